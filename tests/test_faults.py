"""Faults injected into case 1 with the default law: the flight lands or ends with a clear status,
no command is ever non-finite or outside its bounds, and the cycle statuses say what acted."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from ascentguide import assemble
from ascentguide.experiments.campaign import navigation
from ascentguide.experiments.flight import fly_case
from ascentguide.experiments.hindsight import landing_passes
from ascentguide.scenario import FaultSpec, load_scenario

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def base():
    scenario = load_scenario()
    return scenario, assemble.solve_reference(scenario).trajectory


@pytest.fixture(scope="module")
def stress():
    scenario = load_scenario(Path(__file__).parents[1] / "examples" / "stress.toml")
    return scenario, assemble.law_references(scenario, (assemble.DEFAULT,))[assemble.DEFAULT]


def stress_draw(stress, seed, run):
    """Run ``run`` of a 230-run campaign of the stress envelope on ``seed``: its draw, and a
    function that flies it with the default law (again on each call, as the campaign does)."""
    from ascentguide.experiments.campaign import fly_drawn
    from ascentguide.experiments.sampling import draw

    scenario, reference = stress
    drawn = draw(scenario.dispersions, 230, seed)[run]
    return drawn, lambda: fly_drawn(scenario, run, drawn, assemble.DEFAULT, seed, reference)


def fly_with(base, noisy=False, fallback_after_cycles=0, **fault):
    scenario, reference = base
    guidance = scenario.guidance.model_copy(update={"fallback_after_cycles": fallback_after_cycles})
    scenario = scenario.model_copy(update={"faults": [FaultSpec(**fault)], "guidance": guidance})
    nav = navigation(scenario, 1, 0) if noisy else None
    flown = fly_case(scenario, "case1", assemble.DEFAULT, reference, navigation=nav)
    flight, row = flown.flight, flown.row
    model = assemble.problem(scenario)
    assert np.all(np.isfinite(flight.command))
    assert np.all(flight.command >= model.u_lower) and np.all(flight.command <= model.u_upper)
    assert row["outcome"] != "bad_command" and row["outcome"] != "error"
    assert row["outcome"] == "pass" or row["outcome_reason"]  # a clear status either way
    statuses = [c.get("status") for c in flight.cycles]
    return row, statuses


def test_a_navigation_dropout_is_coasted_through(base):
    row, statuses = fly_with(base, kind="navigation_dropout", time_s=40.0, cycles=5)
    assert statuses.count("navigation_invalid") == 5 and row["cycles_navigation_invalid"] == 5
    assert row["outcome"] == "pass"  # measured: 0.1 m, -0.005 deg (no fault: the same)


def test_a_spike_and_a_stale_state_are_rejected(base):
    row, statuses = fly_with(base, kind="navigation_spike", time_s=40.0, altitude_m=3000.0)
    assert statuses.count("navigation_invalid") == 1 and row["outcome"] == "pass"
    row, statuses = fly_with(base, kind="navigation_stale", time_s=40.0, cycles=4)
    assert statuses.count("navigation_invalid") == 4 and row["outcome"] == "pass"


def test_noise_and_bias_steps_end_with_a_status(base):
    # Five times the navigation noise from 40 s: measured pass, 9.4 m, -0.097 deg (AMD EPYC; 8.4 m,
    # -0.074 deg on an Intel Xeon with the end game before, benchmarks/faults_table.py). The thrust-step
    # test estimates the noise it sums over (docs/robustness.md); sized on the scenario's noise
    # alone it fired on noise and this flight ended 2.8 km low (terminal_miss).
    row, statuses = fly_with(base, noisy=True, kind="navigation_noise_step", time_s=40.0, factor=5.0)
    assert row["cycles"] > 300 and row["outcome"] == "pass"
    # A +100 m altitude step from 40 s: the innovation gate rejects it for gate_reset_cycles (3)
    # cycles, then takes it (a step the model cannot explain is planned from).
    row, statuses = fly_with(base, kind="navigation_bias_step", time_s=40.0, altitude_m=100.0)
    assert statuses.count("navigation_invalid") == 3


def test_the_innovation_gate_rejects_a_spike_a_physical_rate_allows(base):
    # +500 m at 45 s: within the physical rate (4 km/s vertical, 200 m margin), but 3700 sigma
    # from the model's one-cycle prediction (measured): rejected for that cycle alone, and the
    # law does not plan from it (measured: pass, +0.1 m).
    row, statuses = fly_with(base, kind="navigation_spike", time_s=45.0, altitude_m=500.0)
    assert statuses.count("navigation_invalid") == 1 and row["outcome"] == "pass"


def test_a_thrust_loss_and_a_density_shear_end_with_a_status(base):
    # 15 % of the thrust lost from 60 s: the estimator's step test returns the thrust factor's
    # variance to its prior and the estimate relearns it (measured: pass, 0.1 m, 0.000 deg;
    # 4.1 km low with no thrust estimate)
    row, _ = fly_with(base, kind="thrust_loss", time_s=60.0, fraction=0.15)
    assert row["outcome"] == "pass"
    # 2 % denser per km below 20 km, thinner above, no air data: the rival estimator, which learns
    # the shear, flies from early on (measured: pass, +0.1 m, 139.96 kPa; 5984 m low without it)
    row, _ = fly_with(base, kind="density_shear", per_km=-0.02)
    assert row["outcome"] == "pass"


def test_without_air_data_the_estimator_with_the_shear_flies_where_the_shear_is_real(base):
    # Perfect navigation, no air data (closedloop._Guided.weigh_the_rival). In a -1 %/km shear the
    # estimator that also learns the shear is the likelier within seconds and flies (measured: the
    # model's shear -1.0000 %/km at the end, pass, +0.1 m, 139.83 kPa; without it -909 m, 141.98
    # kPa). A +50 m altitude step at 30 s, which that estimator takes for a shear of +13 %/km, it
    # explains better for one cycle only: the estimator without the shear flies throughout (the
    # model's shear stays 0) and the flight is as without the rival (-50.1 m, 139.73 kPa: within
    # the 140.7 kPa requirement, the q margin holding the step the gate took, docs/robustness.md).
    row, modelled = _shear_modelled(base, kind="density_shear", per_km=-0.01)
    assert row["outcome"] == "pass" and abs(modelled[-1] + 0.01) < 1e-4
    row, modelled = _shear_modelled(base, kind="navigation_bias_step", time_s=30.0, altitude_m=50.0)
    assert max(abs(b) for b in modelled) == 0.0
    assert abs(row["dr_f_m"] + 50.1) < 1.0 and row["q_max_pa"] < 140.7e3


def test_a_flight_judged_at_the_navigated_final_energy_ends_where_the_vehicle_ends_its_ascent(base):
    # A +2 m/s speed bias from 40 s (benchmarks/navigated_end.py). Ended at the true E_f the flight
    # path has turned for 1.38 s past the navigated E_f: measured -0.319 deg. With [requirements]
    # judged_at = "navigated" the flight ends where the navigated energy reaches E_f, on the target's
    # altitude and flight path (measured +0.05 m, -0.000 deg) and 2 m/s slow (-2.0002 m/s): the bias.
    scenario, reference = base
    fault = FaultSpec(kind="navigation_bias_step", time_s=40.0, velocity_mps=2.0)
    requirements = scenario.requirements.model_copy(update={"judged_at": "navigated"})
    for judged, update in (("true", {}), ("navigated", {"requirements": requirements})):
        faulty = scenario.model_copy(update={"faults": [fault], **update})
        row = fly_case(faulty, "case1", assemble.DEFAULT, reference).row
        if judged == "true":
            assert row["dgamma_f_deg"] < -0.25 and abs(row["dv_f_mps"]) < 0.1
        else:
            assert abs(row["dgamma_f_deg"]) < 0.01 and abs(row["dr_f_m"]) < 1.0
            assert row["dv_f_mps"] == pytest.approx(-2.0, abs=0.01)


def _shear_modelled(base, **fault):
    """Case 1 with the default law and one fault: its row, and the model's shear (per km) each cycle."""
    scenario, reference = base
    faulty = scenario.model_copy(update={"faults": [FaultSpec(**fault)]})
    flown = fly_case(faulty, "case1", assemble.DEFAULT, reference)
    return flown.row, [
        c["density_shear_scale"] - 1.0 for c in flown.flight.cycles if "density_shear_scale" in c
    ]


