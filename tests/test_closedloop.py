"""The truth plant, the tracking baseline and closed-loop flights (issue 4)."""

import dataclasses

import numpy as np
import pytest

from ascentguide import assemble
from ascentguide.assemble import solve_reference
from ascentguide.closedloop import FlightOptions, Navigation, fly
from ascentguide.experiments.flight import flight_record
from ascentguide.guidance.base import FixedModel
from ascentguide.guidance.correction import CorrectionGuidance
from ascentguide.guidance.estimation import AeroEstimator
from ascentguide.guidance.tracking import TrackingGuidance
from ascentguide.model.dynamics import energy_of_si, si_from_normalised
from ascentguide.model.plant import Plant
from ascentguide.scenario import load_scenario


@pytest.fixture(scope="module")
def setup():
    scenario = load_scenario()
    reference = solve_reference(scenario).trajectory
    return scenario, assemble.problem(scenario), reference


def _initial(reference):
    return lambda e: reference.control_at(np.array([e]))[0]


def test_plant_ends_exactly_at_the_final_energy(setup):
    scenario, nominal, reference = setup
    x0 = si_from_normalised(nominal.vehicle, nominal.x0)
    arc = Plant(nominal).propagate(x0, 0.0, 400.0, _initial(reference))
    assert arc.reached_final_energy
    # Event location (not the next step): E at the last sample equals E_f to rounding.
    assert abs(energy_of_si(*arc.final[:2]) - nominal.ef) < 1e-12


def test_plant_flies_the_schedule_against_its_own_energy(setup):
    # A step schedule in E: alpha 1 deg below E_mid, 3 deg above. One arc across the
    # switch must land where two arcs land that are split at E_mid by event location.
    scenario, nominal, _ = setup
    x0 = si_from_normalised(nominal.vehicle, nominal.x0)
    e_mid = nominal.e0 + 0.1 * (nominal.ef - nominal.e0)

    def command(alpha_deg):
        return lambda e: np.array([np.radians(alpha_deg), 1.0])

    def schedule(e):
        return command(1.0 if e < e_mid else 3.0)(e)

    whole = Plant(nominal, rtol=1e-12).propagate(x0, 0.0, 20.0, schedule)
    first = Plant(nominal, rtol=1e-12)
    first.final_energy = e_mid
    arc1 = first.propagate(x0, 0.0, 20.0, command(1.0))
    assert arc1.reached_final_energy and 0 < arc1.t_s[-1] < 20.0
    arc2 = Plant(nominal, rtol=1e-12).propagate(arc1.final, arc1.t_s[-1], 20.0 - arc1.t_s[-1], command(3.0))
    # Measured agreement 1e-6 m, 2e-10 rad; a schedule read against time would miss by metres.
    assert abs(whole.final[0] - arc2.final[0]) < 1e-3
    assert abs(whole.final[2] - arc2.final[2]) < 1e-8
    flat = Plant(nominal).propagate(x0, 0.0, 20.0, command(1.0))
    assert abs(flat.final[2] - whole.final[2]) > np.radians(0.5)  # the switch matters


def test_tracking_reaches_the_target_on_a_nominal_flight(setup):
    scenario, nominal, reference = setup
    flight = fly(nominal, nominal, TrackingGuidance(nominal, reference), _initial(reference))
    err = flight.terminal_errors(nominal)
    # Measured -0.10 m, 5e-4 m/s, -0.0014 deg (no dispersion: only the last 3 s frozen and
    # the reference's interpolation error remain; on the 40-interval reference 2.2 m,
    # -0.008 deg), and 0.010 % more fuel than the reference (5212.43 kg; the CVODES plant's
    # flight: -0.04 m and 0.008 %).
    assert flight.reached_final_energy
    assert abs(err["dr_f_m"]) < 1.0
    assert abs(err["dv_f_mps"]) < 0.005
    assert abs(err["dgamma_f_deg"]) < 0.01
    assert 0 < flight.fuel_kg / reference.fuel_kg - 1 < 2e-4


def test_tracking_gains_are_built_once_a_reference_and_options(setup, monkeypatch):
    # A campaign builds a tracking law a flight on one reference: its gain table (0.6 s of
    # Riccati integration) is kept by problem, reference and options. Kept, it is the table a
    # fresh build gives to the bit; other weights or another reference get their own.
    from ascentguide.guidance import tracking
    from ascentguide.guidance.tracking import TrackingOptions

    _, nominal, reference = setup
    monkeypatch.setattr(tracking, "_GAINS", {})
    first, second = TrackingGuidance(nominal, reference), TrackingGuidance(nominal, reference)
    assert second.gains is first.gains and len(tracking._GAINS) == 1
    monkeypatch.setattr(tracking, "_GAINS", {})
    np.testing.assert_array_equal(TrackingGuidance(nominal, reference).gains, first.gains)
    other = TrackingGuidance(nominal, reference, TrackingOptions(state=(10.0, 0.01)))
    assert not np.allclose(other.gains, first.gains) and len(tracking._GAINS) == 2
    shifted = dataclasses.replace(reference, state=reference.state * (1 + 1e-9))
    assert TrackingGuidance(nominal, shifted).gains is not first.gains and len(tracking._GAINS) == 3


