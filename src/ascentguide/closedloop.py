"""Closed-loop flight: the truth plant, navigation and a guidance law every cycle.

The time sequence is the paper's Figure 3 and eq. (11). At tau_k navigation
gives ``xc_k``. With the default one-cycle latency the guidance spends the
cycle computing, so its command takes effect at tau_{k+1}; meanwhile the
vehicle flies the command in force. The guidance therefore solves from the
state it predicts for tau_{k+1} (its own model, flying the command in force
for one cycle), and its cost integral starts at Ec_{k+1}. With zero latency
the command computed from ``xc_k`` is flown at once.

Between updates the plant flies the command schedule u(E) against its own
current energy. The flight ends at E = E_f by event location. Near the end
the guidance is frozen (the last schedule is flown) once the time to go is
below ``freeze_time_to_go_s``: the remaining interval is then too short for
the controls to correct anything and the linear TPBVP becomes singular.
Within ``watch_time_to_go_s`` of the end, a rejected correction step freezes
it too: there the plan can leave the region where one step per cycle
converges, and further steps only make it worse. With
``end_game_time_to_go_s`` > 0 the end game (:mod:`.guidance.terminal`) flies
the last seconds instead, re-solved every cycle and frozen only in the last
``end_game_freeze_s``: it takes over within that time to go once its
prediction lands on the target, and within ``end_game_backstop_s`` of the
shortest time to go in any case.
"""

from __future__ import annotations

import functools
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from .faults import Faults, navigation_invalid
from .guidance.base import CycleStatus, GuidanceLaw, bounded
from .guidance.estimation import SHEAR, AirDataDensity, scale_height_m
from .guidance.state_filter import StateFilter
from .guidance.terminal import TerminalGuidance
from .model.constants import TIME_UNIT_S
from .model.dynamics import (
    DISPERSION_NAMES,
    NOMINAL_DISPERSION,
    energy,
    energy_of_si,
    normalised_from_si,
    si_from_normalised,
    with_q_margin,
)
from .model.plant import RTOL, Actuators, Plant
from .model.schedule import Schedule, sample


@dataclass
class Navigation:
    """Navigation errors: a constant bias, white noise and a first-order Gauss-Markov error on each state.

    Order ``[altitude m, speed m/s, flight-path rad, mass kg]``; perfect by default.
    The Gauss-Markov error ``b`` (an INS's drift as GPS aiding bounds it) has
    the stationary standard deviation ``markov_std`` and the correlation time
    ``markov_time_s``: ``b(t + dt) = exp(-dt/T) b(t) + sqrt(1 - exp(-2 dt/T))
    markov_std w``, started from its stationary distribution, drawn from its
    own stream so that the white noise is the same with or without it.

    Parameters
    ----------
    bias : tuple of 4 floats
        Constant errors (SI).
    noise_std : tuple of 4 floats
        White noise's standard deviations, a draw per cycle (SI).
    seed : int
        Seed of the noise streams (white, Gauss-Markov, air data, gusts: each its own).
    air_data_q_std, air_data_q_bias : float
        A flush air-data system also measures the dynamic pressure, with this relative white
        noise and relative bias (both 0: no air data).
    air_data_q_bias_std : float
        The air data's declared calibration uncertainty (a relative bias's 1 sigma, the sensor's
        specification, not its actual bias): the plan's q margin holds it beside the
        estimate's standard error (:data:`Q_MARGIN_SIGMAS` of their root sum square).
    markov_std : tuple of 4 floats
        The Gauss-Markov errors' stationary standard deviations (SI).
    markov_time_s : tuple of 4 floats
        Their correlation times (s).
    altitude_bias_std_m : float
        The navigated altitude's declared bias uncertainty (1 sigma, the navigation's
        specification, not its actual bias). Without air data the plan's q is the model's at the
        navigated altitude, dh / H low under an altitude error dh (H the density's scale height):
        the plan's q margin then holds this and the altitude's Gauss-Markov error
        (:data:`Q_MARGIN_SIGMAS` of their root sum square over H). With air data the density
        scale absorbs an altitude bias, and neither counts.
    """

    bias: tuple = (0.0, 0.0, 0.0, 0.0)
    noise_std: tuple = (0.0, 0.0, 0.0, 0.0)
    seed: int = 0
    air_data_q_std: float = 0.0
    markov_std: tuple = (0.0, 0.0, 0.0, 0.0)
    markov_time_s: tuple = (1.0, 1.0, 1.0, 1.0)
    air_data_q_bias: float = 0.0
    air_data_q_bias_std: float = 0.0
    altitude_bias_std_m: float = 0.0

    def __post_init__(self):
        self._rng = np.random.default_rng(self.seed)
        self._markov_rng = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(2,)))
        self._markov, self._markov_t = None, None

    def measure(self, x_si, time_s=None):
        """The state navigation reports for the true state ``x_si`` at ``time_s``."""
        noise = self._rng.standard_normal(4) * np.asarray(self.noise_std, float)
        return np.asarray(x_si, float) + np.asarray(self.bias, float) + noise + self._drift(time_s)

    def _drift(self, time_s):
        """The Gauss-Markov error at ``time_s`` (exact discretisation over the time since the last)."""
        sigma = np.asarray(self.markov_std, float)
        if not sigma.any():
            return np.zeros(4)
        if self._markov is None:
            self._markov = sigma * self._markov_rng.standard_normal(4)
        elif time_s is not None and time_s > self._markov_t:
            decay = np.exp(-(time_s - self._markov_t) / np.asarray(self.markov_time_s, float))
            w = self._markov_rng.standard_normal(4)
            self._markov = decay * self._markov + np.sqrt(1 - decay**2) * sigma * w
        self._markov_t = time_s if time_s is not None else self._markov_t
        return self._markov

    def correlated_error(self):
        """The report's error that persists from one report to the next: the bias and the
        Gauss-Markov error as last drawn (the white noise averages out between reports)."""
        markov = 0.0 if self._markov is None else self._markov
        return np.asarray(self.bias, float) + markov

    @property
    def air_data(self):
        """True if a flush air-data system measures q."""
        return self.air_data_q_std > 0 or self.air_data_q_bias != 0

    def measure_q(self, q_pa):
        """The dynamic pressure the air data reports for the true ``q_pa``."""
        return q_pa * (1 + self.air_data_q_bias + self.air_data_q_std * self._rng.standard_normal())


#: a steered recovery's progress: a new high of the navigated energy by this much (normalised
#: energy, 64 m of energy height: above the envelope's navigation noise)
STEER_PROGRESS = 1e-5


