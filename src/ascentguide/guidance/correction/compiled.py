"""The correction cycle as one CasADi function: the one definition, evaluated by CasADi or compiled to C.

One call is the cycle of :meth:`CorrectionGuidance.step` on a plan already
re-based on the new nodes: the correction step (linearise, assemble, solve,
line search, :meth:`.tpbvp.LinearTPBVP.step_function`) and the outputs the
cycle reports, q at the nodes and the time along the updated plan. Faults a
test or a campaign forces (a singular system, a failed line search) are an
input, so that the compiled path is the path they test.

:func:`cycle` builds it once per smoothed problem, options and backend in a
process: ``"c"`` as generated C compiled once (:func:`.codegen.compiled`,
with the vectorised kernels of :func:`.codegen.lanes_map`), ``"casadi"``
through CasADi's virtual machine; they agree to rounding (tested to 1e-9).
"""

from __future__ import annotations

import casadi as ca

from ...model.dynamics import DISPERSION_NAMES, FastCall
from ...model.problem import U_SCALE, X_OFFSET, X_SCALE
from ...model.trajectory import TIME_UNIT_S, interleave, simpson, simpson_first_half
from .. import codegen
from ..simd import Unvectorisable
from .tpbvp import plain_map

#: names of the cycle function's inputs and outputs
CYCLE_INPUTS = ("Z", "Wp", "Lam", "z_c", "p", "s", "eta_prev", "tilt", "shift", "fault")
CYCLE_OUTPUTS = ("Z_new", "Wp_new", "Lam_new", "stats", "q_ratio", "time_s")
#: the cycle's C is large: -O1 compiles it in 5 s once a machine and runs it at about half -O0's time (41
#: against 76 us a call), the same bits (no contraction, no reordering); the take-away step of ``codegen``
#: is built at -O3
CYCLE_CFLAGS = ("-O1", "-ffp-contract=off")
#: the backends of :func:`cycle`
BACKENDS = ("auto", "c", "casadi")


def _column(values, columns):
    """A constant column repeated ``columns`` times (CasADi does not broadcast)."""
    return ca.repmat(ca.DM(values), 1, columns)


def time_function(problem, span, nodes):
    """``(Z, Wp, p, s ends) -> time (s)`` at the plan's 2N + 1 points, as ``time_along_energy``."""
    N = nodes
    Z, Wp, p = ca.SX.sym("Z", 4, N + 1), ca.SX.sym("Wp", 2, 2 * N + 1), ca.SX.sym("p", len(DISPERSION_NAMES))
    s = ca.SX.sym("s", 2)  # the first and last node
    state = interleave(Z, 0.5 * (Z[:, :-1] + Z[:, 1:]))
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
    """The cycle as one CasADi function: inputs :data:`CYCLE_INPUTS`, outputs :data:`CYCLE_OUTPUTS`.

    ``mapper`` maps the step's pointwise functions (:meth:`.tpbvp.LinearTPBVP.step_function`).
    ``fault``: (singular system, failed line search), 1 to force it.
    ``Z_new``, ``Wp_new``, ``Lam_new`` are the updated plan, or the plan
    given if the step was rejected; ``stats`` as the step function's.
    """
    tp, N = smoothed.tpbvp, options.nodes
    step = tp.step_function(options, mapper=mapper, faults=True)
    plan_time = time_function(problem, smoothed.span, N)
    args = [ca.MX.sym(name, *step.size_in(k)) for k, name in enumerate(step.name_in())]
    Z1, W1, L1, stats = step(*args)
    Z, Wp, Lam, p, s = args[0], args[1], args[2], args[4], args[5]
    accepted = stats[0] > 0
    plan = [ca.if_else(accepted, new, old) for new, old in zip((Z1, W1, L1), (Z, Wp, Lam))]
    q = smoothed.q_nodes(plan[0], p)
    tau = plan_time(plan[0], plan[1], p, ca.vertcat(s[0], s[-1]))
    return ca.Function("correction_cycle", args, [*plan, stats, q, tau], CYCLE_INPUTS, CYCLE_OUTPUTS)


#: the cycles built in this process, by problem signature, options and backend
_CYCLES = {}


def cycle(smoothed, problem, options, backend="auto"):
    """The cycle of :func:`cycle_function`, ready to call (``.outputs(...)``), built once per process.

    ``backend``: ``"c"`` (needs a C compiler), ``"casadi"``, or ``"auto"``:
    ``"c"`` where a C compiler is found.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if backend == "auto":
        backend = "c" if codegen.compiler() is not None else "casadi"
    if backend == "c" and codegen.compiler() is None:
        raise ValueError("backend 'c' needs a C compiler (cc, gcc or clang) on PATH; use 'casadi' or 'auto'")
    key = (problem.signature(), repr(options), backend)
    if key[0] is None or key not in _CYCLES:
        if backend == "c":
            try:
                function = cycle_function(smoothed, problem, options, codegen.lanes_map)
            except Unvectorisable:  # a vehicle model the kernels cannot write: CasADi's own map, in C
                function = cycle_function(smoothed, problem, options)
            _CYCLES[key] = codegen.compiled(function, flags=CYCLE_CFLAGS)
        else:
            _CYCLES[key] = FastCall(cycle_function(smoothed, problem, options))
    return _CYCLES.pop(key) if key[0] is None else _CYCLES[key]
