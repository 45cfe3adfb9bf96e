"""The end game's predictor as one CasADi function: fly a changed u(E) to E_f with RK4.

The guidance model (eq. 1 of :mod:`ascentguide.model.dynamics`) is flown from
a navigated state under ``u(E) = clip(base(E) + change(theta, E))``: the
schedule taken over, ``base``, sampled at :data:`SAMPLES` energies uniform on
[e0, E_f] and interpolated linearly (CasADi's parametric interpolant), and
the change, alpha linear in energy from ``theta[0]`` at e0 to ``theta[1]`` at
E_f, the throttle by ``theta[2]``. Fixed RK4 steps, ``mapaccum``-ed over the
horizon; the crossing of E_f is interpolated linearly in energy. The output
is the scaled miss (altitude, flight path) at E_f, a flag saying the
prediction reached E_f, and the miss's Jacobian in ``theta``: each step's
forward sensitivities by AD, carried to the crossing. The Jacobian costs
three to four times the miss, so a second function gives the miss alone (a
trial of a Newton step needs no more).

Compiled to C where a C compiler is found (:func:`.codegen.compiled`), else
evaluated by CasADi's virtual machine; both are the same function.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..model.dynamics import DISPERSION_NAMES, FastCall, energy_of_si, rk4_step
from ..model.schedule import sample
from . import codegen

#: how many energies the schedule taken over is sampled at, uniform on [e0, E_f]
SAMPLES = 65
#: names of the landing function's inputs and outputs
LANDING_INPUTS = ("x0", "p", "theta", "e0", "base", "lower", "upper")
LANDING_OUTPUTS = ("miss", "reached", "jacobian")


def _energy(x):
    return energy_of_si(x[0], x[1])


def landing_function(problem, step_s, horizon_s, scale, samples=SAMPLES, jacobian=True):
    """``(x0, p, theta, e0, base, lower, upper) -> (miss, reached, jacobian)`` of the end game.

    ``base``: the schedule's (alpha, throttle) at the ``samples`` energies,
    interleaved; ``miss``: (altitude, flight-path) error at E_f over ``scale``.
    The Jacobian is carried step by step (forward sensitivities of each RK4 step, by AD), so the
    steps after the crossing of E_f cost nothing for it either; ``jacobian=False`` leaves it out
    (:func:`miss_function`).
    """
    ef = float(problem.ef)
    target = ca.DM([problem.target_altitude_m, np.radians(problem.target_flight_path_deg)])
    table = ca.interpolant("base", "linear", [np.linspace(0.0, 1.0, samples).tolist()], 2)
    x, p, theta = ca.MX.sym("x", 4), ca.MX.sym("p", len(DISPERSION_NAMES)), ca.MX.sym("theta", 3)
    e0, base = ca.MX.sym("e0"), ca.MX.sym("base", 2 * samples)
    lower, upper = ca.MX.sym("lower", 2), ca.MX.sym("upper", 2)

    def f(state):
        w = ca.fmin(ca.fmax((_energy(state) - e0) / (ef - e0), 0.0), 1.0)
        change = ca.vertcat(theta[0] + (theta[1] - theta[0]) * w, theta[2])
        u = table(w, base) + change
        # clipped with the derivative from inside the bounds (a Newton step holds a parameter on its bound)
        u = ca.if_else(u > upper, upper, ca.if_else(u < lower, lower, u))
        return problem.dynamics.time_si(state, u, p)

    # one step of the carry [x (4), e, done, reached, end (2)]
    carry = ca.MX.sym("carry", 9)
    xk, ek, done, end = carry[:4], carry[4], carry[5], carry[7:9]
    x_new = rk4_step(f, xk, step_s)
    e_new = _energy(x_new)
    w = (ef - ek) / (e_new - ek)
    crossed = ca.vertcat(x_new, e_new, 1, 1, (1 - w) * xk[[0, 2]] + w * x_new[[0, 2]])
    finite = ca.logic_and(e_new == e_new, ca.fabs(ca.sum1(x_new)) < ca.inf)
    failed = ca.vertcat(xk, ek, 1, 0, end)
    going = ca.vertcat(x_new, e_new, 0, 0, end)
    moved = ca.if_else(
        e_new >= ef, crossed, ca.if_else(ca.logic_and(finite, e_new > ek - 1e-12), going, failed)
    )
    params = [p, theta, e0, base, lower, upper]
    start = ca.vertcat(x, _energy(x), 0, 0, 0, 0)
    if jacobian:  # with the carry's derivative in theta, D (9 x 3): D' = d(moved)/d(carry, theta) [D; I]
        D = ca.MX.sym("D", 9, 3)
        D_new = ca.jtimes(moved, ca.vertcat(carry, theta), ca.vertcat(D, ca.DM.eye(3)))
        carry, moved = ca.vertcat(carry, ca.vec(D)), ca.vertcat(moved, ca.vec(D_new))
        start = ca.vertcat(start, ca.DM.zeros(27))
    # short-circuited: the steps after the crossing cost nothing
    step = ca.Function("landing_step", [carry, *params], [ca.if_else(done, carry, moved, True)])
    flown = step.mapaccum("landing_steps", int(horizon_s / step_s))
    last = flown(start, *params)[:, -1]
    miss = (last[7:9] - target) / ca.DM(scale)
    inputs = [x, *params]
    if not jacobian:
        return ca.Function("end_game_miss", inputs, [miss, last[6]], LANDING_INPUTS, LANDING_OUTPUTS[:2])
    jac = ca.reshape(last[9:], 9, 3)[7:9, :] / ca.repmat(ca.DM(scale), 1, 3)
    return ca.Function("end_game_landing", inputs, [miss, last[6], jac], LANDING_INPUTS, LANDING_OUTPUTS)


def miss_function(problem, step_s, horizon_s, scale, samples=SAMPLES):
    """:func:`landing_function` without its Jacobian: ``(x0, ...) -> (miss, reached)``."""
    return landing_function(problem, step_s, horizon_s, scale, samples, jacobian=False)


#: the landing functions built in this process, by the problem's vehicle and the predictor's settings
_BUILT = {}


class LandingPredictor:
    """The end game's prediction of the miss at E_f under a change of a schedule, with its Jacobian.

    Parameters
    ----------
    problem : AscentProblem
        The guidance model.
    step_s, horizon_s : float
        RK4 step and the longest prediction.
    scale : sequence of 2 floats
        The miss's scales (m, rad).
    backend : {"auto", "c", "casadi"}
        Compiled C ("auto": where a C compiler is found) or CasADi's virtual machine.
    """

    def __init__(self, problem, step_s, horizon_s, scale, backend="auto"):
        self.problem = problem
        if backend == "auto":
            backend = "c" if codegen.compiler() is not None else "casadi"
        signature = problem.signature()
        key = (signature, step_s, horizon_s, tuple(scale), backend)
        if signature is None or key not in _BUILT:
            # -O3 (codegen.CFLAGS): the same bits as -O1 (no contraction, no reordering), a call
            # 390 against 481 us, for 1.5 s more of a build once a machine
            built = (landing_function, miss_function)
            functions = tuple(f(problem, step_s, horizon_s, tuple(scale)) for f in built)
            if backend == "c":
                _BUILT[key] = tuple(codegen.compiled(f) for f in functions)
            else:
                _BUILT[key] = tuple(FastCall(f) for f in functions)
        self._function, self._miss = _BUILT[key]
        self.lower = np.asarray(problem.u_lower, float)
        self.upper = np.asarray(problem.u_upper, float)
        self.base, self.e0 = None, None

    def take(self, base, e0):
        """Sample the schedule ``base`` (u(E)) on [e0, E_f] for the predictions from ``e0``."""
        energies = np.linspace(e0, self.problem.ef, SAMPLES)
        self.base = np.ravel(sample(base, energies))
        self.e0 = float(e0)

    def miss(self, x_si, dispersion, theta, jacobian=True):
        """``(scaled miss at E_f, its Jacobian in theta)``; ``(None, None)`` if E_f is not reached.

        ``jacobian=False``: the miss alone (the Jacobian None), a sixth of the work.
        """
        args = (x_si, dispersion, theta, self.e0, self.base, self.lower, self.upper)
        if not jacobian:
            miss, reached = self._miss.outputs(*args)
            return (miss.ravel(), None) if reached.item() and np.all(np.isfinite(miss)) else (None, None)
        miss, reached, jac = self._function.outputs(*args)
        if not reached.item() or not (np.all(np.isfinite(miss)) and np.all(np.isfinite(jac))):
            return None, None
        return miss.ravel(), jac