@dataclass
class FlightOptions:
    """How the closed loop is flown.

    Attributes
    ----------
    cycle_s : float
        Guidance cycle (paper: 0.3 s).
    latency_cycles : {0, 1}
        1: a command takes effect one cycle after the state it was computed
        from (eq. 11, the default); 0: at once.
    freeze_time_to_go_s : float
        Stop updating the command when the predicted time to go is shorter.
    watch_time_to_go_s : float
        Within this time to go, the first rejected correction step (a failed
        line search), or a penalty weight eta grown more than
        ``eta_growth_limit`` times its value on entering this window, also
        freezes the command in force.
    eta_growth_limit : float
        (Also: within ``end_game_fault_time_to_go_s``, a penalty weight grown more than this
        many times its value on entering that window widens the end game's window to it.)
    max_time_s : float
        Give up if E_f is not reached by then.
    stall_time_s : float
        Give up if the true energy has not risen for this long.
    plant_rtol : float
        Relative tolerance of the truth plant's integrator.
    plant_integrator : {"erk", "cvodes", "dop853"}
        "erk" (the default) and "cvodes": a command that is data (a Schedule) is flown in
        compiled code (:mod:`ascentguide.model.plant`), by CasADi's Dormand-Prince pair, the
        whole arc one call of generated C, or by SUNDIALS' CVODES; "dop853": every command by
        SciPy's DOP853 on a Python right-hand side (the reference they are checked against).
        The model's one-cycle predictions use the same integrator.
    prediction_steps : int
        0 (the default): the model's one-cycle predictions (the estimator's, the gate's, the
        latency's) fly the plant's integrator at ``plant_rtol``, as the truth. n > 0: n classical Runge-Kutta
        steps between the arc's samples (:data:`~ascentguide.model.plant.SAMPLE_SPACING_S`
        apart), in compiled code (with CVODES for the plant, 8 steps saved 9 % of a drawn
        flight's CPU). Not the default: with 8 steps, case 1 with air data on a perfect
        navigation had the thrust estimate 5.2 % off at 10 s (0.948; CVODES 0.971, 16 steps
        0.976), and the flights' decisions move (``docs/performance.md``).
    fallback_after_cycles, recover_after_cycles : int
        Bad cycles in a row after which the safe law flies (0: never; the
        tracking law made the hard cases of ``examples/`` land worse, see
        ``docs/robustness.md``), and good cycles of the primary law after which
        it flies again.
    recovery_after_s : float
        If the navigated energy has not risen for this long, regain energy (the
        energy recovery): with more than ``end_game_time_to_go_s`` (or, without
        an end game, ``watch_time_to_go_s``) left, the safe law steers back to
        the reference; nearer the end, alpha on its lower bound at full
        throttle, until the end game takes over or E_f.
    landing_stall_s : float
        The stall window of ``recovery_after_s`` while the law flies its own least-miss landing
        (:func:`lands_itself`): its end game may hold the energy rate near zero in the climb it
        predicts to E_f (throttle 0.91 at 30 km, stress envelope run 211 of seed 6202), which a 3 s
        window takes for a stall.
    recovery_handbacks : int
        How many times a flight's recovery flown by the safe law hands back to
        the law once the navigated energy has risen for ``recovery_after_s``
        (0: it flies to the end game).
    recovery_steer_limit_s : float
        A recovery the safe law steers whose navigated energy has made no new high (by
        :data:`STEER_PROGRESS`) for this long gives way to the fastest climb for the rest of that
        recovery (a vehicle that lost thrust high cannot gain energy on the reference).
    innovation_probability : float
        The navigation gate: a state whose altitude, speed and flight path
        depart from the model's one-cycle prediction beyond the chi-square
        quantile of this tail (3 degrees of freedom) is rejected. The
        departure is measured in the navigation's declared noise (white and
        Gauss-Markov) and a model error of ``model_acceleration_mps2``.
    model_acceleration_mps2 : float
        The acceleration the model may be wrong by over a cycle (dispersions,
        lags, gusts, a thrust loss), in the gate's variance.
    filter_acceleration_mps2 : float
        The state filter's (``navigation_filter``) process noise: the acceleration, white over a
        cycle, its model may be wrong by. Lower than the gate's bound: the filter averages what
        the gate only bounds (``docs/robustness.md``, "The state filter").
    gate_reset_cycles : int
        After this many states rejected by the gate in a row the next one is
        taken (a step the model cannot explain, such as a navigation bias, is
        then planned from).
    end_game_time_to_go_s : float
        Within this time to go under the command in force, the end game's
        predictor-corrector (:mod:`ascentguide.guidance.terminal`) is solved
        every cycle, and it flies in place of the law from the first cycle
        whose prediction lands within the terminal tolerances (0: never). A
        constant control over a longer interval cannot land a dispersed
        vehicle, so until then the law flies.
    end_game_fault_time_to_go_s : float
        The end game's window once the law has re-planned for an engine fault
        (its ``engine_fault``), where wider than ``end_game_time_to_go_s``: the
        model is then less certain and fuel counts less than landing. Also once
        the law's penalty weight has grown within this window beyond
        ``eta_growth_limit`` times its value on entering it: the plan has left
        the region where one correction a cycle converges.
    end_game_backstop_s : float
        Within this shortest time to go (under the energy recovery's command,
        the fastest climb in energy) the end game flies whatever it predicts:
        a plan that buys time with the throttle cannot put it off.
    end_game_freeze_s : float
        In the end game, the command is frozen below this time to go instead
        of ``freeze_time_to_go_s``.
    end_game_corrects_plan : bool
        The end game changes the plan it takes over (True), or the constant
        command in force (:meth:`.guidance.terminal.TerminalGuidance.command`).
    navigation_filter : bool
        Plan from the state filter's estimate (:mod:`.guidance.state_filter`: the reports' white
        noise averaged over the model's one-cycle predictions) instead of each report as it is.
        Perfect navigation is the same either way.
    late_by_processor_time : bool
        False (the default): a step is late (``overrun``, its command not flown)
        only where the law says so, as the correction laws do for a step that
        solves an NLP longer than a cycle; flights then replay bit for bit on
        any machine. True: also where the step used more of its thread's
        processor time than the cycle, a real-time computer of this machine's
        speed; such flights depend on the machine and its load and may not replay.
    end_at_navigated_energy : bool
        False (the default): the flight ends at the true E_f. True: where the navigated energy
        reaches it (the navigation's correlated errors, as the plant reads the command: its
        bias, its Gauss-Markov error, a bias step), as the vehicle's computer ends its ascent;
        the terminal errors are then the true state's there (``[requirements] judged_at``).
    shear_prior_per_km : float
        Without air data, a second estimator that also learns the density shear (its prior, a
        fraction per km) is updated beside the one that flies, on its own prediction, and the
        two trade places when the other's innovations have been the likelier, strongly and
        cycle after cycle, over the last :data:`MODEL_WINDOW` cycles
        (:meth:`_Guided.weigh_the_rival`; ``docs/robustness.md``).
        0: none (the paper's, and any flight with air data, whose fit gives the shear).
    actuator_model : Actuators, optional
        The attitude loop and engine the guidance's one-cycle predictions fly
        (the estimator's, the gate's and the latency's; not the end game's): the
        vehicle's nominal lags, which the guidance knows. Its belief of the
        true controls is carried from cycle to cycle by these predictions.
        None: ideal, the commanded controls are flown at once (the paper's).
    """

    cycle_s: float = 0.3
    latency_cycles: int = 1
    freeze_time_to_go_s: float = 3.0
    watch_time_to_go_s: float = 10.0
    eta_growth_limit: float = 10.0
    max_time_s: float = 600.0
    stall_time_s: float = 10.0
    plant_rtol: float = RTOL
    plant_integrator: str = "erk"
    prediction_steps: int = 0
    fallback_after_cycles: int = 0
    recover_after_cycles: int = 3
    recovery_after_s: float = 3.0
    landing_stall_s: float = 15.0
    recovery_handbacks: int = 1
    recovery_steer_limit_s: float = 30.0
    end_game_time_to_go_s: float = 0.0
    end_game_fault_time_to_go_s: float = 0.0
    end_game_backstop_s: float = 10.0
    end_game_freeze_s: float = 0.6
    end_game_corrects_plan: bool = True
    navigation_filter: bool = True
    innovation_probability: float = 1e-6
    model_acceleration_mps2: float = 3.0
    filter_acceleration_mps2: float = 0.5
    gate_reset_cycles: int = 3
    late_by_processor_time: bool = False
    shear_prior_per_km: float = 0.0
    end_at_navigated_energy: bool = False
    actuator_model: Actuators | None = None

    def __post_init__(self):
        if self.latency_cycles not in (0, 1):
            raise ValueError("latency_cycles must be 0 or 1")
        if self.plant_integrator not in ("erk", "cvodes", "dop853"):
            raise ValueError(
                f"plant_integrator must be 'erk', 'cvodes' or 'dop853', got {self.plant_integrator!r}"
            )
        if not (isinstance(self.prediction_steps, int) and self.prediction_steps >= 0):
            raise ValueError(f"prediction_steps must be an integer >= 0, got {self.prediction_steps!r}")

    @property
    def end_game_wide_s(self):
        """The end game's window after an engine fault or a degraded plan: the wider of its two."""
        return max(self.end_game_time_to_go_s, self.end_game_fault_time_to_go_s)


