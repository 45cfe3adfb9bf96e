"""Hindsight optima: the best off-line optimum of a case with its dispersion known, and on a flight's terms.

IPOPT finds local optima, so each is solved from several seeds (the nominal
optima, the reference, every flight of the case) and the lowest fuel kept.
"""

from __future__ import annotations

import json

import numpy as np

from .. import assemble
from ..model.dynamics import normalised_from_si
from ..model.trajectory import Trajectory
from ..offline import OptimalSolution
from ..reporting.files import write_json
from .flight import terminal_misses, trajectory_series


def equal_terms(scenario, case, row, seeds):
    """The hindsight optimum on a flight's own terms, and the flight's gap to it.

    The target becomes the flight's landing and the q limit its q_max (if
    above the limit): a law that lands looser than asked, or rides above
    the q limit, is not credited for it. The flight is feasible for this
    problem, so its fuel is at least this optimum's (up to discretisation).
    IPOPT finds local optima: it is solved from each of ``seeds`` (off-line
    solutions, e.g. the case's hindsight optimum and the nominal one, or
    flights, see :func:`flown_seed`) and the lowest fuel is kept. NaN if
    the flight missed E_f or no solve converged.
    """
    nan = {"equal_terms_fuel_kg": float("nan"), "equal_terms_gap_percent": float("nan")}
    if not row["reached_final_energy"]:
        return nan
    t, c = scenario.target, scenario.constraints
    target = t.model_copy(
        update={
            "altitude_m": t.altitude_m + row["dr_f_m"],
            "velocity_mps": t.velocity_mps + row["dv_f_mps"],
            "flight_path_deg": t.flight_path_deg + row["dgamma_f_deg"],
        }
    )
    limits = c.model_copy(update={"q_max_pa": max(c.q_max_pa, row["q_max_pa"])})
    # Continuation: the q limit first, then the target; both at once from the
    # hindsight optimum failed to converge for a flight 4.8 % above the q limit.
    stages = [scenario.model_copy(update={"constraints": limits})] if limits.q_max_pa > c.q_max_pa else []
    stages.append(scenario.model_copy(update={"target": target, "constraints": limits}))

    def solved(solution):
        for stage in stages:
            solution = assemble.solve_offline(stage, case, nominal=solution, fallback=False, search=True)
        return solution

    found = lowest(solved, dict(enumerate(seeds)))
    if found is None:
        return nan
    fuel = found[1].fuel_kg
    return {"equal_terms_fuel_kg": fuel, "equal_terms_gap_percent": 100 * (row["fuel_kg"] / fuel - 1)}


def lowest(solve, seeds):
    """``(label, solution)`` of the lowest fuel of ``solve(seed)`` over ``seeds`` (label -> seed).

    IPOPT finds local optima; a seed it fails from is skipped. None if it failed from all.
    """
    best = None
    for label, seed in seeds.items():
        try:
            found = solve(seed)
        except RuntimeError:
            continue
        if best is None or found.fuel_kg < best[1].fuel_kg:
            best = (label, found)
    return best


def flown_seed(truth, record):
    """A flight's own trajectory (normalised, against energy) as a seed of an off-line solve.

    An :class:`~ascentguide.offline.OptimalSolution` whose status is "flown".
    The flight is feasible for its equal-terms problem, so it is a natural
    start where the optimal seeds fail.
    """
    x_si = np.stack([record["altitude_m"], record["velocity_mps"], np.radians(record["flight_path_deg"])])
    x = np.asarray(normalised_from_si(truth.vehicle, np.vstack([x_si, record["mass_kg"]]))).T
    control = np.stack([np.radians(record["alpha_deg"]), record["throttle"]], axis=1)
    trajectory = Trajectory.of_samples(
        record["energy"], x, control, record["time_s"], truth.vehicle.initial_mass_kg
    )
    return OptimalSolution(
        trajectory=trajectory,
        fuel_kg=trajectory.fuel_kg,
        final_time_s=float(trajectory.time_s[-1]),
        solve_time_s=0.0,
        iterations=0,
        success=True,
        status="flown",
        intervals=0,  # plant samples, not a mesh
    )


def best_hindsight(scenario, case, solution, flown, reference, cache_path, fresh=False):
    """The lowest hindsight optimum found: from the nominal optima and from every flight of the case.

    ``solution`` is the nominal-seeded optimum (None if that solve failed),
    ``flown`` the flights as seeds (:func:`flown_seed`) by law, both on the
    search mesh; the case is also solved on the reference mesh from
    ``reference`` (the solution the laws fly). The result is cached at
    ``cache_path`` (None: not cached).
    """
    if cache_path is not None and cache_path.exists() and not fresh:
        return json.loads(cache_path.read_text())
    first = {} if solution is None else {"nominal": solution}  # None: the nominal-seeded solve failed
    seeds = {**first, **flown, "reference": reference}

    def solved(seed):
        if seed is solution:
            return solution
        if seed is reference:
            return assemble.refine(scenario, reference, case)
        return assemble.solve_offline(scenario, case, nominal=seed, fallback=False, search=True)

    found = lowest(solved, seeds)
    if found is None:
        raise assemble.SolveError(f"{scenario.source}: no hindsight optimum of case {case!r} from any seed")
    seed, best = found
    record = {
        "series": trajectory_series(assemble.problem(scenario, case), best.trajectory),
        "fuel_kg": best.fuel_kg,
        "final_time_s": best.final_time_s,
        "status": best.status,
        "seed": seed,
        "intervals": best.intervals,
        "nominal_seed_fuel_kg": float("nan") if solution is None else solution.fuel_kg,
    }
    if cache_path is not None:
        write_json(cache_path, record)
    return record


