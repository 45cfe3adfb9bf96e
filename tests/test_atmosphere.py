"""US 1976 atmosphere against the independent `ambiance` implementation."""

import ambiance
import casadi as ca
import numpy as np

from ascentguide.model.atmosphere import atmosphere_function, density_kgpm3


def test_matches_ambiance_at_60_altitudes():
    # Oracle: ambiance 1.3 (ICAO/US 1976), geometric altitude input.
    altitude = np.linspace(0.0, 47_000.0, 60)
    rho, a = (np.asarray(v).ravel() for v in atmosphere_function(altitude.reshape(1, -1)))
    ref = ambiance.Atmosphere(altitude)
    assert np.max(np.abs(rho / ref.density - 1)) <= 1e-4
    assert np.max(np.abs(a / ref.speed_of_sound - 1)) <= 1e-5


def test_density_at_20_km_matches_reference_file():
    # ghv-vehicle-model.md: rho = 0.08891 kg/m^3 at 20 km.
    assert abs(float(atmosphere_function(20_000.0)[0]) - 0.08891) < 5e-6


def test_casadi_derivative_matches_finite_difference():
    h = ca.SX.sym("h")
    drho = ca.Function("drho", [h], [ca.jacobian(density_kgpm3(h), h)])
    for z in (5_000.0, 25_000.0, 40_000.0):  # inside layers, away from the kinks
        step = 0.5
        fd = (float(atmosphere_function(z + step)[0]) - float(atmosphere_function(z - step)[0])) / (2 * step)
        assert abs(float(drho(z)) / fd - 1) < 1e-6