@dataclass
class Flight:
    """The record of one closed-loop flight, in SI.

    ``t_s``, ``x_si`` (n, 4), ``command`` (n, 2) are the plant's samples.
    ``cycles`` has one dict per guidance cycle: time, energy, navigation
    state and the law's status. ``failure`` says why a flight stopped short
    of E_f, if the plant could not go on (a vehicle lost far off its path).
    ``density_shear_per_km``: the plant's density shear (a fault), which the
    true vehicle's q includes. ``thrust_losses``: the thrust-loss faults as flown,
    ``(time_s, fraction)`` each (a time drawn per flight included).
    """

    t_s: np.ndarray
    x_si: np.ndarray
    command: np.ndarray
    cycles: list = field(default_factory=list)
    reached_final_energy: bool = False
    wall_time_s: dict = field(default_factory=dict)
    failure: str = ""
    density_shear_per_km: float = 0.0
    thrust_losses: tuple = ()

    @property
    def final(self):
        return self.x_si[-1]

    def terminal_errors(self, problem):
        """Altitude, speed and flight-path errors at E = E_f against the target."""
        h, v, gamma, _ = self.final
        return {
            "dr_f_m": float(h - problem.target_altitude_m),
            "dv_f_mps": float(v - problem.target_velocity_mps),
            "dgamma_f_deg": float(np.degrees(gamma) - problem.target_flight_path_deg),
        }

    @property
    def fuel_kg(self):
        return float(self.x_si[0, 3] - self.x_si[-1, 3])

    def cycle_ms(self):
        """Wall time of every guidance call (ms)."""
        return np.array([c["wall_ms"] for c in self.cycles])


def energy_rate(problem, x_si, command, dispersion=None):
    """dE/dt (normalised energy per second) of the guidance model at ``x_si`` (eq. 9)."""
    p = problem.dispersion if dispersion is None else dispersion
    x = normalised_from_si(problem.vehicle, np.asarray(x_si, float))
    return problem.dynamics.outputs_fast.scalar(2, x, command(energy(x)), p) / TIME_UNIT_S


def _degraded(health, eta_watch, options):
    """A cycle whose health says the law has stopped converging (NaN weights never compare true)."""
    if not health.step_accepted:
        return True
    return eta_watch is not None and health.penalty_weight > options.eta_growth_limit * eta_watch


def fly(
    truth,
    model,
    law,
    initial_command,
    options=None,
    navigation=None,
    x0_si=None,
    estimator=None,
    progress=None,
    faults=(),
    fallback=None,
    actuators=None,
    turbulence=None,
):
    """Fly one closed-loop ascent.

    Parameters
    ----------
    truth : AscentProblem
        The true vehicle: its dispersion and initial state drive the plant.
    model : AscentProblem
        What the guidance believes (the nominal problem); it predicts over the latency.
    law : GuidanceLaw
        ``law.step(x_si, time_s)`` returns a :class:`~ascentguide.guidance.base.GuidanceResult`.
    initial_command : Trajectory, Schedule or callable
        ``u(E)`` flown before the first update takes effect (the off-line reference); a
        trajectory's or a schedule's is flown in compiled code.
    options : FlightOptions, optional
    navigation : Navigation, optional
        Perfect when omitted.
    x0_si : array_like, optional
        Initial true state; ``truth``'s initial state by default.
    estimator : AeroEstimator, optional
        Learns the model's aerodynamic scale factors in flight, for the law and the predictions.
        Without air data and with ``options.shear_prior_per_km``, its twin that also learns the
        density shear may fly in its place (``FlightOptions.shear_prior_per_km``); this object is
        then the rival, still updated.
    progress : callable, optional
        Called with the fraction of the energy span flown after each cycle.
    faults : sequence, optional
        Faults to inject (the scenario's ``[[faults]]``, :mod:`ascentguide.faults`).
    fallback : GuidanceLaw or callable, optional
        The safe law the loop hands over to after ``fallback_after_cycles`` bad cycles in a row,
        until the law has ``recover_after_cycles`` good ones (a callable builds it when needed).
    actuators : Actuators, optional
        How the true controls follow the commands (:class:`~ascentguide.model.plant.Actuators`);
        ideal when omitted. The histories keep the commands.
    turbulence : Turbulence, optional
        Vertical gusts in the truth (:mod:`ascentguide.model.turbulence`), a stream seeded by the
        navigation's seed; still air when omitted.
    """
    _check_laws(law, fallback)
    o, navigation = options or FlightOptions(), navigation or Navigation()
    x = np.asarray(si_from_normalised(truth.vehicle, truth.x0) if x0_si is None else x0_si, float)
    plant = _truth_plant(truth, o, navigation, actuators, turbulence)
    injected = Faults(faults, o.cycle_s, seed=navigation.seed + 1)
    guided = _Guided(model, law, estimator, o, injected, fallback, navigation)
    command = bounded(initial_command, model.u_lower, model.u_upper)
    return _Flying(truth, plant, guided, navigation, x, command, progress).run()


def _check_laws(law, fallback):
    """A TypeError naming what a law lacks of :class:`GuidanceLaw` (a fallback may be its factory)."""
    for name, given in (("law", law), ("fallback", fallback)):
        factory = name == "fallback" and callable(given)  # the safe law, built when first needed
        if given is not None and not (factory or isinstance(given, GuidanceLaw)):
            missing = [m for m in ("step", "set_model_dispersion") if not hasattr(given, m)]
            raise TypeError(f"{name}: a guidance law needs {' and '.join(missing)} (GuidanceLaw)")


def _truth_plant(truth, options, navigation, actuators, turbulence):
    """The truth plant: its integrator, lags and gusts (a stream spawned from the navigation's seed)."""
    gusts = None
    if turbulence is not None:
        gusts = turbulence.stream(np.random.SeedSequence(navigation.seed, spawn_key=(GUST_STREAM,)))
    return Plant(truth, rtol=options.plant_rtol, actuators=actuators, gusts=gusts, **_integration(options))


def _integration(options):
    """The :class:`Plant` arguments of ``options.plant_integrator``."""
    if options.plant_integrator == "dop853":
        return {"compiled": False}
    return {"compiled": True, "integrator": options.plant_integrator}


