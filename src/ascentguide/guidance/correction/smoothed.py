"""The smoothed problem of Section 5 in the scaled variables, as the linear TPBVP sees it.

The fuel integrand gains softplus penalties ``mu_u f_p(C, a)`` of the control
bounds (eq. 45), in scaled controls (alpha / 0.1 rad, throttle), and the
sigmoid-weighted penalty ``mu_q C s(a C)`` of ``C = q / q_max - 1`` (eqs. 49
and 50, on C itself: see :func:`.smoothing.sigmoid_weighted`). Everything is
in the problem's scaled state ``z`` against ``s = E / (E_f - E_0)`` of the
nominal problem, so all unknowns are O(1).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ...model.dynamics import DISPERSION_NAMES
from ...model.problem import MIN_ENERGY_RATE, U_SCALE, X_OFFSET, X_SCALE
from .smoothing import sigmoid_weighted, softplus, softplus_curvature_deficit
from .tpbvp import LinearTPBVP

COST_SCALE = X_SCALE[3]  # cost unit: the fuel scale, in mu
ENERGY_RATE_SCALE = 0.04  # dE/dtau near the end at full throttle: the floor's constraint unit


@dataclass
class SmoothedProblem:
    """The compiled pieces of one smoothed problem: the linear TPBVP and the q ratio."""

    tpbvp: LinearTPBVP
    q_ratio: ca.Function  # (z, p) -> q / q_max - 1
    q_nodes: ca.Function  # the same, mapped over the N + 1 nodes
    alpha_lower: float  # alpha's lower bound, scaled: where its softplus is centred
    span: float  # E per unit s


#: smoothed problems built in this process, by problem signature and options (at most ``_KEPT``)
_BUILT, _KEPT = {}, 8


def smoothed_problem(problem, options):
    """The smoothed problem of ``problem`` (an :class:`AscentProblem`) with ``options``.

    Built once per process for a problem with a :meth:`~AscentProblem.signature`
    (0.3 s of symbolic work here): ``p`` is an input of every function in it,
    and nothing in it changes once built, so laws of one problem share it.
    """
    signature = problem.signature()
    if signature is None:
        return _build(problem, options)
    key = (signature, repr(options))
    if key not in _BUILT:
        if len(_BUILT) >= _KEPT:
            _BUILT.pop(next(iter(_BUILT)))
        _BUILT[key] = _build(problem, options)
    return _BUILT[key]


def _build(problem, options):
    o = options
    span = problem.ef - problem.e0
    z, w, p = ca.SX.sym("z", 4), ca.SX.sym("w", 2), ca.SX.sym("p", len(DISPERSION_NAMES))
    x, u = X_OFFSET + X_SCALE * z, U_SCALE * w
    F = ca.Function("F", [z, w, p], [span * problem.f(x, u, p) / X_SCALE])
    fuel = span * problem.g(x, u, p) / COST_SCALE
    w_lo, w_hi = problem.u_lower / U_SCALE, problem.u_upper / U_SCALE
    sharp = (o.sharpness, o.throttle_sharpness)
    # each bound as (y, a), penalised by softplus(y, a): y > 0 is outside
    outside = [[(w[j] - w_hi[j], sharp[j]), (w_lo[j] - w[j], sharp[j])] for j in range(2)]
    bounds = sum(softplus(y, aj) for pair in outside for y, aj in pair)
    c_q = problem.c(x, p)
    smooth = fuel + o.control_weight * bounds + o.q_weight * sigmoid_weighted(c_q, o.sharpness)
    if o.energy_rate_floor:  # the off-line NLP's dE/dtau >= MIN_ENERGY_RATE, smoothed like q
        c_e = (MIN_ENERGY_RATE - problem.energy_rate(x, u, p)) / ENERGY_RATE_SCALE
        smooth = smooth + o.control_weight * sigmoid_weighted(c_e, o.sharpness)
    G = ca.Function("G", [z, w, p], [smooth])
    q_ratio = ca.Function("cq", [z, p], [c_q])
    W = ca.Function("W", [z], [problem.w(X_OFFSET + X_SCALE * z)])
    pin = None
    if o.throttle_bounds == "active-set":
        pin = active_set(w, o.control_weight * ca.gradient(bounds, w), w_lo, w_hi, o, controls=(1,))
    elif o.throttle_bounds != "smooth":
        raise ValueError(f"throttle_bounds must be 'active-set' or 'smooth', got {o.throttle_bounds!r}")
    curvature = None
    if o.held_bound_curvature:
        held = [sum(softplus_curvature_deficit(y, aj) for y, aj in pair) for pair in outside]
        curvature = ca.Function("held", [w], [o.control_weight * ca.diag(ca.vertcat(*held))])
    q_nodes = q_ratio.map(o.nodes + 1)
    filtered = q_ratio if o.q_filter else None  # the filter's margin is the smoothing's width
    tpbvp = LinearTPBVP(F, G, W, o.nodes, o.scheme, o.huu_floor, pin, curvature, filtered, 1.0 / o.sharpness)
    return SmoothedProblem(tpbvp, q_ratio, q_nodes, float(w_lo[0]), span)


def active_set(w, bound_gradient, lo, hi, options, controls):
    """The active set of the bounds of ``controls`` at one point, ``(w, H_w) -> (mask, dw)``.

    Every point within the band of a bound is pinned: on the bound while the
    bound's multiplier (dH/dw without the softplus) holds it there, else, once
    the multiplier pulls it inside by more than ``active_set_release``, at the
    band's inner edge, off the softplus's kink, from where it moves freely
    next cycle. Only the throttle is pinned; alpha keeps the softplus (the
    measured alternatives are in ``docs/guidance.md``).
    """
    hw = ca.SX.sym("hw", 2)
    band, release = options.active_set_band / U_SCALE, options.active_set_release
    mask, step = [], []
    for j in range(2):
        if j not in controls:
            mask.append(0)
            step.append(0)
            continue
        nu = hw[j] - bound_gradient[j]  # < 0: H falls as w_j rises
        # the band's edge itself is outside: a point put there is free next cycle
        near_hi, near_lo = w[j] > hi[j] - 0.999 * band[j], w[j] < lo[j] + 0.999 * band[j]
        to_hi = ca.if_else(nu < release, hi[j], hi[j] - band[j])
        to_lo = ca.if_else(nu > -release, lo[j], lo[j] + band[j])
        mask.append(ca.logic_or(near_hi, near_lo))
        step.append(ca.if_else(near_hi, to_hi - w[j], ca.if_else(near_lo, to_lo - w[j], 0)))
    return ca.Function("pin", [w, hw], [ca.vertcat(*mask), ca.vertcat(*step)])


def scaled_samples(trajectory, s, span):
    """``(Z, Wp, Lambda)`` of a trajectory on the nodes ``s`` (controls also at the midpoints), scaled."""
    e = s * span
    e_all = np.linspace(e[0], e[-1], 2 * len(e) - 1)
    Z = ((trajectory.state_at(e) - X_OFFSET) / X_SCALE).T
    Wp = (trajectory.control_at(e_all) / U_SCALE).T
    if trajectory.costate is not None:
        lam = trajectory.costate_at(e) * X_SCALE / COST_SCALE
    else:
        lam = np.zeros_like(Z.T)
    return Z, Wp, lam.T
