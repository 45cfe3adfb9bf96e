"""The compiled truth plant (CasADi's erk as generated C, or CVODES) against SciPy's DOP853 on the same
right-hand side."""

import dataclasses

import numpy as np
import pytest

from ascentguide import assemble
from ascentguide.guidance.base import bounded
from ascentguide.model import plant
from ascentguide.model.dynamics import DISPERSION_NAMES, NOMINAL_DISPERSION, si_from_normalised
from ascentguide.model.plant import Actuators, Plant
from ascentguide.model.schedule import Schedule
from ascentguide.model.turbulence import Turbulence
from ascentguide.scenario import load_scenario

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def setup():
    scenario = load_scenario()
    nominal = assemble.problem(scenario)
    reference = assemble.solve_reference(scenario).trajectory
    return scenario, nominal, reference


def _fly(plant, x, command, arc_s=0.3):
    """Arcs of ``arc_s`` to E_f, as the closed loop flies them."""
    t = 0.0
    for _ in range(3000):
        arc = plant.propagate(x, t, arc_s, command)
        x, t = arc.final, float(arc.t_s[-1])
        if arc.reached_final_energy or arc.stopped:
            return arc, t
    raise AssertionError("E_f not reached")


@pytest.mark.parametrize(
    "case, integrator",
    [*((case, "erk") for case in ("case1", "case2", "case3", "case4", "case5")), ("case1", "cvodes")],
)
def test_compiled_plant_lands_where_dop853_does(setup, case, integrator):
    # Table 2's cases flown open loop on the off-line reference's schedule, in 0.3 s arcs,
    # all at rtol 1e-10: the final states at E_f agree within 0.1 m, 1e-3 m/s and 1e-5 deg
    # (issue 28's bounds). Measured, erk: case 1 4.5 mm, 2.2e-5 m/s, 1.3e-6 deg, the largest
    # case 2's 11.5 mm, 5.5e-5 m/s, 5.3e-6 deg (DOP853 itself moves 7 mm and 4.0e-6 deg there
    # from rtol 1e-10 to 1e-12); CVODES: case 1 1.6 mm, 7.5e-6 m/s, 3.9e-8 deg.
    scenario, nominal, reference = setup
    truth = assemble.problem(scenario, case)
    x0 = si_from_normalised(truth.vehicle, truth.x0)
    schedule = Schedule.of(reference, lower=nominal.u_lower, upper=nominal.u_upper)
    compiled, t_c = _fly(Plant(truth, integrator=integrator), x0, schedule)
    scipy, t_s = _fly(Plant(truth, compiled=False), x0, schedule)
    assert compiled.reached_final_energy and scipy.reached_final_energy
    d = compiled.final - scipy.final
    assert abs(d[0]) < 0.1 and abs(d[1]) < 1e-3 and abs(np.degrees(d[2])) < 1e-5
    assert abs(t_c - t_s) < 1e-3  # s
    e = [Plant(truth).energy(x) for x in (compiled.final, scipy.final)]
    assert e[0] == pytest.approx(truth.ef, abs=1e-12) and e[1] == pytest.approx(truth.ef, abs=1e-12)


def test_a_compiled_erk_arc_is_casadis_own_to_the_bit(setup, monkeypatch):
    # The time arc's erk integrator as generated C (the plant's) against the same integrator
    # evaluated by CasADi (the plant on a machine without a C compiler), on a lagged, gusty arc of
    # case 1: the samples equal to the bit (measured: equal), so both machines fly the same flights.
    scenario, nominal, reference = setup
    truth = assemble.problem(scenario, "case1")
    x0 = si_from_normalised(truth.vehicle, truth.x0)
    schedule = Schedule.of(reference, lower=nominal.u_lower, upper=nominal.u_upper)
    lags = Actuators(alpha_time_constant_s=0.3, alpha_rate_limit_rad_s=0.1, throttle_time_constant_s=0.2)

    def arc():
        flown = Plant(truth, actuators=lags, gusts=Turbulence(sigma_w_mps=1.5).stream(3))
        return flown.propagate(x0, 0.0, 0.3, schedule).x_si

    compiled = arc()
    monkeypatch.setattr(plant, "_ARCS", {})  # built afresh, without a compiler
    monkeypatch.setattr(plant, "compiler", lambda: None)
    assert np.array_equal(arc(), compiled)