class _Flying:
    """One flight as it is flown: cycle by cycle, the guidance's stage and the plant's, and the histories.

    Each cycle: the faults due act on the plant; the guidance computes (or the energy recovery
    or a freeze holds) the command; the plant flies the command in force for a cycle; the
    flight ends at E_f, at a plant stop, when the energy stalls, or at the time limit.
    """

    def __init__(self, truth, plant, loop, navigation, x, active, progress):
        self.truth, self.plant, self.loop, self.navigation = truth, plant, loop, navigation
        self.o, self.injected = loop.o, loop.faults
        self.t, self.x, self.active, self.frozen, self.stalled = 0.0, x, active, False, 0
        self.ts, self.xs, self.cycles = [np.array([0.0])], [x[:, None]], []
        self.us = [np.asarray(active(energy_of_si(x[0], x[1]))).reshape(1, 2)]
        self.wall = {"plant": 0.0, "guidance": 0.0, "prediction": 0.0}
        self.progress, self.e_span = progress, truth.ef - energy_of_si(x[0], x[1])
        self.base_dispersion = plant.dispersion.copy()
        if navigation.air_data:
            loop.air_data = lambda state: navigation.measure_q(plant.dynamic_pressure_pa(state))
            loop.air_data_std = max(navigation.air_data_q_std, 1e-6)
            loop.air_data_bias_std = navigation.air_data_q_bias_std
            loop.air_data_altitude_std_m = (navigation.noise_std[0], navigation.markov_std[0])
        else:
            loop.altitude_q_std_m = float(np.hypot(navigation.markov_std[0], navigation.altitude_bias_std_m))

    def measure(self, state, time_s):
        """The navigation state at ``time_s``: the navigation's errors, and the faults' on them."""
        nav = self.navigation
        return self.injected.navigation(time_s, nav.measure(state, time_s), nav.noise_std)

    def run(self):
        """Fly to the end; the :class:`Flight`."""
        reached, failure = False, ""
        while self.t < self.o.max_time_s:
            e_now = energy_of_si(self.x[0], self.x[1])
            self.injected.plant(self.t, self.plant, self.base_dispersion)
            pending = self.guide(e_now)
            self.loop.flown(self.active, self.frozen)
            end = self.advance(e_now)
            if end is not None:
                reached, failure = end
                break
            if pending is not None:
                self.active = pending
        if not reached and not failure:
            failure = f"the final energy was not reached in {self.o.max_time_s:g} s"
        return Flight(
            t_s=np.concatenate(self.ts),
            x_si=np.concatenate(self.xs, axis=1).T,
            command=np.concatenate(self.us, axis=0),
            cycles=self.cycles,
            reached_final_energy=reached,
            wall_time_s=self.wall,
            failure=failure,
            density_shear_per_km=float(self.plant.dispersion[5] - 1.0),
            thrust_losses=self.injected.thrust_losses(),
        )

    def guide(self, e_now):
        """The guidance's stage of a cycle; returns the command that takes effect a cycle later, or None.

        The navigation reports once a cycle, and every decision of the cycle reads that report (or
        the guidance's belief from earlier ones), never the true state.
        """
        loop, x, t = self.loop, self.x, self.t
        nav = self.measure(x, t)
        believed = loop.believed(nav)
        if loop.recovering and loop.terminal_due(believed):  # the end game takes over
            loop.recovering, loop.in_end_game, self.frozen = False, True, False
            loop.energies = []  # the stall is over: judge the end game's energy afresh
        elif loop.recovering and loop.recovered(t):  # the energy rises again: the law flies again
            loop.recovering, self.frozen, loop.energies = False, False, []
            self.cycles.append({"t_s": t, "energy": e_now, "wall_ms": 0.0, "message": "energy recovered"})
            _mark(self.cycles[-1], CycleStatus.FALLBACK)
        if loop.recovering or loop.stalling(nav, t, self.frozen):
            # The navigated energy has not risen for recovery_after_s: whatever the plan, regain
            # energy (the safe law far from the end, else the fastest climb in energy) to E_f.
            self.active, self.frozen = loop.recovery(nav, believed, t, self.active), True
            if not loop.recovering:
                loop.recovering, loop.energies, loop.recovery_good = True, [], 0  # judged afresh
                loop.steered_from, loop.steering_stalled = None, False
                self.cycles.append({"t_s": t, "energy": e_now, "wall_ms": 0.0, "message": "energy recovery"})
                _mark(self.cycles[-1], CycleStatus.FALLBACK)
            return None
        if self.frozen:
            return None
        self.frozen, pending = loop.cycle(x, nav, t, self.active, self.cycles, self.wall)
        if self.o.latency_cycles == 0 and pending is not None:
            self.active, pending = pending, None
        return pending

    def energy_error(self):
        """The navigated energy less the true one, as the vehicle's computer reads its command u(E):
        the navigation's correlated errors (its bias, its Gauss-Markov error, a bias step injected),
        which persist over a cycle, not its white noise, which the computer's own rate averages."""
        error = self.navigation.correlated_error() + self.injected.navigation_bias(self.t)
        if not error[:2].any():
            return 0.0
        x = self.x
        return energy_of_si(x[0] + error[0], x[1] + error[1]) - energy_of_si(x[0], x[1])

    def advance(self, e_now):
        """The plant's stage: fly the command in force for a cycle and record it; ``(reached, why)``
        when the flight ends here, else None."""
        w0 = time.perf_counter()
        self.plant.energy_offset = self.energy_error()
        if self.o.end_at_navigated_energy:  # the true energy where the navigated one is E_f
            self.plant.final_energy = self.truth.ef - self.plant.energy_offset
            if not e_now < self.plant.final_energy:  # already there: the ascent ended at this cycle
                return True, ""
        try:
            arc = self.plant.propagate(self.x, self.t, self.o.cycle_s, self.active)
        except RuntimeError as exc:  # the integrator gave up: the flight ends here, recorded
            return False, str(exc)
        self.wall["plant"] += time.perf_counter() - w0
        self.ts.append(arc.t_s[1:])
        self.xs.append(arc.x_si[:, 1:])
        if arc.command is None:
            energies = energy_of_si(arc.x_si[0, 1:], arc.x_si[1, 1:]) + self.plant.energy_offset
            self.us.append(sample(self.active, energies))
        else:
            self.us.append(arc.command)
        self.t, self.x = float(arc.t_s[-1]), arc.final
        e_new = energy_of_si(self.x[0], self.x[1])
        if self.progress is not None:
            self.progress(min(1.0, 1 - (self.truth.ef - e_new) / self.e_span))
        if arc.reached_final_energy or arc.stopped:
            return arc.reached_final_energy, arc.stopped
        self.stalled = self.stalled + 1 if e_new <= e_now else 0
        if self.stalled * self.o.cycle_s >= self.o.stall_time_s:
            return False, f"energy stalled for {self.stalled * self.o.cycle_s:.1f} s"
        return None


def lands_itself(law):
    """True while ``law`` flies its own landing (:class:`~.guidance.base.GuidanceLaw`'s optional
    ``lands_itself``; the correction laws' least miss, the target out of reach): its end game
    predicts to E_f over the whole ascent's horizon, and the loop's, over 40 s, would take over
    with the one control that reaches E_f that soon. Stress envelope run 211 of seed 6202 (thrust
    -15 % at 65 s): the law's landing predicted 0 m at 27 km, the loop's end game took over with a
    predicted -6.2 km, and landed -5.1 km; the law alone, -10 m."""
    return bool(getattr(law, "lands_itself", False))


