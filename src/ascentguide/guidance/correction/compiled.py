"""The whole correction cycle as one function, for the generated-C backend (issue 17).

One call does what :meth:`CorrectionGuidance.step` does phase by phase:
re-base the plan on the new nodes, the correction step (linearise,
assemble, solve, line search), and the outputs the cycle reports: q at the
nodes and the time along the new plan. Generated as C and compiled once
(:func:`ascentguide.guidance.codegen.compiled`), it is called once a cycle
and Python builds only what is asked for.

Re-basing is the plan's own interpolant, as :class:`Trajectory` samples it:
quadratic through each segment's node, midpoint and node for the states
(whose midpoints are the nodes' average, eq. 53) and controls, linear for
the costate. On an unchanged grid it is the identity, to the bit.
"""

from __future__ import annotations

import casadi as ca

from ...model.problem import U_SCALE, X_OFFSET, X_SCALE
from ...model.trajectory import TIME_UNIT_S, interleave, simpson, simpson_first_half
from .smoothed import COST_SCALE
from .tpbvp import plain_map

#: names of the cycle function's inputs and outputs
CYCLE_INPUTS = ("Z", "Wp", "Lam", "grid", "s", "points", "moved", "z_c", "p", "eta_prev", "tilt", "shift")
CYCLE_OUTPUTS = ("Z_new", "Wp_new", "Lam_new", "stats", "q_ratio", "time_s")


def _column(values, columns):
    """A constant column repeated ``columns`` times (CasADi does not broadcast)."""
    return ca.repmat(ca.DM(values), 1, columns)


def _midpoints(nodes):
    return 0.5 * (nodes[:, :-1] + nodes[:, 1:])


def _resample(values, grid, at):
    """``values`` (columns on ``grid``, interval ends and midpoints) at the points ``at``.

    The quadratic through each interval's three points; ``at`` is clipped to
    the grid, and the interval found as ``searchsorted(ends, e, "right") - 1``.
    """
    n = (grid.numel() - 1) // 2
    out = []
    for j in range(at.numel()):
        e = ca.fmin(ca.fmax(at[j], grid[0]), grid[-1])
        column = 0
        for k in range(n):
            e0, em, e1 = grid[2 * k], grid[2 * k + 1], grid[2 * k + 2]
            inside = 1
            if k > 0:
                inside = ca.logic_and(inside, e >= e0)
            if k < n - 1:
                inside = ca.logic_and(inside, e < e1)
            l0 = (e - em) * (e - e1) / ((e0 - em) * (e0 - e1))
            lm = (e - e0) * (e - e1) / ((em - e0) * (em - e1))
            l1 = (e - e0) * (e - em) / ((e1 - e0) * (e1 - em))
            value = l0 * values[:, 2 * k] + lm * values[:, 2 * k + 1] + l1 * values[:, 2 * k + 2]
            column = column + ca.if_else(inside, value, 0)
        out.append(column)
    return ca.horzcat(*out)


def rebase_function(nz, nw, nodes, span):
    """``(Z, Wp, Lam, grid, s, points) -> (Z, Wp, Lam)`` re-based on the nodes ``s``.

    ``grid``: the plan's 2N + 1 energies (E), ``s``: the new nodes (scaled),
    ``points``: the new 2N + 1 energies (E). The arithmetic is that of
    :func:`scaled_samples` on :meth:`CorrectionGuidance.plan`, unit
    conversions included, so that both give the same plan to the bit: the
    active-set throttle tells a throttle on its bound from one an ulp above.
    """
    N = nodes
    Z, Wp, Lam = ca.SX.sym("Z", nz, N + 1), ca.SX.sym("Wp", nw, 2 * N + 1), ca.SX.sym("Lam", nz, N + 1)
    grid, s, points = ca.SX.sym("grid", 2 * N + 1), ca.SX.sym("s", N + 1), ca.SX.sym("points", 2 * N + 1)
    n = 2 * N + 1
    x_scale, x_offset, u_scale = _column(X_SCALE, n), _column(X_OFFSET, n), _column(U_SCALE, n)
    state = x_offset + x_scale * interleave(Z, _midpoints(Z))
    costate = interleave(Lam, _midpoints(Lam)) * COST_SCALE / x_scale
    e = s * span
    x_scale, x_offset = x_scale[:, : N + 1], x_offset[:, : N + 1]
    Z_new = (_resample(state, grid, e) - x_offset) / x_scale
    Wp_new = _resample(u_scale * Wp, grid, points) / u_scale
    Lam_new = _resample(costate, grid, e) * x_scale / COST_SCALE
    return ca.Function("rebase", [Z, Wp, Lam, grid, s, points], [Z_new, Wp_new, Lam_new])


