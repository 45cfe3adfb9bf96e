"""Benchmark: wall time of one correction step by phase, off-line solve times, and
the sharpness trade-off. Not a test; writes benchmarks/results/guidance_step.json.

    python benchmarks/guidance_step.py [--repeats 200]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from ascentguide import assemble
from ascentguide.guidance.correction import CorrectionGuidance
from ascentguide.model.dynamics import si_from_normalised
from ascentguide.offline import solve_energy_domain, solve_time_domain
from ascentguide.reporting.files import write_json
from ascentguide.scenario import load_scenario

# From a wrong reference (another case's optimum) the study flies the paper's problem, not
# anchored, with the project's throttle active set and held bound curvature.
STUDIED = {"anchored": False}


def step_phases(scenario, nominal, reference, x0, repeats):
    """Median and p99 per phase of steps at a converged reference (steady state)."""
    g = CorrectionGuidance(nominal, reference, assemble.correction_options(scenario, **STUDIED))
    for _ in range(5):
        g.step(x0)
    samples = {}
    for _ in range(repeats):
        t0 = time.perf_counter()
        st = g.step(x0).status
        wall = time.perf_counter() - t0
        for k, v in {**st.time_s, "wall": wall}.items():
            samples.setdefault(k, []).append(1e3 * v)
    return {
        k: {"median_ms": float(np.median(v)), "p99_ms": float(np.percentile(v, 99))}
        for k, v in samples.items()
    }


def sharpness_tradeoff(scenario, nominal, reference, x0, offline_fuel):
    rows = []
    for a in (100.0, 300.0, 1000.0):
        for a_t in (300.0, 3000.0, 10000.0):
            options = assemble.correction_options(scenario, sharpness=a, throttle_sharpness=a_t, **STUDIED)
            g = CorrectionGuidance(nominal, reference, options)
            for _ in range(30):
                st = g.step(x0).status
            ref = g.plan()
            rows.append(
                {
                    "sharpness": a,
                    "throttle_sharpness": a_t,
                    "fuel_kg": st.fuel_kg,
                    "fuel_gap_percent": 100 * (st.fuel_kg / offline_fuel - 1),
                    "q_max_pa": st.q_max_pa,
                    "q_excess_percent": 100 * (st.q_max_pa / 140e3 - 1),
                    "throttle_min_node": float(ref.throttle[::2].min()),
                    "alpha_min_deg": float(ref.alpha_deg.min()),
                    "hu_norm": st.hu_norm,
                    "defect_norm": st.defect_norm,
                    "message": st.message,
                }
            )
    return rows


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=200)
    default_out = os.path.join(os.path.dirname(__file__), "results", "guidance_step.json")
    parser.add_argument("--out", default=default_out)
    args = parser.parse_args()
    scenario = load_scenario()
    nominal = assemble.problem(scenario)
    t0 = time.perf_counter()
    energy = solve_energy_domain(nominal, scenario.optimizer.intervals)
    energy_wall = time.perf_counter() - t0
    t0 = time.perf_counter()
    timed = solve_time_domain(nominal, scenario.optimizer.intervals, guess=energy.trajectory)
    time_wall = time.perf_counter() - t0
    wrong = assemble.solve_offline(scenario, "case4")
    x0 = si_from_normalised(nominal.vehicle, nominal.x0)
    out = {
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor(),
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
        },
        "offline": {
            "energy_domain_solve_s": energy.solve_time_s,
            "energy_domain_wall_s": energy_wall,
            "energy_domain_iterations": energy.iterations,
            "time_domain_solve_s": timed.solve_time_s,
            "time_domain_wall_s": time_wall,
            "ratio_time_over_energy": timed.solve_time_s / energy.solve_time_s,
        },
        "step_n10": step_phases(scenario, nominal, wrong.trajectory, x0, args.repeats),
        "sharpness_tradeoff": sharpness_tradeoff(scenario, nominal, wrong.trajectory, x0, energy.fuel_kg),
    }
    write_json(args.out, out)
    print(f"wrote {args.out}")
    s = out["step_n10"]
    print("step at N = 10, median ms: " + ", ".join(f"{k} {v['median_ms']:.3f}" for k, v in s.items()))
    print(f"off-line: energy domain {energy.solve_time_s:.2f} s, time domain {timed.solve_time_s:.2f} s")
    for r in out["sharpness_tradeoff"]:
        print(
            f"a={r['sharpness']:6.0f} a_throttle={r['throttle_sharpness']:6.0f}: "
            f"fuel {r['fuel_kg']:.2f} kg ({r['fuel_gap_percent']:+.3f} %), "
            f"q_max {r['q_max_pa']:.0f} Pa ({r['q_excess_percent']:+.3f} %), "
            f"min throttle {r['throttle_min_node']:.4f}, min alpha {r['alpha_min_deg']:.3f} deg, "
            f"|H_u| {r['hu_norm']:.1e}, {r['message']}"
        )


if __name__ == "__main__":
    main()
