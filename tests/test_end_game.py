"""The end game's predictor-corrector (guidance/terminal.py) and the estimator's thrust factor."""

import dataclasses

import numpy as np
import pytest

from ascentguide import assemble
from ascentguide.assemble import solve_reference
from ascentguide.closedloop import fly
from ascentguide.guidance.estimation import AeroEstimator, EstimatorOptions
from ascentguide.guidance.terminal import TerminalGuidance
from ascentguide.model.dynamics import energy_of_si, si_from_normalised
from ascentguide.model.plant import Plant
from ascentguide.model.schedule import Schedule
from ascentguide.scenario import load_scenario


@pytest.fixture(scope="module")
def setup():
    scenario = load_scenario()
    reference = solve_reference(scenario).trajectory
    return scenario, assemble.problem(scenario), reference


def _fly_estimating(setup, truth, estimator, faults=(), **changes):
    """Fly ``truth`` with the default law and an estimator of one's own (perfect navigation);
    ``changes``: to the scenario's flight options."""
    scenario, nominal, reference = setup
    law, _ = assemble.make_law("correction-adaptive", scenario, nominal, reference)
    options = dataclasses.replace(assemble.flight_options(scenario), **changes)
    return fly(truth, nominal, law, reference.control_at_energy, options, estimator=estimator, faults=faults)


def _state_before_the_end(problem, reference, seconds):
    """The reference's SI state ``seconds`` before E_f."""
    t = reference.time_s[-1] - seconds
    x = np.array([np.interp(t, reference.time_s, reference.state[:, i]) for i in range(4)])
    return si_from_normalised(problem.vehicle, x)


def test_predicted_landing_agrees_with_an_explicit_re_integration(setup):
    # The law's RK4 prediction (0.25 s steps) against the truth plant (DOP853, rtol 1e-10)
    # flying the same schedule (alpha linear in energy, constant throttle) from a state 8 s
    # before E_f, 0.3 deg too shallow: the two landings agree to 0.5 m and 1e-4 deg (measured
    # 0.015 m, 8e-7 deg), so the law's residual is the landing's. The reference ends on alpha's
    # lower bound at full throttle: here the throttle stays at 1, 8 s leave alpha too little
    # authority over the flight path (SciPy's least_squares on the same three parameters finds
    # -0.072 deg at best, a constant alpha), and the landing is within half the requirements
    # (110 m, 0.25 deg; measured -0.81 m, -0.093 deg after the cycle's 4 Newton iterations).
    scenario, nominal, reference = setup
    law = TerminalGuidance(nominal)
    x = _state_before_the_end(nominal, reference, 8.0) + [0.0, 0.0, np.radians(-0.3), 0.0]
    schedule = law.command(x, lambda _e: reference.control[-1])
    predicted = law.residual * np.asarray(law.options.scale)
    arc = Plant(nominal).propagate(x, 0.0, 60.0, schedule)
    assert arc.reached_final_energy
    h, _, gamma, _ = arc.final
    flown = np.array([h - nominal.target_altitude_m, gamma - np.radians(nominal.target_flight_path_deg)])
    assert abs(flown[0] - predicted[0]) < 0.5 and abs(np.degrees(flown[1] - predicted[1])) < 1e-4
    assert abs(flown[0]) < 55.0 and abs(np.degrees(flown[1])) < 0.125
    u = np.array([schedule(e) for e in np.linspace(law.e0, nominal.ef, 50)])
    assert np.all(u >= nominal.u_lower) and np.all(u <= nominal.u_upper)
    assert law.lands  # within the residual scales, 100 m and 0.25 deg