@pytest.mark.slow
def test_correction_guidance_closed_loop_case4(setup):
    # Case 4 (CL -10 %, CD +10 %, +1000 m), one-cycle latency, 0.3 s cycle.
    scenario, nominal, reference = setup
    truth = assemble.problem(scenario, "case4")
    guidance = CorrectionGuidance(nominal, reference, assemble.correction_options(scenario))
    flight = fly(truth, nominal, guidance, _initial(reference), assemble.flight_options(scenario))
    err = flight.terminal_errors(truth)
    assert flight.reached_final_energy
    # The paper's Table 2 worst figures (issue 4); measured -2.8 m, 0.014 m/s, -0.15 deg.
    assert abs(err["dr_f_m"]) <= 110.0
    assert abs(err["dv_f_mps"]) <= 0.5
    assert abs(err["dgamma_f_deg"]) <= 0.25
    accepted = np.mean([c["accepted"] for c in flight.cycles])
    assert accepted >= 0.95, accepted  # measured 0.98: a few cycles keep the last reference
    q_flown = flight_record(truth, flight)["q_pa"].max()
    assert q_flown <= 140_700.0  # issue 4; measured 139.75 kPa


@pytest.mark.slow
def test_estimator_learns_the_aerodynamic_bias(setup):
    scenario, nominal, reference = setup
    truth = assemble.problem(scenario, "case1")
    # the adaptive law solves the paper's problem (as reproduce flies it)
    options = dataclasses.replace(assemble.correction_options(scenario), anchored=False)
    guidance = CorrectionGuidance(nominal, reference, options)
    estimator = AeroEstimator(nominal)
    flight = fly(
        truth, nominal, guidance, _initial(reference), assemble.flight_options(scenario), estimator=estimator
    )
    # The truth is CL x 0.9, CD x 1.1, thrust x 1 (case 1). The thrust factor is estimated too,
    # as a random walk, so the drag and thrust split wanders a little: measured 0.900002,
    # 1.099863, 0.999978 at the end (1e-6 for lift and drag before the thrust was estimated).
    assert abs(estimator.p[0] - 0.9) < 1e-4
    assert abs(estimator.p[1] - 1.1) < 5e-4 and abs(estimator.p[3] - 1.0) < 5e-4
    err = flight.terminal_errors(truth)
    # Ten times the paper's accuracy (issue 4's goal); measured 0.07 m, 3e-4 m/s, 0.005 deg.
    assert abs(err["dr_f_m"]) <= 10.0
    assert abs(err["dv_f_mps"]) <= 0.05
    assert abs(err["dgamma_f_deg"]) <= 0.02


def test_navigation_errors_are_reproducible():
    nav = Navigation(bias=(10.0, 0.0, 0.0, 0.0), noise_std=(1.0, 0.1, 1e-4, 0.0), seed=3)
    again = Navigation(bias=(10.0, 0.0, 0.0, 0.0), noise_std=(1.0, 0.1, 1e-4, 0.0), seed=3)
    x = np.array([20_000.0, 1000.0, 0.0, 110_000.0])
    a, b = nav.measure(x), again.measure(x)
    assert np.array_equal(a, b)
    assert a[3] == x[3]  # no noise asked on the mass
    assert 0 < abs(a[0] - x[0] - 10.0) < 6.0  # bias plus a (< 6 sigma) noise draw


def test_flight_options_reject_other_latencies():
    with pytest.raises(ValueError):
        FlightOptions(latency_cycles=2)


@pytest.mark.slow
def test_zero_latency_case1_lands(setup):
    # Without the terminal health rule this flight lost E_f (eta 0.8 -> 415 over the
    # last 9 s); measured with it: -7.0 m, 0.034 m/s, -0.104 deg.
    scenario, nominal, reference = setup
    truth = assemble.problem(scenario, "case1")
    options = assemble.flight_options(scenario)
    options.latency_cycles = 0
    guidance = CorrectionGuidance(nominal, reference, assemble.correction_options(scenario))
    flight = fly(truth, nominal, guidance, _initial(reference), options)
    err = flight.terminal_errors(truth)
    assert flight.reached_final_energy
    assert abs(err["dr_f_m"]) <= 110.0 and abs(err["dv_f_mps"]) <= 0.5 and abs(err["dgamma_f_deg"]) <= 0.25


def test_scalar_command_path_is_bit_identical(setup):
    # The plant's per-call path must fly exactly what control_at gives (no new rounding).
    _, _, reference = setup
    rng = np.random.default_rng(0)
    energies = np.concatenate(
        [rng.uniform(reference.energy[0] - 0.01, reference.energy[-1] + 0.01, 2000), reference.energy]
    )
    for e in energies:
        assert np.array_equal(reference.control_at(np.array([e]))[0], reference.control_at_energy(e))


def test_a_plant_that_gives_up_ends_the_flight_on_record(setup, monkeypatch):
    # A vehicle lost far off its path can make the adaptive integrator give up
    # (it did in a study of unrobust variants). The flight must end there with
    # its record and the reason, not raise: the fifth arc fails here.
    # The truth is the first plant built (the guidance's predictions have their own).
    scenario, nominal, reference = setup
    calls, plants = {"n": 0}, []
    original, built = Plant.propagate, Plant.__init__

    def recorded(self, *args, **kwargs):
        plants.append(self)
        built(self, *args, **kwargs)

    def failing(self, *args, **kwargs):
        calls["n"] += self is plants[0]
        if self is plants[0] and calls["n"] == 5:
            raise RuntimeError("plant integration failed: Required step size is less than spacing")
        return original(self, *args, **kwargs)

    monkeypatch.setattr(Plant, "__init__", recorded)
    monkeypatch.setattr(Plant, "propagate", failing)
    flight = fly(nominal, nominal, TrackingGuidance(nominal, reference), _initial(reference))
    assert not flight.reached_final_energy
    assert "Required step size" in flight.failure
    assert len(flight.t_s) == len(flight.x_si) == len(flight.command)
    assert flight.t_s[-1] == pytest.approx(4 * 0.3)


