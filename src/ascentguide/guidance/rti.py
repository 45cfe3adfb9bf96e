"""Real-time-iteration NMPC: one SQP step per cycle on a multiple-shooting transcription.

The acados-style peer of the correction guidance (Gros, Zanon, Quirynen,
Bemporad and Diehl, "From linear to nonlinear MPC: bridging the gap via the
real-time iteration", Int. J. Control 93, 2020). The same problem (eq. 11 on
[E_c, E_f]: fuel, the q limit, the energy rate kept positive, the control
bounds, the terminal radius and flight path), the same N and the same
reference, transcribed by multiple shooting in energy: on each of the N
segments the control is constant and the state is carried by RK4
(``substeps`` steps), with the running fuel integrated alongside.

Each cycle re-bases the last plan on the new nodes (its own state and
control at the new energies), fixes the first state to the navigation
state, and takes one SQP step with CasADi's ``sqpmethod`` (``max_iter = 1``,
no line search): the exact Hessian of the Lagrangian, convexified block by
block (eigenvalue clipping), and the QP solved by HPIPM, an interior-point
solver that exploits the stage structure through a Riccati recursion
(Frison and Diehl, "HPIPM: a high-performance quadratic programming
framework for model predictive control", IFAC 2020), the QP solver of
acados. The variables are ordered stage by stage, ``[z_0 w_0 z_1 w_1 ...
z_N]``, and the constraints ``[gap_0 path_0 gap_1 path_1 ... terminal]``, the
layout its structure detection expects. A trust region on the controls'
step keeps the full step from diverging near E_f.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..model.dynamics import energy, normalised_from_si, rk4_step
from ..model.problem import MIN_ENERGY_RATE, U_SCALE, X_LOWER, X_OFFSET, X_SCALE, X_UPPER
from ..model.trajectory import Trajectory
from .base import CycleStatus, FixedModel, GuidanceResult, Health, Status, within_bounds

_FUEL_SCALE = X_SCALE[3]  # cost unit, as the off-line NLP's


@dataclass
class RTIStatus(Status):
    """One real-time iteration: the QP's outcome, the step and the plan's fuel."""

    success: bool = False
    qp_status: str = ""
    step_norm: float = 0.0
    fuel_kg: float = 0.0


@dataclass
class RTIOptions:
    """Settings of the RTI law.

    Attributes
    ----------
    nodes : int
        N, shooting segments on the remaining interval.
    substeps : int
        RK4 steps per segment.
    qp_solver : str
        A structure-exploiting QP solver CasADi bundles: HPIPM (``"hpipm"``), its
        stage structure detected from the sparsity, in its robust mode with a
        finite infinity (1e4): with the defaults it reported success on wrong
        plans (issue 17). CasADi 3.8's fatrop QP interface failed here (its
        restoration phase, then an internal assertion on the objective scale).
    control_step : float
        Trust region on each control's step per cycle, in scaled units (0.1 rad
        of alpha, 1 of throttle): the full step of one SQP iteration diverges
        some 18 s before E_f, where the terminal constraints dominate a short
        horizon (case 4: -269 m, -1.5 deg without it; -15 m, -0.23 deg with 0.2).
    """

    nodes: int = 10
    substeps: int = 2
    qp_solver: str = "hpipm"
    control_step: float = 0.2


class RTIGuidance(FixedModel):
    """One SQP step per cycle (real-time iteration), warm-started by shifting the last plan.

    Parameters
    ----------
    problem : AscentProblem
        The guidance model.
    reference : Trajectory
        The first plan (the off-line optimum).
    options : RTIOptions, optional
    """

    def __init__(self, problem, reference, options=None):
        self.problem = problem
        self.options = o = options or RTIOptions()
        n = o.nodes
        #: the multiple-shooting NLP (``x``, ``f``, ``g``, ``p = E_f - E_c``), for other solvers and tests
        self.nlp = _shooting_nlp(problem, n, o.substeps)
        self.solver = ca.nlpsol("rti", "sqpmethod", self.nlp, _sqp_options(o.qp_solver))
        lbg, ubg = [], []
        for _ in range(n):
            lbg += [0.0] * 4 + [-np.inf, MIN_ENERGY_RATE]
            ubg += [0.0] * 4 + [0.0, np.inf]
        lbg += [-np.inf, 0.0, 0.0]
        ubg += [0.0, 0.0, 0.0]
        self.lbg, self.ubg = np.array(lbg), np.array(ubg)
        self._plan = reference
        self._duals = None
        self.last_vector = None  #: the last decision vector, stage by stage
        self._controls = np.zeros(6 * n + 4, bool)  # where the controls sit in the decision vector
        for k in range(n):
            self._controls[6 * k + 4 : 6 * k + 6] = True

    def bounds(self, z0):
        """The decision vector's bounds with the first state fixed to the scaled ``z0``."""
        n, pr = self.options.nodes, self.problem
        z_lo, z_hi = (X_LOWER - X_OFFSET) / X_SCALE, (X_UPPER - X_OFFSET) / X_SCALE
        w_lo, w_hi = pr.u_lower / U_SCALE, pr.u_upper / U_SCALE
        lbx = np.concatenate([np.concatenate([z0, w_lo])] + [np.concatenate([z_lo, w_lo])] * (n - 1) + [z_lo])
        ubx = np.concatenate([np.concatenate([z0, w_hi])] + [np.concatenate([z_hi, w_hi])] * (n - 1) + [z_hi])
        return lbx, ubx

    def step(self, navigation_state_si, time_s=None):
        """One real-time iteration from the navigation state; the command is the new plan's u(E)."""
        pr, n = self.problem, self.options.nodes
        t0 = time.perf_counter()
        x_c = np.asarray(normalised_from_si(pr.vehicle, np.asarray(navigation_state_si, float)))
        e_c = float(energy(x_c))
        grid = np.linspace(e_c, pr.ef, n + 1)
        z = ((self._plan.state_at(grid) - X_OFFSET) / X_SCALE).T
        w = (self._plan.control_at(grid[:-1]) / U_SCALE).T
        z0 = (x_c - X_OFFSET) / X_SCALE
        z[:, 0] = z0
        guess = np.concatenate([np.concatenate([z[:, k], w[:, k]]) for k in range(n)] + [z[:, n]])
        lbx, ubx = self.bounds(z0)
        guess = np.clip(guess, lbx, ubx)
        d, controls = self.options.control_step, self._controls  # a trust region on the controls' step
        lbx = np.where(controls, np.maximum(lbx, guess - d), lbx)
        ubx = np.where(controls, np.minimum(ubx, guess + d), ubx)
        args = dict(x0=guess, lbx=lbx, ubx=ubx, lbg=self.lbg, ubg=self.ubg, p=pr.ef - e_c)
        if self._duals is not None:
            args["lam_x0"], args["lam_g0"] = self._duals
        sol = self.solver(**args)
        stats = self.solver.stats()
        v = np.asarray(sol["x"]).ravel()
        finite = bool(np.all(np.isfinite(v)))
        qp_ok = finite and stats.get("return_status") in ("Solve_Succeeded", "Maximum_Iterations_Exceeded")
        if finite:
            self._duals = (sol["lam_x"], sol["lam_g"])
        else:
            v = guess
        zs = np.stack([v[6 * k : 6 * k + 4] for k in range(n)] + [v[6 * n :]], axis=1)
        ws = np.stack([v[6 * k + 4 : 6 * k + 6] for k in range(n)], axis=1)
        state = (X_OFFSET[:, None] + X_SCALE[:, None] * zs).T
        control = (U_SCALE[:, None] * np.concatenate([ws, ws[:, -1:]], axis=1)).T
        control = within_bounds(control, pr.u_lower, pr.u_upper)
        plan = Trajectory(
            energy=grid,
            state=state,
            control=control,
            time_s=np.zeros_like(grid),
            mass_ref_kg=pr.vehicle.initial_mass_kg,
        )
        self._plan, self.last_vector = plan, v
        elapsed = time.perf_counter() - t0
        status = RTIStatus(
            success=qp_ok,
            qp_status=str(stats.get("return_status", "")),
            step_norm=float(np.max(np.abs(v - guess))),
            fuel_kg=plan.fuel_kg,
            time_s={"total": elapsed},
        )
        cycle = CycleStatus.OK if finite else CycleStatus.NON_FINITE
        schedule = _PiecewiseConstant(grid, (U_SCALE[:, None] * ws).T)
        return GuidanceResult(
            command=plan, status=status, health=Health(finite, status=cycle), plan=plan, schedule=schedule
        )


