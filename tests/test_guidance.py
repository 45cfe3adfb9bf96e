"""The correction guidance at a frozen navigation state (issue 3's acceptance)."""

import casadi as ca
import numpy as np
import pytest

from ascentguide import assemble
from ascentguide.experiments.converge import converge
from ascentguide.guidance.correction.smoothed import active_set
from ascentguide.guidance.correction.smoothing import sigmoid, sigmoid_weighted, softplus
from ascentguide.scenario import load_scenario


@pytest.fixture(scope="module")
def run():
    # 20 steps from the case-4 hindsight optimum, nominal initial state, N = 10, eq. (53).
    return converge(load_scenario(), "case4", 20)


@pytest.fixture(scope="module")
def nominal_reference():
    # The off-line nominal optimum, solved once for the tests that start from it.
    from ascentguide.assemble import solve_offline

    return solve_offline(load_scenario()).trajectory


def test_penalty_decreases_at_every_step(run):
    steps = run["steps"]
    for r in steps:  # Armijo at the eta in force (eq. 24)
        assert r["penalty_after"] <= r["penalty"] + 1e-12
    for a, b in zip(steps, steps[1:]):  # across steps, wherever eta was not raised
        if b["eta"] == a["eta"]:
            assert b["penalty"] <= a["penalty_after"] + 1e-12


def test_penalty_at_one_eta_never_increases(run):
    # The theory (eqs. 22-38) holds eta fixed: judged at the largest eta used, the
    # penalty of the iterates must not rise (measured: monotone over all 20 steps).
    seq = [r["penalty_common_eta"] for r in run["steps"]]
    assert all(b <= a + 1e-12 for a, b in zip(seq, seq[1:]))


def test_optimality_residuals_fall_by_three_orders(run):
    first, last = run["steps"][0], run["steps"][-1]
    assert last["hu_norm"] <= 1e-3 * first["hu_norm"]
    assert last["defect_norm"] <= 1e-3 * first["defect_norm"]
    assert last["w_norm"] < 1e-10


def test_fuel_close_to_the_offline_optimum(run):
    # Measured +0.93 % against the 40-interval Hermite-Simpson optimum (issue 3 allows 1 %);
    # the 0.3 % same-N criterion is not met by eq. (53), see docs/guidance.md.
    assert abs(run["final_fuel_kg"] / run["offline_fuel_kg"] - 1) <= 0.01


def test_delta_p_negative_while_not_optimal(run):
    for r in run["steps"]:
        if r["hu_norm"] > 1e-6 or r["defect_norm"] > 1e-10:
            assert r["delta_p"] < 0


def test_q_within_half_a_percent_of_the_limit(run):
    assert run["steps"][-1]["q_max_pa"] <= 1.005 * 140_000.0


def test_smoothing_functions():
    y = ca.SX.sym("y")
    f = ca.Function(
        "f",
        [y],
        [softplus(y, 50.0), ca.jacobian(softplus(y, 50.0), y), sigmoid(y, 50.0), sigmoid_weighted(y, 50.0)],
    )
    for v in (-0.3, -0.01, 0.0, 0.02, 0.4):
        fp, dfp, s, sw = (float(x) for x in f(v))
        assert fp > max(0.0, v)  # property (3) of eq. (43)
        assert abs(fp - (v + np.log1p(np.exp(-50 * v)) / 50)) < 1e-12  # eq. (43) itself
        assert abs(dfp - 1 / (1 + np.exp(-50 * v))) < 1e-12  # property (1): derivative is eq. (44)
        assert abs(s - dfp) < 1e-12
        assert abs(sw - v * s) < 1e-15
    assert abs(float(f(1e4)[0]) - 1e4) < 1e-9  # no overflow far from the kink


def test_bad_navigation_input_never_corrupts_the_command(nominal_reference):
    # NaN, wrong shape, or a state past E_f: the step keeps its reference and emits the
    # same bounded, finite command; a good state afterwards is corrected as usual.
    from ascentguide.guidance.correction import CorrectionGuidance
    from ascentguide.model.dynamics import si_from_normalised

    scenario = load_scenario()
    nominal = assemble.problem(scenario)
    g = CorrectionGuidance(nominal, nominal_reference, assemble.correction_options(scenario))
    x0 = si_from_normalised(nominal.vehicle, nominal.x0)
    good = g.step(x0)
    for bad in ([np.nan, 1000.0, 0.0, 110_000.0], [1.0, 2.0], [36_000.0, 2100.0, 0.0, 100_000.0]):
        r = g.step(bad)
        assert not r.status.accepted and r.status.message.startswith("rejected")
        u = r.command.control
        assert np.all(np.isfinite(u))
        assert np.all(u >= nominal.u_lower - 1e-15) and np.all(u <= nominal.u_upper + 1e-15)
        assert np.array_equal(u, good.command.control)
    again = g.step(x0).status  # converged: a step, or nothing left to descend
    assert again.message in ("ok", "no descent direction") and np.isfinite(again.penalty_before)


