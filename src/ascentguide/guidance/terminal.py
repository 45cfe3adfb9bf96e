"""The end game: a predictor-corrector on changes of the plan for the last seconds.

Near E_f the correction law's linear TPBVP becomes singular (the controls'
authority over a radius error falls as the interval squared), and a frozen
u(E) schedule flown open loop carries every model error to the target; worse,
a schedule whose throttle buys time (the way a plan with alpha on its lower
bound brings the flight path down) can stall the true energy, and a schedule
indexed by energy then never ends (``docs/robustness.md``).

This law replaces both in the last seconds. It corrects the schedule it
takes over (the plan's u(E)): each cycle it looks for a change of it, alpha
changed linearly in energy from now to E_f and the throttle by a constant,
under which the guidance model, flown from the navigated state to E = E_f,
lands on the target altitude and flight-path angle (at a fixed energy the
speed follows the altitude): two equations in three unknowns, solved by a
projected minimum-norm Newton iteration on the control bounds, each
residual from an RK4 prediction compiled with its Jacobian by AD
(:mod:`.prediction`), warm-started from the last cycle. It is the numerical predictor-corrector
of entry guidance, applied to the end of an ascent.

Why a change of the plan: where the plan already lands, the end game flies
the plan, whose controls are the fuel optimum's. Replacing it by a constant
throttle and alpha linear in energy (the law before) landed too, but spent
3 to 4 kg of fuel on an undispersed flight: the Newton step took the
throttle off its full-throttle optimum (``docs/guidance.md``). Why alpha's
slope: the fuel optimum ends at full throttle with alpha near its lower
bound, so the throttle has no authority left, and one constant change of
alpha cannot land both the altitude and the flight path.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import lsq_linear

from ..model.dynamics import energy_of_si
from ..model.schedule import Schedule
from .prediction import LandingPredictor

#: the step's damping (in units of the controls' ranges, against the scaled miss): small beside
#: the miss's sensitivities (5 to 30 a range), it only chooses among steps of the same miss
STEP_DAMPING = 1e-3


@dataclass
class TerminalOptions:
    """Settings of the end game.

    Attributes
    ----------
    step_s : float
        RK4 step of the prediction.
    horizon_s : float
        Longest prediction: a control that does not reach E_f by then is rejected.
    scale : tuple
        Residual scales (m, rad): the requirements' order of magnitude.
    iterations : int
        Newton iterations per cycle.
    """

    step_s: float = 0.25
    horizon_s: float = 40.0
    scale: tuple = (100.0, np.radians(0.25))
    iterations: int = 4


class TerminalGuidance:
    """Changes of the plan's schedule that land the target at E_f, re-solved every cycle.

    Parameters
    ----------
    problem : AscentProblem
        The guidance model (bounds, target, dynamics).
    options : TerminalOptions, optional
    """

    def __init__(self, problem, options=None):
        self.problem = problem
        self.options = options or TerminalOptions()
        self.dispersion = np.asarray(problem.dispersion, float).copy()
        self.lower = np.asarray(problem.u_lower, float)
        self.upper = np.asarray(problem.u_upper, float)
        #: the ranges of the controls the parameters change (alpha, alpha, throttle)
        self._range = (self.upper - self.lower)[[0, 0, 1]]
        self.base = None  # the schedule taken over, u(E) -> (alpha rad, throttle)
        self.u = None  # the last solution (the three changes), the next first guess
        self.e0 = None  # the energy the last solution starts from
        self.residual = np.full(2, np.nan)
        o = self.options
        self._predictor = LandingPredictor(problem, o.step_s, o.horizon_s, o.scale)
        self._taken = None  # (the schedule, the energy) the predictor has sampled

    @property
    def lands(self):
        """True when the last solution's predicted miss is within the residual scales (the tolerances)."""
        return bool(np.all(np.abs(self.residual) <= 1.0))

    def reset(self):
        """Forget the last solution and the schedule taken over: the next :meth:`command` starts afresh."""
        self.set_state((None, None, None, np.full(2, np.nan)))

    def state(self):
        """What one cycle carries to the next: the schedule taken over, its changes, their energy,
        the predicted miss; :meth:`set_state` returns to it (a law's snapshot, a choice among starts)."""
        return self.base, self.u, self.e0, self.residual

    def set_state(self, state):
        """Return to a :meth:`state`."""
        self.base, self.u, self.e0, self.residual = state

    def _alpha_change(self, theta, e0, energy):
        """Alpha's change at ``energy`` under ``theta`` solved from ``e0``: linear in energy to E_f."""
        w = min(max((energy - e0) / (self.problem.ef - e0), 0.0), 1.0)
        return theta[0] + (theta[1] - theta[0]) * w

    def schedule(self, theta, e0):
        """``u(E)``: the schedule taken over, changed by ``theta`` (alpha at ``e0`` and at E_f, throttle).

        A :class:`~ascentguide.model.schedule.Schedule` where the schedule taken over is one (flown in
        compiled code), else a function.
        """
        base, lower, upper = self.base, self.lower, self.upper
        theta = np.array(theta, float)
        if isinstance(base, Schedule):
            changed = base.changed(e0, self.problem.ef, *theta)
            if changed is not None:
                return changed

        def u(e):
            change = np.array([self._alpha_change(theta, e0, e), theta[2]])
            return np.clip(np.asarray(base(e), float) + change, lower, upper)

        return u

    def _limits(self, e0):
        """Bounds of the parameters: each keeps the control it changes (alpha at ``e0`` and at E_f,
        the throttle at ``e0``) within the control bounds, so that no parameter moves a clipped control."""
        b0, b1 = np.asarray(self.base(e0), float), np.asarray(self.base(self.problem.ef), float)
        base = np.array([b0[0], b1[0], b0[1]])
        return self.lower[[0, 0, 1]] - base, self.upper[[0, 0, 1]] - base

    def set_model_dispersion(self, dispersion):
        """Predict with another model ``p`` (an in-flight estimate)."""
        self.dispersion = np.asarray(dispersion, float).copy()

    def predict(self, x_si, theta, e0, jacobian=True):
        """Scaled altitude and flight-path errors at E_f under the change ``theta`` of :attr:`base`
        from ``e0``, and their Jacobian in ``theta`` (None unless ``jacobian``); ``(None, None)``
        short of E_f."""
        # by identity: schedules of tables of different lengths do not compare by value
        if self._taken is None or self._taken[0] is not self.base or self._taken[1] != e0:
            self._predictor.take(self.base, e0)
            self._taken = (self.base, e0)
        return self._predictor.miss(x_si, self.dispersion, theta, jacobian)

    def command(self, x_si, base, corrects_plan=True):
        """``u(E)`` from the navigated ``x_si``: a change of ``base``, the schedule in force.

        Where no change of ``base`` lands (a plan that ends on an arc of
        almost no energy rate, say), the first cycle also tries a change of
        the constant control ``base`` commands now, and keeps the schedule
        with the smaller miss; ``corrects_plan=False`` tries only that. Later
        cycles go on changing the schedule taken over first. The solution's changes stay in :attr:`u` (alpha
        now, alpha at E_f, throttle), its predicted miss in :attr:`residual`.
        """
        e0 = energy_of_si(x_si[0], x_si[1])
        if self.u is not None:  # the last changes, re-based on this energy
            theta = self.u.copy()
            theta[0] = self._alpha_change(self.u, self.e0, e0)
            return self._solve(x_si, e0, theta)
        self.base = base
        schedule = self._solve(x_si, e0, np.zeros(3)) if corrects_plan else None
        if self.lands:
            return schedule
        first = (self.base, self.u, self.residual)
        self.base = Schedule.constant_command(base(e0), self.lower, self.upper)
        schedule = self._solve(x_si, e0, np.zeros(3))
        if corrects_plan and not _norm(self.residual) < _norm(first[2]):
            self.base, self.u, self.residual = first
            schedule = self.schedule(self.u, e0)
        return schedule

    def _solve(self, x_si, e0, theta):
        """Newton iterations on the changes ``theta`` of :attr:`base` from ``x_si`` (energy ``e0``)."""
        self.e0 = e0
        lower, upper = self._limits(e0)
        theta = np.clip(theta, lower, upper)
        r, jac = self.predict(x_si, theta, e0)
        if r is None:
            return self._short_of_final_energy(x_si, e0, theta)
        self._newton(x_si, e0, theta, r, jac)
        return self.schedule(self.u, e0)

    def _short_of_final_energy(self, x_si, e0, theta):
        """Where the changes ``theta`` do not reach E_f: the smaller miss of two starts. The changes
        backed toward the schedule taken over (halved, quartered, none: the first that reaches
        E_f), and the fastest climb in energy, which then replaces the schedule taken over.

        The climb alone, as before, lost a landing that rode a low energy rate: stress run 59 of
        seed 7111, predicted within 0.1 m at 100.5 s, its last changes (the throttle cut by 0.68)
        short of E_f at 100.8 s, the climb's -2442 m, and the flight ended -254 m."""
        taken, backed = self.base, None
        for fraction in (0.5, 0.25, 0.0) if np.any(theta) else ():
            r, jac = self.predict(x_si, fraction * theta, e0)
            if r is not None:
                self._newton(x_si, e0, fraction * theta, r, jac)
                backed = (taken, self.u, self.residual)
                break
        climb = (self.lower[0], self.upper[1])
        self.base = Schedule.constant_command(climb, self.lower, self.upper)
        r, jac = self.predict(x_si, np.zeros(3), e0)
        if r is None:
            self.u, self.residual = np.zeros(3), np.full(2, np.inf)
        else:
            self._newton(x_si, e0, np.zeros(3), r, jac)
        if backed is not None and _norm(backed[2]) <= _norm(self.residual):
            self.base, self.u, self.residual = backed
        return self.schedule(self.u, e0)

    def _newton(self, x_si, e0, theta, r, jac):
        """Damped Newton iterations from ``theta`` (its miss ``r`` and Jacobian ``jac``); the
        solution in :attr:`u`, its miss in :attr:`residual`."""
        lower, upper = self._limits(e0)
        span = self._range
        for _ in range(self.options.iterations):
            if jac is None:  # at the step accepted last: only an iteration that follows one needs it
                _, jac = self.predict(x_si, theta, e0)
                if jac is None:
                    break
            step = _step(jac, r, span, lower - theta, upper - theta)
            accepted = False
            for fraction in (1.0, 0.5, 0.25):  # a damped step that lowers the residual
                trial = np.clip(theta + fraction * step, lower, upper)
                rt, _ = self.predict(x_si, trial, e0, jacobian=False)
                if rt is not None and rt @ rt < r @ r:
                    theta, r, jac, accepted = trial, rt, None, True
                    break
            if not (accepted and r @ r > 1e-6):
                break
        self.u, self.residual = theta, r


