"""ascentguide: optimal ascent guidance for air-breathing launch vehicles.

The paper's optimal trajectory correction guidance on the winged-cone
Generic Hypersonic Vehicle, with the tools to fly and judge it::

    import ascentguide as ag

    scenario = ag.load_scenario()                  # the paper's, or a TOML file of your own
    reference = ag.solve_reference(scenario)       # the off-line fuel optimum the laws fly
    flown = ag.fly_case(scenario, "case1", "correction", reference.trajectory)
    print(flown.terminal_errors, flown.outcome)
"""

from importlib import import_module

from .version import __version__

#: each public name and the module that defines it, imported on first use (PEP 562), so that
#: ``ascentguide --help`` and ``--version`` print before CasADi and SciPy load
_EXPORTS = {
    "LAWS": "laws",
    "LawSpec": "laws",
    "register_law": "laws",
    "SolveError": "assemble",
    "make_law": "assemble",
    "problem": "assemble",
    "solve_offline": "assemble",
    "solve_reference": "assemble",
    "FlightOptions": "closedloop",
    "Navigation": "closedloop",
    "fly": "closedloop",
    "FixedModel": "guidance.base",
    "GuidanceLaw": "guidance.base",
    "GuidanceResult": "guidance.base",
    "Health": "guidance.base",
    "Status": "guidance.base",
    "command_schedule": "guidance.base",
    "within_bounds": "guidance.base",
    "run_campaign": "experiments.campaign",
    "CaseFlight": "experiments.flight",
    "fly_case": "experiments.flight",
    "gap_percent": "experiments.hindsight",
    "hindsight_optimum": "experiments.hindsight",
    "reproduce": "experiments.table2",
    "AscentProblem": "model.problem",
    "Trajectory": "model.trajectory",
    "Scenario": "scenario",
    "ScenarioError": "scenario",
    "load_scenario": "scenario",
    "parse_scenario": "scenario",
}


def __getattr__(name):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'ascentguide' has no attribute {name!r}")
    value = getattr(import_module(f".{_EXPORTS[name]}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(__all__)


__all__ = [
    "LAWS",
    "LawSpec",
    "AscentProblem",
    "CaseFlight",
    "FixedModel",
    "FlightOptions",
    "GuidanceLaw",
    "GuidanceResult",
    "Health",
    "Navigation",
    "Scenario",
    "ScenarioError",
    "SolveError",
    "Status",
    "Trajectory",
    "__version__",
    "command_schedule",
    "fly",
    "fly_case",
    "gap_percent",
    "hindsight_optimum",
    "load_scenario",
    "make_law",
    "parse_scenario",
    "problem",
    "register_law",
    "reproduce",
    "run_campaign",
    "solve_offline",
    "solve_reference",
    "within_bounds",
]
