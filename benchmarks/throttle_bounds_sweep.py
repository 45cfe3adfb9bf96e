"""Study: the paper's law with the smoothed throttle against the throttle active set, on random dispersions.

Not a test. Each random case draws CL and CD biases in +-10 %, an initial altitude
error in +-1000 m, speed in +-30 m/s and flight-path angle in +-1 deg (seeded), and is
flown with both ``throttle_bounds`` settings, latency 1, everything else default.
Writes benchmarks/results/throttle_bounds_sweep.json.

    python benchmarks/throttle_bounds_sweep.py [--cases 20] [--seed 7]
"""

from __future__ import annotations

import argparse
import dataclasses
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from ascentguide.report import write_json

MODES = ("smooth", "active-set")
TOLERANCES = {"dr_f_m": 110.0, "dv_f_mps": 0.5, "dgamma_f_deg": 0.25}  # the paper's Table 2 worst
Q_LIMIT_PA = 140_700.0


def random_cases(n, seed):
    rng = np.random.default_rng(seed)
    return [
        {
            "name": f"r{k:02d}",
            "cl_bias": float(rng.uniform(-0.1, 0.1)),
            "cd_bias": float(rng.uniform(-0.1, 0.1)),
            "d_altitude_m": float(rng.uniform(-1000, 1000)),
            "d_velocity_mps": float(rng.uniform(-30, 30)),
            "d_flight_path_deg": float(rng.uniform(-1, 1)),
        }
        for k in range(n)
    ]


def fly_case(job):
    """One flight of the correction guidance; its terminal errors, fuel, q_max and failed steps."""
    case, mode = job
    from ascentguide.cli import solve_offline
    from ascentguide.closedloop import fly
    from ascentguide.guidance.correction import CorrectionGuidance
    from ascentguide.reproduce import flight_record
    from ascentguide.scenario import load_scenario

    base = load_scenario()
    scenario = base.model_copy(update={"cases": [base.cases[0].model_copy(update=case)]})
    model, truth = scenario.problem(), scenario.problem(case["name"])
    reference = solve_offline(scenario).trajectory
    options = dataclasses.replace(scenario.guidance.options(), throttle_bounds=mode)
    law = CorrectionGuidance(model, reference, options)
    flight = fly(truth, model, law, reference.control_at_energy, scenario.guidance.flight_options())
    return {
        "case": case,
        "throttle_bounds": mode,
        "reached_final_energy": flight.reached_final_energy,
        **flight.terminal_errors(truth),
        "fuel_kg": flight.fuel_kg,
        "q_max_pa": float(np.max(flight_record(truth, flight)["q_pa"])),
        "failed_steps": sum(1 for c in flight.cycles if not c.get("accepted", True)),
    }


def summary(rows, mode):
    mine = [r for r in rows if r["throttle_bounds"] == mode]
    landed = [r for r in mine if r["reached_final_energy"]]
    within = [
        r
        for r in landed
        if all(abs(r[k]) <= v for k, v in TOLERANCES.items()) and r["q_max_pa"] <= Q_LIMIT_PA
    ]
    return {
        "flights": len(mine),
        "reached_final_energy": len(landed),
        "within_paper_tolerances_and_q": len(within),
        "max_abs_dr_f_m": max(abs(r["dr_f_m"]) for r in landed),
        "max_abs_dgamma_f_deg": max(abs(r["dgamma_f_deg"]) for r in landed),
        "failed_steps": sum(r["failed_steps"] for r in mine),
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=20)
    parser.add_argument("--seed", type=int, default=7)
    args = parser.parse_args()
    jobs = [(c, m) for c in random_cases(args.cases, args.seed) for m in MODES]
    with ProcessPoolExecutor(2) as pool:
        rows = list(pool.map(fly_case, jobs))
    fuel = {(r["case"]["name"], r["throttle_bounds"]): r["fuel_kg"] for r in rows}
    saving = [fuel[(c["name"], "smooth")] - fuel[(c["name"], "active-set")] for c, _ in jobs[::2]]
    result = {
        "cases": args.cases,
        "seed": args.seed,
        "summary": {m: summary(rows, m) for m in MODES},
        "active_set_fuel_saving_kg": {
            "median": float(np.median(saving)),
            "min": float(min(saving)),
            "max": float(max(saving)),
        },
        "rows": rows,
    }
    out = Path(__file__).parent / "results" / "throttle_bounds_sweep.json"
    write_json(out, result)
    for m in MODES:
        print(m, result["summary"][m])
    print("active set saves (kg):", result["active_set_fuel_saving_kg"], f"; wrote {out}")


if __name__ == "__main__":
    main()