def test_forced_solve_and_line_search_failures_keep_the_plan_then_the_safe_law_flies(base):
    row, statuses = fly_with(base, kind="solve_failure", time_s=40.0, cycles=3)
    assert statuses.count("singular_system") == 3 and row["outcome"] == "pass"
    row, statuses = fly_with(base, kind="line_search_failure", time_s=40.0, cycles=8, fallback_after_cycles=5)
    # the fifth failed cycle in a row hands over to the tracking law (its cycle and the three
    # failures left are flown by it, marked fallback), until three good cycles of the primary
    assert statuses.count("line_search_failed") == 4 and statuses.count("fallback") == 6
    first = statuses.index("line_search_failed")
    assert statuses[first : first + 12] == ["line_search_failed"] * 4 + ["fallback"] * 6 + ["ok"] * 2
    assert row["outcome"] == "pass"


def test_a_guidance_exception_is_a_bad_cycle_not_a_lost_flight(base):
    row, statuses = fly_with(base, kind="guidance_exception", time_s=40.0, cycles=2)
    assert statuses.count("fallback") == 2 and row["outcome"] == "pass"


def test_a_fault_time_drawn_per_flight_is_in_its_range_and_replays():
    # time_max_s: the time is uniform in [time_s, time_max_s], from the flight's own stream, so
    # one seed gives one time (a replay) and 200 seeds cover the range (Kolmogorov-Smirnov
    # against the uniform law, p > 0.01).
    from scipy import stats

    from ascentguide.faults import Faults

    spec = FaultSpec(kind="thrust_loss", time_s=20.0, time_max_s=100.0, fraction=0.15)
    times = [Faults([spec], 0.3, seed=s).specs[0].time_s for s in range(200)]
    assert all(20.0 <= t <= 100.0 for t in times)
    assert Faults([spec], 0.3, seed=7).specs[0].time_s == Faults([spec], 0.3, seed=7).specs[0].time_s
    assert stats.kstest(times, stats.uniform(loc=20.0, scale=80.0).cdf).pvalue > 0.01
    fixed = FaultSpec(kind="thrust_loss", time_s=60.0, fraction=0.15)
    assert Faults([fixed], 0.3, seed=3).specs[0] is fixed


