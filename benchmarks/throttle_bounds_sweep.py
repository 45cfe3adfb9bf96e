"""Study: the paper's law with the smoothed throttle against the throttle active set, on random dispersions.

Not a test. Each random case draws CL and CD biases in +-10 %, an initial altitude
error in +-1000 m, speed in +-30 m/s and flight-path angle in +-1 deg (seeded), and is
flown with both ``throttle_bounds`` settings by the correction law, not anchored (the paper's
problem), latency 1, everything else default.
Writes benchmarks/results/throttle_bounds_sweep.json.

    python benchmarks/throttle_bounds_sweep.py [--cases 20] [--seed 7]
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from dispersed import fly_dispersed, random_cases

from ascentguide.reporting.files import write_json

MODES = ("smooth", "active-set")


def fly_case(job):
    """One flight of the correction guidance; its terminal errors, fuel, q_max and failed steps."""
    case, mode = job
    row = fly_dispersed(None, case["name"], case, "correction", {"anchored": False, "throttle_bounds": mode})
    return {"case": case, "throttle_bounds": mode, **row}


def summary(rows, mode):
    mine = [r for r in rows if r["throttle_bounds"] == mode]
    landed = [r for r in mine if r["reached_final_energy"]]
    within = [r for r in mine if r["within_paper_tolerances_and_q"]]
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
