"""The estimator's noise floor as a study: the fresh m02 miss of docs/missions.md and Table 2's cases 1 and 4.

Run: python benchmarks/estimator_floor.py [--floor 1e-3 1e-6]

Flies, with perfect navigation, the CL +10 %/CD -10 % case of m02 of ten
fresh family draws (seed 2027) and the paper's cases 1 and 4 with the
default law, its estimator's ``floor_std`` (m/s, rad) replaced. The
library's default is (1e-4, 1e-7); docs/missions.md has what this printed.
"""

from __future__ import annotations

import argparse
import dataclasses

from ascentguide import assemble
from ascentguide.experiments.flight import fly_case
from ascentguide.experiments.missions import draw_missions, mission_scenario
from ascentguide.guidance import estimation
from ascentguide.scenario import load_scenario


def with_floor(floor):
    """Every estimator built from now on gets this ``floor_std`` (a study's change, not the product's)."""
    build = estimation.AeroEstimator.__init__

    def init(self, problem, options=None, navigation_std=None):
        options = dataclasses.replace(options or estimation.EstimatorOptions(), floor_std=tuple(floor))
        build(self, problem, options, navigation_std)

    estimation.AeroEstimator.__init__ = init


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--floor", type=float, nargs=2, default=(1e-3, 1e-6), metavar=("MPS", "RAD"))
    args = parser.parse_args()
    with_floor(args.floor)
    fresh = mission_scenario(draw_missions(10, 2027)[2])
    paper = load_scenario()
    for scenario, case in ((fresh, "cl+10_cd-10"), (paper, "case1"), (paper, "case4")):
        reference = assemble.solve_reference(scenario).trajectory
        f = fly_case(scenario, case, assemble.DEFAULT, reference)
        errors = ", ".join(f"{k} {v:+.3f}" for k, v in f.terminal_errors.items())
        print(
            f"floor {tuple(args.floor)} {scenario.source} {case}: {f.outcome}, {errors}, {f.fuel_kg:.2f} kg"
        )


if __name__ == "__main__":
    main()