def test_a_sheared_flights_recorded_q_is_the_plants():
    # The recorded q is the true vehicle's: with a density shear it must equal the plant's own
    # q at each flown state (it ignored the shear before, so +0.3 %/km read about 2 % low at 27 km).
    from ascentguide.closedloop import Flight
    from ascentguide.experiments.flight import flight_record
    from ascentguide.model.plant import Plant

    truth = assemble.problem(load_scenario(), "case1")
    plant = Plant(truth)
    plant.dispersion[5] = 1.003  # the density_shear_scale: +0.3 %/km
    x_si = np.array([[20_000.0, 1000.0, 0.0, 110_000.0], [27_000.0, 1500.0, 0.05, 108_000.0]])
    flight = Flight(t_s=np.array([0.0, 30.0]), x_si=x_si, command=np.array([[0.05, 1.0], [0.04, 1.0]]))
    flight.density_shear_per_km = 0.003
    q = flight_record(truth, flight)["q_pa"]
    np.testing.assert_allclose(q, [plant.dynamic_pressure_pa(x) for x in x_si], rtol=1e-12)
    assert q[1] / flight_record(truth, Flight(flight.t_s, x_si, flight.command))["q_pa"][1] == pytest.approx(
        1.021, abs=1e-12
    )  # 1 + 0.003 (27 - 20): the shear's factor at 27 km