def test_throttle_active_set_puts_the_throttle_on_its_bound_exactly(nominal_reference):
    # The nominal optimum rides full throttle. One correction from its own initial
    # state: with the paper's softplus alone the plan sits ln(mu/nu)/a inside the
    # bound (measured 0.9975 at a = 3000); with the active set it is on it exactly.
    # (The paper's problem, not anchored: anchored, the plan stays on the anchor.)
    import dataclasses

    from ascentguide.guidance.correction import CorrectionGuidance
    from ascentguide.model.dynamics import si_from_normalised

    sc = load_scenario()
    problem, ref = assemble.problem(sc), nominal_reference
    x0 = np.asarray(si_from_normalised(problem.vehicle, problem.x0)).ravel()
    throttle = {}
    for bounds in ("smooth", "active-set"):
        options = dataclasses.replace(assemble.correction_options(sc), throttle_bounds=bounds, anchored=False)
        law = CorrectionGuidance(problem, ref, options)
        for _ in range(3):
            result = law.step(x0)
        assert result.status.accepted
        throttle[bounds] = result.plan.throttle
    assert np.max(np.abs(throttle["active-set"] - 1.0)) < 1e-12
    assert 1e-3 < np.mean(1.0 - throttle["smooth"]) < 5e-3


def test_throttle_pin_rule_on_the_bound_at_the_band_edge_or_free(nominal_reference):
    # The active-set rule at one point (CorrectionOptions: band 5e-3, release 0.1; scaled
    # throttle = throttle): within the band and held by the bound -> onto the bound; within
    # the band but pulled inward by more than the release -> to the band's inner edge;
    # outside the band -> free. Alpha is never pinned.

    sc = load_scenario()
    w_sym = ca.SX.sym("w", 2)
    pin = active_set(
        w_sym, ca.SX.zeros(2), [0.0, 0.0], [1.2, 1.0], assemble.correction_options(sc), controls=(1,)
    )

    def at(throttle, nu):
        mask, dw = pin([0.5, throttle], [0.0, nu])
        return float(mask[0]), float(mask[1]), float(dw[1])

    assert at(0.998, -0.3) == (0.0, 1.0, pytest.approx(0.002, abs=1e-15))
    assert at(0.998, +0.3) == (0.0, 1.0, pytest.approx(0.995 - 0.998, abs=1e-15))
    assert at(0.998, +0.05) == (0.0, 1.0, pytest.approx(0.002, abs=1e-15))  # below the release
    assert at(0.990, -0.3) == (0.0, 0.0, 0.0)  # outside the band
    assert at(0.995, +0.3) == (0.0, 0.0, 0.0)  # on the band's edge: free
    assert at(0.002, +0.3) == (0.0, 1.0, pytest.approx(-0.002, abs=1e-15))  # lower bound


def test_held_bound_curvature_outside_a_bound_only(nominal_reference):
    # At a point with alpha 0.29 deg below its bound (scaled -0.05) the softplus of eq. (45)
    # is linear: its curvature mu a s(1 - s) is 1000 * 300 * 3.1e-7 = 0.09. Held, H_ww(alpha)
    # gains mu a (1/4 - s(1 - s)) = 75000 - 0.09, and nothing else changes: not H_w (the
    # fixed point), not the other blocks, not H_ww at a point inside the bounds. (The
    # eigenvalue floor of H_ww is switched off here: it would hide the difference.)
    import dataclasses

    from ascentguide.guidance.correction import CorrectionGuidance

    sc = load_scenario()
    problem = assemble.problem(sc)
    blocks = {}
    for held in (False, True):
        options = dataclasses.replace(
            assemble.correction_options(sc), held_bound_curvature=held, huu_floor=-1e9
        )
        law = CorrectionGuidance(problem, nominal_reference, options)
        z, lam = law.scaled_plan[1][:, 5], law.scaled_plan[3][:, 5]
        for alpha in (-0.05, 0.3):
            column = law.tpbvp.point(z, [alpha, 0.9], lam, problem.dispersion, np.zeros(6))
            blocks[held, alpha] = law.tpbvp.unpack(column)
    hww = 8  # position of H_ww in the point's blocks
    y = 0.05
    s = 1 / (1 + np.exp(-300 * y))
    extra = 1000 * 300 * (0.25 - s * (1 - s))
    gained = np.asarray(blocks[True, -0.05][hww] - blocks[False, -0.05][hww])
    assert gained == pytest.approx(np.diag([extra, 0.0]), rel=1e-12, abs=1e-9)
    for k in range(len(blocks[True, -0.05])):
        if k != hww:
            assert np.array_equal(np.asarray(blocks[True, -0.05][k]), np.asarray(blocks[False, -0.05][k]))
        assert np.array_equal(np.asarray(blocks[True, 0.3][k]), np.asarray(blocks[False, 0.3][k]))