def test_a_prediction_from_the_final_energy_is_none_never_nan(setup):
    # Campaign runs 161 and 181 of seed 6101 (default envelope) called the end game from a
    # latency prediction a hair short of E_f: the landing's Jacobian in theta was NaN (the
    # schedule's energy fraction divides by E_f - e0) and the least-squares step raised (outcome
    # error). The predictor now says it has no landing; a finite miss comes with a finite Jacobian.
    scenario, nominal, reference = setup
    law = TerminalGuidance(nominal)
    law.base = Schedule.of(reference, lower=nominal.u_lower, upper=nominal.u_upper)
    x = np.array([35_015.5, 1999.92, 2.9e-4, 104_477.5])  # run 161's, and its e0 and theta
    theta = np.array([-9.65786235e-05, -9.65786235e-05, -2.37501531e-01])
    assert law.predict(x, theta, -0.9625251898256357) == (None, None)
    miss, jacobian = law.predict(x, np.zeros(3), energy_of_si(x[0], x[1]))
    assert np.all(np.isfinite(miss)) and np.all(np.isfinite(jacobian))


def test_out_of_reach_state_gets_the_fastest_climb_in_energy(setup):
    # A state from which E_f is not reached in the prediction horizon under any control tried
    # (the engine's thrust scaled to 1 %): the law commands alpha on its lower bound at full
    # throttle and says the residual is infinite, never NaN. The schedule taken over is the
    # reference's own u(E).
    scenario, nominal, reference = setup
    law = TerminalGuidance(nominal)
    law.set_model_dispersion([1.0, 1.0, 1.0, 0.01, 1.0, 1.0])
    schedule = law.command(_state_before_the_end(nominal, reference, 8.0), reference.control_at_energy)
    for e in (law.e0, nominal.ef):
        assert list(schedule(e)) == [nominal.u_lower[0], nominal.u_upper[1]]
    assert np.all(np.isinf(law.residual))
    assert not law.lands
    law.reset()  # a trial that does not land is forgotten: the next one starts from its first guess
    assert law.u is None and np.all(np.isnan(law.residual))


def test_changes_short_of_e_f_keep_the_smaller_miss_of_backing_off_and_the_climb(setup):
    # The last cycle's changes cut the throttle by 0.9: from the reference's state 8 s before E_f
    # the energy then falls, and the prediction does not reach E_f. Two starts are tried: the
    # changes backed toward the schedule taken over (the half cut reaches E_f, and the cycle's
    # Newton iterations end at a miss of (-2.83, -7.29) scales, measured) and the fastest climb
    # in energy, which is the reference's own end (alpha on its lower bound, full throttle) and
    # lands. The smaller miss is kept: the climb (tests/test_faults.py flies a landing where the
    # backed changes are the smaller).
    scenario, nominal, reference = setup
    law = TerminalGuidance(nominal)
    x = _state_before_the_end(nominal, reference, 8.0)
    law.command(x, reference.control_at_energy)
    law.u = np.array([0.0, 0.0, -0.9])
    assert law.predict(x, law.u, law.e0, jacobian=False)[0] is None  # the cut falls short of E_f
    law.command(x, reference.control_at_energy)
    climb = [nominal.u_lower[0], nominal.u_upper[1]]
    assert law.lands and law.base.constant is not None and np.allclose(law.base.constant, climb)


def _fly_window(setup, case, window):
    """Fly ``case`` (a CaseSpec) with the default law, the end game tried within ``window`` s."""
    from ascentguide import fly_case

    scenario, _, reference = setup
    single = scenario.model_copy(update={"cases": [case]})
    options = dataclasses.replace(assemble.flight_options(single), end_game_time_to_go_s=window)
    flown = fly_case(single, case.name, assemble.DEFAULT, reference, flight_options=options)
    model = assemble.problem(scenario)
    commands = flown.flight.command
    assert np.all(commands >= model.u_lower) and np.all(commands <= model.u_upper)
    return flown


def _first_predicted_miss(flown):
    """The first end-game cycle's predicted miss (m, deg), from its record's message."""
    import re

    message = next(
        c["message"] for c in flown.flight.cycles if str(c.get("message", "")).startswith("terminal")
    )
    m = re.match(r"terminal: predicted miss (\S+) m, (\S+) deg", message)
    return float(m.group(1)), float(m.group(2))