def test_a_prediction_that_gives_up_is_a_cycle_without_it(setup, monkeypatch):
    # The guidance's own predictions (the estimator's, the latency's) integrate the model;
    # where that integrator gives up, the cycle plans from the navigated state and the
    # flight goes on: every prediction fails here and case 4's flight still lands.
    scenario, nominal, reference = setup
    original = Plant.propagate
    truth = assemble.problem(scenario, "case4")

    def failing(self, *args, **kwargs):
        if self.problem is not truth:
            raise RuntimeError("plant integration failed: Required step size is less than spacing")
        return original(self, *args, **kwargs)

    monkeypatch.setattr(Plant, "propagate", failing)
    law = TrackingGuidance(nominal, reference)
    flight = fly(truth, nominal, law, _initial(reference))
    assert flight.reached_final_energy and not flight.failure


def test_anchored_nominal_flight_keeps_most_of_the_offline_optimum(setup):
    # A nominal flight (perfect model, no dispersion) against the reference it starts
    # from (the optimum on 120 intervals, 5212.43 kg): the paper's problem gives away
    # 0.115 % (alpha's smoothed bound and the N = 10 mesh), the anchored default 0.013 %
    # (measured on the erk plant, 0.109 and 0.012 % on CVODES'; the LQR tracker 0.010 %; on the
    # 40-interval reference it was 0.037 %). Both land within 0.2 m (measured 0.066 and 0.065 m).
    scenario, nominal, reference = setup
    loss = {}
    for anchored in (False, True):
        options = dataclasses.replace(assemble.correction_options(scenario), anchored=anchored)
        law = CorrectionGuidance(nominal, reference, options)
        flight = fly(nominal, nominal, law, _initial(reference), assemble.flight_options(scenario))
        assert flight.reached_final_energy
        assert abs(flight.terminal_errors(nominal)["dr_f_m"]) < 2.0
        loss[anchored] = flight.fuel_kg / reference.fuel_kg - 1
    assert loss[True] < 0.0002 and loss[False] > 0.0009


@pytest.mark.slow
def test_tracking_lands_with_more_lift_only_with_an_alpha_margin():
    # examples/other_cases.toml, cl +10 %, cd -10 %: alpha sits on its 0 deg bound and
    # so does the nominal optimum over its last 23 s. Measured: on that optimum the
    # tracking law lands 521 m high; on the optimum with alpha >= 1 deg
    # ([tracking] alpha_margin_deg = 1), 32.8 m, -0.159 m/s, 0.186 deg, and the
    # margin costs 16.2 kg nominally (5228.62 against 5212.43 kg).
    from pathlib import Path

    from ascentguide.assemble import solve_tracking_reference

    scenario = load_scenario(Path(__file__).parents[1] / "examples" / "other_cases.toml")
    nominal, truth = assemble.problem(scenario), assemble.problem(scenario, "cl+10_cd-10")
    reference = solve_reference(scenario)
    margined = solve_tracking_reference(scenario, reference).trajectory
    assert margined.control[:, 0].min() > np.radians(1.0 - 1e-3)
    assert 10.0 < margined.fuel_kg - reference.trajectory.fuel_kg < 25.0
    errors = {}
    for name, ref in (("plain", reference.trajectory), ("margin", margined)):
        law = TrackingGuidance(nominal, ref, assemble.tracking_options(scenario))
        flight = fly(truth, nominal, law, _initial(ref), assemble.flight_options(scenario))
        assert flight.reached_final_energy
        errors[name] = flight.terminal_errors(truth)
    assert errors["plain"]["dr_f_m"] > 300.0  # the paper's tolerance is 110 m
    assert abs(errors["margin"]["dr_f_m"]) < 110.0
    assert abs(errors["margin"]["dv_f_mps"]) < 0.5
    assert abs(errors["margin"]["dgamma_f_deg"]) < 0.25


def test_the_plant_stops_a_flight_at_the_ground_and_at_a_structural_q(setup):
    # Engine off, diving: from 300 m at -30 deg the vehicle reaches the ground in about 0.6 s,
    # and the event puts the last sample on it; from 16 km at 1600 m/s, q passes 3 x 140 kPa
    # near 11 km. Either way the arc says why it stopped.
    from ascentguide.model.plant import Plant

    _, nominal, _ = setup
    plant = Plant(nominal)
    arc = plant.propagate([300.0, 1000.0, np.radians(-30.0), 100_000.0], 0.0, 5.0, lambda e: (0.0, 0.0))
    assert arc.stopped == "hit the ground" and not arc.reached_final_energy
    assert abs(arc.x_si[0, -1]) < 1e-6 and arc.t_s[-1] < 1.0
    arc = plant.propagate([16_000.0, 1600.0, np.radians(-30.0), 100_000.0], 0.0, 20.0, lambda e: (0.0, 0.0))
    assert arc.stopped.startswith("q above 3 q_max")
    assert plant.dynamic_pressure_pa(arc.x_si[:, -1]) == pytest.approx(3 * 140_000.0, rel=1e-6)


