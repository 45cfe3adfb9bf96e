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
converges, and further steps only make it worse.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .model.constants import TIME_UNIT_S
from .model.dynamics import energy, energy_of_si, normalised_from_si, si_from_normalised
from .model.plant import Plant


@dataclass
class Navigation:
    """Navigation errors: a constant bias plus white noise on each state.

    Order ``[altitude m, speed m/s, flight-path rad, mass kg]``; perfect by default.
    """

    bias: tuple = (0.0, 0.0, 0.0, 0.0)
    noise_std: tuple = (0.0, 0.0, 0.0, 0.0)
    seed: int = 0

    def __post_init__(self):
        self._rng = np.random.default_rng(self.seed)

    def measure(self, x_si):
        """The state navigation reports for the true state ``x_si``."""
        noise = self._rng.standard_normal(4) * np.asarray(self.noise_std, float)
        return np.asarray(x_si, float) + np.asarray(self.bias, float) + noise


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
    max_time_s : float
        Give up if E_f is not reached by then.
    """

    cycle_s: float = 0.3
    latency_cycles: int = 1
    freeze_time_to_go_s: float = 3.0
    watch_time_to_go_s: float = 10.0
    eta_growth_limit: float = 10.0
    max_time_s: float = 600.0

    def __post_init__(self):
        if self.latency_cycles not in (0, 1):
            raise ValueError("latency_cycles must be 0 or 1")


@dataclass
class Flight:
    """The record of one closed-loop flight, in SI.

    ``t_s``, ``x_si`` (n, 4), ``command`` (n, 2) are the plant's samples.
    ``cycles`` has one dict per guidance cycle: time, energy, navigation
    state and the law's status. ``failure`` says why a flight stopped short
    of E_f, if the plant could not go on (a vehicle lost far off its path).
    """

    t_s: np.ndarray
    x_si: np.ndarray
    command: np.ndarray
    cycles: list = field(default_factory=list)
    reached_final_energy: bool = False
    wall_time_s: dict = field(default_factory=dict)
    failure: str = ""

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


def predict(problem, x_si, duration_s, command, dispersion=None, steps=3):
    """The guidance model's state after flying ``command(E)`` for ``duration_s`` (RK4)."""
    rhs = problem.dynamics.time_si_fast
    p = problem.dispersion if dispersion is None else dispersion

    def f(x):
        return rhs(x, command(energy_of_si(x[0], x[1])), p)

    x, h = np.asarray(x_si, float), duration_s / steps
    for _ in range(steps):
        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def energy_rate(problem, x_si, command, dispersion=None):
    """dE/dt (normalised energy per second) of the guidance model at ``x_si`` (eq. 9)."""
    p = problem.dispersion if dispersion is None else dispersion
    x = normalised_from_si(problem.vehicle, np.asarray(x_si, float))
    return float(problem.energy_rate(x, command(energy(x)), p)) / TIME_UNIT_S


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
):
    """Fly one closed-loop ascent.

    Parameters
    ----------
    truth : AscentProblem
        The true vehicle: its dispersion and initial state drive the plant.
    model : AscentProblem
        What the guidance believes (the nominal problem); used to predict
        over the latency.
    law : GuidanceLaw
        ``law.step(x_si, time_s)`` returns a :class:`~ascentguide.guidance.base.GuidanceResult`.
    initial_command : callable
        ``u(E)`` flown before the first update takes effect (the off-line reference).
    options : FlightOptions, optional
    navigation : Navigation, optional
        Perfect when omitted.
    x0_si : array_like, optional
        Initial true state; ``truth``'s initial state by default.
    estimator : AeroEstimator, optional
        Learns the model's aerodynamic scale factors in flight; the law
        (``set_model_dispersion``) and the latency prediction then use its estimate.
    progress : callable, optional
        Called with the fraction of the energy span flown after each cycle.
    """
    o = options or FlightOptions()
    navigation = navigation or Navigation()
    plant = Plant(truth)
    x = np.asarray(si_from_normalised(truth.vehicle, truth.x0) if x0_si is None else x0_si, float)
    t, active, frozen = 0.0, initial_command, False
    ts, xs, cycles = [np.array([t])], [x[:, None]], []
    us = [np.asarray(active(energy_of_si(x[0], x[1]))).reshape(1, 2)]
    wall = {"plant": 0.0, "guidance": 0.0, "prediction": 0.0}
    e_span = truth.ef - energy_of_si(x[0], x[1])
    reached = False
    p_model = np.asarray(model.dispersion, float)
    previous = None  # (navigation state, command flown) at the start of the last cycle
    eta_watch = None  # the correction guidance's eta on entering the watch window
    failure = ""
    while t < o.max_time_s:
        e_now = energy_of_si(x[0], x[1])
        if not frozen:
            rate = energy_rate(model, x, active, p_model)
            time_to_go = (truth.ef - e_now) / rate if rate > 0 else np.inf
            frozen = time_to_go < o.freeze_time_to_go_s
        pending = None
        if not frozen:
            nav = navigation.measure(x)
            w0 = time.perf_counter()
            if estimator is not None and previous is not None:
                expected = predict(model, previous[0], o.cycle_s, previous[1], estimator.p)
                p_estimate = estimator.update(previous[0], nav, o.cycle_s, previous[1], expected)
                p_model = p_model + estimator.options.model_blend * (p_estimate - p_model)
                law.set_model_dispersion(p_model)
            solve_from = nav
            if o.latency_cycles == 1:
                solve_from = predict(model, nav, o.cycle_s, active, p_model)
            wall["prediction"] += time.perf_counter() - w0
            w0 = time.perf_counter()
            result = law.step(solve_from, t + o.cycle_s * o.latency_cycles)
            dt = time.perf_counter() - w0
            wall["guidance"] += dt
            cycles.append(
                {
                    "t_s": t,
                    "energy": e_now,
                    "navigation": nav,
                    "wall_ms": 1e3 * dt,
                    "cl_scale": float(p_model[0]),
                    "cd_scale": float(p_model[1]),
                    **result.status.scalars(),
                }
            )
            pending = result.command_at
            if time_to_go < o.watch_time_to_go_s and _degraded(result.health, eta_watch, o):
                # Near the end, a rejected step or a penalty weight that blows up says
                # the plan has left the region where one correction per cycle converges.
                # Keep the command in force to the end.
                frozen, pending = True, None
                cycles[-1]["message"] = "frozen: guidance degraded near the end"
            if time_to_go >= o.watch_time_to_go_s:
                eta_watch = result.health.penalty_weight
            if o.latency_cycles == 0 and pending is not None:
                active, pending = pending, None
        previous = (nav, active) if not frozen else None
        w0 = time.perf_counter()
        try:
            arc = plant.propagate(x, t, o.cycle_s, active)
        except RuntimeError as exc:  # the integrator gave up: the flight ends here, recorded
            failure = str(exc)
            break
        wall["plant"] += time.perf_counter() - w0
        ts.append(arc.t_s[1:])
        xs.append(arc.x_si[:, 1:])
        us.append(np.array([active(energy_of_si(*xi[:2])) for xi in arc.x_si[:, 1:].T]).reshape(-1, 2))
        t, x = float(arc.t_s[-1]), arc.final
        e_new = energy_of_si(x[0], x[1])
        if progress is not None:
            progress(min(1.0, 1 - (truth.ef - e_new) / e_span))
        if arc.reached_final_energy:
            reached = True
            break
        if pending is not None:
            active = pending
    return Flight(
        t_s=np.concatenate(ts),
        x_si=np.concatenate(xs, axis=1).T,
        command=np.concatenate(us, axis=0),
        cycles=cycles,
        reached_final_energy=reached,
        wall_time_s=wall,
        failure=failure,
    )
