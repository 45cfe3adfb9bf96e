"""One off-line optimum, solved, checked independently in the time domain and re-integrated explicitly.

The check is the time-domain problem (another independent variable, a mesh
uniform in time, twice as fine) solved from the cold start alone: it does
not see the energy-domain optimum, so it can say the mission is solvable
when the energy-domain route failed, and its fuel checks the optimum's.
"""

from __future__ import annotations

import numpy as np

from .. import assemble
from ..model.plant import reintegrate
from ..model.trajectory import trajectory_to_json
from ..offline import time_domain_seed
from .flight import trajectory_series


def independent_check(problem, optimizer):
    """The time-domain optimum of ``problem`` on twice ``optimizer``'s search mesh, from the cold start."""
    return time_domain_seed(problem, 2 * optimizer.intervals, **optimizer.settings)


def optimize_summary(scenario, case=None):
    """Solve, check independently and re-integrate one problem; the ``optimize`` JSON."""
    problem = assemble.problem(scenario, case)
    sol = assemble.solve_offline(scenario, case)
    cross = independent_check(problem, scenario.optimizer)
    _, mismatch = reintegrate(problem, sol.trajectory)
    traj = sol.trajectory
    series = trajectory_series(problem, traj)
    summary = {
        "case": case or "nominal",
        "fuel_kg": sol.fuel_kg,
        "final_time_s": sol.final_time_s,
        "q_max_pa": float(np.max(series["q_pa"])),
        "final_altitude_m": float(traj.altitude_m[-1]),
        "final_velocity_mps": float(traj.velocity_mps[-1]),
        "final_flight_path_deg": float(traj.flight_path_deg[-1]),
        "solve_time_s": sol.solve_time_s,
        "iterations": sol.iterations,
        "status": sol.status,
        "nodes": 2 * sol.intervals + 1,
        "intervals": sol.intervals,
        "time_domain_fuel_kg": cross.fuel_kg,
        "time_domain_final_time_s": cross.final_time_s,
        "time_domain_solve_time_s": cross.solve_time_s,
        "time_domain_status": cross.status,
        "time_domain_intervals": cross.intervals,
        "fuel_difference_percent": 100 * (cross.fuel_kg / sol.fuel_kg - 1),
        "reintegration_error": mismatch,
        "attempts": sol.extra.get("attempts", []),
        "trajectory": trajectory_to_json(traj),
    }
    return summary, problem, traj, series
