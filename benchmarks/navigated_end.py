"""Study: a navigation bias at the end of the ascent, judged at the true E_f and at the navigated one.

The plant ends a flight at the true E_f and the requirements are judged there. A vehicle's
computer ends its ascent where its navigated energy reaches E_f. With a bias in the navigated
speed or altitude the two differ, and the flight path goes on changing between them. Case 1,
the default law, perfect navigation but for a bias step from 40 s (no air data): the true
state's miss at the true E_f, and at the first sample of the flight whose navigated energy (the
true state plus the bias) reaches E_f, where it is before the plant's end; and the flight flown
again with ``[requirements] judged_at = "navigated"``, which ends it there.

    python benchmarks/navigated_end.py [--json FILE]
"""

from __future__ import annotations

import argparse

import numpy as np
from faults_table import fly_row

from ascentguide import assemble
from ascentguide.model.dynamics import energy_of_si
from ascentguide.reporting.files import output_file, write_json
from ascentguide.scenario import load_scenario

#: the bias steps flown: (altitude m, speed m/s)
STEPS = ((0.0, 0.5), (0.0, 2.0), (0.0, -2.0), (50.0, 0.0), (-50.0, 0.0))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=output_file, help="write the rows here")
    args = parser.parse_args(argv)
    base = load_scenario()
    reference = assemble.solve_reference(base).trajectory
    model = assemble.problem(base)
    target = np.array([model.target_altitude_m, model.target_flight_path_deg])
    rows = []
    navigated_end = base.model_copy(
        update={"requirements": base.requirements.model_copy(update={"judged_at": "navigated"})}
    )
    print(
        "| bias from 40 s | outcome | miss at the true E_f | miss at the navigated E_f | time between "
        "| ended at the navigated E_f: outcome, miss |"
    )
    print("|---|---|---|---|---|---|")
    for altitude_m, speed_mps in STEPS:
        fault = dict(kind="navigation_bias_step", time_s=40.0, altitude_m=altitude_m, velocity_mps=speed_mps)
        flown = fly_row(base, reference, [fault], {}, None)
        t, x = flown.flight.t_s, flown.flight.x_si
        navigated = energy_of_si(x[:, 0] + altitude_m, x[:, 1] + speed_mps)
        k = min(int(np.searchsorted(navigated, model.ef)), len(t) - 1)  # energy rises at the end
        true_miss = np.array([x[-1, 0], np.degrees(x[-1, 2])]) - target
        nav_miss = np.array([x[k, 0], np.degrees(x[k, 2])]) - target
        cells = [f"{a:+.1f} m, {b:+.3f} deg" for a, b in (true_miss, nav_miss)]
        beyond = navigated[-1] < model.ef  # the navigated E_f comes after the plant's end
        if beyond:
            cells[1], nav_miss = "after the true E_f: not flown", np.full(2, np.nan)
        bias = f"{altitude_m:+g} m, {speed_mps:+g} m/s"
        between = "-" if beyond else f"{t[-1] - t[k]:.2f} s"
        ended = fly_row(navigated_end, reference, [fault], {}, None).row
        there = (
            f"{ended['outcome']}, {ended['dr_f_m']:+.1f} m, {ended['dv_f_mps']:+.2f} m/s, "
            f"{ended['dgamma_f_deg']:+.3f} deg"
        )
        print(f"| {bias} | {flown.outcome} | {cells[0]} | {cells[1]} | {between} | {there} |", flush=True)
        rows.append(
            {
                "altitude_bias_m": altitude_m,
                "speed_bias_mps": speed_mps,
                "outcome": flown.outcome,
                "true_end_miss": true_miss.tolist(),
                "navigated_end_miss": nav_miss.tolist(),
                "time_between_s": None if beyond else float(t[-1] - t[k]),
                "ended_at_navigated": {
                    k: ended[k] for k in ("outcome", "dr_f_m", "dv_f_mps", "dgamma_f_deg")
                },
            }
        )
    if args.json:
        write_json(args.json, {"case": "case1", "law": assemble.DEFAULT, "rows": rows}, indent=1)


if __name__ == "__main__":
    main()