def test_a_flight_that_stops_gaining_energy_ends_with_a_reason(setup):
    # A law that shuts the engine off: the energy falls at once, and after 10 s the flight ends
    # as lost with its reason, long before the 600 s limit.
    from ascentguide.guidance.base import GuidanceResult, Status, command_schedule

    scenario, nominal, reference = setup

    class EngineOff(FixedModel):
        def step(self, x, time_s=None):
            return GuidanceResult(command_schedule(reference, reference.control * [1.0, 0.0]), Status())

    options = dataclasses.replace(assemble.flight_options(scenario), recovery_after_s=60.0)  # no recovery
    flight = fly(nominal, nominal, EngineOff(), _initial(reference), options)
    assert not flight.reached_final_energy
    assert flight.failure.startswith("energy stalled for 10.") and flight.t_s[-1] < 12.0
    # With the energy recovery (after 3 s without a rise in the navigated energy) the loop flies
    # alpha on its bound at full throttle from then on. Here, after 3 s engine off, it does not
    # save the vehicle: measured, it dives through 3 q_max, and the flight says so.
    flight = fly(nominal, nominal, EngineOff(), _initial(reference), assemble.flight_options(scenario))
    recovery = [c for c in flight.cycles if c.get("message") == "energy recovery"]
    assert len(recovery) == 1 and recovery[0]["status"] == "fallback" and 3.0 <= recovery[0]["t_s"] <= 4.0
    assert np.all(flight.command[flight.t_s > recovery[0]["t_s"] + 0.3] == [0.0, 1.0])
    assert flight.failure == "q above 3 q_max (structural)"


def test_a_law_without_an_end_game_recovers_near_the_end_by_the_fastest_climb(setup):
    # A law without an end game (the paper's, tracking: end_game_time_to_go_s = 0) whose energy
    # stalls within the watch window. The safe law's steering back to the reference there pulls
    # up and bleeds the energy: the paper's law was lost so in case 3 of Table 2, 3e-6 below E_f,
    # with a reference changed by 1e-12 (docs/closed_loop.md, "Table 2 under rounding"). Within
    # the watch window the recovery flies the fastest climb, as it does within the end game's.
    from ascentguide.guidance.base import GuidanceResult, Status, command_schedule

    scenario, nominal, reference = setup

    class EngineOff(FixedModel):
        def step(self, x, time_s=None):
            return GuidanceResult(command_schedule(reference, reference.control * [1.0, 0.0]), Status())

    class PullUp(FixedModel):  # a safe law that would show: alpha 10 deg, full throttle
        def step(self, x, time_s=None):
            return GuidanceResult(command_schedule(reference, reference.control * 0 + [0.17, 1.0]), Status())

    late = np.searchsorted(reference.time_s, reference.time_s[-1] - 5.0)
    x0 = si_from_normalised(nominal.vehicle, reference.state[late])
    options = assemble.flight_options(scenario, "paper")
    assert options.end_game_time_to_go_s == 0.0
    flight = fly(nominal, nominal, EngineOff(), _initial(reference), options, x0_si=x0, fallback=PullUp)
    recovery = [c for c in flight.cycles if c.get("message") == "energy recovery"]
    assert len(recovery) == 1
    assert np.all(flight.command[flight.t_s > recovery[0]["t_s"] + 0.3] == [0.0, 1.0])
    assert flight.reached_final_energy


def test_a_plant_over_its_call_budget_ends_the_flight_on_record(setup, monkeypatch):
    from ascentguide.model import plant

    scenario, nominal, reference = setup
    monkeypatch.setattr(plant, "CALLS_PER_SECOND", 10)
    monkeypatch.setattr(plant, "MIN_CALLS_PER_ARC", 20)  # fewer than a normal arc needs
    law, _ = assemble.make_law("tracking", scenario, nominal, reference)
    flight = fly(nominal, nominal, law, _initial(reference), assemble.flight_options(scenario))
    assert not flight.reached_final_energy and flight.failure.startswith("plant: over 20 right-hand sides")


def test_every_flown_command_is_inside_its_bounds(setup):
    # The plant flies u(E) clamped to the bounds: the quadratic interpolant of a plan whose
    # nodes sit on alpha's bound dips below it between them (it reached -0.15 deg with the
    # paper's law before the clamp).
    scenario, nominal, reference = setup
    truth = assemble.problem(scenario, "case2")
    for name in ("paper", "correction-adaptive"):
        law, estimator = assemble.make_law(name, scenario, nominal, reference)
        flight = fly(
            truth, nominal, law, _initial(reference), assemble.flight_options(scenario), estimator=estimator
        )
        assert flight.reached_final_energy
        assert np.all(np.isfinite(flight.command))
        assert np.all(flight.command >= nominal.u_lower) and np.all(flight.command <= nominal.u_upper)


def test_air_data_corrects_the_models_density_and_holds_the_q_limit(setup):
    # 5 % denser air (and cl -5 %, cd +5 %): planning with the model's density the default law
    # rides 146.8 kPa; with a flush air-data q measured to 1 % it corrects the model's density,
    # plans with a margin of three standard errors of that estimate, and stays under the
    # 140.7 kPa requirement (measured 138.66 kPa, +37.0 kg of fuel).
    from ascentguide import fly_case
    from ascentguide.scenario import CaseSpec

    scenario, _, reference = setup
    case = CaseSpec(name="dense", density_bias=0.05, cl_bias=-0.05, cd_bias=0.05)
    dense = scenario.model_copy(update={"cases": [case]})
    law = assemble.DEFAULT
    blind = fly_case(dense, "dense", law, reference, navigation=Navigation(seed=3))
    seeing = fly_case(dense, "dense", law, reference, navigation=Navigation(air_data_q_std=0.01, seed=3))
    assert blind.outcome == "q_exceeded" and blind.row["q_max_pa"] > 146_000.0
    assert seeing.outcome == "pass" and seeing.row["q_max_pa"] <= 140_700.0
    # the tracking law cannot replan: the air data only corrects its latency prediction
    tracked = fly_case(
        dense, "dense", "tracking", reference, navigation=Navigation(air_data_q_std=0.01, seed=3)
    )
    assert tracked.outcome in ("pass", "terminal_miss", "q_exceeded")