def hindsight_optimum(scenario, case, reference=None, flights=()):
    """The hindsight optimum of ``case``: the fuel optimum of the truth, its dispersions known.

    The yardstick of every flight's fuel: a search over seeds (the nominal optimum, the
    reference, the flights' own trajectories) for the best converged optimum.

    Parameters
    ----------
    scenario : Scenario
    case : str
        A case's name.
    reference : OptimalSolution, optional
        The scenario's reference solution (:func:`solve_reference`), if already solved.
    flights : sequence of CaseFlight
        Flights of the case whose trajectories seed the search too.

    Returns
    -------
    dict
        ``fuel_kg`` (NaN if no optimum was found), ``series`` (time histories), and how it was
        found (seed, mesh, solve times).

    Examples
    --------
    >>> import ascentguide as ag
    >>> best = ag.hindsight_optimum(ag.load_scenario(), "case1")
    >>> round(best["fuel_kg"])
    5451
    """
    nominal = assemble.solve_offline(scenario)
    reference = reference or assemble.solve_reference(scenario, nominal)
    try:
        solution = assemble.solve_offline(scenario, case, nominal=nominal)
    except assemble.SolveError:
        solution = None
    truth = assemble.problem(scenario, case)
    flown = {f.row["law"]: flown_seed(truth, f.record) for f in flights}
    return best_hindsight(scenario, case, solution, flown, reference, None)


def gap_percent(fuel_kg, hindsight_fuel_kg):
    """A flight's fuel above the hindsight optimum, in percent.

    Parameters
    ----------
    fuel_kg, hindsight_fuel_kg : float
        The flight's fuel and its hindsight optimum's.

    Returns
    -------
    float

    Examples
    --------
    >>> from ascentguide import gap_percent
    >>> round(gap_percent(5457.0, 5450.0), 3)
    0.128
    """
    return 100 * (fuel_kg / hindsight_fuel_kg - 1)


def best_landing_after(scenario, case, record, time_s, dispersion, intervals=None):
    """The best landing that exists from a flight's true state at ``time_s``, its fault known.

    The hindsight of a late fault (a thrust loss, say): from the truth's state at that time
    (``record``, a flight's histories) with the truth's dispersion ``dispersion`` from then on.
    First the off-line optimum to the target itself; where it does not converge, or its flight
    misses, the least weighted terminal miss any control reaches
    (:func:`ascentguide.offline.landing.best_landing`), the least converged one on the mesh and on
    half and twice it. All start from the flight's own trajectory, and each is judged by the
    flight of its controls (:func:`ascentguide.offline.landing.reflown`): its misses and
    trajectory are that flight's, and one that does not reach E_f has an infinite miss.

    Parameters
    ----------
    scenario : Scenario
    case : str
        The case flown.
    record : dict
        The flight's histories (:attr:`CaseFlight.record`).
    time_s : float
        When the fault came.
    dispersion : array_like
        The truth's ``p`` after it (the thrust factor lowered by the loss, say).
    intervals : int, optional
        The NLP's mesh (default: ``[optimizer] intervals``).

    Returns
    -------
    Landing
    """
    from ..offline import solve_energy_domain
    from ..offline.landing import Landing, best_landing, reflown

    truth = assemble.problem(scenario, case)
    k = int(np.searchsorted(np.asarray(record["time_s"]), time_s))
    after = {key: np.asarray(v)[k:] for key, v in record.items() if key != "cycles"}
    first = [after[key][0] for key in ("altitude_m", "velocity_mps", "flight_path_deg", "mass_kg")]
    start = truth.starting_at(*first, dispersion)
    seed = flown_seed(truth, after).trajectory
    n = intervals or scenario.optimizer.intervals
    found = []
    reachable = solve_energy_domain(start, n, guess=seed, fallback=False, **scenario.optimizer.settings)
    if reachable.success:  # the target itself, if its controls fly there: the best landing is it
        target = Landing(0.0, 0.0, 0.0, True, "target reachable: " + reachable.status, reachable.trajectory)
        found.append(reflown(start, target))
        if landing_passes(scenario, found[0]):
            return found[0]
    # IPOPT finds local optima, and from a flight's own trajectory it may not converge on one
    # mesh while it does on others (thrust -15 % from 100 s: 40 intervals ran out of iterations
    # at a 53 weighted miss, 20 and 80 converged at 8.0): the least converged miss of three meshes
    meshes = dict.fromkeys((n, n // 2, 2 * n))
    found += [reflown(start, best_landing(start, m, seed, **scenario.optimizer.settings)) for m in meshes]
    return min([f for f in found if f.success] or found, key=lambda f: f.weighted_miss)


def landing_passes(scenario, landing):
    """True where ``landing`` (a :class:`~ascentguide.offline.landing.Landing`) converged and its
    errors at E_f are within the scenario's ``[requirements]``: a landing that passes exists, so a
    flight that misses has no excuse, even where the target itself did not converge (IPOPT ran out
    of iterations on it, say). An unconverged iterate proves nothing: its dynamics need not hold.
    """
    t = landing.trajectory
    if not landing.success or t is None:
        return False
    target = scenario.target
    errors = {
        "dr_f_m": t.altitude_m[-1] - target.altitude_m,
        "dv_f_mps": t.velocity_mps[-1] - target.velocity_mps,
        "dgamma_f_deg": t.flight_path_deg[-1] - target.flight_path_deg,
    }
    return not terminal_misses(errors, scenario.requirements)
