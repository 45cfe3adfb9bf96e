"""Benchmark: instructions per flight, a figure that does not depend on the machine's speed.

Runs Valgrind's callgrind on one process that builds everything and flies case 1 (or, with
``--draw K``, run K of the envelope draws ``ascentguide bench`` flies) with the default law
``--flights`` times, and on one that builds everything and flies it once less;
the difference of their instruction counts is one warm flight. This machine has no hardware
counters (``perf stat`` reports them unsupported), so callgrind counts instead: about 60
times slower than native, a few minutes each.

    python benchmarks/instructions.py [--draw K] [--json results/instructions.json]
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from ascentguide.reporting.files import output_file, write_json

FLY = """
import sys
from ascentguide import assemble
from ascentguide.experiments.bench import THROUGHPUT_SEED
from ascentguide.experiments.campaign import fly_drawn
from ascentguide.experiments.flight import fly_case
from ascentguide.experiments.sampling import draw
from ascentguide.scenario import load_scenario
scenario = load_scenario()
reference = assemble.law_references(scenario, (assemble.DEFAULT,))[assemble.DEFAULT]
k = int(sys.argv[2])
drawn = draw(scenario.dispersions, k + 1, THROUGHPUT_SEED) if k >= 0 else None
for _ in range(int(sys.argv[1])):
    if k < 0:
        fly_case(scenario, "case1", assemble.DEFAULT, reference)
    else:
        fly_drawn(scenario, k, drawn[k], assemble.DEFAULT, THROUGHPUT_SEED, reference)
"""


def instructions(flights, workdir, run=-1):
    """Instructions callgrind counts for a process that flies ``flights`` flights (of draw ``run``;
    -1: case 1)."""
    script = Path(workdir) / "fly.py"
    script.write_text(FLY, encoding="utf-8")
    out = Path(workdir) / f"callgrind.{flights}"
    command = ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", sys.executable, str(script)]
    subprocess.run([*command, str(flights), str(run)], check=True, capture_output=True)
    summary = re.search(r"^summary: (\d+)", out.read_text(errors="replace"), re.MULTILINE)
    return int(summary.group(1))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--flights", type=int, default=2, help="flights in the longer process (>= 2)")
    parser.add_argument("--draw", type=int, default=-1, help="run K of the bench's draws (default: case 1)")
    parser.add_argument("--json", type=output_file, help="write the figures here")
    args = parser.parse_args(argv)
    if shutil.which("valgrind") is None:
        sys.exit("instructions: valgrind is not installed")
    with tempfile.TemporaryDirectory() as workdir:
        more = instructions(args.flights, workdir, args.draw)
        fewer = instructions(args.flights - 1, workdir, args.draw)
    flight = "case1" if args.draw < 0 else f"run {args.draw} of the bench's draws"
    result = {"flight": flight, "instructions_per_flight": more - fewer, "process_instructions": more}
    print(json.dumps(result, indent=1))
    if args.json:
        write_json(args.json, result, indent=1)


if __name__ == "__main__":
    main()