def test_schedules_are_the_functions_they_replace_to_the_bit(setup):
    # A Schedule called from Python gives what the closures it replaced gave: the reference's
    # controls within bounds (bounded), and the sum of two trajectories' controls, at 400
    # energies from below the grid to above it.
    _, nominal, reference = setup
    lo, hi = nominal.u_lower, nominal.u_upper
    closure = bounded(reference.control_at_energy, lo, hi)
    one = Schedule.of(reference, lower=lo, upper=hi)
    two = Schedule.of(reference, reference, lower=lo, upper=hi)
    for e in np.linspace(reference.energy[0] - 0.01, reference.energy[-1] + 0.01, 400):
        assert np.array_equal(one(e), closure(e))
        u = reference.control_at_energy(e)
        assert np.array_equal(two(e), np.clip(u + u, lo, hi))


def test_a_schedule_sampled_at_many_energies_is_its_calls_to_the_bit(setup):
    # Schedule.at (vectorised, what the end game and the flight record use) against calling the
    # schedule at each energy: one table, two tables with a change, a constant, and a NaN table
    # point (the bounds' middle), at 300 energies beyond the grid at both ends.
    _, nominal, reference = setup
    lo, hi = nominal.u_lower, nominal.u_upper
    energies = np.linspace(reference.energy[0] - 0.01, reference.energy[-1] + 0.01, 300)
    control = reference.control.copy()
    control[7] = np.nan
    nan = dataclasses.replace(reference, control=control)
    schedules = [
        Schedule.of(reference, lower=lo, upper=hi),
        Schedule.of(reference, reference, lower=lo, upper=hi).changed(
            energies[40], energies[250], 0.01, -0.02, 0.1
        ),
        Schedule.constant_command((0.02, 0.7), lo, hi),
        Schedule.of(nan, lower=lo, upper=hi),
    ]
    for schedule in schedules:
        assert np.array_equal(schedule.at(energies), np.array([schedule(e) for e in energies]))


def _engine_off():
    """The nominal vehicle with no thrust: a dive from 20 km that stops the plant."""
    dead = assemble.problem(load_scenario())
    dead.dispersion = NOMINAL_DISPERSION.copy()
    dead.dispersion[DISPERSION_NAMES.index("thrust_scale")] = 0.0
    return dead


@pytest.mark.parametrize("speed_mps, stop", [(1_000.0, "hit the ground"), (2_000.0, "structural")])
def test_compiled_plant_stops_like_dop853(setup, speed_mps, stop):
    # Engine off, diving at -30 deg from 20 km: at 1000 m/s the vehicle reaches the ground,
    # at 2000 m/s q passes 3 q_max first. Both integrators stop for that reason, at times
    # within 0.02 s (the compiled plant locates the stop between samples 0.075 s apart by
    # linear interpolation, DOP853 by its event function).
    _, nominal, _ = setup
    dead = _engine_off()
    x0 = np.array([20_000.0, speed_mps, np.radians(-30.0), 100_000.0])
    schedule = Schedule.constant_command((0.0, 0.0), nominal.u_lower, nominal.u_upper)
    a = Plant(dead).propagate(x0, 0.0, 60.0, schedule)
    b = Plant(dead, compiled=False).propagate(x0, 0.0, 60.0, schedule)
    assert a.stopped == b.stopped and stop in a.stopped
    assert abs(a.t_s[-1] - b.t_s[-1]) < 0.02


def test_compiled_actuator_lags_agree_with_dop853(setup):
    # Lagged alpha (0.3 s, 5 deg/s) and throttle (0.5 s) over 20 s of the reference's
    # schedule: the compiled plant's states and true controls agree with DOP853's to
    # 1 mm, 1e-5 m/s and 1e-7 rad (rtol 1e-10 both).
    scenario, nominal, reference = setup
    lags = Actuators(0.3, np.radians(5.0), 0.5)
    x0 = si_from_normalised(nominal.vehicle, nominal.x0)
    schedule = Schedule.of(reference, lower=nominal.u_lower, upper=nominal.u_upper)
    ends = []
    for compiled in (True, False):
        plant, x, t = Plant(nominal, actuators=lags, compiled=compiled), x0, 0.0
        for _ in range(67):
            arc = plant.propagate(x, t, 0.3, schedule)
            x, t = arc.final, float(arc.t_s[-1])
        ends.append((x, plant.controls))
    (xa, ua), (xb, ub) = ends
    assert abs(xa[0] - xb[0]) < 1e-3 and abs(xa[1] - xb[1]) < 1e-5 and abs(xa[2] - xb[2]) < 1e-7
    assert np.max(np.abs(ua - ub)) < 1e-7


