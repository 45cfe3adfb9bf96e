"""One off-line optimum, solved, cross-checked in the time domain and re-integrated explicitly."""

from __future__ import annotations

import numpy as np

from .. import assemble
from ..model.plant import reintegrate
from ..offline import solve_time_domain
from .flight import trajectory_series


def optimize_summary(scenario, case=None):
    """Solve, cross-check and re-integrate one problem; the ``optimize`` JSON."""
    problem = assemble.problem(scenario, case)
    sol = assemble.solve_offline(scenario, case)
    cross = solve_time_domain(problem, scenario.optimizer.intervals, guess=sol.trajectory)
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
        "fuel_difference_percent": 100 * (cross.fuel_kg / sol.fuel_kg - 1),
        "reintegration_error": mismatch,
    }
    return summary, problem, traj, series
