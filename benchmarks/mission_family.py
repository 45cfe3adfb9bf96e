"""The mission family of docs/missions.md: draw missions, solve each with optimize's defaults and check it.

Run: python benchmarks/mission_family.py [--count 40] [--seed 2027] [--out results/missions] [--workers 2]

Writes OUT/missions.csv (a row per mission: the draw, optimize's status, fuel
and time, the independent check's), OUT/scenarios/mNN.toml (each mission as
a scenario, for `ascentguide reproduce --scenario`) and prints the table of
docs/missions.md.
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pandas as pd

from ascentguide.experiments.missions import draw_missions, mission_scenario_text, solve_mission


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=40)
    parser.add_argument("--seed", type=int, default=2027)
    parser.add_argument("--out", type=Path, default=Path("results/missions"))
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    missions = draw_missions(args.count, args.seed)
    (args.out / "scenarios").mkdir(parents=True, exist_ok=True)
    for m in missions:
        (args.out / "scenarios" / f"{m.name}.toml").write_text(mission_scenario_text(m))
    with ProcessPoolExecutor(args.workers) as pool:
        rows = []
        for row in pool.map(solve_mission, missions):
            rows.append(row)
            print(
                row["name"],
                row["optimize_status"],
                f"{row['optimize_fuel_kg']:.2f}",
                row["check_status"],
                f"{row['check_fuel_kg']:.2f}",
                f"{row['fuel_difference_percent']:+.3f} %",
                flush=True,
            )
    table = pd.DataFrame(rows)
    table.to_csv(args.out / "missions.csv", index=False)
    print()
    print(markdown(table))


def markdown(table):
    """The table of docs/missions.md."""
    lines = [
        "| mission | h0 km | v0 m/s | gam0 deg | hf km | vf m/s | gamf deg | q_max kPa | m0 t "
        "| optimize | fuel kg | t_f s | mesh | check | fuel kg | t_f s | diff % |",
        "|---" * 18 + "|",
    ]
    for r in table.itertuples():
        cells = [
            r.name,
            f"{r.initial_altitude_m / 1e3:.2f}",
            f"{r.initial_velocity_mps:.0f}",
            f"{r.initial_flight_path_deg:+.2f}",
            f"{r.target_altitude_m / 1e3:.2f}",
            f"{r.target_velocity_mps:.0f}",
            f"{r.target_flight_path_deg:+.2f}",
            f"{r.q_max_pa / 1e3:.1f}",
            f"{r.initial_mass_kg / 1e3:.1f}",
            r.optimize_status,
            f"{r.optimize_fuel_kg:.2f}",
            f"{r.optimize_time_s:.2f}",
            str(r.optimize_intervals),
            r.check_status,
            f"{r.check_fuel_kg:.2f}",
            f"{r.check_time_s:.2f}",
            f"{r.fuel_difference_percent:+.3f}",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
