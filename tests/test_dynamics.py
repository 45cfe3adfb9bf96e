"""The three forms of the equations of motion agree with each other."""

import casadi as ca
import numpy as np
import pytest

from ascentguide import assemble
from ascentguide.model.constants import TIME_UNIT_S
from ascentguide.model.dynamics import (
    Dynamics,
    energy,
    normalised_from_si,
    si_from_normalised,
    state_from_si,
    with_q_margin,
)
from ascentguide.model.vehicle import ghv
from ascentguide.scenario import load_scenario


def _random_states(rng, n):
    """Valid states over the flight envelope: 17-36 km, 1000-2000 m/s, |gamma| < 10 deg."""
    return [
        (
            rng.uniform(17e3, 36e3),
            rng.uniform(1000, 2000),
            rng.uniform(-10, 10),
            rng.uniform(100e3, 110e3),
            rng.uniform(0, np.radians(12)),
            rng.uniform(0.2, 1.0),
        )
        for _ in range(n)
    ]


def test_energy_domain_is_time_domain_over_energy_rate():
    # Eq. (9) against eq. (1): d x_n/dE = (d x_n/dtau) / (dE/dtau), with dE/dtau taken
    # independently as the chain rule of E = V^2/2 - 1/R along the time-domain rates.
    vehicle = ghv()
    dyn = Dynamics(vehicle)
    p = [0.9, 1.1, 1.0, 1.0, 1.0, 1.0]
    rng = np.random.default_rng(1)
    for h, v, gamma, m, alpha, phi in _random_states(rng, 50):
        x_si = np.array([h, v, np.radians(gamma), m])
        u = [alpha, phi]
        rates_si = np.asarray(dyn.time_si(x_si, u, p)).ravel()
        x = state_from_si(vehicle, h, v, gamma, m)
        # normalised rates by hand from the SI ones (eqs. 4 and 6)
        scale = np.array(
            [1 / 6_371_000.0, 1 / np.sqrt(9.80665 * 6_371_000.0), 1.0, 1 / vehicle.initial_mass_kg]
        )
        rates_n = TIME_UNIT_S * scale * rates_si
        de_dtau = x[1] * rates_n[1] + rates_n[0] / x[0] ** 2
        expected = rates_n / de_dtau
        got = np.asarray(dyn.energy(x, u, p)).ravel()
        assert np.allclose(got, expected, rtol=1e-10, atol=1e-10 * np.abs(expected).max())
        # and eq. (9)'s dE/dtau = V a_T
        assert abs(float(dyn.outputs(x, u, p)[2]) / de_dtau - 1) < 1e-10


def test_normalisation_round_trip():
    vehicle = ghv()
    x_si = np.array([23_456.7, 1_543.2, np.radians(3.21), 104_321.0])
    back = si_from_normalised(vehicle, normalised_from_si(vehicle, x_si))
    assert np.allclose(back, x_si, rtol=1e-14)
    sym = normalised_from_si(vehicle, ca.DM(x_si))
    assert np.allclose(np.asarray(sym).ravel(), normalised_from_si(vehicle, x_si), rtol=1e-15)


def test_energy_definition():
    # Eq. (8) at Table 1's initial state, by hand: V = 1000 / sqrt(g0 r0), R = 1 + 20/6371.
    x = state_from_si(ghv(), 20_000.0, 1_000.0, 0.0, 110_000.0)
    v = 1000.0 / np.sqrt(9.80665 * 6_371_000.0)
    assert abs(float(energy(x)) - (v**2 / 2 - 1 / (1 + 20 / 6371))) < 1e-15


def test_dispersion_is_a_parameter_not_a_new_model():
    # CL -10 % and CD +10 % change lift and drag by exactly those factors.
    vehicle = ghv()
    dyn = Dynamics(vehicle)
    x = state_from_si(vehicle, 25_000.0, 1_500.0, 2.0, 105_000.0)
    u = [np.radians(4.0), 1.0]
    nominal = np.asarray(dyn.normalised(x, u, [1, 1, 1, 1, 1, 1])).ravel()
    no_thrust = [0.0, 0.0]  # throttle 0 and alpha 0: only drag acts along the path
    d1 = np.asarray(dyn.normalised(x, no_thrust, [1, 1, 1, 1, 1, 1])).ravel()
    d2 = np.asarray(dyn.normalised(x, no_thrust, [1, 1.1, 1, 1, 1, 1])).ravel()
    gravity = -np.sin(x[2]) / x[0] ** 2
    assert abs((d2[1] - gravity) / (d1[1] - gravity) - 1.1) < 1e-12
    assert not np.allclose(nominal, np.asarray(dyn.normalised(x, u, [0.9, 1.1, 1, 1, 1, 1])).ravel())