class _Guided:
    """The guidance side of one flight: navigation in and checked, estimation, latency prediction,
    the law (or the safe law), the freeze."""

    def __init__(self, model, law, estimator, options, faults, fallback, navigation):
        self.model, self.law, self.estimator, self.o = model, law, estimator, options
        self.faults, self.fallback = faults, fallback
        self.gate = _Gate(navigation, options)
        self.expected = None  # the model's prediction of this cycle's state, from the last one
        #: the state the guidance believes this cycle (the state filter's estimate, or the navigation
        #: state taken, or across a rejected one the prediction)
        self.estimate = None
        #: None where it is off, or where the navigation has no white noise (the report is then the
        #: estimate, bit for bit)
        self.state_filter = None
        if options.navigation_filter:
            a = options.filter_acceleration_mps2
            f = StateFilter(model.dynamics, navigation.noise_std, a, options.cycle_s)
            self.state_filter = f if f.active else None
        self.p_model = np.asarray(model.dispersion, float)
        #: (the last cycle's start: its navigation state or, where that was rejected, the prediction;
        #: the command flown from it; whether the start is a navigation state)
        self.previous = None
        self.nav, self.good_nav = None, None  # this cycle's; (time, state) of the last planned from
        self.eta_watch = None  # the law's penalty weight on entering the watch window
        #: its penalty weight on entering the engine fault's end-game window; grown beyond the limit since
        self.eta_window, self.plan_degraded = None, False
        self.bad = self.good = 0  # bad and good cycles of the primary law in a row
        self.in_fallback = False
        self.energies = []  # (time, navigated energy) of the last valid navigation states
        self.recovering = False
        self.recovery_steers = False  # the recovery is the safe law's (far from the end)
        self.handbacks = 0  # recoveries handed back to the law
        self.recovery_good = 0  # the law's accepted steps in a row while the recovery flies
        self.steered_from = None  # (time, navigated energy) of the steering's highest energy yet
        self.steering_stalled = False  # the steering did not raise the energy (recovery_steer_limit_s)
        self.air_data = None  # true state -> measured q (Pa), when the vehicle has air data
        self.air_data_std = 0.0  # its relative noise
        self.air_data_bias_std = 0.0  # its declared calibration uncertainty (relative, 1 sigma)
        self.air_data_altitude_std_m = (0.0, 0.0)  # the navigated altitude's white and Gauss-Markov
        self.density = None  # the air data's density estimate
        self.density_std = 0.0  # its relative standard error, as the last prediction used it
        self.altitude_q_std_m = 0.0  # no air data: the altitude's declared error, the gate's steps (m)
        self.end_game = TerminalGuidance(model) if options.end_game_time_to_go_s > 0 else None
        #: without air data, the estimator with the density shear beside the one that flies (or the
        #: one without, once they have traded places)
        self.rival = None
        self.evidence = deque(maxlen=MODEL_WINDOW)  # for the rival, cycle by cycle (nats)
        self.rival_innovations = deque(maxlen=MODEL_WINDOW)  # its normalised innovations
        self.consistent = np.inf  # their sum over the window, at most
        #: the model's one-cycle predictions (the estimator's, the latency's), integrated as the plant
        #: is; its dispersion is set before each
        self.predictor = Plant(
            model,
            **_integration(options),
            actuators=options.actuator_model,
            fixed_steps=options.prediction_steps,
        )
        #: the model's belief of the true (alpha, throttle) now, with lagged actuators (None: unknown,
        #: a prediction then starts them at its command, as the plant starts its own)
        self.controls = None
        self._last_prediction = None  # (command, its other inputs, its result) of the last prediction
        self.in_end_game = False
        self.last_valid = None  # the last physically valid navigation state

    def predicted(self, x_si, t, command, dispersion, controls=None):
        """``(state, controls)``: the model's state one cycle after ``x_si`` under ``command`` and
        ``dispersion``, the actuators started at ``controls``, and its controls then (None with ideal
        actuators); ``(None, None)`` where its integrator gives up (the cycle then goes on without
        the prediction).

        The last prediction is kept: a cycle's latency prediction is the next cycle's prediction of
        its state (the same start, command, model and controls), which is then not integrated again.
        """
        key = tuple(
            None if v is None else np.asarray(v, float).tobytes() for v in (x_si, dispersion, controls)
        )
        last = self._last_prediction
        if last is not None and last[0] is command and last[1] == key:
            return tuple(None if v is None else v.copy() for v in last[2])
        self.predictor.dispersion = np.array(dispersion, float)
        self.predictor.controls = None if controls is None else np.array(controls, float)
        try:
            arc = self.predictor.propagate(x_si, t, self.o.cycle_s, command)
        except RuntimeError:
            result = None, None
        else:
            result = arc.final, self.predictor.controls
        self._last_prediction = (command, key, tuple(None if v is None else v.copy() for v in result))
        return result

    @property
    def predicting_with(self):
        """The model the one-cycle predictions fly: the estimator's, where it estimates."""
        return self.estimator.p if self.estimator is not None else self.p_model

    def stalling(self, nav, t, frozen):
        """True when the navigated energy has not risen over the last ``recovery_after_s``.

        The slope of a straight line through the valid navigated energies of
        that window: noise of a few hundred J/kg does not trigger it. In the
        frozen end game the navigation state ``nav`` is read for this alone.
        """
        if frozen:
            if not navigation_invalid(nav, None, 0.0):
                self.energies.append((t, energy_of_si(nav[0], nav[1])))
        slope = self._energy_slope(t)
        return slope is not None and slope <= 0.0

    def recovered(self, t):
        """True when a recovery flown by the safe law may hand back to the law: the navigated energy
        has risen over the last ``recovery_after_s`` and the law's last ``recover_after_cycles``
        steps were accepted, at most ``recovery_handbacks`` times a flight."""
        if not self.recovery_steers or self.handbacks >= self.o.recovery_handbacks:
            return False
        if self.recovery_good < self.o.recover_after_cycles:
            return False
        slope = self._energy_slope(t)
        if slope is None or slope <= 0.0:
            return False
        self.handbacks += 1
        return True

    def _energy_slope(self, t):
        """The sign of the least-squares slope of the valid navigated energies over the last
        ``recovery_after_s`` (``landing_stall_s`` while the law lands itself; their centred times'
        dot product with them); None with too few."""
        span = self.o.landing_stall_s if lands_itself(self.law) else self.o.recovery_after_s
        window = [(ti, e) for ti, e in self.energies if ti >= t - span - self.o.cycle_s - 1e-9]
        self.energies = window
        if len(window) < 3 or window[-1][0] - window[0][0] < span - 1e-9:
            return None
        times, values = np.array(window).T
        return float((times - times.mean()) @ (values - values.mean()))

    def believed(self, nav):
        """The state the guidance believes: ``nav`` where physically valid, else the last valid
        navigation state (None before any). Called once a cycle, as the report arrives."""
        if not navigation_invalid(nav, None, 0.0):
            self.last_valid = nav
        return self.last_valid

    def time_to_go(self, x, active):
        """The model's time to go (s) from the state ``x`` under the command in force; infinite
        where the state is unknown (None) or the energy does not rise."""
        if x is None:
            return np.inf
        rate = energy_rate(self.model, x, active, self.p_model)
        return (self.model.ef - energy_of_si(x[0], x[1])) / rate if rate > 0 else np.inf

    def end_game_window(self):
        """The time to go (s) within which the end game is tried: ``end_game_time_to_go_s``, or
        ``end_game_fault_time_to_go_s`` where wider once the law has re-planned for an engine fault
        or its plan has degraded in that window (:meth:`_watch_the_plan`);
        0 while the law lands itself (:func:`lands_itself`)."""
        o = self.o
        if lands_itself(self.law):
            return 0.0
        if getattr(self.law, "engine_fault", False) or self.plan_degraded:
            return o.end_game_wide_s
        return o.end_game_time_to_go_s

    def terminal_due(self, x):
        """True when the end game has a law and the shortest time to go is within its backstop.

        The shortest: under the energy recovery's command, the fastest climb in
        energy. A plan that buys time with the throttle would otherwise put the
        end game off while the true energy stalls.
        """
        if self.end_game is None or lands_itself(self.law):
            return False
        backstop = min(self.o.end_game_backstop_s, self.o.end_game_time_to_go_s)
        return self.shortest_time_to_go(x) < backstop

    def shortest_time_to_go(self, x):
        """The model's time to go (s) from ``x`` under the fastest climb in energy."""
        return self.time_to_go(x, self.recovery_command())

    def recovery(self, nav, believed, t, active):
        """The energy recovery's command this cycle.

        With more than the end game's window (the watch window, without an end game) left under
        the fastest climb, the safe law (tracking the reference) steers the path back to it: alpha
        on its lower bound from mid-climb is a ballistic arc that ends kilometres low. Nearer the
        end, or without a safe law, the fastest climb in energy, :meth:`recovery_command`, judged
        from the state ``believed`` (:meth:`believed`). A rejected navigation state ``nav`` keeps
        ``active``.
        """
        # Where even the fastest climb cannot raise the energy here (its time to go infinite:
        # high, after a thrust loss), or the steering has made no new high of it for
        # recovery_steer_limit_s, the fastest climb flies: it dives to where the energy rises. The
        # safe law steering back to the reference held stress-envelope flights near 30 km for 500 s.
        # Near the end is the end game's window, or the watch window for a law without an end
        # game: steering back to the reference a few seconds from E_f pulls up and bleeds energy.
        to_go = self.shortest_time_to_go(believed)
        near = max(self.o.end_game_time_to_go_s, self.o.watch_time_to_go_s)
        far = np.isfinite(to_go) and to_go > near
        self.recovery_steers = far and self.fallback is not None and not self.steering_stalled
        if not self.recovery_steers:
            return self.recovery_command()
        if navigation_invalid(nav, None, 0.0):
            return active
        e_nav = energy_of_si(nav[0], nav[1])
        self.energies.append((t, e_nav))
        if self.steered_from is None or e_nav > self.steered_from[1] + STEER_PROGRESS:
            self.steered_from = (t, e_nav)  # the steering's highest energy yet, and when
        elif t - self.steered_from[0] >= self.o.recovery_steer_limit_s:
            self.steering_stalled = True
        if not hasattr(self.fallback, "step"):  # a factory: the safe law is built when first needed
            self.fallback = self.fallback()
        try:  # the law keeps planning from the navigated states, to fly again once it converges
            status = self.law.step(nav, t).health.status
        except Exception:  # a guidance exception: not a good cycle
            status = CycleStatus.FALLBACK
        # a late step (the out-of-reach decision) has converged all the same: the safe law flies now
        good = status in (CycleStatus.OK, CycleStatus.OVERRUN)
        self.recovery_good = self.recovery_good + 1 if good else 0
        return bounded(self.fallback.step(nav, t), self.model.u_lower, self.model.u_upper)

    @functools.cached_property
    def _recovery_command(self):
        lower, upper = self.model.u_lower, self.model.u_upper
        return Schedule.constant_command((lower[0], upper[1]), lower, upper)

    def recovery_command(self):
        """u(E) of the energy recovery: alpha on its lower bound, full throttle."""
        return self._recovery_command

    def cycle(self, x, nav, t, active, cycles, wall):
        """One guidance cycle on the navigation state ``nav`` (``x``, the true state, is what the
        air data measures); returns ``(frozen, the new command or None)``.

        Its stages, in order: the navigation state, checked; the freeze by time to go from the
        state believed (the navigation state taken, else the model's prediction of it); the
        estimates (the aerodynamics', the air data's); the latency prediction; the end game, or
        its trial; the law's step (or the safe law's) and how it is judged.
        """
        record = {"t_s": t, "energy": energy_of_si(x[0], x[1]), "navigation": nav}
        record.update(zip(DISPERSION_NAMES, map(float, self.p_model)))  # the model the law plans with
        taken = self._navigation_taken(nav, t, record)
        state = self.estimate
        time_to_go = self.time_to_go(state, active)
        if not self.in_end_game and self.terminal_due(state):
            self.in_end_game = True
        freeze = self.o.end_game_freeze_s if self.in_end_game else self.o.freeze_time_to_go_s
        if time_to_go < freeze:
            return True, None
        cycles.append(record)
        if not taken:
            return False, None  # coast on the command in force, on the law's last plan
        w0 = time.perf_counter()
        self._estimate(x, nav)
        solve_from = self.estimate
        if self.o.latency_cycles == 1:  # where the vehicle will be when the command is flown
            # The end game predicts on from here with the commanded controls: its RK4 flown with
            # the lags (their belief here its start) saturated the controls near E_f, where a
            # lagged control has no authority left, and stalled the energy (docs/robustness.md).
            ahead, _ = self.predicted(nav, t, active, self.predicting_with, self.controls)
            if ahead is not None:  # a filtered estimate is carried on by its offset from the report
                filtered = self.estimate is not nav
                p = self.predicting_with
                solve_from = self.state_filter.predict(nav, active, p, ahead)[0] if filtered else ahead
        wall["prediction"] += time.perf_counter() - w0
        if self.in_end_game:
            return False, self._end_game_cycle(solve_from, active, record, wall)
        if self.end_game is not None and time_to_go < self.end_game_window():
            command = self._end_game_cycle(solve_from, active, record, wall, trial=True)
            if command is not None:  # its prediction lands: it flies from now on
                self.in_end_game = True
                return False, command
        return self._law_cycle(solve_from, t, time_to_go, record, wall)

    def _navigation_taken(self, nav, t, record):
        """Check the navigation state (its physics, then the innovation gate); False if rejected."""
        good = None if self.good_nav is None else self.good_nav[1]
        why = navigation_invalid(nav, good, t - (self.good_nav or (t,))[0])
        self.expected, self.controls = self._expected(t)
        prior = self._filter_prior()
        why = why or self.gate.judge(nav, self.expected)
        if why:  # no estimate from it either
            self.nav = None
            self.estimate = self.expected if prior is None else self.state_filter.coast(prior)
            self._judge(CycleStatus.NAVIGATION_INVALID)
            record.update(message=f"rejected: {why}", accepted=False, wall_ms=0.0)
            _mark(record, CycleStatus.NAVIGATION_INVALID)
            return False
        self.nav, self.good_nav = nav, (t, nav)
        step_m = self.gate.innovation[0] if self.gate.forced else 0.0
        if self.air_data is None and step_m > 0:
            # the navigated altitude stepped up, beyond what the model explains: the navigation may
            # now be biased by the step, the truth that much lower, in denser air. The q margin
            # holds it: its k sigma is the step (docs/robustness.md, "What a flight without air
            # data can hold")
            self.altitude_q_std_m = float(np.hypot(self.altitude_q_std_m, step_m / Q_MARGIN_SIGMAS))
        self.energies.append((t, energy_of_si(nav[0], nav[1])))
        self.estimate = nav
        if self.state_filter is not None:
            if prior is None or self.gate.forced:  # a step the model cannot explain: start from it
                self.state_filter.reset(nav)
            else:
                self.estimate = self.state_filter.update(prior, nav, self.gate.noise_variance())
        return True

    def _filter_prior(self):
        """The state filter's prediction of this cycle's state from its last estimate, or None (no
        filter, perfect navigation, or no prediction: the first cycle, after a freeze)."""
        f = self.state_filter
        if f is None or self.previous is None or self.expected is None:
            return None
        start, flown, _, _ = self.previous
        return f.predict(start, flown, self.predicting_with, self.expected)

    def _estimate(self, x, nav):
        """The aerodynamic estimator's update over the last cycle, and the air data's density."""
        if self.estimator is not None and self.previous is not None and self.previous[2]:
            before, flown, _, controls = self.previous
            # Integrated as the plant is (``prediction_steps``): the prediction's own error must
            # stay below the estimator's floor (1e-7 rad); one RK4 step of a cycle erred 1.35e-7
            # rad where the plan's alpha leaves its bound, and was taken for drag.
            if self.expected is not None:
                u = flown(energy_of_si(before[0], before[1]))
                if controls is not None:  # the lagged controls the model believes were flown
                    u = self.predictor.actuators.flown(controls, u)
                p_estimate = self.estimator.update(
                    before, nav, self.o.cycle_s, u, self.expected, density_std=self.density_std
                )
                if (
                    self.air_data is None
                    and self.o.shear_prior_per_km > 0
                    and self.weigh_the_rival(before, flown, controls, u, nav)
                ):
                    p_estimate = self.estimator.p.copy()
                self.p_model = self.p_model + self.estimator.options.model_blend * (p_estimate - self.p_model)
                # an anchored law keeps its anchor until the estimate departs from the nominal model
                self.law.set_model_dispersion(self.p_model, keep_anchor=not self.estimator.departed)
        if self.air_data is not None:
            self._density_from_air_data(x, nav)
        elif self.altitude_q_std_m > 0:
            # the plan's q is the model's at the navigated altitude: it holds k sigma of its error
            margin = 1 + Q_MARGIN_SIGMAS * self.altitude_q_std_m / scale_height_m(nav[0])
            keep = self.estimator is not None and not self.estimator.departed
            self.law.set_model_dispersion(with_q_margin(self.p_model, margin), keep_anchor=keep)

    def weigh_the_rival(self, before, flown, controls, u, nav):
        """Update the rival estimator over the last cycle (from ``before`` under ``flown``, ``u`` at
        its start) and weigh it against the one that flies; True where they traded places.

        Each cycle's evidence is the log-likelihood ratio of the two innovations, clipped to
        :data:`MODEL_CLIP` so that no one cycle decides (the step of a navigation bias is one
        cycle the shear explains better, and every one after it worse). They trade places when
        its sum over the last :data:`MODEL_WINDOW` cycles is beyond half its most: the rival's
        innovations the likelier by 5 nats a cycle on average, which precise navigation gives in
        a few seconds of a shear, and noisy navigation never (about 0.07 nats a cycle in a
        -1 %/km shear), so that there the estimator without the shear flies. And only where the
        rival's innovations are consistent with their covariance: their normalised squares'
        sum over the window within its chi-square quantile of tail ``innovation_probability``.
        The likelier of two models that are both wrong may fly the worse: with an actuator lag
        the guidance does not model, both are 1e5 to 1e9 times their covariance, and the shear's
        traded in flew case 1 to -8563 m (the estimator without it lands). The same test weighs
        them back.
        """
        if self.rival is None:
            if SHEAR in self.estimator.estimated:
                return False
            from scipy.stats import chi2

            self.rival = self.estimator.twin(shear_prior_per_km=self.o.shear_prior_per_km)
            self.consistent = chi2.isf(self.o.innovation_probability, 2 * MODEL_WINDOW)
        predicted, _ = self.predicted(before, 0.0, flown, self.rival.p, controls)
        if predicted is None:
            return False
        self.rival.update(before, nav, self.o.cycle_s, u, predicted)
        ratio = np.nan_to_num(self.rival.log_likelihood - self.estimator.log_likelihood, nan=-MODEL_CLIP)
        self.evidence.append(float(np.clip(ratio, -MODEL_CLIP, MODEL_CLIP)))
        self.rival_innovations.append(self.rival.normalised_innovation)
        if sum(self.evidence) <= 0.5 * MODEL_CLIP * MODEL_WINDOW:
            return False
        if not sum(self.rival_innovations) <= self.consistent:  # NaN: not consistent
            return False
        self.estimator, self.rival = self.rival, self.estimator
        self.evidence.clear()
        self.rival_innovations.clear()
        return True

    def _law_cycle(self, solve_from, t, time_to_go, record, wall):
        """The law's step from ``solve_from``, judged; the safe law's where it flies.

        Returns ``(frozen, the new command or None)``.
        """
        o, model = self.o, self.model
        w0, c0 = time.perf_counter(), time.thread_time()
        try:
            self.faults.guidance(t, self.law)
            result = self.law.step(solve_from, t + o.cycle_s * o.latency_cycles)
        except Exception as exc:  # a guidance exception is a bad cycle, never a lost flight
            result, error = None, f"{type(exc).__name__}: {exc}"
        dt, busy = time.perf_counter() - w0, time.thread_time() - c0
        wall["guidance"] += dt
        record["wall_ms"], record["cpu_ms"] = 1e3 * dt, 1e3 * busy
        if result is None:
            status = CycleStatus.FALLBACK
            record.update(message=f"exception: {error}", accepted=False)
        else:
            record.update(result.status.scalars())
            self._watch_the_plan(result.health.penalty_weight, time_to_go)
            record["plan_degraded"] = self.plan_degraded  # the end game then tried from the wider window
            # Late where the law says so; by the step's own processor time only on request, since
            # it changes with the machine and its load (a campaign's records then do not replay).
            late = o.late_by_processor_time and busy > o.cycle_s
            status = CycleStatus.OVERRUN if late else result.health.status
        self._judge(status)
        if self.in_fallback or result is None:
            _mark(record, CycleStatus.FALLBACK)
            if not self.in_fallback:  # nothing handed over yet: keep the command in force
                return False, None
            safe = self.fallback.step(solve_from, t + o.cycle_s * o.latency_cycles)
            return False, bounded(safe, model.u_lower, model.u_upper)
        _mark(record, status)
        if time_to_go < o.watch_time_to_go_s and _degraded(result.health, self.eta_watch, o):
            # Near the end, a rejected step or a penalty weight that blows up says the plan
            # has left the region where one correction per cycle converges: keep the command.
            record["message"] = "frozen: guidance degraded near the end"
            return True, None
        if time_to_go >= o.watch_time_to_go_s:
            self.eta_watch = result.health.penalty_weight
        if status == CycleStatus.OVERRUN:
            return False, None  # a late command is not flown
        return False, bounded(result, model.u_lower, model.u_upper)

    def _watch_the_plan(self, eta, time_to_go):
        """Within the engine fault's end-game window, note a plan whose penalty weight has grown past
        ``eta_growth_limit`` times its value on entering it: the end game is then tried from there.

        Seed 6111's run 31 of the default envelope (the high-lift corner): the plan's alpha rode its
        lower bound from 84 s, eta went from 1.9 to 52 at 103.8 s and to 1.5e4 by 111 s, and the
        target was out of reach from 107 s (its hindsight); the end game's 20 s window opened at
        108.6 s, and it landed +83.8 m, -0.297 deg. Tried from 103.8 s, it lands -25.6 m."""
        if not (time_to_go < self.o.end_game_wide_s and np.isfinite(eta)):
            return
        if self.eta_window is None:
            self.eta_window = eta
        elif eta > self.o.eta_growth_limit * max(self.eta_window, 1e-12):
            self.plan_degraded = True

    def _end_game_cycle(self, solve_from, active, record, wall, trial=False):
        """One end-game cycle: the change of the plan that lands the target (:mod:`.guidance.terminal`).

        A ``trial`` that does not land returns None, records nothing, and the
        next trial starts afresh from the command in force.
        """
        w0 = time.perf_counter()
        if not energy_of_si(solve_from[0], solve_from[1]) < self.model.ef:
            if not trial:  # predicted past E_f: nothing left to correct, the command in force flies
                record.update(message="terminal: predicted past E_f", accepted=True, wall_ms=0.0)
                _mark(record, CycleStatus.OK)
            return None
        self.end_game.set_model_dispersion(self.p_model)
        try:
            schedule = self.end_game.command(solve_from, active, self.o.end_game_corrects_plan)
        except Exception as exc:  # a guidance exception is a bad cycle, never a lost flight
            message = f"exception: {type(exc).__name__}: {exc}"
            record.update(message=message, accepted=False, wall_ms=1e3 * (time.perf_counter() - w0))
            _mark(record, CycleStatus.FALLBACK)
            return None
        finally:
            dt = time.perf_counter() - w0
            wall["guidance"] += dt
        if trial and not self.end_game.lands:
            self.end_game.reset()
            return None
        residual = self.end_game.residual * np.asarray(self.end_game.options.scale)
        record.update(
            wall_ms=1e3 * dt,
            accepted=True,
            message=f"terminal: predicted miss {residual[0]:.1f} m, {np.degrees(residual[1]):.3f} deg",
        )
        _mark(record, CycleStatus.OK)
        return bounded(schedule, self.model.u_lower, self.model.u_upper)

    def _density_from_air_data(self, x, nav):
        """The model's density scale and shear from the measured q against the standard atmosphere's
        at the navigated state (:class:`~.guidance.estimation.AirDataDensity`)."""
        if self.density is None:
            white, markov = self.air_data_altitude_std_m
            self.density = AirDataDensity(
                self.p_model[2], self.air_data_std, altitude_white_std_m=white, altitude_markov_std_m=markov
            )
        q_measured = self.air_data(x)
        q_standard = self.model.dynamics.outputs_fast.scalar(
            0, normalised_from_si(self.model.vehicle, nav), [0, 0], NOMINAL_DISPERSION
        )
        scale, shear, error = self.density.update(nav[0], q_measured / q_standard)
        self.density_std = error
        p = self.p_model.copy()
        p[2], p[5] = scale, shear
        self.p_model = p
        if self.estimator is not None:
            self.estimator.p[[2, 5]] = p[[2, 5]]
        # plan the q limit for the density's upper bound here: k standard errors of the estimate, a
        # density factor the plan's forces see too, and with the air data's declared calibration
        # uncertainty k root sum squares, the rest of it on q alone (docs/robustness.md: the two)
        k = Q_MARGIN_SIGMAS
        planned = p.copy()
        planned[2] *= 1 + k * error
        calibrated = (1 + k * np.hypot(error, self.air_data_bias_std)) / (1 + k * error)
        # a density other than the anchor's releases it here (docs/guidance.md: kept, it flew worse)
        self.law.set_model_dispersion(with_q_margin(planned, calibrated))

    def _judge(self, status):
        """Count the primary law's bad and good cycles; hand over to the safe law and back."""
        if status == CycleStatus.OK:
            self.bad, self.good = 0, self.good + 1
        else:
            self.bad, self.good = self.bad + 1, 0
        hand_over = self.o.fallback_after_cycles and self.bad >= self.o.fallback_after_cycles
        if not self.in_fallback and hand_over and self.fallback is not None:
            if not hasattr(self.fallback, "step"):  # a factory: the safe law is built when first needed
                self.fallback = self.fallback()
            self.in_fallback = True
        elif self.in_fallback and self.good >= self.o.recover_after_cycles:
            self.in_fallback = False

    def flown(self, active, frozen):
        """Remember where this cycle starts and the command flown over it, for the next cycle's
        prediction: from the navigation state, or across a rejected one from the prediction."""
        start = self.nav if self.nav is not None else self.expected
        previous = (start, active, self.nav is not None, self.controls)
        self.previous = None if frozen or start is None else previous

    def _expected(self, t):
        """``(state, controls)``: the model's now, one cycle from the last cycle's start (None, None
        on the first cycle).

        With the estimator's parameters where it estimates (its prediction is this one).
        """
        if self.previous is None:
            return None, None
        start, flown, _, controls = self.previous
        return self.predicted(start, t - self.o.cycle_s, flown, self.predicting_with, controls)


