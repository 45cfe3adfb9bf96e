"""Benchmark: flights per core-second of a campaign, and where a flight's time goes.

Not a test. Flies the first K draws of the default scenario's envelope (seed 1, with its
navigation noise) with the default law, in one process, once per plant tolerance and
correction backend, side by side, and reports per flight: wall time, its split (plant,
guidance, latency prediction, recording), and how far each variant's terminal errors and
fuel are from the first's. Writes benchmarks/results/campaign_throughput.json.

    python benchmarks/campaign_throughput.py [--flights 12] [--rtol 1e-10 1e-8 1e-6] [--backends casadi c]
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
    parser.add_argument("--backends", nargs="+", default=["casadi"], choices=["casadi", "c"])
    parser.add_argument(
        "--out", type=Path, default=Path(__file__).parent / "results" / "campaign_throughput.json"
    )
    args = parser.parse_args()
    base = load_scenario()
    reference = assemble.solve_reference(base).trajectory
    draws = draw(base.dispersions, args.flights, 1)
    results = {}
    for backend in args.backends:
        guidance = base.guidance.model_copy(update={"backend": backend})
        scenario = base.model_copy(update={"guidance": guidance})
        if backend == "c":  # compile (or load) the cycle once, outside the timed flights
            assemble.make_law(assemble.DEFAULT, scenario, assemble.problem(scenario), reference)
        for rtol in args.rtol:
            options = dataclasses.replace(assemble.flight_options(scenario), plant_rtol=rtol)
            rows, t0 = [], time.perf_counter()
            for k, parameters in enumerate(draws):
                flown = campaign.fly_drawn(scenario, k, parameters, assemble.DEFAULT, 1, reference, options)
                rows.append(flown.row)
            wall = time.perf_counter() - t0
            results[f"rtol {rtol:g}, backend {backend}"] = {"wall_s": wall, "rows": rows}
    tight = next(iter(results.values()))["rows"]
    report = {"machine": machine(), "flights": args.flights, "law": assemble.DEFAULT, "variants": {}}
    for name, r in results.items():
        split = {
            k: float(np.mean([row["wall_time_s"][k] for row in r["rows"]]))
            for k in r["rows"][0]["wall_time_s"]
        }
        change = {
            k: float(max(abs(a[k] - b[k]) for a, b in zip(r["rows"], tight)))
            for k in ("dr_f_m", "dv_f_mps", "dgamma_f_deg", "fuel_kg", "q_max_pa")
        }
        same_outcomes = sum(a["outcome"] == b["outcome"] for a, b in zip(r["rows"], tight))
        report["variants"][name] = {
            "wall_per_flight_s": r["wall_s"] / args.flights,
            "flights_per_core_second": args.flights / r["wall_s"],
            "split_per_flight_s": split,
            "largest_change_against_tightest": change,
            "same_outcome_as_tightest": same_outcomes,
        }
        per = r["wall_s"] / args.flights
        print(
            f"{name}: {per:.2f} s a flight ({1 / per:.2f} per core-second); "
            + ", ".join(f"{k} {v:.2f} s" for k, v in split.items())
            + "; largest change: "
            + ", ".join(f"{k} {v:.2g}" for k, v in change.items())
            + f"; same outcome as the first {same_outcomes}/{args.flights}"
        )
    write_json(args.out, report)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
