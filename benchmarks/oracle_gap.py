"""Study: the correction guidance given the truth model (an oracle), on the default cases.

Not a test. It separates the two parts of the paper's law's gap: what the model
error costs (Table 2's correction row minus this) and what the N = 10 plan with its
smoothing costs (this). Writes benchmarks/results/oracle_gap.json.

    python benchmarks/oracle_gap.py [--nodes N] [--scheme simpson|hermite-simpson] [--cases case1 case4]
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from ascentguide.reporting.files import write_json
from ascentguide.scenario import load_scenario


def fly_oracle(job):
    from ascentguide import assemble
    from ascentguide.closedloop import fly

    case, changes = job
    scenario = load_scenario()
    truth = assemble.problem(scenario, case)
    nominal = assemble.solve_offline(scenario)
    hindsight = assemble.solve_offline(scenario, case, nominal=nominal).fuel_kg
    reference = assemble.solve_reference(scenario, nominal).trajectory
    law, _ = assemble.make_law("correction", scenario, truth, reference, **changes)  # it knows the truth
    flight = fly(truth, truth, law, reference.control_at_energy, assemble.flight_options(scenario))
    return {
        "case": case,
        **flight.terminal_errors(truth),
        "fuel_kg": flight.fuel_kg,
        "hindsight_fuel_kg": hindsight,
        "gap_percent": 100 * (flight.fuel_kg / hindsight - 1),
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nodes", type=int, default=10)
    parser.add_argument("--scheme", default="simpson", choices=("simpson", "hermite-simpson"))
    parser.add_argument("--cases", nargs="*", default=[c.name for c in load_scenario().cases])
    args = parser.parse_args()
    changes = {"nodes": args.nodes, "scheme": args.scheme}
    with ProcessPoolExecutor(2) as pool:
        rows = list(pool.map(fly_oracle, [(c, changes) for c in args.cases]))
    out = Path(__file__).parent / "results" / "oracle_gap.json"
    write_json(out, {"options": changes, "rows": rows})
    for r in rows:
        print(
            f"{r['case']}: {r['dr_f_m']:+.2f} m, {r['dgamma_f_deg']:+.4f} deg, "
            f"{r['fuel_kg']:.2f} kg, gap {r['gap_percent']:+.3f} %"
        )
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
