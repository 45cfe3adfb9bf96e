"""Study: the correction guidance given the truth model (an oracle), on the default cases.

Not a test. It separates the two parts of the paper's law's gap: what the model
error costs (Table 2's correction row minus this) and what the N = 10 plan with its
smoothing costs (this). Writes benchmarks/results/oracle_gap.json.

    python benchmarks/oracle_gap.py
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from ascentguide.report import write_json
from ascentguide.scenario import load_scenario


def fly_oracle(case):
    from ascentguide.cli import solve_offline
    from ascentguide.closedloop import fly
    from ascentguide.guidance.correction import CorrectionGuidance

    scenario = load_scenario()
    truth = scenario.problem(case)
    nominal = solve_offline(scenario)
    hindsight = solve_offline(scenario, case, nominal=nominal).fuel_kg
    reference = nominal.trajectory
    law = CorrectionGuidance(truth, reference, scenario.guidance.options())  # the guidance knows the truth
    flight = fly(truth, truth, law, reference.control_at_energy, scenario.guidance.flight_options())
    return {
        "case": case,
        **flight.terminal_errors(truth),
        "fuel_kg": flight.fuel_kg,
        "hindsight_fuel_kg": hindsight,
        "gap_percent": 100 * (flight.fuel_kg / hindsight - 1),
    }


def main():
    cases = [c.name for c in load_scenario().cases]
    with ProcessPoolExecutor(2) as pool:
        rows = list(pool.map(fly_oracle, cases))
    out = Path(__file__).parent / "results" / "oracle_gap.json"
    write_json(out, {"rows": rows})
    for r in rows:
        print(
            f"{r['case']}: {r['dr_f_m']:+.2f} m, {r['dgamma_f_deg']:+.4f} deg, "
            f"{r['fuel_kg']:.2f} kg, gap {r['gap_percent']:+.3f} %"
        )
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