def test_the_end_game_takes_over_within_its_window_once_a_trial_lands(setup):
    # A constructed case (cl +1.8 %, cd -5.5 %, thrust +3.2 %, perfect navigation), once without
    # the end game and with it tried within 10 s and 30 s of time to go (under the command in
    # force: the instantaneous rate's, so the first trial comes earlier than the window says).
    # The mechanism: no window, no end game; within one, it flies from the first trial whose
    # predicted miss is within the residual scales (100 m, 0.25 deg), and lands. Measured: no
    # end game 0.0 m; 10 s: from 10.5 s before the end, first predicted miss 0.0 m, 0.000 deg,
    # lands 0.064 m; 30 s: from 40.2 s, 0.0 m, 0.000 deg, lands 0.066 m.
    from ascentguide.scenario import CaseSpec

    case = CaseSpec(name="constructed", cl_bias=0.018, cd_bias=-0.055, thrust_bias=0.032)
    none, late, early = (_fly_window(setup, case, w) for w in (0.0, 10.0, 30.0))
    assert none.outcome == "pass" and _end_game_lead_s(none) is None
    assert late.outcome == "pass" and 8.0 < _end_game_lead_s(late) < 14.0
    assert early.outcome == "pass" and _end_game_lead_s(early) > 20.0
    for flown in (late, early):
        miss_m, miss_deg = _first_predicted_miss(flown)
        assert abs(miss_m) <= 100.0 and abs(miss_deg) <= 0.25  # it flew once a trial landed
        errors = flown.terminal_errors  # within half the requirements (110 m, 0.25 deg)
        assert abs(errors["dr_f_m"]) < 55.0 and abs(errors["dgamma_f_deg"]) < 0.125


@pytest.mark.slow
def test_estimator_learns_the_thrust_factor_when_the_throttle_moves(setup):
    # Thrust +5 %, perfect navigation: along the path thrust and drag act alike, but they
    # depend differently on the flight condition (and thrust has a normal component T sin
    # alpha), so over the ascent the estimator separates them even at full throttle. Measured:
    # thrust 1.049999, drag 0.999995, lift 1.0000000 at the end, from the prior 1, 1, 1.
    scenario, nominal, reference = setup
    case = scenario.cases[0].model_copy(
        update={"name": "thrust", "cl_bias": 0.0, "cd_bias": 0.0, "thrust_bias": 0.05, "density_bias": 0.0}
    )
    truth = assemble.problem(scenario.model_copy(update={"cases": [case]}), "thrust")
    estimator = AeroEstimator(nominal)
    _fly_estimating(setup, truth, estimator)
    assert estimator.estimated == [0, 1, 3]
    assert abs(estimator.p[3] - 1.05) < 1e-3 and abs(estimator.p[1] - 1.0) < 1e-3
    assert abs(estimator.p[0] - 1.0) < 1e-3


