"""Study: Table 2 under rounding, every case and law flown at eight plant tolerances.

Not a test; prints the table of `docs/closed_loop.md` ("Table 2 under rounding") and writes it
as JSON. A plant tolerance of 0.8e-10 to 1.3e-10 instead of 1e-10 moves the truth by about
1e-10 relative, what another CPU, another CasADi or a reference solved on another NLP graph
does; the laws' discrete decisions (a step rejected, the freeze, the end game's start) can
grow it. Each (case, law): its outcomes over the eight flights and the spread of its fuel.

    python benchmarks/table2_rounding.py [--json results/table2_rounding.json]

About 80 flights: 2 to 3 minutes.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections import Counter

from ascentguide import assemble
from ascentguide.experiments.flight import fly_case
from ascentguide.model.plant import RTOL
from ascentguide.reporting.files import output_file, write_json
from ascentguide.scenario import load_scenario

#: the plant's relative tolerances flown, as multiples of the default (1 is Table 2's flight)
FACTORS = (1.0, 0.8, 0.9, 0.95, 1.05, 1.1, 1.2, 1.3)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=output_file, help="write the rows here")
    args = parser.parse_args()
    scenario = load_scenario()
    laws = assemble.TABLE2_LAWS
    references = assemble.law_references(scenario, laws, assemble.solve_reference(scenario))
    rows = []
    print("| case | law | outcomes (8 tolerances) | fuel kg, min to max | worst dr_f, dgamma_f |")
    print("|---|---|---|---|---|")
    for case in (c.name for c in scenario.cases):
        for law in laws:
            options = assemble.flight_options(scenario, law)
            flights = [
                fly_case(
                    scenario,
                    case,
                    law,
                    references[law],
                    flight_options=dataclasses.replace(options, plant_rtol=factor * RTOL),
                ).row
                for factor in FACTORS
            ]
            outcomes = dict(Counter(r["outcome"] for r in flights))
            fuel = [r["fuel_kg"] for r in flights]
            row = {
                "case": case,
                "law": law,
                "outcomes": outcomes,
                "fuel_kg": fuel,
                "dr_f_m": [r["dr_f_m"] for r in flights],
                "dgamma_f_deg": [r["dgamma_f_deg"] for r in flights],
            }
            rows.append(row)
            worst_dr = max(abs(v) for v in row["dr_f_m"])
            worst_dg = max(abs(v) for v in row["dgamma_f_deg"])
            said = ", ".join(f"{k} {v}" for k, v in sorted(outcomes.items()))
            print(
                f"| {case} | `{law}` | {said} | {min(fuel):.2f} to {max(fuel):.2f} | "
                f"{worst_dr:.1f} m, {worst_dg:.3f} deg |"
            )
    if args.json:
        write_json(args.json, {"factors": FACTORS, "rows": rows}, indent=1)


if __name__ == "__main__":
    main()