def test_a_declared_air_data_calibration_holds_the_q_limit_under_its_bias(setup):
    # Case 1, air data q to 1 % with a bias of -3 %: q read low is density read low, and the law
    # rides 142.17 kPa, above the 140.7 kPa requirement. Declared as the sensor's calibration
    # uncertainty (1 % at 1 sigma: the bias is its 3 sigma), the plan's q margin is three times
    # the root sum square of it and the estimate's standard error: 139.42 kPa, +10.0 kg. The
    # calibration's share of the margin is on q alone (model.dynamics.with_q_margin), so the
    # landing holds too: +0.05 m, +0.002 deg here. As a density factor the plan's forces saw
    # too, it missed the flight path: -0.184 deg here, -0.254 deg in the fault table's flight.
    from ascentguide import fly_case

    scenario, _, reference = setup

    def flown(bias_std):
        navigation = Navigation(air_data_q_std=0.01, air_data_q_bias=-0.03, air_data_q_bias_std=bias_std)
        return fly_case(scenario, "case1", assemble.DEFAULT, reference, navigation=navigation)

    blind, declared = flown(0.0), flown(0.01)
    assert blind.outcome == "q_exceeded" and blind.row["q_max_pa"] > 141_500.0
    assert declared.outcome == "pass" and declared.row["q_max_pa"] <= 140_000.0
    assert abs(declared.row["dr_f_m"]) < 1.0 and abs(declared.row["dgamma_f_deg"]) < 0.01
    assert 0.0 < declared.row["fuel_kg"] - blind.row["fuel_kg"] < 30.0


def test_an_air_data_q_bias_is_a_density_bias_no_law_can_tell_apart(setup):
    # Why an undeclared q bias cannot be held (docs/robustness.md, the fault table): two worlds
    # whose every measurement is the same. A: case 1, q read 3 % low. B: the air 3 % thinner,
    # lift, drag and thrust coefficients 1 / 0.97 larger (the forces and the fuel flow are the
    # same, the scramjet's thrust being linear in the density), q read true. Both fly the same
    # flight but for rounding, which the estimator's drag and thrust, traded early in the climb,
    # grow from 1e-12 at 0.9 s to 4e-4 at 3.3 s (measured): the same landing and fuel, and B's
    # q 0.97 times A's (measured 0.9715: A 143.97 kPa, B 139.86 kPa). A law that held A's q at
    # 140.7 kPa would hold B's near 136.5 kPa, a margin every unbiased flight pays; declared
    # (air_data_q_bias_std), that margin is what the plan holds. Noiseless air data, so that
    # A's noise and B's are the same numbers; B's bias of 1e-15 keeps its air data flown.
    from ascentguide import fly_case

    scenario, _, reference = setup
    a = next(c for c in scenario.cases if c.name == "case1")
    b = a.model_copy(
        update=dict(
            name="thin",
            density_bias=-0.03,
            cl_bias=(1 + a.cl_bias) / 0.97 - 1,
            cd_bias=(1 + a.cd_bias) / 0.97 - 1,
            thrust_bias=1 / 0.97 - 1,
        )
    )
    twins = scenario.model_copy(update={"cases": [a, b]})
    law = assemble.DEFAULT
    biased = fly_case(twins, "case1", law, reference, navigation=Navigation(air_data_q_bias=-0.03))
    thin = fly_case(twins, "thin", law, reference, navigation=Navigation(air_data_q_bias=1e-15))
    for flown in (biased, thin):  # the same landing, as the same measurements give
        assert abs(flown.row["dr_f_m"]) < 1.0 and abs(flown.row["dgamma_f_deg"]) < 0.01
    assert abs(biased.row["fuel_kg"] - thin.row["fuel_kg"]) < 2.0
    assert thin.row["q_max_pa"] / biased.row["q_max_pa"] == pytest.approx(0.97, abs=0.005)
    assert biased.outcome == "q_exceeded" and thin.outcome == "pass"


def test_a_declared_altitude_uncertainty_holds_the_q_limit_without_air_data(setup):
    # Case 1 without air data, a navigation altitude bias of +50 m from the start: the plan's q is
    # the model's at the navigated altitude, 50 m / H = 0.8 % low, and the law rides 140.78 kPa
    # (measured) above the 140.7 kPa requirement; no step shows the bias to the gate. Declared as
    # the navigation's altitude bias uncertainty (20 m at 1 sigma: the bias is its 2.5 sigma), the
    # plan's q margin is 3 x 20 m / H (H 6.3 km): 139.49 kPa, +3.5 kg. The margin is on q alone,
    # so the landing is the same: the bias itself, -50 m.
    from ascentguide import fly_case

    scenario, _, reference = setup

    def flown(std_m):
        navigation = Navigation(bias=(50.0, 0.0, 0.0, 0.0), altitude_bias_std_m=std_m)
        return fly_case(scenario, "case1", assemble.DEFAULT, reference, navigation=navigation)

    blind, declared = flown(0.0), flown(20.0)
    assert blind.outcome == "q_exceeded" and blind.row["q_max_pa"] > 140_700.0
    assert declared.outcome == "pass" and declared.row["q_max_pa"] <= 140_000.0
    assert abs(declared.row["dr_f_m"] - blind.row["dr_f_m"]) < 1.0
    assert 0.0 < declared.row["fuel_kg"] - blind.row["fuel_kg"] < 15.0