def time_function(problem, span, nodes):
    """``(Z, Wp, p, s ends) -> time (s)`` at the plan's 2N + 1 points, as ``time_along_energy``."""
    N = nodes
    Z, Wp, p = ca.SX.sym("Z", 4, N + 1), ca.SX.sym("Wp", 2, 2 * N + 1), ca.SX.sym("p", 4)
    s = ca.SX.sym("s", 2)  # the first and last node
    state = interleave(Z, _midpoints(Z))
    n = 2 * N + 1
    state = _column(X_OFFSET, n) + _column(X_SCALE, n) * state
    y = 1.0 / ca.vec(problem.energy_rate.map(n)(state, _column(U_SCALE, n) * Wp, p))
    h = (s[1] - s[0]) * span / N
    tau = [0.0]
    for k in range(N):
        y0, ym, y1 = y[2 * k], y[2 * k + 1], y[2 * k + 2]
        tau += [tau[2 * k] + simpson_first_half(h, y0, ym, y1), tau[2 * k] + simpson(h, y0, ym, y1)]
    return ca.Function("plan_time", [Z, Wp, p, s], [ca.horzcat(*tau) * TIME_UNIT_S])


def cycle_function(smoothed, problem, options, mapper=plain_map):
    """The whole cycle as one CasADi function: inputs :data:`CYCLE_INPUTS`, outputs :data:`CYCLE_OUTPUTS`.

    ``mapper`` maps the step's pointwise functions (:meth:`.tpbvp.LinearTPBVP.step_function`).

    ``Z_new``, ``Wp_new``, ``Lam_new`` are the updated plan, or the re-based
    one if the step was rejected; ``stats`` as the step function's.
    """
    tp, N = smoothed.tpbvp, options.nodes
    step = tp.step_function(options, mapper=mapper)
    rebase = rebase_function(tp.nz, tp.nw, N, smoothed.span)
    plan_time = time_function(problem, smoothed.span, N)
    Z, Wp = ca.MX.sym("Z", tp.nz, N + 1), ca.MX.sym("Wp", tp.nw, 2 * N + 1)
    Lam, zc = ca.MX.sym("Lam", tp.nz, N + 1), ca.MX.sym("zc", tp.nz)
    grid, s, points = ca.MX.sym("grid", 2 * N + 1), ca.MX.sym("s", N + 1), ca.MX.sym("points", 2 * N + 1)
    p, eta_prev = ca.MX.sym("p", tp.np_), ca.MX.sym("eta_prev")
    T, shift = ca.MX.sym("tilt", tp.nz + tp.nw, 2 * N + 1), ca.MX.sym("shift", tp.nz, N + 1)
    moved = ca.MX.sym("moved")  # 0: the grid is unchanged, the plan is kept as it is
    rebased = rebase(Z, Wp, Lam, grid, s, points)
    based = [ca.if_else(moved, new, old) for new, old in zip(rebased, (Z, Wp, Lam))]
    Z1, W1, L1, stats = step(*based, zc, p, s, eta_prev, T, shift)
    accepted = stats[0] > 0
    plan = [ca.if_else(accepted, new, old) for new, old in zip((Z1, W1, L1), based)]
    q = smoothed.q_nodes(plan[0], p)
    tau = plan_time(plan[0], plan[1], p, ca.vertcat(s[0], s[-1]))
    return ca.Function(
        "correction_cycle",
        [Z, Wp, Lam, grid, s, points, moved, zc, p, eta_prev, T, shift],
        [*plan, stats, q, tau],
        CYCLE_INPUTS,
        CYCLE_OUTPUTS,
    )
