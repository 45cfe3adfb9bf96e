"""Benchmark: flights per core-second of a campaign, and where a flight's time goes.

Not a test. Flies the first K draws of the default scenario's envelope (seed 1, with its
navigation noise) with the default law, in one process, once per plant tolerance, side by
side, and reports per flight: wall time, its split (plant, guidance, latency prediction,
recording), and how far each tolerance's terminal errors and fuel are from the tightest's.
Writes benchmarks/results/campaign_throughput.json.

    python benchmarks/campaign_throughput.py [--flights 12] [--rtol 1e-10 1e-8 1e-6]
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from ascentguide import assemble
from ascentguide.experiments import campaign
from ascentguide.experiments.bench import machine
from ascentguide.experiments.sampling import draw
from ascentguide.reporting.files import write_json
from ascentguide.scenario import load_scenario


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--flights", type=int, default=12)
    parser.add_argument("--rtol", type=float, nargs="+", default=[1e-10, 1e-8, 1e-6])
    parser.add_argument(
        "--out", type=Path, default=Path(__file__).parent / "results" / "campaign_throughput.json"
    )
    args = parser.parse_args()
    scenario = load_scenario()
    reference = assemble.solve_reference(scenario).trajectory
    draws = draw(scenario.dispersions, args.flights, 1)
    results = {}
    for rtol in args.rtol:
        options = dataclasses.replace(assemble.flight_options(scenario), plant_rtol=rtol)
        rows, t0 = [], time.perf_counter()
        for k, parameters in enumerate(draws):
            flown = campaign.fly_drawn(scenario, k, parameters, assemble.DEFAULT, 1, reference, options)
            rows.append(flown.row)
        wall = time.perf_counter() - t0
        results[rtol] = {"wall_s": wall, "rows": rows}
    tight = results[min(args.rtol)]["rows"]
    report = {"machine": machine(), "flights": args.flights, "law": assemble.DEFAULT, "tolerances": {}}
    for rtol, r in results.items():
        split = {
            k: float(np.mean([row["wall_time_s"][k] for row in r["rows"]]))
            for k in r["rows"][0]["wall_time_s"]
        }
        change = {
            k: float(max(abs(a[k] - b[k]) for a, b in zip(r["rows"], tight)))
            for k in ("dr_f_m", "dv_f_mps", "dgamma_f_deg", "fuel_kg", "q_max_pa")
        }
        same_outcomes = sum(a["outcome"] == b["outcome"] for a, b in zip(r["rows"], tight))
        report["tolerances"][str(rtol)] = {
            "wall_per_flight_s": r["wall_s"] / args.flights,
            "flights_per_core_second": args.flights / r["wall_s"],
            "split_per_flight_s": split,
            "largest_change_against_tightest": change,
            "same_outcome_as_tightest": same_outcomes,
        }
        per = r["wall_s"] / args.flights
        print(
            f"rtol {rtol:g}: {per:.2f} s a flight ({1 / per:.2f} per core-second); "
            + ", ".join(f"{k} {v:.2f} s" for k, v in split.items())
            + "; largest change: "
            + ", ".join(f"{k} {v:.2g}" for k, v in change.items())
            + f"; same outcome {same_outcomes}/{args.flights}"
        )
    write_json(args.out, report)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