def _step(jac, r, span, lowest, highest):
    """The Newton step: the least-squares solution of ``jac @ step = -r`` within the parameters'
    bounds (``lowest <= step <= highest``), in units of each control's range.

    A bounded least-squares problem (SciPy's BVLS): where a bound holds a parameter, the others
    make the smallest miss they can. Solving free and clipping after, as this did before, dropped
    the part of a step that the clipped parameter's partner had to make; the trial then missed by
    more, was rejected, and the end game held a miss its parameters could have halved (a
    -2 %/km shear with air data: -0.255 deg). A damping of :data:`STEP_DAMPING` on the step's
    size picks the smallest step where the miss does not fix one (three parameters, two misses).
    """
    n = len(span)
    A = np.vstack([jac * span, STEP_DAMPING * np.eye(n)])
    b = np.concatenate([-np.asarray(r, float), np.zeros(n)])
    lo, hi = lowest / span, highest / span
    free = np.linalg.lstsq(A, b, rcond=-1)[0]  # lsq_linear's own first answer, at a tenth of its cost
    if np.all((free >= lo) & (free <= hi)):
        return span * free
    return span * lsq_linear(A, b, bounds=(lo, hi), method="bvls").x


def _norm(residual):
    """A residual's size; an unreachable E_f (inf) is the largest."""
    return float(np.hypot(*residual))