def test_an_altitude_step_the_gate_takes_holds_the_q_limit_by_its_size(setup):
    # Case 1 without air data, the navigated altitude steps +50 m at 30 s. The innovation gate
    # rejects it for 3 cycles, then takes it (closedloop._Gate): the navigation may now be biased by
    # the step, the truth 50 m lower in denser air. The q margin's 3 sigma becomes the step, 50 m /
    # H (0.8 %): measured 139.73 kPa, where without it the law rode 140.83 kPa, above the 140.7
    # kPa requirement (docs/robustness.md). A step down (-100 m) flies the truth higher, in thinner
    # air, and adds no margin: measured 137.59 kPa (a margin of its size would be 1.6 % lower).
    from ascentguide import fly_case
    from ascentguide.scenario import FaultSpec

    scenario, _, reference = setup

    def flown(step_m):
        fault = FaultSpec(kind="navigation_bias_step", time_s=30.0, altitude_m=step_m)
        return fly_case(scenario.model_copy(update={"faults": [fault]}), "case1", assemble.DEFAULT, reference)

    up, down = flown(50.0), flown(-100.0)
    assert up.outcome == "pass" and 139_000.0 < up.row["q_max_pa"] <= 140_000.0
    assert abs(up.row["dr_f_m"] + 50.0) < 1.0  # the navigated target: the bias itself
    assert down.outcome == "pass" and 137_000.0 < down.row["q_max_pa"] < 138_000.0


def test_the_air_datas_density_noise_is_not_taken_for_lift_drag_or_thrust(setup):
    # Case 1 (CL -10 %, CD +10 %, thrust nominal) with air data (q to 1 %) on a perfect
    # navigation: the density the estimator's prediction uses carries the air data's noise
    # (0.5 % a cycle), far above the estimator's noise floor (1e-7 rad). Taken as a considered
    # input (its standard error through the density's sensitivity), the thrust estimate stays
    # within 5 % of the truth and moves by at most 2 % a cycle. Measured: 0.972 to 1.013, steps
    # of 0.8 % at most (CD 1.00 to 1.14); before, 0.843 to 1.183, steps of 20.5 % (CD 0.60 to 1.44).
    from ascentguide import fly_case

    scenario, _, reference = setup
    flown = fly_case(
        scenario, "case1", assemble.DEFAULT, reference, navigation=Navigation(air_data_q_std=0.01, seed=1)
    )
    thrust = np.array([c["thrust_scale"] for c in flown.flight.cycles if "thrust_scale" in c])
    assert np.abs(thrust - 1.0).max() < 0.05
    assert np.abs(np.diff(thrust)).max() < 0.02
    assert flown.outcome == "pass"


def test_an_overrun_is_judged_by_the_steps_processor_time_only_on_request(setup):
    # With late_by_processor_time, a cycle is late when its step uses more processor time than the
    # 0.3 s cycle. A step that waits 0.5 s (a loaded machine's other work, here a sleep) is not
    # late; one that computes for 0.35 s is, once, and its command is not flown. Both measured on
    # the thread's clock. By default neither is late: the flight does not depend on the machine.
    import time

    scenario, nominal, reference = setup
    default = dataclasses.replace(assemble.flight_options(scenario), max_time_s=3.0)
    options = dataclasses.replace(default, late_by_processor_time=True)

    class Slow(FixedModel):
        def __init__(self, pause):
            self.law, _ = assemble.make_law("tracking", scenario, nominal, reference)
            self.pause, self.calls = pause, 0

        def step(self, x, time_s=None):
            self.calls += 1
            if self.calls == 3:
                self.pause()
            return self.law.step(x, time_s)

    def spin(seconds=0.35):
        end = time.thread_time() + seconds
        while time.thread_time() < end:
            pass

    waited = fly(nominal, nominal, Slow(lambda: time.sleep(0.5)), _initial(reference), options)
    computed = fly(nominal, nominal, Slow(spin), _initial(reference), options)
    assert [c["status"] for c in waited.cycles].count("overrun") == 0
    assert max(c["wall_ms"] for c in waited.cycles) >= 500.0
    late = [c for c in computed.cycles if c["status"] == "overrun"]
    assert len(late) == 1 and late[0]["cpu_ms"] >= 350.0
    timeless = fly(nominal, nominal, Slow(spin), _initial(reference), default)
    slow = [c for c in timeless.cycles if c["cpu_ms"] >= 350.0]
    assert len(slow) == 1 and slow[0]["status"] != "overrun"


def test_default_law_flies_the_optimum_when_nothing_is_dispersed(setup):
    # The default law is anchored until its estimate departs from the nominal model. On the
    # undispersed flight the estimate never departs (chi-square test, false-alarm 1e-6 a cycle),
    # so the law flies the off-line optimum: measured 5213.10 kg against the tracking law's
    # 5212.94 kg on the same reference, +0.003 % (unanchored, the law burned 5218.57 kg, +0.108 %:
    # docs/guidance.md). The bound: 0.01 % of the tracking law's fuel.
    scenario, nominal, reference = setup
    law, estimator = assemble.make_law("correction-adaptive", scenario, nominal, reference)
    options = assemble.flight_options(scenario)
    flight = fly(nominal, nominal, law, _initial(reference), options, estimator=estimator)
    tracked = fly(nominal, nominal, TrackingGuidance(nominal, reference), _initial(reference))
    assert not estimator.departed and law.anchor is not None
    assert flight.reached_final_energy and abs(flight.terminal_errors(nominal)["dr_f_m"]) < 1.0
    assert flight.fuel_kg <= tracked.fuel_kg * (1 + 1e-4)


