"""U.S. Standard Atmosphere 1976, 0 to 86 km geometric, written for CasADi.

Every function accepts floats, NumPy arrays or CasADi symbols, so the same
definition serves the plant, the NLP and the generated C code. Layers are
selected with ``casadi.if_else``; temperature is continuous across the layer
boundaries and its slope jumps, as in the standard itself.
"""

from __future__ import annotations

import math

import casadi as ca

from .constants import (
    G0_MPS2,
    US76_EARTH_RADIUS_M,
    US76_GAMMA,
    US76_GAS_CONSTANT,
    US76_SEA_LEVEL_PRESSURE_PA,
    US76_SEA_LEVEL_TEMPERATURE_K,
)

# Geopotential base altitude (m) and lapse rate (K/m) of each layer.
_LAYERS = (
    (0.0, -6.5e-3),
    (11_000.0, 0.0),
    (20_000.0, 1.0e-3),
    (32_000.0, 2.8e-3),
    (47_000.0, 0.0),
    (51_000.0, -2.8e-3),
    (71_000.0, -2.0e-3),
)
TOP_GEOMETRIC_ALTITUDE_M = 86_000.0  # m, top of the layers above


def _base_values():
    """Base temperature (K) and pressure (Pa) of each layer, by the hydrostatic law."""
    bases = []
    temperature, pressure = US76_SEA_LEVEL_TEMPERATURE_K, US76_SEA_LEVEL_PRESSURE_PA
    for i, (h_base, lapse) in enumerate(_LAYERS):
        bases.append((h_base, lapse, temperature, pressure))
        h_top = _LAYERS[i + 1][0] if i + 1 < len(_LAYERS) else 84_852.0
        temperature, pressure = _layer(h_top, h_base, lapse, temperature, pressure)
    return tuple(bases)


def _layer(h, h_base, lapse, t_base, p_base):
    dh = h - h_base
    if lapse == 0.0:
        return t_base, p_base * _exp(-G0_MPS2 * dh / (US76_GAS_CONSTANT * t_base))
    temperature = t_base + lapse * dh
    return temperature, p_base * (t_base / temperature) ** (G0_MPS2 / (US76_GAS_CONSTANT * lapse))


def _exp(x):
    return math.exp(x) if isinstance(x, float) else ca.exp(x)


_BASES = _base_values()


def geopotential_altitude_m(altitude_m):
    """Geopotential altitude H = r z / (r + z) of a geometric altitude z (m)."""
    return US76_EARTH_RADIUS_M * altitude_m / (US76_EARTH_RADIUS_M + altitude_m)


#: per layer: base altitude, lapse rate, base temperature, base pressure, the
#: gradient law's exponent g0 / (R L) and the isothermal law's R T_b
_CONSTANTS = tuple(
    (h_base, lapse, t_base, p_base)
    + (G0_MPS2 / (US76_GAS_CONSTANT * lapse) if lapse else 0.0, US76_GAS_CONSTANT * t_base)
    for h_base, lapse, t_base, p_base in _BASES
)


def temperature_pressure(altitude_m):
    """Temperature (K) and pressure (Pa) at a geometric altitude (m).

    The layer's constants are selected first and the two laws evaluated
    once, so a symbolic altitude costs one power and one exponential, and
    its derivatives go through no untaken layer.
    """
    h = geopotential_altitude_m(altitude_m)
    # Start from the top layer and select each lower one below its top.
    h_base, lapse, t_base, p_base, exponent, rt_base = _CONSTANTS[-1]
    for layer, (h_top, *_) in zip(_CONSTANTS[-2::-1], _BASES[:0:-1]):
        below = h < h_top
        h_base, lapse, t_base, p_base, exponent, rt_base = (
            ca.if_else(below, new, old)
            for new, old in zip(layer, (h_base, lapse, t_base, p_base, exponent, rt_base))
        )
    dh = h - h_base
    temperature = t_base + lapse * dh
    gradient = p_base * (t_base / temperature) ** exponent
    isothermal = p_base * ca.exp(-G0_MPS2 * dh / rt_base)
    return temperature, ca.if_else(lapse == 0, isothermal, gradient)


def density_kgpm3(altitude_m):
    """Air density (kg/m^3) at a geometric altitude (m)."""
    temperature, pressure = temperature_pressure(altitude_m)
    return pressure / (US76_GAS_CONSTANT * temperature)


def speed_of_sound_mps(altitude_m):
    """Speed of sound (m/s) at a geometric altitude (m)."""
    temperature, _ = temperature_pressure(altitude_m)
    return ca.sqrt(US76_GAMMA * US76_GAS_CONSTANT * temperature)


_h = ca.SX.sym("altitude_m")
#: Compiled numeric atmosphere: altitude (m) -> (density kg/m^3, speed of sound m/s).
atmosphere_function = ca.Function(
    "us76", [_h], [density_kgpm3(_h), speed_of_sound_mps(_h)], ["altitude_m"], ["rho", "a"]
)
