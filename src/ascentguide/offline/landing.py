"""The best landing that exists from a state: the least weighted terminal miss, by direct collocation.

Where the target cannot be reached any more (an engine that lost thrust late, say), the off-line
optimum has no solution. The yardstick of a law's miss is then the smallest miss any control
achieves from the same true state, the fault known: the energy-domain NLP of
:class:`~.collocation.EnergyDomainNLP` with its terminal conditions moved into the cost,

    J = (dh / scale_h)^2 + (dgamma / scale_gamma)^2 + fuel_weight * fuel,

the q limit, the energy-rate floor and the control bounds kept as constraints, warm from a
trajectory that reaches E_f (a flight's own). IPOPT finds a local optimum: the best landing
*found*. Where the target is still reachable the off-line optimum itself is the answer:
:func:`ascentguide.experiments.hindsight.best_landing_after` tries it first. Either is a claim at
the collocation's nodes; :func:`reflown` flies its controls, and that flight is the landing.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..model.constants import EARTH_RADIUS_M
from ..model.dynamics import energy_of_si, normalised_from_si
from ..model.plant import reintegrate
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
        costates from the multipliers; after :func:`reflown`, its flight's samples; None where no
        NLP was solved.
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


def reflown(problem, landing, scale=SCALE):
    """``landing`` flown: its controls u(E) integrated explicitly from ``problem``'s initial state
    under its dispersion (:func:`~ascentguide.model.plant.reintegrate`, as dymos' ``simulate``
    checks a collocation solution), its misses and trajectory the flight's.

    A collocation optimum is a claim about the dynamics at its nodes; the flight of its controls
    is the landing that exists. Where the optimum rides the energy-rate floor the two part: after
    a thrust loss at 75.7 s (stress seed 6202's run 217) an optimum to the target on 40 intervals
    held alpha at 0 and the throttle at 0.25 over a first interval of 4.8 s, and its controls,
    flown, never reached E_f (-21 km, -15 deg when they ran out). Such a landing is
    ``success=False`` with an infinite miss.

    Returns
    -------
    Landing
    """
    if landing.trajectory is None:
        return landing
    status = f"{landing.status}; flown"

    def no_landing(why):
        nan = float("nan")
        return Landing(nan, nan, float("inf"), False, f"{status}: {why}", landing.trajectory)

    times = landing.trajectory.time_s
    if not (np.all(np.isfinite(times)) and np.all(np.diff(times) > 0)):  # an iterate, not a flight
        return no_landing("its times do not rise")
    try:
        arc, _ = reintegrate(problem, landing.trajectory)
    except RuntimeError as exc:  # the integrator gave up
        return no_landing(exc)
    if not arc.reached_final_energy:
        return no_landing("E_f not reached")
    h, _, gamma, _ = arc.final
    dh = float(h - problem.target_altitude_m)
    dgamma = float(np.degrees(gamma) - problem.target_flight_path_deg)
    vehicle = problem.vehicle
    energy = np.asarray(energy_of_si(arc.x_si[0], arc.x_si[1]), float)
    state = np.asarray(normalised_from_si(vehicle, arc.x_si)).T
    control = landing.trajectory.control_at(energy)
    flown = Trajectory.of_samples(energy, state, control, arc.t_s, vehicle.initial_mass_kg)
    return Landing(dh, dgamma, weighted_miss(dh, dgamma, scale), landing.success, status, flown)
