"""The README's Python example and the examples/ scripts, run as a user runs them."""

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
pytestmark = pytest.mark.slow


def readme_python_example():
    """The fenced ``python`` block of the README's "Python API" section."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text[text.index("## Python API") :]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_the_readme_example_flies_a_case_and_prints_its_errors_and_gap(tmp_path):
    code = readme_python_example()
    assert len(code.strip().splitlines()) <= 20
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    first, second = done.stdout.strip().splitlines()
    outcome, errors = first.split(" ", 1)
    errors = {k: float(v) for k, v in re.findall(r"'(\w+)': ([-+\d.e]+)", errors)}
    fuel, gap = map(
        float, re.fullmatch(r"fuel ([\d.]+) kg, ([+-][\d.]+) % above the hindsight optimum", second).groups()
    )
    # Table 2's case-1 flight of the default law: 5457.08 kg, +0.111 % against this flight's own
    # hindsight, 0.036 m (README, 2026-12-24; AMD EPYC, CasADi 3.8.2, the erk plant). Its last bits
    # depend on the platform and the law's discrete decisions grow them: the line has read 5457.08
    # to 5457.75 kg and +0.111 to +0.123 % across machines of the same type, CasADi versions, an
    # Intel Xeon, the plant's integrator and changes of the loop. The tolerances are about twice
    # that spread.
    assert outcome == "pass" and abs(errors["dr_f_m"]) < 0.1
    assert abs(errors["dv_f_mps"]) < 1e-3 and abs(errors["dgamma_f_deg"]) < 1e-3
    assert fuel == pytest.approx(5457.5, abs=0.5) and gap == pytest.approx(0.119, abs=0.01)


def test_custom_vehicle_example_lands(tmp_path):
    done = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "custom_vehicle.py")],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    out = done.stdout
    assert "(Solve_Succeeded)" in out and "reached E_f: True" in out
    errors = dict(re.findall(r"(d\w+) ([+-][\d.]+)", out.splitlines()[-1]))
    # the paper's Table 2 tolerances; measured -0.981 m, +0.005 m/s, -0.038 deg
    assert abs(float(errors["dr_f_m"])) <= 110 and abs(float(errors["dv_f_mps"])) <= 0.5
    assert abs(float(errors["dgamma_f_deg"])) <= 0.25


@pytest.mark.parametrize("name", ["other_cases.toml", "stress.toml"])
def test_example_scenarios_are_valid(name):
    from ascentguide.scenario import load_scenario

    scenario = load_scenario(ROOT / "examples" / name)
    assert scenario.cases


@pytest.mark.slow
@pytest.mark.parametrize("name", ["q120.toml", "aero15.toml"])
def test_the_hard_examples_land_every_case_with_the_default_law(name):
    # examples/q120.toml: the paper's five cases under q_max = 120 kPa; examples/aero15.toml:
    # lift and drag biases of 15 % in all four directions. Each case flown with the default law
    # must meet the scenario's requirements (the paper's tolerances and its q limit). Measured
    # (`ascentguide reproduce --scenario examples/NAME`): docs/robustness.md.
    from ascentguide import assemble
    from ascentguide.experiments.flight import fly_case
    from ascentguide.scenario import load_scenario

    scenario = load_scenario(ROOT / "examples" / name)
    assert scenario.guidance.law == assemble.DEFAULT
    reference = assemble.solve_reference(scenario).trajectory
    for case in scenario.cases:
        row = fly_case(scenario, case.name, assemble.DEFAULT, reference).row
        assert row["outcome"] == "pass", (case.name, row["outcome_reason"])


def test_a_law_of_your_own_flies_a_case_and_a_campaign_by_its_registration(tmp_path):
    # examples/custom_law.py: one class and one register_law call; fly_case flies it by name, and a
    # 20-run campaign on two Dask workers, which never ran the script that registered it. Measured
    # on case 1: terminal_miss at -139.2 m, -0.28 deg (the example says it is not a good law);
    # what is asserted is that it flies to E_f by name and that all 20 runs are flown, none an error.
    done = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "custom_law.py")],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    lines = done.stdout.strip().splitlines()
    assert lines[0].startswith("case 1: ") and "reached E_f True" in lines[0]
    outcomes = ast.literal_eval(lines[1].removeprefix("20 runs: "))
    assert sum(outcomes.values()) == 20 and outcomes["error"] == 0
