"""Benchmark: instructions per flight, a figure that does not depend on the machine's speed.

Runs Valgrind's callgrind on one process that builds everything and flies case 1 with the
default law ``--flights`` times, and on one that builds everything and flies it once less;
the difference of their instruction counts is one warm flight. This machine has no hardware
counters (``perf stat`` reports them unsupported), so callgrind counts instead: about 60
times slower than native, a few minutes each.

    python benchmarks/instructions.py [--json results/instructions.json]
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

FLY = """
import sys
from ascentguide import assemble
from ascentguide.experiments.flight import fly_case
from ascentguide.scenario import load_scenario
scenario = load_scenario()
reference = assemble.law_references(scenario, (assemble.DEFAULT,))[assemble.DEFAULT]
for _ in range(int(sys.argv[1])):
    fly_case(scenario, "case1", assemble.DEFAULT, reference)
"""


def instructions(flights, workdir):
    """Instructions callgrind counts for a process that flies ``flights`` flights."""
    script = Path(workdir) / "fly.py"
    script.write_text(FLY, encoding="utf-8")
    out = Path(workdir) / f"callgrind.{flights}"
    command = ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", sys.executable, str(script)]
    subprocess.run([*command, str(flights)], check=True, capture_output=True)
    summary = re.search(r"^summary: (\d+)", out.read_text(errors="replace"), re.MULTILINE)
    return int(summary.group(1))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--flights", type=int, default=2, help="flights in the longer process (>= 2)")
    parser.add_argument("--json", help="write the figures here")
    args = parser.parse_args(argv)
    if shutil.which("valgrind") is None:
        sys.exit("instructions: valgrind is not installed")
    with tempfile.TemporaryDirectory() as workdir:
        more, fewer = instructions(args.flights, workdir), instructions(args.flights - 1, workdir)
    result = {"flight": "case1", "instructions_per_flight": more - fewer, "process_instructions": more}
    print(json.dumps(result, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1), encoding="utf-8")


if __name__ == "__main__":
    main()
