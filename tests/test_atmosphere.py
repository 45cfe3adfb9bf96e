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


def test_second_derivative_evaluates_one_layer_law():
    # The layer's constants are selected before the law is evaluated, so the density's second
    # derivative in altitude, as the guidance's Hessians use it, holds one exponential and the
    # power of one layer. Counted at commit 2c209e2: 290 instructions, 4 powers, 1 exp; with
    # every layer's law evaluated and selected after (before it): 505, 20 and 2.
    h = ca.SX.sym("h")
    f = ca.Function("d2rho", [h], [ca.hessian(density_kgpm3(h), h)[0]])
    ops = [f.instruction_id(k) for k in range(f.n_instructions())]
    assert sum(op in (ca.OP_POW, ca.OP_CONSTPOW) for op in ops) <= 4
    assert sum(op == ca.OP_EXP for op in ops) == 1
    assert f.n_instructions() <= 300