def test_a_dispersed_model_releases_the_anchor_once(setup):
    # The anchor is exact for its own model only: a law with release_anchor drops it the first
    # time it is given another model, for good, and a snapshot carries whether it has.
    scenario, nominal, reference = setup
    law, _ = assemble.make_law("correction-adaptive", scenario, nominal, reference)
    kept = law.snapshot()
    law.set_model_dispersion(nominal.dispersion)  # the anchor's own model: kept
    assert law.anchor is not None
    law.set_model_dispersion([0.95, 1.05, 1.0, 1.0, 1.0, 1.0])
    assert law.anchor is None
    released = law.snapshot()
    law.set_model_dispersion(nominal.dispersion)
    assert law.anchor is None  # released for good
    fresh, _ = assemble.make_law("correction-adaptive", scenario, nominal, reference)
    fresh.restore(released)
    assert fresh.anchor is None
    again, _ = assemble.make_law("correction-adaptive", scenario, nominal, reference)
    again.restore(kept)
    assert again.anchor is not None


def test_the_estimator_learns_the_aerodynamics_through_a_modelled_actuator_lag(setup):
    # A 0.45 s alpha lag (6 deg/s) and a 0.25 s throttle lag in the truth, case 1 (CL x 0.9,
    # CD x 1.1). The guidance whose predictions fly the same lags learns the truth as well as in an
    # ideal flight (measured 0.900000, 1.099981, 0.999997; lands 0.05 m, 2e-4 deg); one that
    # assumes the commands are flown at once takes the lag's missing lift and drag for
    # aerodynamics (measured CD x 1.36, thrust x 1.07). Its innovations are then 1e5 to 1e9 times
    # their covariance, and so are the rival estimator's, which learns a density shear too: the
    # rival, likelier for a while but not consistent, never flies (traded in, case 1 ended 8563 m
    # low; closedloop._Guided.weigh_the_rival), so the model's shear stays 0.
    from ascentguide.model.plant import Actuators

    scenario, nominal, reference = setup
    truth = assemble.problem(scenario, "case1")
    lags = Actuators(0.45, np.radians(6.0), 0.25)
    estimates = {}
    for model in (None, lags):
        options = dataclasses.replace(assemble.correction_options(scenario), anchored=False)
        estimator = AeroEstimator(nominal)
        flown = dataclasses.replace(assemble.flight_options(scenario), actuator_model=model)
        flight = fly(
            truth,
            nominal,
            CorrectionGuidance(nominal, reference, options),
            _initial(reference),
            flown,
            estimator=estimator,
            actuators=lags,
        )
        estimates[model is not None] = estimator.p, flight.terminal_errors(truth)
        assert all(c["density_shear_scale"] == 1.0 for c in flight.cycles if "density_shear_scale" in c)
    p, err = estimates[True]
    assert np.max(np.abs(p[[0, 1, 3]] - [0.9, 1.1, 1.0])) < 1e-3  # 1e-3: 50 times the measured
    assert abs(err["dr_f_m"]) <= 10.0 and abs(err["dgamma_f_deg"]) <= 0.02  # as the ideal flight's
    assert abs(estimates[False][0][1] - 1.1) > 0.1  # without the model the drag estimate is wrong


def test_a_campaign_models_the_envelopes_centre_and_a_named_case_its_plant():
    # The default envelope draws the alpha lag from U(0.2, 0.5) s, its rate limit from U(5, 10)
    # deg/s and the throttle lag from U(0.1, 0.3) s: the guidance models their centres.
    scenario = load_scenario()
    nominal = scenario.dispersions.nominal_plant(scenario.plant)
    lags = assemble.flight_options(scenario, nominal_plant=nominal).actuator_model
    assert lags.alpha_time_constant_s == pytest.approx(0.35, abs=1e-12)
    assert lags.alpha_rate_limit_rad_s == pytest.approx(np.radians(7.5), abs=1e-12)
    assert lags.throttle_time_constant_s == pytest.approx(0.2, abs=1e-12)
    assert assemble.flight_options(scenario).actuator_model is None  # Table 2's ideal plant
    ideal = scenario.model_copy(
        update={"guidance": scenario.guidance.model_copy(update={"actuator_model": "ideal"})}
    )
    assert assemble.flight_options(ideal, nominal_plant=nominal).actuator_model is None


def test_the_end_game_window_widens_once_the_law_has_re_planned_for_an_engine_fault():
    # [guidance] end_game_time_to_go_s (20 s) and end_game_fault_time_to_go_s (30 s): the default
    # law gets both; a law without an estimator (the paper's) keeps the backstop-capped window.
    from types import SimpleNamespace

    from ascentguide.closedloop import _Guided

    scenario = load_scenario()
    options = assemble.flight_options(scenario)
    assert (options.end_game_time_to_go_s, options.end_game_fault_time_to_go_s) == (20.0, 30.0)
    paper = assemble.flight_options(scenario, "paper")
    assert paper.end_game_fault_time_to_go_s == paper.end_game_time_to_go_s
    for fault, degraded, window in ((False, False, 20.0), (True, False, 30.0), (False, True, 30.0)):
        guided = SimpleNamespace(o=options, law=SimpleNamespace(engine_fault=fault), plan_degraded=degraded)
        assert _Guided.end_game_window(guided) == window
    own = SimpleNamespace(o=options, law=object(), plan_degraded=False)
    assert _Guided.end_game_window(own) == 20.0  # a law of one's own
    # a law flying its own least-miss landing (the target out of reach) keeps it to E_f: the loop's
    # end game is neither tried nor made to take over by the backstop
    landing = SimpleNamespace(
        o=options,
        law=SimpleNamespace(engine_fault=True, lands_itself=True),
        end_game=object(),
        plan_degraded=False,
    )
    assert _Guided.end_game_window(landing) == 0.0 and not _Guided.terminal_due(landing, None)


