"""Study: why the paper's law gives fuel away on a nominal flight, and what removing it costs.

Not a test. The nominal optimum rides alpha's lower bound for about a third of the
flight; the softplus of eq. (45) holds the N = 10 plan 0.15 to 0.17 deg inside it.
Each variant below (the default options but for what it names; "paper's curvature"
is the exact softplus Hessian, without ``held_bound_curvature``) is flown (latency 1,
0.3 s cycle):

1. on the nominal vehicle from the nominal state (gap to the nominal optimum);
2. on the nine named cases (the paper's five and examples/other_cases.toml), fuel
   against the tracking baseline;
3. on random dispersions (as in throttle_bounds_sweep.py), for robustness.

Writes benchmarks/results/alpha_bound_study.json.

    python benchmarks/alpha_bound_study.py [--random 30] [--seed 11]
"""

from __future__ import annotations

import argparse
import dataclasses
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from throttle_bounds_sweep import Q_LIMIT_PA, TOLERANCES, random_cases

from ascentguide.report import write_json

OTHER = str(Path(__file__).parents[1] / "examples" / "other_cases.toml")
VARIANTS = {
    "paper's curvature": {"held_bound_curvature": False},
    "default": {},
    "offset 0.17 deg": {"alpha_bound_offset_deg": 0.17},
    "N = 20": {"nodes": 20},
    "N = 40": {"nodes": 40},
    "N = 40, offset 0.17 deg": {"nodes": 40, "alpha_bound_offset_deg": 0.17},
    "tracking": None,
}


def fly_one(job):
    """One flight: ``(scenario file or None, case name, case update or None, variant)``."""
    path, case, update, variant = job
    from ascentguide.cli import solve_offline
    from ascentguide.closedloop import fly
    from ascentguide.guidance.correction import CorrectionGuidance
    from ascentguide.guidance.tracking import TrackingGuidance
    from ascentguide.reproduce import flight_record
    from ascentguide.scenario import load_scenario

    scenario = load_scenario(path)
    if update is not None:
        scenario = scenario.model_copy(update={"cases": [scenario.cases[0].model_copy(update=update)]})
    model = scenario.problem()
    truth = model if case == "nominal" else scenario.problem(case)
    reference = solve_offline(scenario).trajectory
    options = VARIANTS[variant]
    if options is None:
        law = TrackingGuidance(model, reference)
    else:
        law = CorrectionGuidance(
            model, reference, dataclasses.replace(scenario.guidance.options(), **options)
        )
    flight = fly(truth, model, law, reference.control_at_energy, scenario.guidance.flight_options())
    errors = flight.terminal_errors(truth)
    q_max = float(np.max(flight_record(truth, flight)["q_pa"]))
    within = flight.reached_final_energy and q_max <= Q_LIMIT_PA
    within = within and all(abs(errors[k]) <= v for k, v in TOLERANCES.items())
    return {
        "case": case,
        "variant": variant,
        **errors,
        "fuel_kg": flight.fuel_kg,
        "nominal_optimum_fuel_kg": reference.fuel_kg,
        "q_max_pa": q_max,
        "within_paper_tolerances_and_q": bool(within),
        "failed_steps": sum(1 for c in flight.cycles if not c.get("accepted", True)),
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--random", type=int, default=30)
    parser.add_argument("--seed", type=int, default=11)
    args = parser.parse_args()
    named = [(None, "nominal", None)] + [(None, f"case{k}", None) for k in range(1, 6)]
    named += [(OTHER, c, None) for c in ("cl+10_cd-10", "speed-30", "gamma+1", "dense_weak")]
    drawn = [(None, c["name"], c) for c in random_cases(args.random, args.seed)]
    jobs = [(*c, v) for c in named + drawn for v in VARIANTS]
    with ProcessPoolExecutor(2) as pool:
        rows = list(pool.map(fly_one, jobs))
    by = {(r["case"], r["variant"]): r for r in rows}
    result = {"random": args.random, "seed": args.seed, "variants": {}, "rows": rows}
    for v in VARIANTS:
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
        }
    out = Path(__file__).parent / "results" / "alpha_bound_study.json"
    write_json(out, result)
    for v, s in result["variants"].items():
        beats = " ".join(f"{d:+.1f}" for d in s["fuel_minus_tracking_kg"].values())
        print(
            f"{v:23s} nominal gap {s['nominal_gap_percent']:+.3f} %  fuel - tracking (kg) {beats}"
            f"  worst {s['named_worst_abs_dr_f_m']:.1f} m {s['named_worst_abs_dgamma_f_deg']:.3f} deg"
            f"  random: {s['random_within_paper_tolerances_and_q']}/{args.random} within,"
            f" worst {s['random_worst_abs_dr_f_m']:.0f} m, {s['random_failed_steps']} failed steps"
        )
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