def test_the_best_landing_after_a_late_thrust_loss_bounds_the_laws_miss(base):
    # Thrust -15 % from 110 s, case 1: the target is out of reach, so the hindsight is the least
    # weighted miss sqrt((dh / 100 m)^2 + (dgamma / 0.25 deg)^2) from the true state at the loss,
    # the loss known (best_landing_after). The flight itself reaches E_f from there, so the best is
    # no worse than the flight's own miss; and the law is within twice it (issue 29). Measured: the
    # law -82.1 m, -1.297 deg (5.25); the best found -20.3 m, -1.224 deg (4.90).
    from ascentguide.experiments.hindsight import best_landing_after
    from ascentguide.offline.landing import weighted_miss

    scenario, reference = base

    def fly_loss(time_s):
        faulty = scenario.model_copy(
            update={"faults": [FaultSpec(kind="thrust_loss", time_s=time_s, fraction=0.15)]}
        )
        return fly_case(faulty, "case1", assemble.DEFAULT, reference)

    flown = fly_loss(110.0)
    p = assemble.problem(scenario, "case1").dispersion.copy()
    p[3] *= 0.85
    best = best_landing_after(scenario, "case1", flown.record, 110.0, p)
    law = weighted_miss(flown.row["dr_f_m"], flown.row["dgamma_f_deg"])
    assert best.success and 1.0 < best.weighted_miss <= law <= 2 * best.weighted_miss
    # 60 s before the end the target is still reachable: the off-line optimum to it converges,
    # and its controls, flown from the truth at the loss, land within the requirements
    early = fly_loss(60.0)
    target = best_landing_after(scenario, "case1", early.record, 60.0, p)
    assert target.status.startswith("target reachable") and landing_passes(scenario, target)
    assert early.outcome == "pass"


def test_a_landing_is_judged_by_the_flight_of_its_controls(base):
    # offline.landing.reflown flies a landing's u(E) explicitly (DOP853) from its start. The
    # reference's flight (the nominal optimum on 120 intervals) lands within the re-integration
    # tolerances of tests/test_offline.py (100 m, 0.1 deg; measured: -2.6 m, +0.012 deg); the same
    # trajectory with the throttle cut to zero claims the same end at its nodes but never
    # reaches E_f, and is no landing.
    import dataclasses

    from ascentguide.offline.landing import Landing, reflown

    scenario, reference = base
    problem = assemble.problem(scenario)
    claimed = Landing(0.0, 0.0, 0.0, True, "Solve_Succeeded", reference)
    flown = reflown(problem, claimed)
    assert flown.success and abs(flown.altitude_miss_m) < 100.0 and abs(flown.flight_path_miss_deg) < 0.1
    assert landing_passes(scenario, flown)
    idle = reference.control.copy()
    idle[:, 1] = 0.0
    coasting = reflown(
        problem, dataclasses.replace(claimed, trajectory=dataclasses.replace(reference, control=idle))
    )
    assert (
        not coasting.success and coasting.weighted_miss == np.inf and not landing_passes(scenario, coasting)
    )


def test_the_stress_envelopes_reachable_target_after_a_loss_was_an_optimum_that_does_not_fly(stress):
    # Stress seed 6202's run 217 (thrust -15 % at 75.7 s): the off-line optimum to the target from
    # the truth at the loss converges on 40 intervals by holding alpha at 0 and the throttle at
    # 0.25 over a first interval of 4.8 s, on the energy-rate floor; flown, its controls never
    # reach E_f. Judged by the flight of the landings found, the target is out of reach (the best
    # flown: -1322 m, -1.55 deg, weighted 14.6; the law's 19.8, within twice it), where the
    # collocation's word alone judged the law's miss (-1837 m) a miss with no excuse.
    from ascentguide.experiments.campaign import fault_hindsight, run_scenario

    run, fly = stress_draw(stress, 6202, 217)
    flown = fly()
    found = fault_hindsight(*run_scenario(stress[0], 217, run), flown)
    assert flown.outcome == "terminal_miss" and not found["fault_reachable"]
    assert found["fault_best_converged"] and 10.0 < found["fault_best_weighted_miss"] < 20.0
    assert found["law_weighted_miss"] <= 2 * found["fault_best_weighted_miss"]


