"""Study: faults and unmodelled plant dynamics injected into case 1, flown with the default law.

Not a test (`tests/test_faults.py` asserts outcomes); prints the table of
`docs/robustness.md` ("The fault table"), one row per fault, and writes it as JSON.

    python benchmarks/faults_table.py [--json results/faults_table.json]

"with air data": a flush air-data system measuring q to 1 % (the default
envelope's), otherwise perfect navigation; "declared": the navigation's specification of an
error the plan's q margin holds. Each row is one flight. A row with a thrust
loss also has the hindsight's best landing from the true state at the loss, the loss known
(weighted miss: sqrt((dh / 100 m)^2 + (dgamma / 0.25 deg)^2)), and the law's against it.
"""

from __future__ import annotations

import argparse

from ascentguide import assemble
from ascentguide.closedloop import Navigation
from ascentguide.experiments.campaign import navigation
from ascentguide.experiments.flight import fly_case
from ascentguide.experiments.hindsight import best_landing_after, landing_passes
from ascentguide.offline.landing import weighted_miss
from ascentguide.reporting.files import output_file, write_json
from ascentguide.scenario import FaultSpec, PlantSpec, load_scenario

AIR = {"air_data_q_std": 0.01}
CAL = {"air_data_q_bias_std": 0.01}  # the air data's declared calibration uncertainty (1 sigma)
BIAS, SPIKE = "navigation_bias_step", "navigation_spike"

#: (label, faults, [plant] changes, navigation: None perfect, a dict of Navigation fields, or "noisy")
ROWS = [
    ("none", [], {}, None),
    ("dropout, 5 cycles from 40 s", [dict(kind="navigation_dropout", time_s=40.0, cycles=5)], {}, None),
    ("spike +3 km at 40 s", [dict(kind=SPIKE, time_s=40.0, altitude_m=3000.0)], {}, None),
    ("stale, 4 cycles from 40 s", [dict(kind="navigation_stale", time_s=40.0, cycles=4)], {}, None),
    ("noise x5 from 40 s", [dict(kind="navigation_noise_step", time_s=40.0, factor=5.0)], {}, "noisy"),
    ("forced solve failure, 3 cycles", [dict(kind="solve_failure", time_s=40.0, cycles=3)], {}, None),
    ("guidance exception, 2 cycles", [dict(kind="guidance_exception", time_s=40.0, cycles=2)], {}, None),
    ("thrust -15 % from 60 s", [dict(kind="thrust_loss", time_s=60.0, fraction=0.15)], {}, None),
    ("thrust -15 % from 80 s", [dict(kind="thrust_loss", time_s=80.0, fraction=0.15)], {}, None),
    ("thrust -15 % from 100 s", [dict(kind="thrust_loss", time_s=100.0, fraction=0.15)], {}, None),
    ("thrust -15 % from 110 s", [dict(kind="thrust_loss", time_s=110.0, fraction=0.15)], {}, None),
    ("density shear -1 %/km", [dict(kind="density_shear", per_km=-0.01)], {}, None),
    ("density shear -1 %/km, air data", [dict(kind="density_shear", per_km=-0.01)], {}, AIR),
    ("density shear +2 %/km, air data", [dict(kind="density_shear", per_km=0.02)], {}, AIR),
    ("density shear -2 %/km, air data", [dict(kind="density_shear", per_km=-0.02)], {}, AIR),
    ("altitude bias +50 m from 30 s", [dict(kind=BIAS, time_s=30.0, altitude_m=50.0)], {}, None),
    ("altitude bias +50 m from the start", [], {}, {"bias": (50.0, 0.0, 0.0, 0.0)}),
    (
        "altitude bias +50 m from the start, 20 m declared",
        [],
        {},
        {"bias": (50.0, 0.0, 0.0, 0.0), "altitude_bias_std_m": 20.0},
    ),
    (
        "altitude bias +100 m from 30 s, air data",
        [dict(kind="navigation_bias_step", time_s=30.0, altitude_m=100.0)],
        {},
        AIR,
    ),
    (
        "altitude bias -100 m from 30 s, air data",
        [dict(kind="navigation_bias_step", time_s=30.0, altitude_m=-100.0)],
        {},
        AIR,
    ),
    ("air-data q bias +3 %", [], {}, {**AIR, "air_data_q_bias": 0.03}),
    ("air-data q bias -3 %", [], {}, {**AIR, "air_data_q_bias": -0.03}),
    ("air-data q bias +3 %, calibration 1 % declared", [], {}, {**AIR, "air_data_q_bias": 0.03, **CAL}),
    ("air-data q bias -3 %, calibration 1 % declared", [], {}, {**AIR, "air_data_q_bias": -0.03, **CAL}),
    ("navigation spike +500 m at 45 s", [dict(kind=SPIKE, time_s=45.0, altitude_m=500.0)], {}, None),
    ("alpha lag 0.5 s, 5 deg/s", [], dict(alpha_time_constant_s=0.5, alpha_rate_limit_deg_s=5.0), None),
    ("severe turbulence (MIL-F-8785C 1e-5)", [], dict(turbulence="severe"), "noisy"),
    ("turbulence sigma_w 5 m/s", [], dict(turbulence_sigma_mps=5.0), "noisy"),
]


