"""The best landing that exists from a state: the least weighted terminal miss, by direct collocation.

Where the target cannot be reached any more (an engine that lost thrust late, say), the off-line
optimum has no solution. The yardstick of a law's miss is then the smallest miss any control
achieves from the same true state, the fault known: the energy-domain NLP of
:class:`~.collocation.EnergyDomainNLP` with its terminal conditions moved into the cost,

    J = (dh / scale_h)^2 + (dgamma / scale_gamma)^2 + fuel_weight * fuel,

the q limit, the energy-rate floor and the control bounds kept as constraints, warm from a
trajectory that reaches E_f (a flight's own). IPOPT finds a local optimum: the best landing
*found*. Where the target is still reachable the off-line optimum itself is the answer (a miss of
0): :func:`ascentguide.experiments.hindsight.best_landing_after` tries it first.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..model.constants import EARTH_RADIUS_M
from ..model.problem import X_OFFSET, X_SCALE
from ..model.trajectory import Trajectory
from .collocation import WARM_START_OPTIONS, EnergyDomainNLP, energy_domain_trajectory, ipopt_options

#: the miss's scales: the end game's, the requirements' order of magnitude (m, deg)
SCALE = (100.0, 0.25)
#: the fuel's weight in the cost, in the NLP's fuel unit: a tie-breaker among equal misses
FUEL_WEIGHT = 1e-4


@dataclass
class Landing:
    """The least-bad landing from a state.

    Attributes
    ----------
    altitude_miss_m, flight_path_miss_deg : float
        Its altitude and flight-path errors at E_f.
    weighted_miss : float
        ``sqrt((dh / scale_h)^2 + (dgamma / scale_gamma)^2)``: 1 is a miss of one scale.
    success : bool
        IPOPT converged.
    status : str
        IPOPT's return status.
    trajectory : Trajectory or None
        The landing's trajectory on the NLP's grid (its last iterate where IPOPT did not converge),
        costates from the multipliers; None where no NLP was solved.
    """

    altitude_miss_m: float
    flight_path_miss_deg: float
    weighted_miss: float
    success: bool
    status: str
    trajectory: Trajectory | None = None


def weighted_miss(altitude_miss_m, flight_path_miss_deg, scale=SCALE):
    """``sqrt((dh / scale_h)^2 + (dgamma / scale_gamma)^2)`` of a landing's errors (m, deg)."""
    return float(np.hypot(altitude_miss_m / scale[0], flight_path_miss_deg / scale[1]))


def best_landing(problem, intervals, guess, scale=SCALE, fuel_weight=FUEL_WEIGHT, print_level=0, **settings):
    """The least weighted terminal miss from ``problem``'s initial state, its dispersion known.

    Parameters
    ----------
    problem : AscentProblem
        The truth from the state of interest: its initial state is that state, its dispersion
        the truth's with the fault in it.
    intervals : int
        Hermite-Simpson intervals on [E0, E_f].
    guess : Trajectory
        A trajectory from that state to E_f (the flight's own): the NLP's start.
    scale : (float, float)
        The miss's scales (m, deg).
    fuel_weight : float
        The fuel's weight in the cost (the NLP's fuel unit): a tie-breaker among equal misses.
    print_level : int
        IPOPT's.
    **settings
        :func:`~.collocation.ipopt_options`' iteration cap and tolerance.

    Returns
    -------
    Landing
    """
    nlp = EnergyDomainNLP(problem, intervals)
    hs = nlp.hs
    w = problem.w(nlp.x_end)
    miss_m = w[0] * X_SCALE[0] * EARTH_RADIUS_M
    miss_deg = w[1] * X_SCALE[2] * 180.0 / np.pi
    cost = (miss_m / scale[0]) ** 2 + (miss_deg / scale[1]) ** 2 + fuel_weight * hs.cost
    g = ca.vertcat(hs.defects, ca.vec(nlp.path))
    lbg = np.concatenate([np.zeros(hs.defects.numel()), nlp.path_lbg])
    ubg = np.concatenate([np.zeros(hs.defects.numel()), nlp.path_ubg])
    # warm from a trajectory that reaches E_f (a flight's own): the terminal conditions, moved into
    # the cost, no longer hold the iterates, and from a cold start IPOPT wanders
    options = ipopt_options(print_level, **settings, **WARM_START_OPTIONS)
    solver = ca.nlpsol("best_landing", "ipopt", {"x": nlp.x, "f": cost, "g": g, "p": hs.theta}, options)
    lbx, ubx = nlp.bounds(problem, (problem.x0 - X_OFFSET) / X_SCALE)
    grid_e = nlp.grid(problem)
    x0 = np.clip(nlp.pack(guess.state_at(grid_e).T, guess.control_at(grid_e).T), lbx, ubx)
    sol = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=nlp.parameters(problem))
    stats = solver.stats()
    misses = ca.Function("misses", [nlp.x], [miss_m, miss_deg])(sol["x"])
    dh, dgamma = float(misses[0]), float(misses[1])
    miss = weighted_miss(dh, dgamma, scale)
    trajectory = energy_domain_trajectory(problem, hs, grid_e, sol)
    return Landing(dh, dgamma, miss, bool(stats["success"]), str(stats["return_status"]), trajectory)