def test_an_isp_bias_changes_the_fuel_flow_alone():
    # Eq. (1): dm/dt = -T / (Isp g0). Isp +3 % divides the fuel flow by 1.03 and leaves the
    # other rates as they were; thrust +3 % multiplies the fuel flow by 1.03 too (same Isp).
    vehicle = ghv()
    dyn = Dynamics(vehicle)
    x_si = [25_000.0, 1_500.0, np.radians(2.0), 105_000.0]
    u = [np.radians(4.0), 0.8]
    nominal = np.asarray(dyn.time_si(x_si, u, [1, 1, 1, 1, 1, 1])).ravel()
    isp = np.asarray(dyn.time_si(x_si, u, [1, 1, 1, 1, 1.03, 1])).ravel()
    thrust = np.asarray(dyn.time_si(x_si, u, [1, 1, 1, 1.03, 1, 1])).ravel()
    assert isp[3] == pytest.approx(nominal[3] / 1.03, rel=1e-14)
    assert np.array_equal(isp[:3], nominal[:3])
    assert thrust[3] == pytest.approx(nominal[3] * 1.03, rel=1e-14)


def test_fast_call_is_bit_identical_and_returns_fresh_arrays():
    # The plant's buffered right-hand side must be the same virtual machine, exactly,
    # and each call must return its own array (the integrator keeps earlier stages).
    from ascentguide.model.dynamics import FastCall
    from ascentguide.scenario import load_scenario

    problem = assemble.problem(load_scenario(), "case4")
    slow, fast = problem.dynamics.time_si, FastCall(problem.dynamics.time_si)
    rng = np.random.default_rng(1)
    first = None
    for _ in range(50):
        x = np.array([rng.uniform(15e3, 40e3), rng.uniform(800, 2200), rng.uniform(-0.1, 0.1), 1.05e5])
        u = np.array([rng.uniform(0.0, 0.2), rng.uniform(0.0, 1.0)])
        out = fast(x, u, problem.dispersion)
        assert np.array_equal(out, np.asarray(slow(x, u, problem.dispersion)).ravel())
        if first is None:
            first, kept = out, out.copy()
    assert np.array_equal(first, kept)


def test_fast_call_is_safe_across_threads():
    # One FastCall object, four threads evaluating different states at once: each must
    # get its own state's derivative (a shared buffer would mix them up).
    from concurrent.futures import ThreadPoolExecutor

    from ascentguide.model.dynamics import FastCall
    from ascentguide.scenario import load_scenario

    problem = assemble.problem(load_scenario())
    fast, slow = FastCall(problem.dynamics.time_si), problem.dynamics.time_si
    u = np.array([0.05, 1.0])

    def run(k):
        x = np.array([20e3 + 1e3 * k, 1000.0 + 100 * k, 0.01 * k, 1.1e5])
        results = [fast(x, u, problem.dispersion) for _ in range(2000)]
        expected = np.asarray(slow(x, u, problem.dispersion)).ravel()
        return all(np.array_equal(r, expected) for r in results)

    with ThreadPoolExecutor(4) as pool:
        assert all(pool.map(run, range(4)))


def test_the_q_limit_sees_the_density_shear_the_forces_see():
    # The path constraint C = q / q_max - 1 (eq. 43's q) and the forces' q are one density:
    # scale x (1 + (shear - 1) per km above 20 km) x US 1976. Oracle: ambiance's density at
    # 25 km, shear -2 %/km (factor 0.90), scale 1.03. Found missing from C: a plan under an
    # estimated shear held q against the unsheared density and flew 1.1 % above q_max.
    import ambiance

    problem = assemble.problem(load_scenario())
    x = state_from_si(problem.vehicle, 25_000.0, 1_500.0, 2.0, 105_000.0)
    p = [1.0, 1.0, 1.03, 1.0, 1.0, 0.98]
    rho = float(ambiance.Atmosphere(25_000.0).density[0]) * 1.03 * (1 - 0.02 * 5)
    expected = 0.5 * rho * 1_500.0**2
    q_constraint = (float(problem.c(x, p)) + 1.0) * problem.q_max_pa
    q_forces = float(problem.dynamics.outputs(x, [0.05, 1.0], p)[0])
    assert q_constraint == pytest.approx(expected, rel=1e-4)  # the atmosphere's own bound against ambiance
    assert q_forces == pytest.approx(q_constraint, rel=1e-14)


def test_a_q_margin_raises_the_q_limits_q_and_leaves_the_forces():
    # with_q_margin(p, k): density x k, lift, drag and thrust / k. The scramjet's thrust is
    # linear in the density (T = 0.5 phi Isp rho v g0 C_T), so every rate of eq. (1) is the
    # same to rounding, and the path constraint's q is k times higher. Found needed: the air
    # data's density margin as a density factor moved the forces too, and a plan that held q
    # missed the flight path at E_f by -0.254 deg (docs/robustness.md's fault table).
    problem = assemble.problem(load_scenario())
    x = state_from_si(problem.vehicle, 25_000.0, 1_500.0, 2.0, 105_000.0)
    u = [np.radians(4.0), 0.8]
    p = np.array([0.93, 1.06, 1.02, 0.97, 1.01, 0.99])
    margined = with_q_margin(p, 1.04)
    assert np.asarray(problem.dynamics.normalised(x, u, margined)).ravel() == pytest.approx(
        np.asarray(problem.dynamics.normalised(x, u, p)).ravel(), rel=1e-13
    )
    q_ratio = (float(problem.c(x, margined)) + 1.0) / (float(problem.c(x, p)) + 1.0)
    assert q_ratio == pytest.approx(1.04, rel=1e-13)
    assert margined[[4, 5]].tolist() == p[[4, 5]].tolist()