class _Gate:
    """The navigation gate: an innovation test of each state against the model's prediction of it.

    The innovation's variance per state: twice the white noise's (this state's error and the last
    one's), the Gauss-Markov error's change over a cycle, and the model's error, an acceleration
    ``model_acceleration_mps2`` over the cycle (1/2 a dt^2 in altitude, a dt in speed, a dt / V in
    flight path). Where the navigation is noisier than declared (a noise step), the variance is
    the innovations' own: 1.4826 times their median absolute value over the last
    :data:`GATE_WINDOW` cycles (a Hampel filter), which one outlier does not move. Mass is judged
    by the physical rate alone (:func:`.faults.navigation_invalid`).
    """

    def __init__(self, navigation, options):
        from scipy.stats import chi2

        dt = options.cycle_s
        white = np.asarray(navigation.noise_std, float)[:3]
        sigma = np.asarray(navigation.markov_std, float)[:3]
        decay = np.exp(-dt / np.asarray(navigation.markov_time_s, float)[:3])
        a = options.model_acceleration_mps2
        self._variance = (
            2 * white**2 + 2 * (1 - decay) * sigma**2 + np.array([(0.5 * a * dt**2) ** 2, (a * dt) ** 2, 0.0])
        )
        self._acceleration_dt = a * dt
        self._limit = chi2.isf(options.innovation_probability, 3)
        self._reset = options.gate_reset_cycles
        self._recent = deque(maxlen=GATE_WINDOW)  # the last innovations, rejected ones too
        self.rejected = 0  # states rejected by the gate in a row
        self.forced = False  # the last state was taken only because the gate had rejected enough
        self.spread = None  # the innovations' robust spread over the last window (None before it is full)
        self.innovation = np.zeros(3)  # the last judged state's innovation (altitude, speed, flight path)

    def noise_variance(self):
        """The report's white noise variance the last judged innovations show (half their robust
        spread's square: an innovation is the difference of two reports' errors), or None."""
        return None if self.spread is None else 0.5 * self.spread**2

    def judge(self, nav, expected):
        """Why ``nav`` is inconsistent with ``expected``, or '' (also after ``gate_reset_cycles``)."""
        self.forced, self.innovation = False, np.zeros(3)
        if expected is None:
            return ""
        innovation = self.innovation = np.asarray(nav[:3]) - expected[:3]
        self._recent.append(np.abs(innovation))
        variance = self._variance.copy()
        variance[2] += (self._acceleration_dt / max(float(expected[1]), 1.0)) ** 2
        if len(self._recent) == self._recent.maxlen:
            self.spread = 1.4826 * _median(self._recent)
            variance = np.maximum(variance, self.spread**2)
        d2 = float(np.sum(innovation**2 / variance))
        self.forced = not d2 <= self._limit and self.rejected >= self._reset
        if d2 <= self._limit or self.forced:
            self.rejected = 0
            return ""
        self.rejected += 1
        return f"navigation innovation {np.sqrt(d2):.1f} sigma from the model's prediction"


def _median(rows):
    """``np.median(rows, axis=0)``, to the bit, by a sort: a twentieth of its cost on a few rows."""
    ordered = np.sort(np.array(rows), axis=0)
    half = len(ordered) // 2
    return ordered[half] if len(ordered) % 2 else 0.5 * (ordered[half - 1] + ordered[half])


#: the cycles over which the navigation gate measures the innovations' spread
GATE_WINDOW = 15
#: the gusts' random stream: spawned from the navigation's seed, apart from its noise (0) and Markov (2) ones
GUST_STREAM = 3
#: the law plans with the density this many standard errors of the air data's estimate above it,
#: or without air data its q this many of the navigated altitude's declared correlated error over H
Q_MARGIN_SIGMAS = 3.0
#: the cycles over which the rival estimator is weighed, and the most one cycle's evidence counts
#: (nats; docs/robustness.md)
MODEL_WINDOW, MODEL_CLIP = 20, 10.0

#: the cycle statuses in order: a cycle's ``status_code`` is the index of its status
STATUSES = tuple(CycleStatus)


def _mark(record, status):
    record["status"] = str(status)
    record["status_code"] = STATUSES.index(status)