def test_a_thrust_loss_that_puts_the_target_out_of_reach_is_landed_at_the_least_miss(base):
    # Thrust -15 % from 80 s, case 1 (issue 29): the estimate moves beyond 10 % and the model's
    # energy rate steps by 15 %; the law re-plans 5 cycles later, finds no optimum to the target
    # and a least weighted miss beyond three requirement scales, and flies that landing, corrected
    # by the end game's predictor, to the end. The hindsight from the true state at the loss, the
    # loss known (a campaign's fault_hindsight, as --hindsight records it), bounds it: the law
    # within twice the best found (issue 29's criterion). Measured: the law -1303 m, -2.430 deg
    # (weighted 16.26); the best found -1257 m, -2.206 deg (15.36); peak 877 m below the target.
    # Before the least-miss landing the law chased the target and ended -3894 m, -4.419 deg (42.8).
    from ascentguide.experiments.campaign import fault_hindsight

    scenario, reference = base
    faulty = scenario.model_copy(
        update={"faults": [FaultSpec(kind="thrust_loss", time_s=80.0, fraction=0.15)]}
    )
    flown = fly_case(faulty, "case1", assemble.DEFAULT, reference)
    messages = [c.get("message", "") for c in flown.flight.cycles]
    assert any(m.startswith("out of reach") for m in messages)
    # the cycle that decided (two NLPs, 0.8 s of processor time here) is late by the law's word,
    # on any machine: the only overrun, the first cycle out of reach, its command not flown
    late = [k for k, c in enumerate(flown.flight.cycles) if c["status"] == "overrun"]
    assert len(late) == 1 and messages.index(messages[late[0]]) == late[0]
    assert messages[late[0]].startswith("out of reach")
    assert flown.flight.thrust_losses == ((80.0, 0.15),)
    found = fault_hindsight(faulty, "case1", flown)
    best, law = found["fault_best_weighted_miss"], found["law_weighted_miss"]
    assert not found["fault_reachable"] and 3.0 < best <= law <= 2 * best
    assert max(flown.record["altitude_m"]) < scenario.target.altitude_m + 1000.0  # no overshoot


def test_with_no_re_plan_left_a_failed_one_flies_the_best_landing_found(base, monkeypatch):
    # Thrust -15 % from 60 s, case 1, every re-plan's IPOPT made to fail (injected): the target
    # is reachable (the fault table's row lands), so the least miss found after each failed
    # re-plan is within three requirement scales and the first two keep the plan, as before; the
    # third has no re-plan after it (max_replans, 3), and the best landing found flies from then
    # on (measured: from 66.3 s, predicted miss 0.0 m; landed +0.0 m, 0.000 deg). Where it
    # matters: stress seed 6211's run 100 kept its plan after three failed re-plans and ended
    # -6.9 km; it now lands (docs/robustness.md, "The state filter").
    from ascentguide.guidance.correction import law as correction_law

    solve, failed = correction_law.solve_energy_domain, []

    def failing(*args, **kwargs):
        failed.append(True)
        return dataclasses.replace(solve(*args, **kwargs), success=False)

    monkeypatch.setattr(correction_law, "solve_energy_domain", failing)
    scenario, reference = base
    faulty = scenario.model_copy(
        update={"faults": [FaultSpec(kind="thrust_loss", time_s=60.0, fraction=0.15)]}
    )
    flown = fly_case(faulty, "case1", assemble.DEFAULT, reference)
    landing = [c for c in flown.flight.cycles if c.get("message", "").startswith("out of reach")]
    assert len(failed) == correction_law.CorrectionOptions().max_replans == 3
    assert landing and landing[0]["t_s"] > 60.0 and "re-planned" not in str(flown.flight.cycles)
    assert flown.outcome == "pass" and abs(flown.row["dr_f_m"]) < 10.0


def test_a_failed_re_plan_with_no_landing_to_fly_goes_on_with_the_plan(base, monkeypatch):
    # Thrust -15 % from 80 s, case 1 (the target out of reach: the test above), with every
    # least-miss prediction made non-finite (injected): no candidate landing is kept, so the law
    # goes on with its plan (measured: -3896 m, -5.65 deg, as the law flew before it had the
    # least-miss landing). It once unpacked the missing candidate and raised a TypeError at the
    # first failed re-plan (82.8 s), a guidance exception that left the fault test disarmed.
    from ascentguide.guidance.correction import law as correction_law
    from ascentguide.guidance.terminal import TerminalGuidance

    class Blind(TerminalGuidance):
        @property
        def residual(self):
            return np.full(2, np.nan)

        @residual.setter
        def residual(self, value):
            pass

    monkeypatch.setattr(correction_law, "TerminalGuidance", Blind)
    scenario, reference = base
    faulty = scenario.model_copy(
        update={"faults": [FaultSpec(kind="thrust_loss", time_s=80.0, fraction=0.15)]}
    )
    flown = fly_case(faulty, "case1", assemble.DEFAULT, reference)
    messages = [c.get("message", "") for c in flown.flight.cycles]
    assert not any(m.startswith("exception") or m.startswith("out of reach") for m in messages)
    assert flown.outcome in ("pass", "terminal_miss")


