"""NLP guidance: full re-optimisation at every cycle, the upper reference of on-line optimisation.

The same problem and the same N as the correction guidance, transcribed by
Hermite-Simpson (:class:`ascentguide.offline.EnergyDomainNLP`, built once)
and solved by IPOPT from the current navigation state, warm-started with the
previous cycle's primal and dual solution.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..model.dynamics import energy, normalised_from_si
from ..model.problem import U_SCALE, X_OFFSET, X_SCALE
from ..model.trajectory import Trajectory, interleave
from ..offline import WARM_START_OPTIONS, EnergyDomainNLP, ipopt_options
from .base import CycleStatus, FixedModel, GuidanceResult, Health, Status, within_bounds


@dataclass
class NLPStatus(Status):
    """One re-optimisation: IPOPT's iterations and success, and the plan's fuel."""

    iterations: int = 0
    success: bool = False
    solve_time_s: float = 0.0
    fuel_kg: float = 0.0


class NLPGuidance(FixedModel):
    """Re-optimise eq. (11) on [E_c, E_f] with IPOPT every cycle.

    Parameters
    ----------
    problem : AscentProblem
        The guidance model.
    reference : Trajectory
        The first initial guess (the off-line optimum).
    intervals : int
        N, collocation intervals (the correction guidance's nodes).
    max_iterations : int
        IPOPT's iteration cap per cycle.
    """

    def __init__(self, problem, reference, intervals=10, max_iterations=100):
        self.problem, self.n = problem, intervals
        self.nlp = EnergyDomainNLP(problem, intervals)
        # capped as a flight NLP guidance would be; a capped solve keeps the previous guess
        options = ipopt_options(0, **WARM_START_OPTIONS, warm_start_init_point="yes", max_iter=max_iterations)
        self.solver = self.nlp.solver(options)
        self._guess = reference
        self._duals = None

    def step(self, navigation_state_si, time_s=None):
        """Solve from the navigation state; returns the command and IPOPT's statistics."""
        pr, n, hs = self.problem, self.n, self.nlp.hs
        x_c = np.asarray(normalised_from_si(pr.vehicle, np.asarray(navigation_state_si, float)))
        e_c = float(energy(x_c))
        grid = np.linspace(e_c, pr.ef, 2 * n + 1)
        z = ((self._guess.state_at(grid) - X_OFFSET) / X_SCALE).T
        w = (self._guess.control_at(grid) / U_SCALE).T
        z[:, 0] = (x_c - X_OFFSET) / X_SCALE
        lbx, ubx = self.nlp.bounds(pr, z[:, 0])
        x0 = np.clip(hs.pack(z[:, ::2], w[:, ::2], z[:, 1::2], w[:, 1::2]), lbx, ubx)
        parameters = self.nlp.parameters(pr, e_c)
        args = dict(x0=x0, lbx=lbx, ubx=ubx, lbg=self.nlp.lbg, ubg=self.nlp.ubg, p=parameters)
        if self._duals is not None:
            args["lam_x0"], args["lam_g0"] = self._duals
        t0 = time.perf_counter()
        sol = self.solver(**args)
        elapsed = time.perf_counter() - t0
        stats = self.solver.stats()
        zn, wn, zm, wm, _ = hs.unpack(sol["x"])
        state = (X_OFFSET[:, None] + X_SCALE[:, None] * interleave(zn, zm)).T
        control = (U_SCALE[:, None] * interleave(wn, wm)).T
        control = within_bounds(control, pr.u_lower, pr.u_upper)
        traj = Trajectory(
            energy=grid,
            state=state,
            control=control,
            time_s=np.zeros_like(grid),
            mass_ref_kg=pr.vehicle.initial_mass_kg,
            midpoints=True,
        )
        if stats["success"]:
            self._guess, self._duals = traj, (sol["lam_x"], sol["lam_g"])
        status = NLPStatus(
            iterations=int(stats["iter_count"]),
            success=bool(stats["success"]),
            solve_time_s=elapsed,
            fuel_kg=traj.fuel_kg,
            time_s={"total": elapsed},
        )
        return GuidanceResult(
            command=traj,
            status=status,
            health=Health(
                status.success, status=CycleStatus.OK if status.success else CycleStatus.STEP_REJECTED
            ),
            plan=traj,
        )
