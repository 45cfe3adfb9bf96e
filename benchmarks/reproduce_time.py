"""Benchmark: wall time of `ascentguide reproduce` on the default scenario, from an empty cache.

Not a test; writes benchmarks/results/reproduce.json.

    python benchmarks/reproduce_time.py
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from ascentguide.experiments.bench import machine
from ascentguide.experiments.table2 import reproduce
from ascentguide.reporting.files import write_json
from ascentguide.scenario import load_scenario


def main():
    with tempfile.TemporaryDirectory() as out:
        result = reproduce(load_scenario(), out, show_progress=False)
        cached = reproduce(load_scenario(), out, show_progress=False)
    figures = {
        "machine": machine(),
        "reproduce_wall_time_s": result["wall_time_s"],
        "reproduce_from_cache_wall_time_s": cached["wall_time_s"],
        "flights": len(result["rows"]),
        "plant_s": sum(r["wall_time_s"]["plant"] for r in result["rows"]),
        "guidance_s": sum(r["wall_time_s"]["guidance"] for r in result["rows"]),
        "prediction_s": sum(r["wall_time_s"]["prediction"] for r in result["rows"]),
        "recording_s": sum(r["wall_time_s"]["recording"] for r in result["rows"]),
    }
    path = Path(__file__).parent / "results" / "reproduce.json"
    write_json(path, figures)
    print(
        f"reproduce: {figures['reproduce_wall_time_s']:.1f} s ({figures['flights']} flights), "
        f"from the cache {figures['reproduce_from_cache_wall_time_s']:.1f} s; wrote {path}"
    )


if __name__ == "__main__":
    main()
