"""The exact penalty's weight and the Armijo backtracking of eqs. (22) to (25), as CasADi expressions.

Written once, symbolically, for the cycle function (:mod:`.compiled`). The
backtracking short-circuits: trial m is evaluated only if trial m - 1 failed.
"""

from __future__ import annotations

import casadi as ca

VIOLATION_FLOOR = 1e-14  # below it the iterate counts as feasible


def _isfinite(x):
    return ca.logic_and(x == x, ca.fabs(x) < ca.inf)


def penalty_weight(eta_prev, lam_max, violation, dcost):
    """The weight eta of the exact L1 penalty (eq. 22).

    eta > max|lambda| makes the penalty exact. It is raised only when the
    margin gets thin, and then well above, so it stays fixed between rare
    updates; and raised further if needed for the direction to descend
    while infeasible.
    """
    eta = ca.if_else(eta_prev >= 1.1 * lam_max, eta_prev, 1.5 * lam_max)
    needs_more = ca.logic_and(violation > VIOLATION_FLOOR, dcost > 0)
    return ca.if_else(needs_more, ca.fmax(eta, 2.0 * dcost / ca.fmax(violation, VIOLATION_FLOOR)), eta)


def backtrack(penalty, delta_p, trial_penalty, options, admissible=None):
    """Armijo backtracking (eqs. 24 and 25): the first ``l = backtrack^m``, m = 0, 1, ...

    that gives ``trial_penalty(l) <= penalty + armijo l delta_p`` and, if
    given, ``admissible(l)`` (a filter on the trial plan, beyond the paper:
    see :class:`.options.CorrectionOptions`). Returns ``[l, the trial's
    penalty, m]``, or ``[0, penalty, max_backtracks]`` if no trial up to
    ``max_backtracks`` does.
    """

    def attempt(m):
        step = options.backtrack**m
        value = trial_penalty(step)
        ok = ca.logic_and(_isfinite(value), value <= penalty + options.armijo * step * delta_p)
        if admissible is not None:
            ok = ca.logic_and(ok, admissible(step))
        fail = ca.vertcat(0.0, penalty, m) if m == options.max_backtracks else attempt(m + 1)
        return ca.if_else(ok, ca.vertcat(step, value, m), fail, True)

    return attempt(0)


def peak_filter(peak_now, trial_peak, margin):
    """The filter ``step -> admissible`` of a path constraint's peak, for :func:`backtrack`.

    ``peak_now`` is the plan's largest constraint ratio (``q / q_max - 1``
    at its nodes), ``trial_peak(step)`` the trial plan's. A trial may not
    lift the peak above ``margin``, nor above the peak now where that is
    higher: the penalty holds the constraint only inside its cost, so an
    Armijo step can lower the penalty while lifting the plan through the
    limit. ``margin`` is the smoothing's width (1 / sharpness), within which
    the smoothed optimum itself may lie.
    """
    limit = ca.fmax(peak_now, margin)
    return lambda step: trial_peak(step) <= limit
