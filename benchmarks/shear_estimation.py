"""Study: the density shear without air data, learnt by the estimator or not.

Without air data the estimator learns lift, drag and thrust (a density level is the same to the
dynamics as the three together). The default law weighs a rival estimator that also learns
``p``'s ``density_shear_scale`` and flies it where its innovations are strongly the likelier
(``[guidance] shear_prior_per_km``, ``closedloop._Guided.weigh_the_rival``). Here, on the fault
table's rows without air data, more shears and navigation steps, and Table 2's five cases (perfect
navigation); with ``--noisy`` also cases 1 to 5 in a -1 %/km shear and without one, with the
envelope's navigation errors (seeds 1 and 2) and no air data:

- ``none``: no rival (``shear_prior_per_km = 0``), the law before;
- ``rival``: the default law;
- ``always P``: the shear always estimated, with a prior of P per km
  (``EstimatorOptions.shear_prior_per_km``).

    python benchmarks/shear_estimation.py [--variants none rival always] [--priors 0.01 0.003 0.001]
        [--noisy] [--json FILE]
"""

from __future__ import annotations

import argparse
import dataclasses

from faults_table import ROWS, fly_row

from ascentguide import assemble, register_law
from ascentguide.experiments.campaign import navigation
from ascentguide.experiments.flight import fly_case
from ascentguide.guidance.estimation import AeroEstimator, EstimatorOptions
from ascentguide.laws import LAWS
from ascentguide.reporting.files import output_file, write_json
from ascentguide.scenario import FaultSpec, load_scenario

#: the fault table's rows flown (no air data)
FAULT_ROWS = ("none", "density shear -1 %/km", "altitude bias +50 m from 30 s", "thrust -15 % from 60 s")
SHEAR, STEP = "density_shear", "navigation_bias_step"
#: more rows of the same kind: (label, faults)
MORE_ROWS = [
    *((f"density shear {b:+g} %/km", [dict(kind=SHEAR, per_km=b / 100)]) for b in (-2, -0.5, -0.2, 1, 2)),
    (
        "density shear -1 %/km, thrust -15 % from 60 s",
        [dict(kind=SHEAR, per_km=-0.01), dict(kind="thrust_loss", time_s=60.0, fraction=0.15)],
    ),
    ("altitude bias -50 m from 30 s", [dict(kind=STEP, time_s=30.0, altitude_m=-50.0)]),
    ("altitude bias +100 m from 30 s", [dict(kind=STEP, time_s=30.0, altitude_m=100.0)]),
    ("altitude bias +50 m from 60 s", [dict(kind=STEP, time_s=60.0, altitude_m=50.0)]),
    ("speed bias +2 m/s from 40 s", [dict(kind=STEP, time_s=40.0, velocity_mps=2.0)]),
    (
        "density shear -1 %/km, altitude bias +50 m from 30 s",
        [dict(kind=SHEAR, per_km=-0.01), dict(kind=STEP, time_s=30.0, altitude_m=50.0)],
    ),
]


def shear_law(prior_per_km):
    """Register the default law with the shear always estimated under ``prior_per_km``; its name."""
    name = f"{assemble.DEFAULT}-shear-{prior_per_km:g}"
    default = LAWS[assemble.DEFAULT]

    def build(scenario, model, reference, navigation_std=None, **changes):
        law, _ = default.build(scenario, model, reference, navigation_std, **changes)
        return law, AeroEstimator(model, EstimatorOptions(shear_prior_per_km=prior_per_km), navigation_std)

    description = f"the default law, the density shear always estimated (prior {prior_per_km:g}/km)"
    register_law(name, dataclasses.replace(default, build=build, description=description))
    return name


def variants(base, names, priors):
    """``(label, scenario, law)`` of each variant named."""
    if "none" in names:
        guidance = base.guidance.model_copy(update={"shear_prior_per_km": 0.0})
        yield "none", base.model_copy(update={"guidance": guidance}), assemble.DEFAULT
    if "rival" in names:
        yield "rival", base, assemble.DEFAULT
    for prior in priors if "always" in names else ():
        yield f"always {100 * prior:g} %/km", base, shear_law(prior)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variants", nargs="+", default=["none", "rival", "always"])
    parser.add_argument("--priors", type=float, nargs="*", default=[0.01, 0.003, 0.001])
    parser.add_argument("--noisy", action="store_true", help="also fly noisy navigation without air data")
    parser.add_argument("--json", type=output_file, help="write the rows here")
    args = parser.parse_args(argv)
    base = load_scenario()
    reference = assemble.solve_reference(base).trajectory
    rows = []
    columns = ("variant", "flight", "outcome", "miss at E_f", "q max", "fuel", "model's shear at the end")
    print("| " + " | ".join((*columns, "cycles with a shear")) + " |")
    print("|---|---|---|---|---|---|---|---|")
    for variant, scenario, law in variants(base, args.variants, args.priors):
        for label, flown in _flights(scenario, reference, law, args.noisy):
            r = flown.row
            modelled = [
                c["density_shear_scale"] - 1.0 for c in flown.flight.cycles if "density_shear_scale" in c
            ]
            shear, sheared = modelled[-1], sum(b != 0.0 for b in modelled)
            miss = f"{r['dr_f_m']:+.1f} m, {r['dgamma_f_deg']:+.3f} deg"
            print(
                f"| {variant} | {label} | {r['outcome']} | {miss} | {r['q_max_pa'] / 1e3:.2f} kPa"
                f" | {r['fuel_kg']:.2f} kg | {100 * shear:+.3f} %/km | {sheared} |",
                flush=True,
            )
            keys = ("outcome", "dr_f_m", "dgamma_f_deg", "q_max_pa", "fuel_kg")
            rows.append({"variant": variant, "flight": label, **{k: r[k] for k in keys}, "shear": shear})
            rows[-1]["cycles_with_a_shear"] = sheared
    if args.json:
        write_json(args.json, {"law": assemble.DEFAULT, "rows": rows}, indent=1)


def _flights(scenario, reference, law, noisy):
    """``(label, flight)`` of each row, Table 2's cases and, with ``noisy``, the noisy flights."""
    for label, *row in ROWS:
        if label in FAULT_ROWS:
            yield label, fly_row(scenario, reference, *row, law=law)
    for label, faults in MORE_ROWS:
        yield label, fly_row(scenario, reference, faults, {}, None, law=law)
    for case in scenario.cases:
        yield case.name, fly_case(scenario, case.name, law, reference)
    if not noisy:
        return
    blind = scenario.navigation.model_copy(update={"air_data_q_std": 0.0})
    for faults in ([], [FaultSpec(kind=SHEAR, per_km=-0.01)]):
        flown = scenario.model_copy(update={"navigation": blind, "faults": faults})
        for seed in (1, 2):
            for case in scenario.cases:
                label = f"{case.name}, noise seed {seed}{', shear -1 %/km' if faults else ''}"
                nav = navigation(flown, seed, 0)
                yield label, fly_case(flown, case.name, law, reference, navigation=nav)


if __name__ == "__main__":
    main()
