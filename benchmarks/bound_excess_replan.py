"""Study: the high-lift corner, and a re-plan when the plan leaves its alpha bound.

In the default envelope's rare misses of the high-lift corner (CL high, CD low) the law's plan
takes alpha below its lower bound by degrees near the end (the smoothed bound's softplus is a
finite penalty), and plans a pull-up at E_f to land; the flown command is clipped at the bound,
so the plan cannot be flown (seed 7007 run 205, `docs/montecarlo.md`). The re-plan's trigger is
the TPBVP's violation (defects and boundary errors), which does not see that excess. The variant
``excess`` also counts the cycles whose plan is more than ``--excess-deg`` below alpha's lower
bound, and re-plans (IPOPT, which holds the bounds) after ``--cycles`` of them in a row; it
replaces the law's private ``_replan_due``, the trigger's only hook.

Draws of the default envelope restricted to its corner (CL +9 to +12 %, CD -12 to -9 %), a seed
of their own, each flown by the default law and by the variant:

    python benchmarks/bound_excess_replan.py [--runs 40] [--seed 8101] [--json FILE]

Measured (2026-12-24, the defaults): 40 of 40 pass both ways; the trigger re-planned 3 of them,
which then landed within 2.6 m and 0.014 deg of the default's. Seed 7007 run 205 itself is not
saved by it: its plan goes 1 to 4 deg below the bound in its last 30 s, the three re-plans are
tried (at 32.7 to 32.9 km), and IPOPT (30 iterations, warm from the first reference) converges in
none of them.
"""

from __future__ import annotations

import argparse

import numpy as np

from ascentguide import assemble
from ascentguide.experiments import campaign
from ascentguide.experiments.sampling import draw
from ascentguide.guidance.correction import CorrectionGuidance
from ascentguide.reporting.files import output_file, write_json
from ascentguide.scenario import load_scenario


def _excess_trigger(excess_deg, cycles):
    """``CorrectionGuidance._replan_due`` that also counts the plan's alpha below its lower bound."""
    due = CorrectionGuidance._replan_due

    def replan_due(self, violation, x_si):
        alpha = self.plan().control[:, 0]
        below = np.degrees(self.problem.u_lower[0] - alpha.min())
        self._below = getattr(self, "_below", 0) + 1 if below > excess_deg else 0
        return due(self, violation, x_si) or (
            self._below >= cycles and self.replans < self.options.max_replans
        )

    return replan_due


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=40)
    parser.add_argument("--seed", type=int, default=8101)
    parser.add_argument("--excess-deg", type=float, default=1.0)
    parser.add_argument("--cycles", type=int, default=5)
    parser.add_argument("--json", type=output_file, help="write the rows here")
    args = parser.parse_args(argv)
    base = load_scenario()
    corner = {
        **base.dispersions.model_dump(),
        "cl_bias": {"distribution": "uniform", "low": 0.09, "high": 0.12},
        "cd_bias": {"distribution": "uniform", "low": -0.12, "high": -0.09},
    }
    scenario = base.model_copy(update={"dispersions": type(base.dispersions).model_validate(corner)})
    law = assemble.DEFAULT
    reference = assemble.law_references(scenario, (law,))[law]
    draws = draw(scenario.dispersions, args.runs, args.seed, "random")
    rows, original = [], CorrectionGuidance._replan_due
    print("| run | CL | CD | default law | with the excess trigger |")
    print("|---|---|---|---|---|")
    for run, parameters in enumerate(draws):
        cells = []
        for variant in ("default", "excess"):
            CorrectionGuidance._replan_due = (
                original if variant == "default" else _excess_trigger(args.excess_deg, args.cycles)
            )
            try:
                flown = campaign.fly_drawn(scenario, run, parameters, law, args.seed, reference)
            finally:
                CorrectionGuidance._replan_due = original
            r = flown.row
            replans = sum("re-planned" in c.get("message", "") for c in flown.flight.cycles)
            miss = f"{r['dr_f_m']:+.1f} m, {r['dv_f_mps']:+.3f} m/s, {r['dgamma_f_deg']:+.3f} deg"
            cells.append(f"{r['outcome']}, {miss}" + (f", {replans} re-plan(s)" if replans else ""))
            rows.append(
                {
                    "run": run,
                    "variant": variant,
                    **{k: r[k] for k in ("outcome", "dr_f_m", "dv_f_mps", "dgamma_f_deg", "fuel_kg")},
                    "replans": replans,
                }
            )
        cl, cd = parameters["cl_bias"], parameters["cd_bias"]
        print(f"| {run} | {cl:+.3f} | {cd:+.3f} | {cells[0]} | {cells[1]} |", flush=True)
    for variant in ("default", "excess"):
        mine = [r for r in rows if r["variant"] == variant]
        passed = sum(r["outcome"] == "pass" for r in mine)
        worst = max(abs(r["dgamma_f_deg"]) for r in mine)
        print(f"{variant}: {passed} of {len(mine)} pass; max |dgamma| {worst:.3f} deg")
    if args.json:
        write_json(args.json, rows, indent=1)


if __name__ == "__main__":
    main()
