"""Fly the first missions of the family (docs/missions.md) with the default law and with tracking.

Run: python benchmarks/mission_flights.py [--first 10] [--draws 40] [--seed 2027] [--out FILE.csv]

The missions are the first FIRST of the DRAWS missions drawn with SEED: with the defaults,
m00 to m09 of docs/missions.md's table (a draw depends on how many are drawn). Each mission
is flown in its three cases (nominal, CL -10 %/CD +10 %, CL +10 %/CD -10 %) by
the default law and by the tracking law, each on the reference it flies, perfect
navigation, as `ascentguide reproduce --scenario` flies them (without the hindsight
optima: `reproduce` adds the gaps). Writes a row per flight and prints the outcome counts
and, per mission, the nominal case's fuel of the default law less the tracking law's.
"""

from __future__ import annotations

import argparse
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pandas as pd

from ascentguide import assemble
from ascentguide.experiments.flight import fly_case
from ascentguide.experiments.missions import draw_missions, mission_scenario

LAWS = (assemble.DEFAULT, "tracking")
COLUMNS = ("case", "law", "outcome", "dr_f_m", "dv_f_mps", "dgamma_f_deg", "fuel_kg", "q_max_pa")


def fly_mission(mission):
    """The mission's rows: every case with each law."""
    scenario = mission_scenario(mission)
    references = assemble.law_references(scenario, LAWS)
    rows = []
    for case in [c.name for c in scenario.cases]:  # the family's cases, nominal among them
        for law in LAWS:
            row = fly_case(scenario, case, law, references[law]).row
            rows.append({"mission": mission.name, **{k: row[k] for k in COLUMNS}})
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--first", type=int, default=10)
    parser.add_argument("--draws", type=int, default=40)
    parser.add_argument("--seed", type=int, default=2027)
    parser.add_argument("--out", type=Path, default=Path("results/mission_flights.csv"))
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with ProcessPoolExecutor(args.workers) as pool:
        flown = pool.map(fly_mission, draw_missions(args.draws, args.seed)[: args.first])
        rows = [r for mission_rows in flown for r in mission_rows]
    table = pd.DataFrame(rows)
    table.to_csv(args.out, index=False)
    print("| mission | case | law | outcome | dr_f m | dv_f m/s | dgam_f deg | fuel kg | q_max kPa |")
    print("|---" * 9 + "|")
    for r in table.itertuples():
        print(
            f"| {r.mission} | {r.case} | {r.law} | {r.outcome} | {r.dr_f_m:+.2f} | {r.dv_f_mps:+.4f} "
            f"| {r.dgamma_f_deg:+.4f} | {r.fuel_kg:.2f} | {r.q_max_pa / 1e3:.2f} |"
        )
    for law in LAWS:
        print(law, dict(Counter(table[table.law == law].outcome)))
    nominal = table[table.case == "nominal"].pivot(index="mission", columns="law", values="fuel_kg")
    print("nominal fuel, default law less tracking (kg):")
    print((nominal[assemble.DEFAULT] - nominal["tracking"]).round(2).to_string())


if __name__ == "__main__":
    main()
