"""The paper's cases flown with lagged actuators in the truth plant (docs/closed_loop.md).

Run: python benchmarks/actuator_lags.py [--cases case1,case4]

Each row: the scenario's [plant] lags, a case, a law, its outcome, terminal
errors, fuel and q_max, with perfect navigation.
"""

from __future__ import annotations

import argparse

import ascentguide as ag
from ascentguide import assemble
from ascentguide.scenario import default_scenario_text

#: (alpha lag s, alpha rate limit deg/s, throttle lag s); (0, 0, 0) is the paper's ideal plant
LAGS = ((0.0, 0.0, 0.0), (0.1, 10.0, 0.3), (0.3, 5.0, 0.5))


def lagged(alpha_s, rate_deg_s, throttle_s):
    text = default_scenario_text()
    for key, value in (
        ("alpha_time_constant_s", alpha_s),
        ("alpha_rate_limit_deg_s", rate_deg_s),
        ("throttle_time_constant_s", throttle_s),
    ):
        text = text.replace(f"{key} = 0.0", f"{key} = {value}")
    return ag.parse_scenario(text, f"lags {alpha_s} s, {rate_deg_s} deg/s, {throttle_s} s")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default="case1,case4")
    args = parser.parse_args()
    reference = None
    for lags in LAGS:
        scenario = lagged(*lags)
        reference = reference or ag.solve_reference(scenario).trajectory  # the lags are the truth's only
        for case in args.cases.split(","):
            for law in (assemble.DEFAULT, "tracking"):
                f = ag.fly_case(scenario, case, law, reference)
                e, q_kpa = f.terminal_errors, f.row["q_max_pa"] / 1e3
                print(
                    f"{lags} {case} {law}: {f.outcome}, {e['dr_f_m']:+.2f} m, {e['dv_f_mps']:+.3f} m/s, "
                    f"{e['dgamma_f_deg']:+.3f} deg, {f.fuel_kg:.2f} kg, q_max {q_kpa:.2f} kPa",
                    flush=True,
                )


if __name__ == "__main__":
    main()
