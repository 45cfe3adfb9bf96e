"""The exact penalty's weight and the Armijo backtracking of eqs. (22) to (25), written once.

Both rules are written against a few operations (:class:`Numeric` for the
Python cycle, :class:`Symbolic` for the compiled step), so that the two
paths run the same rule.
"""

from __future__ import annotations

import math

import casadi as ca

VIOLATION_FLOOR = 1e-14  # below it the iterate counts as feasible


class Numeric:
    """Plain floats; ``select`` evaluates only the branch taken."""

    @staticmethod
    def select(condition, if_true, if_false):
        return if_true() if condition else if_false()

    @staticmethod
    def where(condition, a, b):
        return a if condition else b

    fmax = staticmethod(max)
    logic_and = staticmethod(lambda a, b: a and b)
    isfinite = staticmethod(math.isfinite)


class Symbolic:
    """CasADi expressions; ``select`` short-circuits, so a trial is evaluated only if the last failed."""

    @staticmethod
    def select(condition, if_true, if_false):
        a, b = if_true(), if_false()
        a, b = (ca.vertcat(*v) if isinstance(v, tuple) else v for v in (a, b))
        return ca.if_else(condition, a, b, True)

    where = staticmethod(ca.if_else)
    fmax = staticmethod(ca.fmax)
    logic_and = staticmethod(ca.logic_and)

    @staticmethod
    def isfinite(x):
        return ca.logic_and(x == x, ca.fabs(x) < ca.inf)


def penalty_weight(eta_prev, lam_max, violation, dcost, ops=Numeric):
    """The weight eta of the exact L1 penalty (eq. 22).

    eta > max|lambda| makes the penalty exact. It is raised only when the
    margin gets thin, and then well above, so it stays fixed between rare
    updates; and raised further if needed for the direction to descend
    while infeasible.
    """
    eta = ops.where(eta_prev >= 1.1 * lam_max, eta_prev, 1.5 * lam_max)
    needs_more = ops.logic_and(violation > VIOLATION_FLOOR, dcost > 0)
    return ops.where(needs_more, ops.fmax(eta, 2.0 * dcost / ops.fmax(violation, VIOLATION_FLOOR)), eta)


def backtrack(penalty, delta_p, trial_penalty, options, ops=Numeric, admissible=None):
    """Armijo backtracking (eqs. 24 and 25): the first ``l = backtrack^m``, m = 0, 1, ...

    that gives ``trial_penalty(l) <= penalty + armijo l delta_p`` and, if
    given, ``admissible(l)`` (a filter on the trial plan, beyond the paper:
    see :class:`.options.CorrectionOptions`). Returns ``(l, the trial's
    penalty, m)``, or ``(0, penalty, max_backtracks)`` if no trial up to
    ``max_backtracks`` does.
    """

    def attempt(m):
        step = options.backtrack**m
        value = trial_penalty(step)
        ok = ops.logic_and(ops.isfinite(value), value <= penalty + options.armijo * step * delta_p)
        if admissible is not None:
            ok = ops.logic_and(ok, admissible(step))
        if m == options.max_backtracks:
            fail = lambda: (0.0, penalty, m)  # noqa: E731
        else:
            fail = lambda: attempt(m + 1)  # noqa: E731
        return ops.select(ok, lambda: (step, value, m), fail)

    return attempt(0)


def peak_filter(peak_now, trial_peak, margin, ops=Numeric):
    """The filter ``step -> admissible`` of a path constraint's peak, for :func:`backtrack`.

    ``peak_now`` is the plan's largest constraint ratio (``q / q_max - 1``
    at its nodes), ``trial_peak(step)`` the trial plan's. A trial may not
    lift the peak above ``margin``, nor above the peak now where that is
    higher: the penalty holds the constraint only inside its cost, so an
    Armijo step can lower the penalty while lifting the plan through the
    limit. ``margin`` is the smoothing's width (1 / sharpness), within which
    the smoothed optimum itself may lie.
    """
    limit = ops.fmax(peak_now, margin)
    return lambda step: trial_peak(step) <= limit