@pytest.mark.slow
def test_the_estimator_learns_a_density_shear_where_asked(setup):
    # Case 1 (cl -10 %, cd +10 %) in a density shear of -1 %/km, perfect navigation, the shear
    # estimated with a prior of 1 %/km (EstimatorOptions.shear_prior_per_km; the default law does
    # not: docs/robustness.md). Measured: shear 0.9900001, lift 0.899999, drag 1.10009, thrust
    # 1.000015 at the end, landing +0.04 m, 0.000 deg. Without the shear, and without the rival
    # estimator that learns it (FlightOptions.shear_prior_per_km 0), the three factors take it
    # (lift 0.872, drag 1.147, thrust 0.887) and the flight misses by -650 m, -2.62 deg.
    scenario, nominal, reference = setup
    case = scenario.cases[0].model_copy(update={"name": "sheared", "density_shear_per_km": -0.01})
    truth = assemble.problem(scenario.model_copy(update={"cases": [case]}), "sheared")
    estimator = AeroEstimator(nominal, EstimatorOptions(shear_prior_per_km=0.01))
    errors = _fly_estimating(setup, truth, estimator).terminal_errors(truth)
    assert estimator.estimated == [0, 1, 3, 5]
    assert abs(estimator.p[5] - 0.99) < 1e-4  # the shear to 0.01 %/km
    assert abs(estimator.p[0] - 0.9) < 1e-3 and abs(estimator.p[1] - 1.1) < 1e-3
    assert abs(errors["dr_f_m"]) < 55.0 and abs(errors["dgamma_f_deg"]) < 0.125  # half the requirements
    blind = _fly_estimating(setup, truth, AeroEstimator(nominal), shear_prior_per_km=0.0)
    assert blind.terminal_errors(truth)["dr_f_m"] < -110.0  # beyond the requirement, no estimate of the shear


def test_the_estimators_log_likelihood_is_its_innovations_gaussian_density(setup):
    # AeroEstimator.log_likelihood, which weighs the rival estimator (closedloop), against
    # scipy.stats.multivariate_normal on the innovation and its covariance J P J' + R built here
    # from the definitions (J = dt df/dp at the start, P the prior, R the noise): equal to 1e-9.
    from scipy.stats import multivariate_normal

    _, nominal, reference = setup
    x0 = _state_before_the_end(nominal, reference, 60.0)
    u = reference.control_at_energy(energy_of_si(x0[0], x0[1]))
    one_cycle = EstimatorOptions(state_acceleration_mps2=0.0)  # each innovation alone: this definition
    estimator = AeroEstimator(nominal, one_cycle, navigation_std=[5.0, 0.1, 1e-4, 0.0])
    predicted = x0 + [30.0, 20.0, 1e-3, -3.0]
    measured = predicted + [0.0, 0.05, -2e-4, 0.0]
    jac = 0.3 * nominal.dynamics.sensitivity_fast.first(x0, u, estimator.p)[np.ix_([1, 2], [0, 1, 3])]
    cov = estimator.cov.copy()
    cov[2, 2] += estimator.options.thrust_drift_std**2  # the thrust's random walk, before the update
    innovation = jac @ cov @ jac.T + estimator.noise
    estimator.update(x0, measured, 0.3, u, predicted)
    expected = multivariate_normal(mean=np.zeros(2), cov=innovation).logpdf([0.05, -2e-4])
    assert estimator.log_likelihood == pytest.approx(expected, rel=1e-9)