def test_stress_run_6211_100_lands_its_best_landing_after_three_failed_re_plans(stress, monkeypatch):
    # The draw the rule above was found on (stress envelope, seed 6211, run 100: thrust -15 % at
    # 66 s): three re-plans at 22.9 to 23.8 km find no optimum in their 30 iterations. Measured:
    # flying the best landing after the third, -17.9 m, -0.072 deg (a pass); keeping the plan, as
    # before, -6914.5 m, +1.868 deg.
    from ascentguide.guidance.correction import CorrectionGuidance
    from ascentguide.guidance.correction import law as correction_law

    _, flown = stress_draw(stress, 6211, 100)
    landed = flown()
    assert landed.outcome == "pass" and abs(landed.row["dr_f_m"]) < 30.0
    out_of_reach, kept = CorrectionGuidance._out_of_reach, correction_law.OUT_OF_REACH_MISS

    def as_before(law, here, x_si, beyond):  # the least miss flown only beyond three scales
        return out_of_reach(law, here, x_si, kept)

    monkeypatch.setattr(CorrectionGuidance, "_out_of_reach", as_before)
    assert flown().row["dr_f_m"] < -4000.0


def test_stress_run_7111_59_keeps_its_landing_where_its_changes_fall_short_of_e_f(stress, monkeypatch):
    # Stress envelope, seed 7111, run 59 (thrust -15 % at 69.5 s): declared out of reach at
    # 73.8 s, its landing predicted within 0.1 m of the target from 94.5 to 100.5 s, riding a
    # low energy rate with the throttle cut by 0.68. At 100.8 s those changes fall short of E_f;
    # the end game then tries them backed toward the schedule it took over beside the fastest
    # climb in energy, and keeps the smaller miss (guidance/terminal.py). Measured: +4.7 m,
    # -0.033 deg (a pass); the climb alone, as before, predicted -2442 m and ended -254 m,
    # -0.338 deg.
    from ascentguide.guidance.terminal import TerminalGuidance

    _, flown = stress_draw(stress, 7111, 59)
    landed = flown()
    assert landed.outcome == "pass" and abs(landed.row["dr_f_m"]) < 30.0
    short = TerminalGuidance._short_of_final_energy

    def climb_alone(law, x_si, e0, theta):  # no changes to back: the fastest climb alone
        return short(law, x_si, e0, np.zeros(3))

    monkeypatch.setattr(TerminalGuidance, "_short_of_final_energy", climb_alone)
    assert flown().row["dr_f_m"] < -200.0


def test_a_thrust_estimate_that_trades_thrust_for_drag_is_not_taken_for_a_fault(base):
    # The law's fault trigger asks for a step in the thrust it plans with (beyond
    # replan_thrust_change, 10 %) and in the model's energy rate (replan_energy_rate_change):
    # where thrust and drag act alike an estimate may trade one for the other by 10 % and more
    # (measured before the air data's density was a considered input of the estimator: 17.6 %,
    # case 1, q to 1 %, perfect navigation). Stepped along the reference from 70 s: thrust +15 %
    # with the drag that leaves dE/dt as it was (dE/dt is affine in the drag factor: solved
    # exactly from two evaluations) is not a fault over 12 cycles; thrust -15 % alone re-plans
    # after replan_settle_cycles (5) + 1 cycles (from 70 s the target is out of reach: it says so).
    from ascentguide.guidance.correction import CorrectionGuidance
    from ascentguide.model.dynamics import normalised_from_si

    reference = base[1]
    model, options, states, k = along_reference(base, 70.0, 12)

    laws = []

    def messages(p):
        law = CorrectionGuidance(model, reference, options)
        laws.append(law)
        for x in states[:2]:
            law.step(x)
        law.set_model_dispersion(p)
        return [law.step(x).status.message for x in states[2:]]

    x = normalised_from_si(model.vehicle, states[2])
    u = reference.control[k + 2]
    rate = model.dynamics.outputs_fast.outputs

    def energy_rate(p):
        return float(rate(x, u, p)[2][0, 0])

    traded = model.dispersion.copy()
    traded[3] *= 1.15
    nominal_rate, at_1 = energy_rate(model.dispersion), energy_rate(traded)
    at_2 = energy_rate(traded * [1, 2, 1, 1, 1, 1])  # the drag factor doubled
    traded[1] += (nominal_rate - at_1) / (at_2 - at_1) * traded[1]  # the drag that keeps dE/dt
    assert energy_rate(traded) == pytest.approx(nominal_rate, rel=1e-9)
    assert "re-planned" not in messages(traded) and not laws[-1].engine_fault
    lost = model.dispersion.copy()
    lost[3] *= 0.85
    acted = [acts(m) for m in messages(lost)]
    assert acted.index(True) == options.replan_settle_cycles  # here: out of reach (-1415 m)
    assert laws[-1].engine_fault  # and the loop's end game is then tried from 30 s to go


