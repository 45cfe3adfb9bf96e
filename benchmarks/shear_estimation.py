"""Study: the density shear as a fourth factor of the estimator, on flights without air data.

Not the default law. Without air data the default law's estimator learns lift, drag and
thrust (a density level is the same to the dynamics as the three together), not how the
density changes with altitude, and a -1 %/km shear misses by about 900 m (`docs/robustness.md`).
Here the estimator also learns ``p``'s ``density_shear_scale``
(``EstimatorOptions.shear_prior_per_km``) with a prior of each ``--priors`` (0: the default
law's estimator), on the fault table's rows without air data and on Table 2's five cases (perfect
navigation), each flight with the default law otherwise.

    python benchmarks/shear_estimation.py [--priors 0 0.01 0.003 0.001] [--json FILE]
"""

from __future__ import annotations

import argparse
import dataclasses
import json

from faults_table import ROWS, fly_row

from ascentguide import assemble, register_law
from ascentguide.experiments.flight import fly_case
from ascentguide.guidance.estimation import AeroEstimator, EstimatorOptions
from ascentguide.laws import LAWS
from ascentguide.scenario import load_scenario

#: the fault table's rows flown (no air data)
FAULT_ROWS = ("none", "density shear -1 %/km", "altitude bias +50 m from 30 s", "thrust -15 % from 60 s")


def shear_law(prior_per_km):
    """Register the default law with the shear estimated under ``prior_per_km``; its name."""
    name = f"{assemble.DEFAULT}-shear-{prior_per_km:g}"
    default = LAWS[assemble.DEFAULT]

    def build(scenario, model, reference, navigation_std=None, **changes):
        law, _ = default.build(scenario, model, reference, navigation_std, **changes)
        return law, AeroEstimator(model, EstimatorOptions(shear_prior_per_km=prior_per_km), navigation_std)

    description = f"the default law, the density shear estimated (prior {prior_per_km:g}/km)"
    register_law(name, dataclasses.replace(default, build=build, description=description))
    return name


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--priors", type=float, nargs="+", default=[0.0, 0.01, 0.003, 0.001])
    parser.add_argument("--json", help="write the rows here")
    args = parser.parse_args(argv)
    base = load_scenario()
    reference = assemble.solve_reference(base).trajectory
    rows = []
    print("| shear prior | flight | outcome | miss at E_f | q max | fuel | the model's shear at the end |")
    print("|---|---|---|---|---|---|---|")
    for prior in args.priors:
        law = shear_law(prior) if prior > 0 else assemble.DEFAULT
        for label, flown in _flights(base, reference, law):
            r = flown.row
            shear = flown.flight.cycles[-1].get("density_shear_scale", 1.0) - 1.0
            miss = f"{r['dr_f_m']:+.1f} m, {r['dgamma_f_deg']:+.3f} deg"
            print(
                f"| {prior:g}/km | {label} | {r['outcome']} | {miss} | {r['q_max_pa'] / 1e3:.2f} kPa"
                f" | {r['fuel_kg']:.2f} kg | {100 * shear:+.3f} %/km |",
                flush=True,
            )
            keys = ("outcome", "dr_f_m", "dgamma_f_deg", "q_max_pa", "fuel_kg")
            rows.append({"prior_per_km": prior, "flight": label, **{k: r[k] for k in keys}, "shear": shear})
    if args.json:
        with open(args.json, "w", encoding="utf-8") as handle:
            json.dump({"law": assemble.DEFAULT, "rows": rows}, handle, indent=1)


def _flights(base, reference, law):
    """``(label, flight)`` of each of :data:`FAULT_ROWS` and Table 2's cases, flown with ``law``."""
    for label, *row in ROWS:
        if label in FAULT_ROWS:
            yield label, fly_row(base, reference, *row, law=law)
    for case in base.cases:
        yield case.name, fly_case(base, case.name, law, reference)


if __name__ == "__main__":
    main()
