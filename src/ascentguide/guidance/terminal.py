"""The end game: a predictor-corrector on constant controls for the last seconds.

Near E_f the correction law's linear TPBVP becomes singular (the controls'
authority over a radius error falls as the interval squared), and a frozen
u(E) schedule flown open loop carries every model error to the target; worse,
a schedule whose throttle buys time (the way a plan with alpha on its lower
bound brings the flight path down) can stall the true energy, and a schedule
indexed by energy then never ends (``docs/robustness.md``).

This law replaces both in the last seconds. Each cycle it looks for a
schedule, alpha linear in energy from now to E_f and a constant throttle,
under which the guidance model, flown from the navigated state to E = E_f,
lands on the target altitude and flight-path angle (at a fixed energy the
speed follows the altitude): two equations in three unknowns, solved by a
projected minimum-norm Newton iteration on the control bounds, each
residual from an RK4 prediction, the Jacobian by finite differences,
warm-started from the last cycle. It is the numerical predictor-corrector
of entry guidance, applied to the end of an ascent.

Why alpha's slope: the fuel optimum ends at full throttle with alpha near
its lower bound, so the throttle has no authority left, and one constant
alpha cannot land both the altitude and the flight path. It landed such
draws in least squares at the edge of the tolerances (``docs/robustness.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.dynamics import energy_of_si, rk4_step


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
    """Constant controls that land the target at E_f, re-solved every cycle.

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
        #: bounds of the parameters (alpha now, alpha at E_f, throttle)
        self._theta_lower, self._theta_upper = self.lower[[0, 0, 1]], self.upper[[0, 0, 1]]
        self.u = None  # the last solution (alpha now, alpha at E_f, throttle), the next first guess
        self.e0 = None  # the energy the last solution starts from
        self.residual = np.full(2, np.nan)

    @property
    def lands(self):
        """True when the last solution's predicted miss is within the residual scales (the tolerances)."""
        return bool(np.all(np.abs(self.residual) <= 1.0))

    def reset(self):
        """Forget the last solution: the next :meth:`command` starts from its ``first_guess``."""
        self.u, self.e0, self.residual = None, None, np.full(2, np.nan)

    def schedule(self, theta, e0):
        """``u(E)`` of the parameters ``theta`` = (alpha at ``e0``, alpha at E_f, throttle)."""
        alpha_lo, alpha_hi = self.lower[0], self.upper[0]
        a0, a1, throttle = (float(v) for v in theta)
        span = self.problem.ef - e0

        def u(e):
            alpha = a0 + (a1 - a0) * min(max((e - e0) / span, 0.0), 1.0)
            return np.array([min(max(alpha, alpha_lo), alpha_hi), throttle])

        return u

    def _project(self, theta):
        return np.clip(theta, self._theta_lower, self._theta_upper)

    def set_model_dispersion(self, dispersion):
        """Predict with another model ``p`` (an in-flight estimate)."""
        self.dispersion = np.asarray(dispersion, float).copy()

    def predict(self, x_si, command):
        """Scaled altitude and flight-path errors at E_f flying ``command(E)``; None short of E_f."""
        pr, o = self.problem, self.options
        rhs, p, h = pr.dynamics.time_si_fast, self.dispersion, o.step_s

        def f(x):
            return rhs(x, command(energy_of_si(x[0], x[1])), p)

        x, e = np.asarray(x_si, float), energy_of_si(x_si[0], x_si[1])
        target = np.array([pr.target_altitude_m, np.radians(pr.target_flight_path_deg)])
        for _ in range(int(o.horizon_s / h)):
            x_new = rk4_step(f, x, h)
            e_new = energy_of_si(x_new[0], x_new[1])
            if e_new >= pr.ef:  # the crossing, by linear interpolation in energy
                w = (pr.ef - e) / (e_new - e)
                end = (1 - w) * x[[0, 2]] + w * x_new[[0, 2]]
                return (end - target) / np.asarray(o.scale)
            if not np.all(np.isfinite(x_new)) or e_new <= e - 1e-12:
                break
            x, e = x_new, e_new
        return None

    def command(self, x_si, first_guess):
        """``u(E)`` from the navigated ``x_si``; ``first_guess`` (alpha rad, throttle) starts the first cycle.

        The solution's parameters stay in :attr:`u` (alpha now, alpha at E_f,
        throttle), its predicted miss in :attr:`residual`.
        """
        e0 = energy_of_si(x_si[0], x_si[1])
        if self.u is None:
            guess = np.clip(np.asarray(first_guess, float), self.lower, self.upper)
            theta = np.array([guess[0], guess[0], guess[1]])
        else:  # the last schedule, re-based on this energy
            theta = self.u.copy()
            theta[0] = self.schedule(self.u, self.e0)(e0)[0]
        theta = self._project(theta)
        self.e0 = e0

        def miss(parameters):
            return self.predict(x_si, self.schedule(parameters, e0))

        r = miss(theta)
        if r is None:  # E_f out of reach from the guess: the fastest climb in energy first
            theta = np.array([self.lower[0], self.lower[0], self.upper[1]])
            r = miss(theta)
            if r is None:
                self.u, self.residual = theta, np.full(2, np.inf)
                return self.schedule(theta, e0)
        span = self._theta_upper - self._theta_lower
        for _ in range(self.options.iterations):
            jac = np.empty((2, 3))
            for j in range(3):
                d = np.zeros(3)
                d[j] = 1e-3 * span[j] * (1 if theta[j] + 1e-3 * span[j] <= self._theta_upper[j] else -1)
                rj = miss(theta + d)
                if rj is None:
                    break
                jac[:, j] = (rj - r) / d[j]
            else:
                # the minimum-norm step in units of each control's range
                step = span * np.linalg.lstsq(jac * span, -r, rcond=1e-8)[0]
                accepted = False
                for fraction in (1.0, 0.5, 0.25):  # a damped step that lowers the residual
                    trial = self._project(theta + fraction * step)
                    rt = miss(trial)
                    if rt is not None and rt @ rt < r @ r:
                        theta, r, accepted = trial, rt, True
                        break
                if accepted and r @ r > 1e-6:
                    continue
            break
        self.u, self.residual = theta, r
        return self.schedule(theta, e0)