def test_a_thrust_estimate_that_follows_a_loss_over_seconds_re_plans(base, monkeypatch):
    # The estimator follows a loss over seconds, its drag estimate rising with it (stress envelope
    # run 159 of seed 6202, thrust -15 % at 78 s: 3 % in the first cycle, 5 % within 2 s, 11 % after
    # 10 s, the drag +4 %). Fed that estimate cycle by cycle along the reference from 70 s, the law
    # acts (re-plans, or finds the target out of reach) once the thrust is 10 % off and the energy
    # rate 10 % off the model before the loss. With the energy rate's reference taken at half the
    # change instead of a quarter (BEFORE_FAULT_FRACTION), the reference follows the estimate to
    # 0.95 and the rate never moves 10 % from it: the law does not act in the 20 cycles.
    from ascentguide.guidance.correction import CorrectionGuidance
    from ascentguide.guidance.correction import law as correction_law

    reference = base[1]
    model, options, states, _ = along_reference(base, 70.0, 22)
    thrust = [1.0, 1.0, 0.97, 0.955, 0.95, 0.935, 0.925, 0.915, 0.91, 0.905, 0.90]
    thrust += [0.895] * (len(states) - len(thrust))
    drag = np.interp(thrust, [0.895, 1.0], [1.04, 1.0])

    def acted():
        law = CorrectionGuidance(model, reference, options)
        out = []
        for x, f_t, f_d in zip(states, thrust, drag):
            p = model.dispersion.copy()
            p[1], p[3] = p[1] * f_d, p[3] * f_t
            law.set_model_dispersion(p)
            out.append(acts(law.step(x).status.message))
        return out

    assert any(acted())
    monkeypatch.setattr(correction_law, "BEFORE_FAULT_FRACTION", 0.5)
    assert not any(acted())


def test_a_re_plan_that_finds_no_optimum_is_tried_again_from_the_other_guess(base, monkeypatch):
    # Thrust -15 % at once along the reference from 40 s (the target still reachable). The first
    # re-plan is forced to fail: the plan and the thrust it was made with stay, so the fault test
    # fires again, and replan_settle_cycles + 1 cycles later the law re-plans from the first
    # reference (the first try was warm from the plan). Before, a failed re-plan took the new
    # thrust as the plan's, and the test never fired again (stress envelope runs 6 and 187).
    from ascentguide.guidance.correction import CorrectionGuidance
    from ascentguide.guidance.correction import law as correction_law

    reference = base[1]
    model, options, states, _ = along_reference(base, 40.0, 16)
    law = CorrectionGuidance(model, reference, options)
    solve, guesses = correction_law.solve_energy_domain, []

    def first_fails(problem, nodes, guess=None, **settings):
        guesses.append(guess)
        solution = solve(problem, nodes, guess=guess, **settings)
        return dataclasses.replace(solution, success=False) if len(guesses) == 1 else solution

    monkeypatch.setattr(correction_law, "solve_energy_domain", first_fails)
    for x in states[:2]:
        law.step(x)
    lost = model.dispersion.copy()
    lost[3] *= 0.85
    law.set_model_dispersion(lost)
    messages = [law.step(x).status.message for x in states[2:]]
    assert len(guesses) == 2 and guesses[1] is reference and guesses[0] is not reference
    settle = options.replan_settle_cycles
    assert messages.index("re-planned") == 2 * settle + 1 and law.replans == 2