def test_the_joint_filter_collects_what_one_cycle_innovations_lose(setup):
    # Reports with the stress envelope's white noise (50 m, 0.5 m/s, 0.05 deg) of a truth flown at
    # a fixed command from 60 s before E_f, its lift, drag and thrust factors drawn from the
    # estimator's prior, 60 seeds, 30 cycles (9 s). Each one-cycle innovation is the difference of
    # two reports' errors. Taken alone (state_acceleration_mps2 = 0) the lift factor's error is
    # measured 0.048 RMS, and its square over the stated variance averages 0.25, below
    # chi-square(60)'s 99 % interval over 60 (0.59 to 1.53, scipy.stats): its covariance is not the
    # error's. Filtered with the states, the error is 0.0099 RMS, and the same average 0.72, within
    # the interval (the process noise, 0.5 m/s^2, is more than this truth has). Drag and thrust act
    # alike at one command, and both estimates stay near their prior.
    from scipy.stats import chi2

    _, nominal, reference = setup
    x0 = _state_before_the_end(nominal, reference, 60.0)
    u = reference.control_at_energy(energy_of_si(x0[0], x0[1]))
    std, dt, seeds, cycles = np.array([50.0, 0.5, np.radians(0.05), 0.0]), 0.3, 60, 30
    truth, predictor = Plant(nominal), Plant(nominal)
    errors = {}
    for acceleration in (0.5, 0.0):
        lift = []
        for seed in range(seeds):
            rng = np.random.default_rng(seed)
            truth.dispersion = nominal.dispersion.copy()
            truth.dispersion[[0, 1, 3]] += rng.normal(size=3) * [0.2, 0.2, 0.1]
            states = [x0]
            for k in range(cycles):
                states.append(truth.propagate(states[-1], k * dt, dt, lambda e: u).final)
            reports = [x + rng.normal(size=4) * std for x in states]
            options = EstimatorOptions(state_acceleration_mps2=acceleration, fault_window=0)
            estimator = AeroEstimator(nominal, options, navigation_std=std)
            for before, after in zip(reports, reports[1:]):
                predictor.dispersion = estimator.p.copy()
                predicted = predictor.propagate(before, 0.0, dt, lambda e: u).final
                estimator.update(before, after, dt, u, predicted)
            lift.append((estimator.p[0] - truth.dispersion[0], np.sqrt(estimator.cov[0, 0])))
        errors[acceleration] = np.array(lift)
    joint, alone = errors[0.5], errors[0.0]
    rms = {k: float(np.sqrt(np.mean(v[:, 0] ** 2))) for k, v in errors.items()}
    assert rms[0.5] < rms[0.0] / 3  # measured 0.0099 against 0.048
    low, high = chi2.ppf([0.005, 0.995], seeds) / seeds
    assert low < np.mean((joint[:, 0] / joint[:, 1]) ** 2) < high
    assert np.mean((alone[:, 0] / alone[:, 1]) ** 2) < low  # measured 0.25: its sigma overstated


def _end_game_lead_s(flown):
    """How long before the end the end game first flew (s), or None."""
    cycles = flown.flight.cycles
    first = next((c["t_s"] for c in cycles if str(c.get("message", "")).startswith("terminal")), None)
    return None if first is None else float(flown.flight.t_s[-1] - first)


@pytest.mark.slow
def test_innovation_monitor_relearns_a_thrust_step(setup):
    # Case 1 (cl -10 %, cd +10 %), 15 % of the thrust lost at 60 s, perfect navigation. The
    # thrust factor's random walk (0.1 % a cycle) alone follows the step too slowly and the
    # split with drag goes wrong: measured 0.7235 at the end (truth 0.85), 5963.8 kg. The
    # step test (the sum of 20 innovations beyond its chi-square quantile) returns the
    # thrust's variance to its prior: measured 0.85015, 5575.2 kg; both land.
    from ascentguide.guidance.estimation import EstimatorOptions
    from ascentguide.scenario import FaultSpec

    scenario, nominal, reference = setup
    truth = assemble.problem(scenario, "case1")
    fault = [FaultSpec(kind="thrust_loss", time_s=60.0, fraction=0.15)]
    final = {}
    for window in (20, 0):
        estimator = AeroEstimator(nominal, EstimatorOptions(fault_window=window))
        flight = _fly_estimating(setup, truth, estimator, faults=fault)
        final[window] = (estimator.p[3], flight.fuel_kg)
    assert abs(final[20][0] - 0.85) < 2e-3 and final[20][1] < 5600.0
    assert abs(final[0][0] - 0.85) > 0.05 and final[0][1] > 5800.0


