"""Smooth approximations of the inequality constraints, eqs. (41) to (50)."""

from __future__ import annotations

import casadi as ca


def sigmoid(z, a):
    """Eq. (44): s(z, a) = 1 / (1 + exp(-a z))."""
    return 0.5 * (1 + ca.tanh(0.5 * a * z))  # the same function, without overflow


def softplus(y, a):
    """Eq. (43): f_p(y, a) = y + ln(1 + exp(-a y)) / a > max(0, y), written stably."""
    ay = a * y
    return (ca.fmax(ay, 0) + ca.log1p(ca.exp(-ca.fabs(ay)))) / a


def softplus_curvature_deficit(y, a):
    """What f_p''(y, a) = a s (1 - s) lacks of its peak a / 4 beyond the bound (y > 0).

    Outside a bound the softplus turns linear, its gradient saturates and its
    curvature vanishes; adding this holds the curvature at its peak there.
    """
    s = sigmoid(y, a)
    return ca.if_else(y > 0, a * (0.25 - s * (1 - s)), 0)


def sigmoid_weighted(c, a):
    """Eq. (49) with the zeroth derivative of C: c s(a c), a smooth max(0, c).

    Eq. (50) weights the q-th time derivative C^(q) by the sigmoid. With a
    constant weight that term is the exact derivative d/dE [f_p(C, a)], which
    adds only a boundary term to the cost and leaves the optimality
    conditions unchanged (a shift of the costate), so the constraint would
    not act at all. Weighting C itself keeps the paper's switching
    multiplier mu = mu_hat s(a C) and makes the term act (see
    docs/guidance.md and tests/test_guidance.py).
    """
    return c * sigmoid(c, a)
