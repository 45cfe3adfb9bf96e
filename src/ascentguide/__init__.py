"""ascentguide: optimal ascent guidance for air-breathing launch vehicles.

The paper's optimal trajectory correction guidance on the winged-cone
Generic Hypersonic Vehicle, with the tools to fly and judge it::

    import ascentguide as ag

    scenario = ag.load_scenario()                  # the paper's, or a TOML file of your own
    reference = ag.solve_reference(scenario)       # the off-line fuel optimum the laws fly
    flown = ag.fly_case(scenario, "case1", "correction", reference.trajectory)
    print(flown.terminal_errors, flown.outcome)
"""

from .assemble import LAWS, SolveError, make_law, problem, solve_offline, solve_reference
from .closedloop import FlightOptions, Navigation, fly
from .experiments.flight import CaseFlight, fly_case
from .experiments.hindsight import gap_percent, hindsight_optimum
from .experiments.table2 import reproduce
from .model.problem import AscentProblem
from .model.trajectory import Trajectory
from .scenario import Scenario, ScenarioError, load_scenario, parse_scenario
from .version import __version__

__all__ = [
    "LAWS",
    "AscentProblem",
    "CaseFlight",
    "FlightOptions",
    "Navigation",
    "Scenario",
    "ScenarioError",
    "SolveError",
    "Trajectory",
    "__version__",
    "fly",
    "fly_case",
    "gap_percent",
    "hindsight_optimum",
    "load_scenario",
    "make_law",
    "parse_scenario",
    "problem",
    "reproduce",
    "solve_offline",
    "solve_reference",
]
