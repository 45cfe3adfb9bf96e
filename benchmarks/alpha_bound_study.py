"""Study: why the paper's law gives fuel away on a nominal flight, and what removing it costs.

Not a test. The nominal optimum rides alpha's lower bound for about a third of the
flight; the softplus of eq. (45) holds the N = 10 plan 0.15 to 0.17 deg inside it.
Each variant below (a named law with the options the study changes; "paper" is the
paper's law as published, the others keep the throttle active set and the held bound
curvature) is flown (latency 1, 0.3 s cycle):

1. on the nominal vehicle from the nominal state (gap to the nominal optimum);
2. on the nine named cases (the paper's five and examples/other_cases.toml), fuel
   against the tracking baseline;
3. on random dispersions (as in throttle_bounds_sweep.py), for robustness.

Writes benchmarks/results/alpha_bound_study.json.

    python benchmarks/alpha_bound_study.py [--random 30] [--seed 11] [--variants NAME ...]
        [--tracking-margin-deg M] [--out FILE]
"""

from __future__ import annotations

import argparse
import statistics
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from dispersed import fly_dispersed, random_cases

from ascentguide.reporting.files import write_json

OTHER = str(Path(__file__).parents[1] / "examples" / "other_cases.toml")
VARIANTS = {  # name -> (named law, correction options changed by the study)
    "paper": ("paper", {}),
    "paper's problem (held curvature, active set)": ("correction", {"anchored": False}),
    "N = 20": ("correction", {"anchored": False, "nodes": 20}),
    "N = 40": ("correction", {"anchored": False, "nodes": 40}),
    "anchored (default)": ("correction", {}),
    "adaptive": ("correction-adaptive", {}),
    "tracking": ("tracking", {}),
}


def fly_one(job):
    """One flight: ``(scenario file or None, case name, case update or None, variant, tracking margin)``."""
    path, case, update, variant, margin = job
    flown = fly_dispersed(path, case, update, *VARIANTS[variant], margin)
    return {"case": case, "variant": variant, **flown}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--random", type=int, default=30)
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument(
        "--variants",
        nargs="+",
        choices=list(VARIANTS),
        default=list(VARIANTS),
        help="tracking is always flown",
    )
    parser.add_argument(
        "--tracking-margin-deg",
        type=float,
        default=None,
        help="the tracking law's alpha margin on the default scenario's cases (its own: 0)",
    )
    parser.add_argument(
        "--out", type=Path, default=Path(__file__).parent / "results" / "alpha_bound_study.json"
    )
    args = parser.parse_args()
    variants = [v for v in VARIANTS if v in args.variants or v == "tracking"]
    named = [(None, "nominal", None)] + [(None, f"case{k}", None) for k in range(1, 6)]
    named += [(OTHER, c, None) for c in ("cl+10_cd-10", "speed-30", "gamma+1", "dense_weak")]
    drawn = [(None, c["name"], c) for c in random_cases(args.random, args.seed)]
    jobs = [
        (*c, v, args.tracking_margin_deg if c[0] is None else None) for c in named + drawn for v in variants
    ]
    with ProcessPoolExecutor(2) as pool:
        rows = list(pool.map(fly_one, jobs))
    by = {(r["case"], r["variant"]): r for r in rows}
    result = {
        "random": args.random,
        "seed": args.seed,
        "tracking_margin_deg": args.tracking_margin_deg,
        "variants": {},
        "rows": rows,
    }
    tracked = [c for _, c, _ in drawn if by[(c, "tracking")]["within_paper_tolerances_and_q"]]
    for v in variants:
        nominal = by[("nominal", v)]
        versus = {c: by[(c, v)]["fuel_kg"] - by[(c, "tracking")]["fuel_kg"] for _, c, _ in named[1:]}
        mine = [by[(c, v)] for _, c, _ in drawn]
        result["variants"][v] = {
            "nominal_gap_percent": 100 * (nominal["fuel_kg"] / nominal["nominal_optimum_fuel_kg"] - 1),
            "fuel_minus_tracking_kg": versus,
            "named_worst_abs_dr_f_m": max(abs(by[(c, v)]["dr_f_m"]) for _, c, _ in named),
            "named_worst_abs_dgamma_f_deg": max(abs(by[(c, v)]["dgamma_f_deg"]) for _, c, _ in named),
            "random_within_paper_tolerances_and_q": sum(r["within_paper_tolerances_and_q"] for r in mine),
            "random_worst_abs_dr_f_m": max(abs(r["dr_f_m"]) for r in mine) if mine else None,
            "random_failed_steps": sum(r["failed_steps"] for r in mine),
            # against tracking, where tracking itself lands within the tolerances and q
            "random_fuel_minus_tracking_kg": {
                c: by[(c, v)]["fuel_kg"] - by[(c, "tracking")]["fuel_kg"] for c in tracked
            },
        }
    out = args.out
    write_json(out, result)
    for v, s in result["variants"].items():
        beats = " ".join(f"{d:+.1f}" for d in s["fuel_minus_tracking_kg"].values())
        print(
            f"{v:23s} nominal gap {s['nominal_gap_percent']:+.3f} %  fuel - tracking (kg) {beats}"
            f"  worst {s['named_worst_abs_dr_f_m']:.1f} m {s['named_worst_abs_dgamma_f_deg']:.3f} deg"
            f"  random: {s['random_within_paper_tolerances_and_q']}/{args.random} within,"
            f" worst {s['random_worst_abs_dr_f_m']:.0f} m, {s['random_failed_steps']} failed steps"
        )
        if v != "tracking" and tracked:
            d = sorted(s["random_fuel_minus_tracking_kg"].values())
            print(
                f"{'':23s} where tracking lands ({len(d)}): less fuel in {sum(x < 0 for x in d)},"
                f" median {statistics.median(d):+.2f} kg, most {d[-1]:+.3f} kg"
            )
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
