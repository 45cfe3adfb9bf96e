"""Shared by the studies: random dispersion cases and one closed-loop flight of a dispersed case.

Not a benchmark itself. Imported by ``throttle_bounds_sweep.py`` and
``alpha_bound_study.py`` (run from this directory, which Python puts on the path).
"""

from __future__ import annotations

import functools

import numpy as np


def random_cases(n, seed):
    """``n`` seeded cases: CL, CD +-10 %, altitude +-1000 m, speed +-30 m/s, flight path +-1 deg."""
    rng = np.random.default_rng(seed)
    return [
        {
            "name": f"r{k:02d}",
            "cl_bias": float(rng.uniform(-0.1, 0.1)),
            "cd_bias": float(rng.uniform(-0.1, 0.1)),
            "d_altitude_m": float(rng.uniform(-1000, 1000)),
            "d_velocity_mps": float(rng.uniform(-30, 30)),
            "d_flight_path_deg": float(rng.uniform(-1, 1)),
        }
        for k in range(n)
    ]


def _scenario(path, tracking_margin_deg=None):
    """The scenario at ``path``, with another tracking margin if one is given."""
    from ascentguide.scenario import load_scenario

    scenario = load_scenario(path)
    if tracking_margin_deg is None:
        return scenario
    tracking = scenario.tracking.model_copy(update={"alpha_margin_deg": tracking_margin_deg})
    return scenario.model_copy(update={"tracking": tracking})


@functools.lru_cache(maxsize=4)
def _references(path, tracking_margin_deg=None):
    """The correction's and the tracking law's references, solved once per scenario and process."""
    from ascentguide.assemble import solve_reference, solve_tracking_reference

    scenario = _scenario(path, tracking_margin_deg)
    reference = solve_reference(scenario)
    return reference.trajectory, solve_tracking_reference(scenario, reference).trajectory


def fly_dispersed(path, case, update, law, changes=None, tracking_margin_deg=None):
    """One flight and its figures.

    ``path``: scenario file or None (the default); ``case``: a case name, or
    "nominal" for the undispersed vehicle; ``update``: fields that replace
    the scenario's first case (a random case), or None; ``law``: a named
    law; ``changes``: correction options this study varies;
    ``tracking_margin_deg``: replaces the scenario's ``[tracking]
    alpha_margin_deg`` if given.
    """
    from ascentguide import assemble
    from ascentguide.closedloop import fly
    from ascentguide.experiments.flight import flight_record, outcome

    scenario = _scenario(path, tracking_margin_deg)
    if update is not None:
        scenario = scenario.model_copy(update={"cases": [scenario.cases[0].model_copy(update=update)]})
    model = assemble.problem(scenario)
    truth = model if case == "nominal" else assemble.problem(scenario, case)
    reference, tracked = _references(path, tracking_margin_deg)
    flown = tracked if law == "tracking" else reference
    guidance, estimator = assemble.make_law(law, scenario, model, flown, **(changes or {}))
    options = assemble.flight_options(scenario)
    flight = fly(truth, model, guidance, flown.control_at_energy, options, estimator=estimator)
    row = {
        "reached_final_energy": flight.reached_final_energy,
        **flight.terminal_errors(truth),
        "fuel_kg": flight.fuel_kg,
        "nominal_optimum_fuel_kg": reference.fuel_kg,
        "q_max_pa": float(np.max(flight_record(truth, flight)["q_pa"])),
        "failed_steps": sum(1 for c in flight.cycles if not c.get("accepted", True)),
    }
    row["within_paper_tolerances_and_q"] = outcome(row, scenario.requirements)[0] == "pass"
    return row