@pytest.mark.parametrize("factor", [1.0, 5.0])
def test_thrust_step_test_ignores_noise_and_finds_a_step(setup, factor):
    # Innovations as the estimator sees them, n_k - n_(k-1), for the default envelope's
    # navigation noise (0.1 m/s, 0.01 deg) and five times it, 20 seeds never used to size the
    # test (its tail, 1e-6 a cycle, was chosen on seeds 0-19 and 100-119). Without a step
    # the test should fire in about 0.03 of 30,000 cycles for known noise (binomial, 1e-6
    # a cycle); measured: 0 at both noise levels. A 0.2 m/s a cycle bias (15 % of the
    # thrust, about) from cycle 1500: measured first fire after 2 to 5 cycles at the
    # scenario's noise, 11 to 19 at five times it (the test sized on the scenario's noise
    # alone fired at every few cycles on noise x5: docs/robustness.md).
    from ascentguide.guidance.estimation import AeroEstimator

    _, nominal, _ = setup
    std = np.array([10.0, 0.1, np.radians(0.01), 0.0])
    false_alarms, delays = 0, []
    for seed in range(1000, 1020):
        estimator = AeroEstimator(nominal, navigation_std=std)
        errors = np.random.default_rng(seed).normal(size=(3001, 2)) * factor * std[1:3]
        innovations = np.diff(errors, axis=0)
        innovations[1500:, 0] += 0.2
        fired = [k for k in range(3000) if estimator.thrust_step(innovations[k])]
        false_alarms += sum(k < 1500 for k in fired)
        delays.append(min(k for k in fired if k >= 1500) - 1500)
    assert false_alarms <= 2  # P(>= 3) = 4.5e-6 for independent tests at 1e-6
    assert max(delays) <= (8 if factor == 1.0 else 40)


def test_the_newton_step_is_the_bounded_least_squares_one():
    # jac d = -r with J = [[1, 2], [1, -1]], r = (-3, 0): the free solution is d = (1, 1). With the
    # first parameter at most 0.5, the least squares over d2 of (0.5 + 2 d2 - 3)^2 + (0.5 - d2)^2
    # is d2 = 1.1 (closed form: 10 d2 - 11 = 0); clipping the free step gives (0.5, 1.0), which
    # leaves a larger miss. The damping (1e-3) moves the answer by about 1e-6.
    from ascentguide.guidance.terminal import _step

    jac, r, span = np.array([[1.0, 2.0], [1.0, -1.0]]), np.array([-3.0, 0.0]), np.ones(2)
    assert _step(jac, r, span, np.full(2, -5.0), np.full(2, 5.0)) == pytest.approx([1.0, 1.0], abs=1e-5)
    assert _step(jac, r, span, np.full(2, -5.0), np.array([0.5, 5.0])) == pytest.approx([0.5, 1.1], abs=1e-5)
    # in units of each control's range: the same problem with the second parameter's range 4
    scaled = _step(
        jac / np.array([1.0, 4.0]), r, np.array([1.0, 4.0]), np.full(2, -20.0), np.array([0.5, 20.0])
    )
    assert scaled == pytest.approx([0.5, 4.4], abs=1e-4)


def test_an_exception_in_the_end_game_is_a_bad_cycle_recorded_in_full(setup, monkeypatch):
    # Two end-game cycles raise (after it has taken over: its changes are in force). Each is a
    # bad cycle recorded with its time like any other (its record had no wall time, so the
    # flight's record failed to build and a campaign counted an error), and the flight goes on
    # to E_f. Case 1 with the default law: it lands as without the fault (0.1 m, 0.0 deg).
    from ascentguide.experiments.flight import fly_case

    scenario, _, reference = setup
    command, raised = TerminalGuidance.command, []

    def failing(self, *args, **kwargs):
        if self.u is not None and len(raised) < 2:
            raised.append(True)
            raise RuntimeError("injected")
        return command(self, *args, **kwargs)

    monkeypatch.setattr(TerminalGuidance, "command", failing)
    flown = fly_case(scenario, "case1", assemble.DEFAULT, reference)
    cycles = flown.flight.cycles
    bad = [c for c in cycles if c.get("message") == "exception: RuntimeError: injected"]
    assert len(raised) == 2 and len(bad) == 2
    assert all(c["status"] == "fallback" for c in bad)
    assert len(flown.flight.cycle_ms()) == len(cycles)
    assert flown.outcome == "pass"
