"""Study: re-fly chosen runs of a campaign with the end game tried within other windows.

Not a test. Each run is flown with its own draw and navigation noise (as
``montecarlo replay`` does) under the campaign's scenario, with
``end_game_time_to_go_s`` set to each window; the default law. Prints one
line per run and window and writes benchmarks/results/end_game_window.json.

    python benchmarks/end_game_window.py CAMPAIGN_DIR 166,191 [--windows 10,20,30]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from ascentguide import assemble
from ascentguide.experiments.campaign import final_energy, fly_drawn, fly_record
from ascentguide.experiments.sampling import draw
from ascentguide.reporting.files import write_json
from ascentguide.scenario import Scenario


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("campaign", type=Path)
    parser.add_argument("runs", help="comma-separated run numbers")
    parser.add_argument("--windows", default="10,20,30", help="end-game windows, s")
    args = parser.parse_args()
    identity = json.loads((args.campaign / "campaign.json").read_text())
    scenario = Scenario.model_validate(identity["scenario"])
    draws = draw(scenario.dispersions, identity["runs"], identity["seed"], identity["sampler"])
    law = assemble.DEFAULT
    reference = assemble.law_references(scenario, (law,))[law]
    rows = []
    for window in (float(w) for w in args.windows.split(",")):
        options = dataclasses.replace(assemble.flight_options(scenario, law), end_game_time_to_go_s=window)
        for run in (int(r) for r in args.runs.split(",")):
            flown = fly_drawn(scenario, run, draws[run], law, identity["seed"], reference, options)
            record = {"window_s": window, **fly_record(run, law, draws[run], flown, final_energy(scenario))}
            rows.append(record)
            errors = f"{record['dr_f_m']:9.1f} m  {record['dgamma_f_deg']:7.3f} deg"
            q = f"{record['q_max_pa'] / 1e3:7.2f} kPa"
            print(f"window {window:4.1f} s  run {run:5d}  {record['outcome']:13s}  {errors}  {q}", flush=True)
    out = Path(__file__).parent / "results" / "end_game_window.json"
    write_json(out, {"campaign": str(args.campaign), "rows": rows})


if __name__ == "__main__":
    main()
