"""A family of missions other than the paper's: drawn, written as scenarios, solved and checked.

The family (``docs/missions.md``) varies the initial and target states, the
q limit and the initial mass around the paper's mission. Each mission is the
default scenario with those fields changed and the cases of
:data:`FAMILY_CASES`, so everything else (the laws' tuning, the dispersion
envelope, the navigation) is the default's.
"""

from __future__ import annotations

import re
import time
from dataclasses import asdict, dataclass

import numpy as np

from .. import assemble
from ..scenario import default_scenario_text, parse_scenario
from .optimize import independent_check

#: the family's ranges: name -> (low, high), uniform
FAMILY = {
    "initial_altitude_m": (18_000.0, 26_000.0),
    "initial_velocity_mps": (900.0, 1_400.0),
    "initial_flight_path_deg": (-1.0, 1.5),
    "target_altitude_m": (30_000.0, 38_000.0),
    "target_velocity_mps": (1_700.0, 2_300.0),
    "target_flight_path_deg": (-0.5, 1.0),
    "q_max_pa": (100_000.0, 160_000.0),
    "initial_mass_kg": (95_000.0, 125_000.0),
}

#: the cases a family mission is flown on: nominal, and the lift and drag dispersed both ways
FAMILY_CASES = (
    ("nominal", 0.0, 0.0),
    ("cl-10_cd+10", -0.1, 0.1),
    ("cl+10_cd-10", 0.1, -0.1),
)


@dataclass(frozen=True)
class Mission:
    """One mission of the family, in SI with named units."""

    name: str
    initial_altitude_m: float
    initial_velocity_mps: float
    initial_flight_path_deg: float
    target_altitude_m: float
    target_velocity_mps: float
    target_flight_path_deg: float
    q_max_pa: float
    initial_mass_kg: float


def draw_missions(count, seed):
    """``count`` missions drawn uniformly from :data:`FAMILY` with NumPy's generator seeded by ``seed``.

    Every range puts the target's energy above the initial one's, so no draw is rejected.
    """
    rng = np.random.default_rng(seed)
    draws = {name: rng.uniform(lo, hi, count) for name, (lo, hi) in FAMILY.items()}
    return [
        Mission(name=f"m{k:02d}", **{name: round(float(v[k]), 3) for name, v in draws.items()})
        for k in range(count)
    ]


def _section(name, body):
    return f"[{name}]\n" + "".join(f"{key} = {value!r}\n" for key, value in body.items()) + "\n"


def mission_scenario_text(mission):
    """The default scenario's TOML with the mission's states, q limit and mass, and the family's cases."""
    m = mission
    text = default_scenario_text().split("\n", 1)[1]  # its first line names the paper's mission
    initial = {
        "altitude_m": m.initial_altitude_m,
        "velocity_mps": m.initial_velocity_mps,
        "flight_path_deg": m.initial_flight_path_deg,
    }
    target = {
        "altitude_m": m.target_altitude_m,
        "velocity_mps": m.target_velocity_mps,
        "flight_path_deg": m.target_flight_path_deg,
    }
    text = re.sub(r"^\[initial\][^\[]*", _section("initial", initial), text, count=1, flags=re.M)
    text = re.sub(r"^\[target\][^\[]*", _section("target", target), text, count=1, flags=re.M)
    text = re.sub(r"^q_max_pa = .*$", f"q_max_pa = {m.q_max_pa!r}", text, count=1, flags=re.M)
    text = re.sub(
        r"^initial_mass_kg = .*$", f"initial_mass_kg = {m.initial_mass_kg!r}", text, count=1, flags=re.M
    )
    text = text[: text.index("\n[[cases]]")] + "\n"
    cases = "".join(
        f'\n[[cases]]\nname = "{name}"\ncl_bias = {cl}\ncd_bias = {cd}\n' for name, cl, cd in FAMILY_CASES
    )
    return f"# ascentguide scenario: mission {m.name} of the family of docs/missions.md\n" + text + cases


def mission_scenario(mission):
    """The mission as a validated :class:`~ascentguide.scenario.Scenario`."""
    return parse_scenario(mission_scenario_text(mission), f"<mission {mission.name}>")


def solve_mission(mission):
    """``optimize``'s solve on the mission's defaults and the independent check: one row of the table."""
    scenario = mission_scenario(mission)
    row = asdict(mission)
    start = time.perf_counter()
    try:
        sol = assemble.solve_offline(scenario)
        row.update(
            optimize_status=sol.status,
            optimize_fuel_kg=sol.fuel_kg,
            optimize_time_s=sol.final_time_s,
            optimize_intervals=sol.intervals,
            optimize_reason="",
        )
    except assemble.SolveError as err:
        row.update(
            optimize_status="not solved",
            optimize_fuel_kg=float("nan"),
            optimize_time_s=float("nan"),
            optimize_intervals=0,
            optimize_reason=str(err).split(": ", 1)[-1],
        )
    row["optimize_wall_s"] = time.perf_counter() - start
    check = independent_check(assemble.problem(scenario), scenario.optimizer)
    row.update(
        check_status=check.status,
        check_fuel_kg=check.fuel_kg if check.success else float("nan"),
        check_time_s=check.final_time_s if check.success else float("nan"),
        check_intervals=check.intervals,
    )
    row["fuel_difference_percent"] = 100 * (row["optimize_fuel_kg"] / row["check_fuel_kg"] - 1)
    return row
