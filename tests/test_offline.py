"""The off-line optimum: cross-checked, re-integrated, and mesh-converged."""

import numpy as np
import pytest

from ascentguide import assemble
from ascentguide.experiments.optimize import optimize_summary
from ascentguide.model.problem import AscentProblem
from ascentguide.offline import solve_energy_domain
from ascentguide.scenario import load_scenario


@pytest.fixture(scope="module")
def nominal():
    summary, problem, traj, series = optimize_summary(load_scenario())
    return summary, problem, traj, series


def test_energy_and_time_domain_agree_on_fuel(nominal):
    s = nominal[0]
    assert s["status"] == "Solve_Succeeded" and s["time_domain_status"] == "Solve_Succeeded"
    assert abs(s["time_domain_fuel_kg"] / s["fuel_kg"] - 1) <= 0.002  # issue 2: 0.2 %


def test_terminal_conditions_and_q_limit(nominal):
    s = nominal[0]
    assert abs(s["final_altitude_m"] - 35_000.0) < 1e-3
    assert abs(s["final_velocity_mps"] - 2_000.0) < 1e-3  # follows from E_f and R_f
    assert abs(s["final_flight_path_deg"]) < 1e-6
    assert s["q_max_pa"] <= 140_140.0


def test_reintegration_matches_the_optimum(nominal):
    # Explicit time-domain integration (DOP853, rtol 1e-10) of the optimal u(E).
    r = nominal[0]["reintegration_error"]
    assert r["reached_final_energy"]
    assert abs(r["altitude_m"]) <= 100.0
    assert abs(r["velocity_mps"]) <= 1.0
    assert abs(r["flight_path_deg"]) <= 0.1


def test_controls_within_bounds(nominal):
    _, problem, traj, _ = nominal
    assert np.all(traj.control >= problem.u_lower - 1e-8)
    assert np.all(traj.control <= problem.u_upper + 1e-8)


def test_fuel_converges_with_the_mesh():
    # Hermite-Simpson at 20, 40 and 80 intervals: fuel within 0.05 % of the finest.
    problem = AscentProblem()
    fuel = {n: solve_energy_domain(problem, n).fuel_kg for n in (20, 40, 80)}
    assert all(abs(f / fuel[80] - 1) < 5e-4 for f in fuel.values()), fuel


def test_costates_make_the_hamiltonian_stationary_where_alpha_is_free():
    # The costates handed to the guidance come from the NLP's defect multipliers
    # (lambda = -nu). Where alpha is off its bound, dH/d alpha = 0 must hold with
    # them, pointwise and independently of any mesh. Measured: max |H_alpha| 0.003
    # (scaled H per scaled alpha) over the off-line grid; with the multipliers'
    # sign (the bug this guards against) it was 0.78.
    from ascentguide.guidance.correction import CorrectionGuidance
    from ascentguide.guidance.correction.smoothed import COST_SCALE
    from ascentguide.model.problem import U_SCALE, X_OFFSET, X_SCALE

    scenario = load_scenario()
    ref = solve_energy_domain(assemble.problem(scenario), scenario.optimizer.intervals).trajectory
    law = CorrectionGuidance(assemble.problem(scenario), ref, assemble.correction_options(scenario))
    Z, W = ((ref.state - X_OFFSET) / X_SCALE).T, (ref.control / U_SCALE).T
    L = (ref.costate * X_SCALE / COST_SCALE).T
    free = np.degrees(ref.control[:, 0]) > 0.05
    h_alpha = [
        float(np.asarray(law.tpbvp.point(Z[:, j], W[:, j], L[:, j], law.dispersion, np.zeros(6)))[-2, 0])
        for j in np.flatnonzero(free)
    ]
    assert np.max(np.abs(h_alpha)) < 0.01


def test_one_nlp_serves_a_search_over_other_targets_limits_and_dispersions():
    # A search's NLP (offline.collocation.energy_domain_nlp, search=True) is built once for a
    # vehicle and mesh, the dispersion, the q limit and the target its parameters, and expanded
    # to SX. Built for one problem, it must solve another to that problem's own W and C (eq. 11),
    # and to the optimum of the problem's own NLP (MX, its constants in it): measured the same fuel
    # to the bit; 1e-9 allows for the two graphs' rounding on another platform.
    from ascentguide.offline import collocation

    a = AscentProblem(vehicle_key="test-ghv")
    b = AscentProblem(
        vehicle_key="test-ghv",
        target_altitude_m=33_000.0,
        target_flight_path_deg=0.5,
        q_max_pa=120_000.0,
        dispersion=[1.05, 0.95, 1.02, 0.97, 1.0, 1.0],
    )
    solve_energy_domain(a, 20, search=True)
    nlp = collocation.energy_domain_nlp(b, 20, search=True)
    assert nlp is collocation.energy_domain_nlp(a, 20, search=True)
    shared = solve_energy_domain(b, 20, search=True)
    own = solve_energy_domain(b, 20)
    assert shared.success and shared.fuel_kg == pytest.approx(own.fuel_kg, rel=1e-9)
    traj = shared.trajectory
    assert traj.altitude_m[-1] == pytest.approx(33_000.0, abs=1e-3)
    assert traj.flight_path_deg[-1] == pytest.approx(0.5, abs=1e-6)
    q_ratio = np.asarray(b.c.map(traj.energy.size)(traj.state.T, b.dispersion)).ravel()
    assert q_ratio.max() <= 1e-6  # IPOPT's constraint tolerance, scaled by q_max
    assert q_ratio.max() >= -1e-3  # and the lower limit binds: a 140 kPa limit would leave it slack