def test_anchored_guidance_holds_the_offline_optimum_exactly(nominal_reference):
    # With the anchor (the off-line optimum, 40 Hermite-Simpson intervals) made a
    # solution of the N = 10 problem by its tilt and shift, a step from the anchor's
    # own initial state moves nothing (measured 6e-13 in scaled
    # units), and the command is the anchor's u(E) itself, within bounds; without
    # the anchor the same step moves the plan by 0.28 (the mesh and the softplus).
    import dataclasses

    from ascentguide.guidance.correction import CorrectionGuidance
    from ascentguide.model.dynamics import si_from_normalised

    sc = load_scenario()
    problem = assemble.problem(sc)
    x0 = np.asarray(si_from_normalised(problem.vehicle, problem.x0))
    moved = {}
    for anchored in (False, True):
        options = dataclasses.replace(assemble.correction_options(sc), anchored=anchored)
        law = CorrectionGuidance(problem, nominal_reference, options)
        before = [v.copy() for v in law.scaled_plan[1:3]]
        result = law.step(x0)
        moved[anchored] = max(float(np.max(np.abs(a - b))) for a, b in zip(law.scaled_plan[1:3], before))
        assert result.status.accepted
    assert moved[True] < 1e-6
    assert moved[False] > 1e-2
    energies = np.linspace(problem.e0, problem.ef, 57)[:-1]
    anchor_u = np.clip(nominal_reference.control_at(energies), problem.u_lower, problem.u_upper)
    command = np.array([result.command_at(e) for e in energies])
    assert np.max(np.abs(command - anchor_u)) < 1e-6


@pytest.mark.parametrize("peak_now, expected", [(-0.01, (0.25, 0.5625, 2)), (0.02, (0.0, 1.0, 12))])
def test_the_q_filter_cuts_the_step_where_the_plan_would_cross_the_limit(peak_now, expected):
    # Closed form: penalty (1 - l)^2, Armijo accepts l = 1; the trial's q ratio is
    # peak_now + 0.04 l, the margin 0.002. Below it, l <= (0.002 - peak_now) / 0.04 = 0.3 is admissible
    # (l = 0.5^2); above it, no step that lifts the peak further is (l = 0 after 12 halvings).
    # The rule is symbolic (the cycle function's); evaluated here at x = 1.
    from ascentguide.guidance.correction import CorrectionOptions
    from ascentguide.guidance.correction.linesearch import backtrack, peak_filter

    o = CorrectionOptions()
    x = ca.SX.sym("x")
    admissible = peak_filter(peak_now * x, lambda l: peak_now * x + 0.04 * l, 0.002 * x)
    found = backtrack(x, -2.0 * x, lambda l: (x - l) ** 2, o, admissible)
    symbolic = ca.Function("search", [x], [found])(1.0)
    np.testing.assert_allclose(np.asarray(symbolic).ravel(), expected, atol=1e-15)


def test_a_plan_that_stops_converging_is_replanned_from_the_navigated_state():
    # A plan knocked off its solution (scaled states +0.2: violation 4.2) whose steps are forced
    # to fail keeps its violation above replan_violation (3 here: above the undisturbed plan's
    # 2.1 at this state); at the 20th such cycle the law solves eq. (11) from the navigated state
    # and flies its optimum: the plan's fuel is that of solve_energy_domain from the same state
    # on the same 10 intervals (to 1e-6 relative: only the grids' rounding differs), its violation
    # in the law's own eq. (53) is below the threshold (measured 0.33), and the paper's law,
    # which never re-plans, keeps the knocked-off plan.
    from ascentguide.guidance.correction import PAPER, CorrectionGuidance, CorrectionOptions
    from ascentguide.model.dynamics import si_from_normalised
    from ascentguide.offline.collocation import solve_energy_domain

    scenario = load_scenario()
    model = assemble.problem(scenario)
    reference = assemble.solve_reference(scenario).trajectory
    k = len(reference.energy) // 3
    x = np.asarray(si_from_normalised(model.vehicle, reference.state[k]), float).ravel()
    messages = {}
    for name, options in (
        ("replans", CorrectionOptions(anchored=False, replan_violation=3.0)),
        ("paper", CorrectionOptions(**{**PAPER, "replan_violation": 3.0})),
    ):
        law = CorrectionGuidance(model, reference, options)
        assert law.step(x).status.violation < 3.0
        (s, Z, Wp, Lam), *rest = law.snapshot()
        law.restore(((s, Z + 0.2, Wp, Lam), None, None, *rest[2:]))
        law.inject("line_search_failed", 25)
        messages[name] = [law.step(x).status for _ in range(22)]
    replans = [st.message for st in messages["replans"]]
    assert replans[:19] == ["line search failed"] * 19 and replans[19] == "re-planned"
    assert all(st.violation > 3.0 for st in messages["replans"][:20])
    assert messages["replans"][20].violation < 3.0 and replans[20:] == ["line search failed"] * 2
    assert "re-planned" not in [st.message for st in messages["paper"]]
    here = model.starting_at(x[0], x[1], np.degrees(x[2]), x[3], model.dispersion)
    optimum = solve_energy_domain(here, 10, guess=reference, fallback=False)
    assert optimum.success
    assert messages["replans"][19].fuel_kg == pytest.approx(optimum.fuel_kg, rel=1e-6)