def test_compiled_plant_in_turbulence_agrees_with_dop853(setup):
    # Case 1 open loop in 1 s arcs through vertical gusts of sigma 1.5 m/s (MIL-F-8785C's
    # severe intensity at 80 000 ft), the same stream for both, through the same spline of the
    # gust samples (plant.gust_spline: SciPy's, as polynomials in compiled code). The final
    # states agree within issue 28's still-air bounds (measured: 2.1 mm, 1.0e-5 m/s, 3.5e-7 deg),
    # and the gusts move the flight by a hundred times that (measured: 0.92 m). While the
    # compiled arc held the gust over its last piece, to E_f in the energy domain, the flight
    # paths differed by 1.0e-5 deg at rtol 1e-10 and 1.1e-5 at 1e-12.
    scenario, nominal, reference = setup
    truth = assemble.problem(scenario, "case1")
    x0 = si_from_normalised(truth.vehicle, truth.x0)
    schedule = Schedule.of(reference, lower=nominal.u_lower, upper=nominal.u_upper)
    ends = []
    for compiled, sigma in ((True, 1.5), (False, 1.5), (True, 0.0)):
        gusts = Turbulence(sigma_w_mps=sigma).stream(1)
        arc, _ = _fly(Plant(truth, compiled=compiled, gusts=gusts), x0, schedule, arc_s=1.0)
        assert arc.reached_final_energy
        ends.append(arc.final)
    d = ends[0] - ends[1]
    assert abs(d[0]) < 0.1 and abs(d[1]) < 1e-3 and abs(np.degrees(d[2])) < 1e-5
    assert abs(ends[0][0] - ends[2][0]) > 0.3  # m: the gusts' effect


@pytest.mark.parametrize("knots", [4, 5, 7, 12])
def test_gust_polynomials_are_scipys_spline(knots):
    # The compiled arc's gust coefficients (one fixed matrix a sample count) evaluated piece by
    # piece equal SciPy's not-a-knot spline through the same samples (make_interp_spline's
    # BSpline, evaluated by SciPy) to 1e-13 of the samples' size: a rounding, not a model, change.
    values = np.random.default_rng(knots).normal(size=knots)
    coefficients = plant.gust_polynomials(values).reshape(-1, 4)
    breaks = plant.gust_breaks(knots)
    fractions = np.linspace(0.0, 1.0, 97)
    piece = np.clip(np.searchsorted(breaks, fractions, side="right") - 1, 0, len(coefficients) - 1)
    mine = np.array([np.polyval(coefficients[i], f - breaks[i]) for i, f in zip(piece, fractions)])
    assert np.max(np.abs(mine - plant.gust_spline(values)(fractions))) < 1e-13 * np.max(np.abs(values))


def test_the_command_is_read_at_the_navigated_energy(setup):
    # The vehicle's computer reads u(E) at its navigated energy: with the navigation's energy
    # error d (Plant.energy_offset) the compiled plant flies the schedule at E + d. Case 1 open
    # loop, d = 100 m of energy height (an altitude bias of +100 m): the compiled plant with the
    # offset lands where DOP853 lands flying the function e -> schedule(e + d) (issue 28's bounds;
    # measured 1.9 mm), and the offset moves the landing by more than a hundred times them (39.5 m).
    scenario, nominal, reference = setup
    truth = assemble.problem(scenario, "case1")
    x0 = si_from_normalised(truth.vehicle, truth.x0)
    schedule = Schedule.of(reference, lower=nominal.u_lower, upper=nominal.u_upper)
    plant = Plant(truth)
    d = plant.energy(x0 + [100.0, 0.0, 0.0, 0.0]) - plant.energy(x0)
    plant.energy_offset = d
    offset, _ = _fly(plant, x0, schedule)
    shifted, _ = _fly(Plant(truth, compiled=False), x0, lambda e: schedule(e + d))
    as_is, _ = _fly(Plant(truth), x0, schedule)
    delta = offset.final - shifted.final
    assert abs(delta[0]) < 0.1 and abs(delta[1]) < 1e-3 and abs(np.degrees(delta[2])) < 1e-5
    assert abs(offset.final[0] - as_is.final[0]) > 10.0  # m


