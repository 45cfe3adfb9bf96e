"""Missions other than the paper's: the family of docs/missions.md solves, checks and flies.

Sources: the acceptance of issue 27 (optimize's fuel within 0.3 % of an
independent solve on every solvable mission); the independent solve is the
time domain from its own cold start on twice the mesh.
"""

import json

import numpy as np
import pytest

from ascentguide import assemble
from ascentguide.experiments.flight import fly_case
from ascentguide.experiments.missions import FAMILY, draw_missions, mission_scenario, solve_mission
from ascentguide.scenario import ScenarioError, default_scenario_text, load_scenario, parse_scenario

#: three missions of the family, drawn once with this seed (not chosen by their results)
MISSIONS = draw_missions(3, seed=3)


def test_draws_are_inside_the_family():
    for m in draw_missions(40, seed=2027):
        for name, (lo, hi) in FAMILY.items():
            assert lo <= getattr(m, name) <= hi


@pytest.fixture(scope="module")
def rows():
    return [solve_mission(m) for m in MISSIONS]


def test_family_missions_solve_on_defaults_within_a_third_of_a_percent_of_the_check(rows):
    for row in rows:
        assert row["check_status"] == "Solve_Succeeded", row["name"]
        assert row["optimize_status"] == "Solve_Succeeded", (row["name"], row["optimize_reason"])
        assert abs(row["fuel_difference_percent"]) <= 0.3, row


def test_a_mission_that_needs_the_adaptive_barrier_solves():
    # m13 of docs/missions.md: from the time-domain seed the proximal walk with IPOPT's
    # monotone barrier ends at Restoration_Failed; the adaptive one solves it, measured
    # 3978.10 kg against the check's 3978.10 kg. Bound: the 0.3 %.
    row = solve_mission(draw_missions(40, seed=2027)[13])
    assert row["optimize_status"] == "Solve_Succeeded", row["optimize_reason"]
    assert abs(row["fuel_difference_percent"]) <= 0.3, row


def test_a_family_mission_flies_the_dispersed_case_with_the_default_law():
    scenario = mission_scenario(MISSIONS[0])
    reference = assemble.solve_reference(scenario)
    flown = fly_case(scenario, "cl-10_cd+10", assemble.DEFAULT, reference.trajectory)
    assert flown.outcome == "pass", flown.row["outcome_reason"]
    # the requirement follows the mission's own q limit, +0.5 %
    assert flown.row["q_max_pa"] <= scenario.constraints.q_max_pa * 1.005


def _scenario(old, new):
    text = default_scenario_text()
    assert old in text
    return parse_scenario(text.replace(old, new), "<test>")


def test_the_q_requirement_follows_the_q_limit():
    s = _scenario("q_max_pa = 140000.0", "q_max_pa = 110000.0")
    assert s.requirements.q_max_pa == pytest.approx(110_550.0, rel=1e-12)
    assert load_scenario().requirements.q_max_pa == pytest.approx(140_700.0, rel=1e-12)  # the paper's


def test_an_initial_q_above_the_limit_is_named_without_a_solve():
    # 18 km at 1400 m/s is about 118 kPa (US 1976 atmosphere), above a 100 kPa limit
    s = _scenario(
        "altitude_m = 20000.0\nvelocity_mps = 1000.0", "altitude_m = 18000.0\nvelocity_mps = 1400.0"
    )
    s = s.model_copy(update={"constraints": s.constraints.model_copy(update={"q_max_pa": 100_000.0})})
    reason = assemble.problem(s).plainly_infeasible()
    assert reason is not None and "initial state's dynamic pressure" in reason
    with pytest.raises(assemble.SolveError, match="has no solution: the initial state's dynamic pressure"):
        assemble.solve_offline(s)


def test_a_vehicle_too_heavy_to_climb_is_reported_as_infeasible():
    s = _scenario("initial_mass_kg = 110000.0", "initial_mass_kg = 300000.0")
    with pytest.raises(assemble.SolveError, match="looks infeasible"):
        assemble.solve_offline(s)


def test_optimize_json_is_an_initial_guess(tmp_path):
    from ascentguide.experiments.optimize import optimize_summary
    from ascentguide.reporting.files import write_json

    scenario = load_scenario()
    summary = optimize_summary(scenario)[0]
    write_json(tmp_path / "o.json", summary)
    text = default_scenario_text().replace(
        'initial_guess = "auto"', f'initial_guess = "{tmp_path / "o.json"}"'
    )
    warm = assemble.solve_offline(parse_scenario(text, "<test>"))
    assert warm.success
    # the same optimum from its own solution: fuel to 1e-6 relative (IPOPT tol 1e-10)
    assert warm.fuel_kg == pytest.approx(summary["fuel_kg"], rel=1e-6)
    assert warm.extra["attempts"][0]["method"].startswith("energy domain, warm")


def test_a_bad_initial_guess_file_is_one_line_naming_the_field(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"trajectory": {"energy": [3, 2, 1]}}))
    text = default_scenario_text().replace('initial_guess = "auto"', f'initial_guess = "{bad}"')
    with pytest.raises(ScenarioError, match="optimizer.initial_guess: .*increasing"):
        assemble.solve_offline(parse_scenario(text, "<test>"))


def test_solver_knobs_reach_ipopt():
    # one iteration cannot solve the paper's mission: the failure names the knob and what was tried
    s = _scenario("max_iterations = 500", "max_iterations = 1")
    with pytest.raises(assemble.SolveError, match="max_iterations = 1") as err:
        assemble.solve_offline(s)
    assert "Maximum_Iterations_Exceeded" in str(err.value) and "\n" not in str(err.value)
    assert np.isfinite(s.optimizer.tolerance)
