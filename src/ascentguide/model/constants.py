"""Physical constants and the paper's normalisation, each with its unit.

The values are the usual ones of the winged-cone GHV literature (mean Earth
radius, standard gravity, US76), so that results compare across tools.
"""

import math

EARTH_RADIUS_M = 6_371_000.0  # m, mean Earth radius r0 (gravity and normalisation)
G0_MPS2 = 9.80665  # m/s^2, standard gravity g0

# U.S. Standard Atmosphere 1976
US76_EARTH_RADIUS_M = 6_356_766.0  # m, radius for geometric -> geopotential altitude
US76_GAS_CONSTANT = 287.05287  # J/(kg K), specific gas constant of dry air
US76_GAMMA = 1.4  # -, ratio of specific heats
US76_SEA_LEVEL_PRESSURE_PA = 101_325.0  # Pa
US76_SEA_LEVEL_TEMPERATURE_K = 288.15  # K

# Normalisation of the paper's eqs. (4) and (6)
VELOCITY_UNIT_MPS = math.sqrt(G0_MPS2 * EARTH_RADIUS_M)  # m/s, sqrt(g0 r0)
TIME_UNIT_S = math.sqrt(EARTH_RADIUS_M / G0_MPS2)  # s, sqrt(r0/g0)