def test_a_fixed_step_prediction_errs_below_the_estimators_floor(setup):
    # The guidance's one-cycle predictions fly classical RK4 (FlightOptions.prediction_steps = 8:
    # steps of 9.4 ms) where the truth flies CVODES at rtol 1e-10. The estimator compares each
    # cycle's measured speed and flight path with that prediction, with a floor of 1e-4 m/s and
    # 1e-7 rad for the prediction's own error (EstimatorOptions.floor_std), so the prediction must
    # err well below it. The hardest arcs: lagged actuators started 2 deg and 0.2 of throttle off
    # the command, so the alpha rate limit (8 deg/s) lets go inside the arc, a kink RK4 steps
    # across. Over the reference's states: measured 1.0e-5 m/s and 3.2e-8 rad with 8 steps
    # (bounds: a fifth and a half of the floor), 3.1e-5 m/s and 1.6e-7 rad with 4.
    _, nominal, reference = setup
    command = Schedule.of(reference, lower=nominal.u_lower, upper=nominal.u_upper)
    lags = Actuators(
        alpha_time_constant_s=0.3, alpha_rate_limit_rad_s=np.radians(8.0), throttle_time_constant_s=0.15
    )
    worst = {m: np.zeros(4) for m in (4, 8)}
    for k in range(0, len(reference.energy) - 5, 5):
        x0 = si_from_normalised(nominal.vehicle, reference.state[k])
        u0 = np.asarray(command(reference.energy[k])) + [np.radians(2.0), -0.2]
        finals = {}
        for m in (0, 4, 8):
            plant = Plant(nominal, actuators=lags, fixed_steps=m)
            plant.controls = u0.copy()
            finals[m] = plant.propagate(x0, 0.0, 0.3, command).final
        for m in (4, 8):
            worst[m] = np.maximum(worst[m], np.abs(finals[m] - finals[0]))
    assert worst[8][1] < 2e-5 and worst[8][2] < 5e-8
    assert worst[8][2] < 0.5 * worst[4][2]  # the error shrinks with the step


def test_a_compiled_arc_records_the_command_it_flew(setup):
    # The compiled arc returns the command it read at each sample after the first (generated C,
    # beside the stop tests' energy and q). Against the Python schedule at the samples' navigated
    # energies, over a flight of case 1 with an energy offset to E_f (its last arc ends in the
    # energy domain) and over the structural stop of test_compiled_plant_stops_like_dop853:
    # equal to rounding (measured 1.5e-14 rad and 3.3e-16 of throttle; read without the offset,
    # 3.7e-3), so within 1e-12.
    scenario, nominal, reference = setup
    truth = assemble.problem(scenario, "case1")
    x, t = si_from_normalised(truth.vehicle, truth.x0), 0.0
    schedule = Schedule.of(reference, lower=nominal.u_lower, upper=nominal.u_upper)
    plant = Plant(truth)
    plant.energy_offset = plant.energy(x + [50.0, 0.0, 0.0, 0.0]) - plant.energy(x)
    worst, arcs = 0.0, []
    for _ in range(3000):
        arc = plant.propagate(x, t, 0.5, schedule)
        arcs.append(arc)
        x, t = arc.final, float(arc.t_s[-1])
        if arc.reached_final_energy:
            break
    dead = _engine_off()
    x0 = np.array([20_000.0, 2_000.0, np.radians(-30.0), 100_000.0])
    stop = Schedule.constant_command((0.0, 0.0), nominal.u_lower, nominal.u_upper)
    broken = Plant(dead).propagate(x0, 0.0, 60.0, stop)
    assert arcs[-1].reached_final_energy and "structural" in broken.stopped
    for arc, flown, offset in [(a, schedule, plant.energy_offset) for a in arcs] + [(broken, stop, 0.0)]:
        energies = plant.energy(arc.x_si[:, 1:]) + offset
        assert arc.command.shape == (arc.x_si.shape[1] - 1, 2)
        worst = max(worst, float(np.max(np.abs(arc.command - flown.at(energies)))))
    assert worst < 1e-12
