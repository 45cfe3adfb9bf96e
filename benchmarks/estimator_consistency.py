"""Study: is the estimator's joint filter of the states consistent with its process noise?

With white navigation noise the aerodynamic estimator filters the altitude, speed and flight path
with its factors (``[guidance] estimator_acceleration_mps2``, the acceleration its model misses a
cycle). A filter whose covariance is the truth's has normalised innovations r' S^-1 r distributed
as chi-square with their dimension's degrees of freedom (2: speed and flight path, the
estimator's ``normalised_innovation``): mean 2, median 1.39, 95th percentile 5.99. Too little
process noise and they are larger (the filter trusts a model the gusts and lags make wrong); too
much, smaller. Here, for each acceleration, the envelope's first runs of a seed with the default
law, every update's normalised innovation, and the flights' outcomes.

    python benchmarks/estimator_consistency.py [--scenario FILE] [--seed S] [--runs N]
        [--accelerations 0.05 0.2 0.5 1] [--json FILE]
"""

from __future__ import annotations

import argparse
import collections

import numpy as np
from scipy.stats import chi2

from ascentguide import assemble
from ascentguide.experiments.campaign import fly_drawn
from ascentguide.experiments.sampling import draw
from ascentguide.guidance.estimation import AeroEstimator
from ascentguide.reporting.files import output_file, write_json
from ascentguide.scenario import load_scenario


def _recording(store):
    """Wrap :meth:`AeroEstimator.update` to append each update's normalised innovation to ``store``."""
    update = AeroEstimator.update

    def recorded(self, *args, **kwargs):
        p = update(self, *args, **kwargs)
        store.append(self.normalised_innovation)
        return p

    AeroEstimator.update = recorded


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", help="scenario TOML (default: the paper's, its default envelope)")
    parser.add_argument("--seed", type=int, default=6109)
    parser.add_argument("--runs", type=int, default=24)
    parser.add_argument("--accelerations", type=float, nargs="+", default=[0.05, 0.2, 0.5, 1.0])
    parser.add_argument("--json", type=output_file, help="write the rows here")
    args = parser.parse_args(argv)
    base = load_scenario(args.scenario)
    reference = assemble.law_references(base, (assemble.DEFAULT,))[assemble.DEFAULT]
    draws = draw(base.dispersions, args.runs, args.seed)
    store = []
    _recording(store)
    rows = []
    print(f"chi-square(2): mean 2, median {chi2.median(2):.2f}, 95th percentile {chi2.ppf(0.95, 2):.2f}")
    print("| acceleration | updates | mean | median | 95th percentile | outcomes |")
    print("|---|---|---|---|---|---|")
    for acceleration in args.accelerations:
        guidance = base.guidance.model_copy(update={"estimator_acceleration_mps2": acceleration})
        scenario = base.model_copy(update={"guidance": guidance})
        store.clear()
        outcomes = collections.Counter(
            fly_drawn(scenario, k, draws[k], assemble.DEFAULT, args.seed, reference).outcome
            for k in range(args.runs)
        )
        nis = np.array(store)
        row = {
            "acceleration_mps2": acceleration,
            "updates": len(nis),
            "mean": float(nis.mean()),
            "median": float(np.median(nis)),
            "p95": float(np.quantile(nis, 0.95)),
            "outcomes": dict(outcomes),
        }
        rows.append(row)
        counts = ", ".join(f"{k} {v}" for k, v in sorted(outcomes.items()))
        print(
            f"| {acceleration:g} m/s^2 | {row['updates']} | {row['mean']:.2f} | {row['median']:.2f}"
            f" | {row['p95']:.2f} | {counts} |",
            flush=True,
        )
    if args.json:
        write_json(args.json, {"scenario": args.scenario, "seed": args.seed, "runs": args.runs, "rows": rows})


if __name__ == "__main__":
    main()