def test_a_plan_that_degrades_late_hands_over_to_the_end_game_from_the_wider_window(monkeypatch):
    # Seed 6111's run 31 of the default envelope (CL +6.5 %, CD -9.0 %): the plan's alpha rides its
    # lower bound, and within 30 s to go its penalty weight grows from 1.9 to 52 at 103.8 s. Its
    # hindsight lands the target from the truth at 103 s and not from 107 s (+85.5 m at best).
    # With the end game tried from 20 s only, it takes over at 122.7 s and the flight ends at
    # +83.8 m, -0.297 deg (a terminal miss, `ascentguide montecarlo replay`); tried from 30 s once
    # the weight has grown tenfold, it lands -25.6 m, -0.047 deg. Measured on seeds 6109 to 6111:
    # 2 of the 690 flights move (docs/montecarlo.md). Flown with the estimator that takes each
    # one-cycle innovation alone (estimator_acceleration_mps2 = 0) and the state filter at the
    # gate's 3 m/s^2 (filter_acceleration_mps2), the ones this was found with: the joint filter of
    # the states lands the run either way, and at 0.5 m/s^2 its plan does not degrade.
    from ascentguide.closedloop import _Guided
    from ascentguide.experiments.campaign import fly_drawn
    from ascentguide.experiments.sampling import draw

    scenario = load_scenario()
    found_with = {"estimator_acceleration_mps2": 0.0, "filter_acceleration_mps2": 3.0}
    guidance = scenario.guidance.model_copy(update=found_with)
    scenario = scenario.model_copy(update={"guidance": guidance})
    references = assemble.law_references(scenario, (assemble.DEFAULT,))
    run = draw(scenario.dispersions, 230, 6111)[31]

    def flown():
        return fly_drawn(scenario, 31, run, assemble.DEFAULT, 6111, references[assemble.DEFAULT])

    widened = flown()
    assert widened.outcome == "pass" and abs(widened.row["dgamma_f_deg"]) < 0.1
    degraded = widened.record["cycles"]["plan_degraded"]  # recorded on the law's cycles: 0 until 103.8 s
    times = widened.record["cycles"]["t_s"][degraded == 1.0]
    assert len(times) > 0 and abs(times[0] - 103.8) < 0.35
    monkeypatch.setattr(_Guided, "_watch_the_plan", lambda self, eta, time_to_go: None)
    assert flown().outcome == "terminal_miss"


def test_no_decision_of_the_loop_reads_the_true_state(setup, monkeypatch):
    # Navigation reports 100 m high, without noise. Every state the loop takes a time to go from
    # (the freeze, the end game's trigger, the energy recovery's choice) is then the navigation's
    # or the model's prediction from it, 100 m above the truth of that cycle; reading the truth,
    # as it once did, gives 0 m. Source: the bias itself (the prediction over one 0.3 s cycle
    # moves the altitude by the same amount along both).
    from ascentguide import closedloop, fly_case

    scenario, _, reference = setup
    truth, offsets = {}, []
    guide, time_to_go = closedloop._Flying.guide, closedloop._Guided.time_to_go

    def guided(self, e_now):
        truth["h"] = self.x[0]
        return guide(self, e_now)

    def timed(self, x, active):
        if x is not None:
            offsets.append(x[0] - truth["h"])
        return time_to_go(self, x, active)

    monkeypatch.setattr(closedloop._Flying, "guide", guided)
    monkeypatch.setattr(closedloop._Guided, "time_to_go", timed)
    flown = fly_case(
        scenario, "case1", assemble.DEFAULT, reference, navigation=Navigation(bias=(100.0, 0, 0, 0))
    )
    assert flown.flight.reached_final_energy and len(offsets) > 400
    assert np.min(offsets) > 99.0 and np.max(offsets) < 101.0


def test_the_latency_prediction_is_the_next_cycles_prediction_integrated_once(setup, monkeypatch):
    # With air data (so no rival estimator), one cycle's latency prediction (from its navigation
    # state, under the command in force, with the estimator's model) is the next cycle's prediction
    # of its state for the gate and the estimator: two predictions asked a cycle, one integrated.
    # Counted: the plant's arcs less the truth's (one a cycle) against the cycles that planned.
    from ascentguide import closedloop, fly_case

    scenario, _, reference = setup
    calls = {"asked": 0, "arcs": 0, "truth": 0}
    predicted, propagate, advance = closedloop._Guided.predicted, Plant.propagate, closedloop._Flying.advance

    def asked(self, *args, **kwargs):
        calls["asked"] += 1
        return predicted(self, *args, **kwargs)

    def arc(self, *args, **kwargs):
        calls["arcs"] += 1
        return propagate(self, *args, **kwargs)

    def flown(self, e_now):
        calls["truth"] += 1
        return advance(self, e_now)

    monkeypatch.setattr(closedloop._Guided, "predicted", asked)
    monkeypatch.setattr(Plant, "propagate", arc)
    monkeypatch.setattr(closedloop._Flying, "advance", flown)
    flight = fly_case(
        scenario, "case1", assemble.DEFAULT, reference, navigation=Navigation(air_data_q_std=0.01)
    )
    planned = len(flight.flight.cycles)
    assert flight.outcome == "pass" and planned > 400
    assert calls["asked"] >= 2 * planned - 2  # the gate's (but on the first cycle) and the latency's
    assert calls["arcs"] - calls["truth"] <= planned + 1  # one integrated a cycle
