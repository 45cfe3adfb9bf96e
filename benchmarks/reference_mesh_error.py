"""The reference's own discretisation error on the missions of docs/missions.md.

Run: python benchmarks/reference_mesh_error.py [--first 10] [--draws 40] [--seed 2027] [--fine 360] [--skip 0]

For each mission: the reference the laws fly (the nominal optimum on the
scenario's reference mesh, 120 intervals) and the same problem solved on
FINE intervals warm from it. Their fuel difference is how well the reference
knows its own optimum: two laws that fly it nominally and differ by less
cannot be told apart by fuel.
"""

from __future__ import annotations

import argparse

from ascentguide import assemble
from ascentguide.experiments.missions import draw_missions, mission_scenario
from ascentguide.offline import solve_energy_domain


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--first", type=int, default=10)
    parser.add_argument("--draws", type=int, default=40)
    parser.add_argument("--seed", type=int, default=2027)
    parser.add_argument("--fine", type=int, default=360)
    parser.add_argument("--skip", type=int, default=0, help="start at this mission (resume a run)")
    args = parser.parse_args()
    print(f"| mission | reference kg (mesh) | {args.fine} intervals kg | reference - fine kg |")
    print("|---|---|---|---|")
    for m in draw_missions(args.draws, args.seed)[args.skip : args.first]:
        scenario = mission_scenario(m)
        reference = assemble.solve_reference(scenario)
        fine = solve_energy_domain(assemble.problem(scenario), args.fine, guess=reference.trajectory)
        diff = reference.fuel_kg - fine.fuel_kg if fine.success else float("nan")
        print(
            f"| {m.name} | {reference.fuel_kg:.2f} ({reference.intervals}) | "
            f"{fine.fuel_kg:.2f} ({fine.status}) | {diff:+.2f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