def fly_row(base, reference, faults, plant, nav, law=assemble.DEFAULT):
    scenario = base.model_copy(
        update={"faults": [FaultSpec(**f) for f in faults], "plant": PlantSpec(**plant)}
    )
    if nav == "noisy":
        navigation_ = navigation(scenario, 1, 0)  # the envelope's navigation errors, seed 1
    elif nav is not None:
        navigation_ = Navigation(seed=1, **nav)
    else:
        navigation_ = None
    return fly_case(scenario, "case1", law, reference, navigation=navigation_)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=output_file, help="write the rows here")
    args = parser.parse_args(argv)
    base = load_scenario()
    reference = assemble.solve_reference(base).trajectory
    rows = []
    print("| fault | outcome | miss at E_f | q max | fuel | cycles not ok | best landing after the fault |")
    print("|---|---|---|---|---|---|---|")
    for label, faults, plant, nav in ROWS:
        flown = fly_row(base, reference, faults, plant, nav)
        r = flown.row
        statuses = [c.get("status") for c in flown.flight.cycles]
        counts = {s: statuses.count(s) for s in sorted(set(statuses) - {"ok", None})}
        miss = f"{r['dr_f_m']:+.1f} m, {r['dv_f_mps']:+.2f} m/s, {r['dgamma_f_deg']:+.3f} deg"
        if not r["reached_final_energy"]:
            miss = f"not reached: {r['failure']}"
        outcome = r["outcome"] + (f" ({r['outcome_reason']})" if r["outcome"] != "pass" else "")
        line = f"| {label} | {outcome} | {miss} | {r['q_max_pa'] / 1e3:.2f} kPa | {r['fuel_kg']:.1f} kg |"
        best = _best_after_thrust_loss(base, flown, faults)
        print(f"{line} {', '.join(f'{k} {v}' for k, v in counts.items()) or '-'} | {best[0]} |", flush=True)
        keys = ("outcome", "outcome_reason", "dr_f_m", "dv_f_mps", "dgamma_f_deg", "q_max_pa", "fuel_kg")
        rows.append({"fault": label, **{k: r[k] for k in keys}, "statuses": counts, "best_landing": best[1]})
    if args.json:
        write_json(args.json, {"case": "case1", "law": assemble.DEFAULT, "rows": rows}, indent=1)


def _best_after_thrust_loss(base, flown, faults):
    """``(cell, record)``: the hindsight's best landing from the true state at a thrust loss, the
    loss known (:func:`ascentguide.experiments.hindsight.best_landing_after`), and the law's weighted
    miss over it; ``("-", None)`` for a row without a thrust loss."""
    loss = next((f for f in faults if f["kind"] == "thrust_loss"), None)
    if loss is None:
        return "-", None
    p = assemble.problem(base, "case1").dispersion.copy()
    p[3] *= 1 - loss["fraction"]
    best = best_landing_after(base, "case1", flown.record, loss["time_s"], p)
    r = flown.row
    law = weighted_miss(r["dr_f_m"], r["dgamma_f_deg"])
    peak = max(flown.record["altitude_m"]) - base.target.altitude_m
    found = {k: v for k, v in vars(best).items() if k != "trajectory"}
    record = {**found, "law_weighted_miss": law, "peak_above_target_m": peak}
    if landing_passes(base, best):
        return f"target reachable; the law's weighted miss {law:.2f}", record
    ratio = law / best.weighted_miss
    cell = (
        f"{best.altitude_miss_m:+.1f} m, {best.flight_path_miss_deg:+.3f} deg "
        f"(weighted {best.weighted_miss:.2f}); "
        f"the law's {law:.2f}, {ratio:.2f} x; peak {peak:+.0f} m above the target"
    )
    return cell, record


if __name__ == "__main__":
    main()