class _PiecewiseConstant:
    """u(E) constant on each shooting segment, as the transcription flies it."""

    def __init__(self, grid, controls):
        self.grid, self.controls = grid, controls

    def __call__(self, energy):
        k = int(np.clip(np.searchsorted(self.grid, energy, side="right") - 1, 0, len(self.controls) - 1))
        return self.controls[k]


def _shooting_nlp(problem, n, substeps):
    """The multiple-shooting NLP on ``n`` stages of RK4 (``substeps`` a stage), in the energy
    interval's fraction, with the fuel integrated alongside as the cost."""
    p = problem.dispersion
    z, w, d_e = ca.SX.sym("z", 4), ca.SX.sym("w", 2), ca.SX.sym("d_e")
    x, u = X_OFFSET + X_SCALE * z, U_SCALE * w
    rhs = ca.Function(
        "rhs",
        [z, w, d_e],
        [ca.vertcat(d_e * problem.f(x, u, p) / X_SCALE, d_e * problem.g(x, u, p) / _FUEL_SCALE)],
    )
    h = 1.0 / (n * substeps)
    y = ca.vertcat(z, 0)  # the state and the fuel integrated alongside
    for _ in range(substeps):
        y = rk4_step(lambda yy: rhs(yy[:4], w, d_e), y, h)
    shoot = ca.Function("shoot", [z, w, d_e], [y[:4], y[4]])
    path = ca.Function("path", [z, w], [ca.vertcat(problem.c(x, p), problem.energy_rate(x, u, p))])
    end = ca.Function("end", [z], [ca.vertcat(problem.c(x, p), problem.w(x))])
    Z = [ca.MX.sym(f"z{k}", 4) for k in range(n + 1)]
    W = [ca.MX.sym(f"w{k}", 2) for k in range(n)]
    theta = ca.MX.sym("d_e")
    variables, constraints, cost = [], [], 0
    for k in range(n):
        z_next, fuel = shoot(Z[k], W[k], theta)
        variables += [Z[k], W[k]]
        constraints += [z_next - Z[k + 1], path(Z[k], W[k])]
        cost += fuel
    variables.append(Z[n])
    constraints.append(end(Z[n]))
    return {"x": ca.vertcat(*variables), "f": cost, "g": ca.vertcat(*constraints), "p": theta}


def _sqp_options(qp_solver):
    """One SQP step a cycle: exact Hessian, eigenvalues clipped, no line search, the QP's failures kept."""
    return {
        "expand": True,
        "max_iter": 1,
        "max_iter_ls": 0,
        "hessian_approximation": "exact",
        "convexify_strategy": "eigen-clip",
        "qpsol": qp_solver,
        "qpsol_options": {
            "error_on_fail": False,
            "inf": 1e4,
            "hpipm": {"mode": "robust", "iter_max": 50},
        },
        "print_header": False,
        "print_iteration": False,
        "print_status": False,
        "print_time": False,
        "error_on_fail": False,
    }