def along_reference(base, from_s, count):
    """Case 1's model and correction options, ``count`` SI states of the reference from ``from_s``,
    and the index of the first (what the thrust-fault tests step the law along)."""
    scenario, reference = base
    model = assemble.problem(scenario)
    k = int(np.searchsorted(np.asarray(reference.time_s), from_s))
    states = [si_state(model, reference.state[j]) for j in range(k, k + count)]
    return model, assemble.correction_options(scenario), states, k


def acts(message):
    """True for a cycle in which the law acted on a thrust fault: re-planned, or found the target
    out of reach."""
    return message == "re-planned" or message.startswith("out of reach")


def si_state(model, state):
    """A reference point's normalised state in SI (the law's navigation input)."""
    from ascentguide.model.dynamics import si_from_normalised

    return np.asarray(si_from_normalised(model.vehicle, np.asarray(state, float))).ravel()


def test_a_stall_mid_climb_is_recovered_by_steering_and_handed_back(base, monkeypatch):
    # Constructed from the 2302-run campaign's two gross misses (seed 7001, runs 686 and 1047):
    # there the plan pulled alpha up mid-climb until the energy stopped rising. Here the law's
    # command is replaced by alpha 8.6 deg at full throttle from 60 to 63 s of case 1. The
    # recovery engages 3 s after the energy stops rising; far from the end the safe law steers
    # the path back while the law keeps planning, and hands back once the energy rises and the
    # law's steps are accepted again. Measured: it lands (0.07 m, 0.000 deg). Flown as before
    # (alpha on its bound at full throttle until the end game), the same stall is a ballistic arc:
    # the end game takes it over at 87.9 s predicting -6606 m (asserted: beyond 5 km), and its
    # bounded Newton steps fly it back to the target over 75 s (+0.05 m at 162.6 s, 2026-12-24;
    # with its steps clipped, before, it ended 10.4 km low).
    import dataclasses

    from ascentguide import closedloop
    from ascentguide.guidance.correction import CorrectionGuidance
    from ascentguide.model.schedule import Schedule

    step = CorrectionGuidance.step

    def stuck(self, x, time_s=None):
        result = step(self, x, time_s)
        if time_s is not None and 60.0 <= time_s < 63.0:
            pr = self.problem
            pull_up = Schedule.constant_command((np.radians(8.6), 1.0), pr.u_lower, pr.u_upper)
            result = dataclasses.replace(result, schedule=pull_up)
        return result

    monkeypatch.setattr(CorrectionGuidance, "step", stuck)
    scenario, reference = base
    flown = fly_case(scenario, "case1", assemble.DEFAULT, reference)
    messages = [(c["t_s"], c.get("message")) for c in flown.flight.cycles]
    engaged = [t for t, m in messages if m == "energy recovery"]
    handed = [t for t, m in messages if m == "energy recovered"]
    assert len(engaged) == 1 and 60.0 < engaged[0] < 64.0 and len(handed) == 1 and handed[0] > engaged[0]
    assert flown.outcome == "pass"
    # the law's steps late (overrun, as the out-of-reach decision is) while the recovery flies are
    # converged steps all the same: the hand-back comes at the same cycle
    from ascentguide.guidance.base import CycleStatus

    def late(self, x, time_s=None):
        result = stuck(self, x, time_s)
        if time_s is not None and time_s >= 63.0:
            result = dataclasses.replace(
                result, health=dataclasses.replace(result.health, status=CycleStatus.OVERRUN)
            )
        return result

    monkeypatch.setattr(CorrectionGuidance, "step", late)
    slow = fly_case(scenario, "case1", assemble.DEFAULT, reference)
    assert [
        t for t, m in ((c["t_s"], c.get("message")) for c in slow.flight.cycles) if m == "energy recovered"
    ] == handed
    monkeypatch.setattr(closedloop._Guided, "recovery", lambda self, *_: self.recovery_command())
    ballistic = fly_case(scenario, "case1", assemble.DEFAULT, reference)
    messages = [c.get("message", "") for c in ballistic.flight.cycles]
    handed_over = next(m for m in messages if m.startswith("terminal"))
    assert float(handed_over.split("miss ")[1].split(" m")[0]) < -5000.0
    assert ballistic.outcome == "pass" and ballistic.flight.t_s[-1] > flown.flight.t_s[-1] + 10.0
