"""Study: each fault of `docs/robustness.md`'s table injected into case 1, flown with the default law.

Not a test (`tests/test_faults.py` asserts the outcomes); prints one table row per fault.

    python benchmarks/faults_table.py
"""

from __future__ import annotations

from ascentguide import assemble
from ascentguide.experiments.campaign import navigation
from ascentguide.experiments.flight import fly_case
from ascentguide.scenario import FaultSpec, load_scenario

CASES = [
    ("none", {}, 0, False),
    ("dropout 5 cycles @40 s", dict(kind="navigation_dropout", time_s=40.0, cycles=5), 0, False),
    ("spike +3 km @40 s", dict(kind="navigation_spike", time_s=40.0, altitude_m=3000.0), 0, False),
    ("stale 4 cycles @40 s", dict(kind="navigation_stale", time_s=40.0, cycles=4), 0, False),
    ("noise x5 @40 s (noisy nav)", dict(kind="navigation_noise_step", time_s=40.0, factor=5.0), 0, True),
    ("bias +100 m @40 s", dict(kind="navigation_bias_step", time_s=40.0, altitude_m=100.0), 0, False),
    ("solve failure 3 cycles", dict(kind="solve_failure", time_s=40.0, cycles=3), 0, False),
    ("line-search failure 8 cycles, K=5", dict(kind="line_search_failure", time_s=40.0, cycles=8), 5, False),
    ("guidance exception 2 cycles", dict(kind="guidance_exception", time_s=40.0, cycles=2), 0, False),
    ("thrust loss 15 % @60 s", dict(kind="thrust_loss", time_s=60.0, fraction=0.15), 0, False),
    ("density shear -2 %/km", dict(kind="density_shear", per_km=-0.02), 0, False),
]


def main():
    base = load_scenario()
    reference = assemble.solve_reference(base).trajectory
    for label, fault, k, noisy in CASES:
        guidance = base.guidance.model_copy(update={"fallback_after_cycles": k})
        scenario = base.model_copy(
            update={"faults": [FaultSpec(**fault)] if fault else [], "guidance": guidance}
        )
        flown = fly_case(
            scenario,
            "case1",
            assemble.DEFAULT,
            reference,
            navigation=navigation(scenario, 1, 0) if noisy else None,
        )
        statuses = [c.get("status") for c in flown.flight.cycles]
        counts = {s: statuses.count(s) for s in set(statuses) if s != "ok"}
        r = flown.row
        errors = f"{r['dr_f_m']:.1f} m, {r['dv_f_mps']:+.3f} m/s, {r['dgamma_f_deg']:+.3f} deg"
        print(f"{label} | {r['outcome']} | {errors} | {counts} | {r.get('outcome_reason', '')}", flush=True)


if __name__ == "__main__":
    main()
