"""One closed-loop flight of a scenario's case with a named law: its record, row and outcome."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .. import assemble
from ..closedloop import STATUSES, Flight, fly
from ..model.dynamics import energy_of_si, normalised_from_si


def outcome(row, requirements, lower=None, upper=None):
    """``(outcome, reason)`` of a flight's row against the scenario's ``[requirements]``.

    With the control bounds ``lower`` and ``upper``, a flown command that is not
    finite or leaves them (``alpha_min_deg`` and the like in the row) is a
    ``bad_command``, whatever else happened.
    """
    if lower is not None:
        flown = (row["alpha_min_deg"], row["alpha_max_deg"], row["throttle_min"], row["throttle_max"])
        low = (np.degrees(lower[0]), np.degrees(lower[0]), lower[1], lower[1])
        high = (np.degrees(upper[0]), np.degrees(upper[0]), upper[1], upper[1])
        if not all(lo - 1e-9 <= v <= hi + 1e-9 for v, lo, hi in zip(flown, low, high)):
            return "bad_command", "a flown command was not finite or left its bounds"
    if not row["reached_final_energy"]:
        return "lost", row.get("failure") or "the final energy was not reached"
    r = requirements
    misses = terminal_misses(row, r)
    if misses:
        return "terminal_miss", "; ".join(misses)
    if not row["q_max_pa"] <= r.q_max_pa:
        return "q_exceeded", f"q_max {row['q_max_pa'] / 1e3:.2f} kPa above {r.q_max_pa / 1e3:.2f}"
    return "pass", ""


def terminal_misses(errors, requirements):
    """Each terminal error of ``errors`` (``dr_f_m``, ``dv_f_mps``, ``dgamma_f_deg``) beyond the
    ``[requirements]``, as ``"key value beyond limit"``; empty where all are within (NaN is beyond)."""
    r = requirements
    return [
        f"{key} {errors[key]:+.4g} beyond {limit:g}"
        for key, limit in (("dr_f_m", r.dr_f_m), ("dv_f_mps", r.dv_f_mps), ("dgamma_f_deg", r.dgamma_f_deg))
        if not abs(errors[key]) <= limit
    ]


def flight_record(truth, flight):
    """Time histories (SI) and per-cycle status of a flight, as plain arrays.

    q is the true vehicle's, as the plant flew it: a density shear included.
    """
    x = np.asarray(normalised_from_si(truth.vehicle, flight.x_si.T))
    n = x.shape[1]
    p = np.array(truth.dispersion, float)
    p[5] = 1.0 + flight.density_shear_per_km  # the plant's, a fault's included
    q, mach = (np.asarray(v).ravel() for v in truth.dynamics.outputs.map(n)(x, flight.command.T, p)[:2])
    cycles = flight.cycles
    keys = set()  # each a numeric scalar in some cycle, tested until found
    for c in cycles:
        keys.update(k for k, v in c.items() if k not in keys and np.isscalar(v) and not isinstance(v, str))
    keys = sorted(keys)
    return {
        "time_s": flight.t_s,
        "altitude_m": flight.x_si[:, 0],
        "velocity_mps": flight.x_si[:, 1],
        "flight_path_deg": np.degrees(flight.x_si[:, 2]),
        "mass_kg": flight.x_si[:, 3],
        "alpha_deg": np.degrees(flight.command[:, 0]),
        "throttle": flight.command[:, 1],
        "q_pa": q,
        "mach": mach,
        "energy": energy_of_si(flight.x_si[:, 0], flight.x_si[:, 1]),
        "fuel_kg": flight.x_si[0, 3] - flight.x_si[:, 3],
        "cycles": {k: np.array([c.get(k, np.nan) for c in cycles], float) for k in keys},
    }


def trajectory_series(problem, trajectory):
    """Named time histories (SI) of an off-line trajectory, for figures and JSON."""
    q = np.asarray(
        problem.dynamics.outputs.map(len(trajectory.energy))(
            trajectory.state.T, trajectory.control.T, problem.dispersion
        )[0]
    ).ravel()
    return {
        "time_s": trajectory.time_s,
        "altitude_m": trajectory.altitude_m,
        "velocity_mps": trajectory.velocity_mps,
        "flight_path_deg": trajectory.flight_path_deg,
        "alpha_deg": trajectory.alpha_deg,
        "throttle": trajectory.throttle,
        "q_pa": q,
    }


@dataclass
class CaseFlight:
    """A flown case: the closed loop's :class:`Flight`, its table row and its time histories.

    Parameters
    ----------
    flight : Flight
        What :func:`ascentguide.fly` returned: time, states, commands and the cycles' records.
    row : dict
        The summary: terminal errors, fuel, q_max, the cycles' statuses and the ``outcome``.
    record : dict
        The time histories (SI, with units in the keys), as ``histories.nc`` keeps them.
    """

    flight: Flight
    row: dict
    record: dict

    @property
    def terminal_errors(self):
        """Altitude, speed and flight-path errors at E_f (m, m/s, deg)."""
        return {k: self.row[k] for k in ("dr_f_m", "dv_f_mps", "dgamma_f_deg")}

    @property
    def outcome(self):
        """``pass``, or ``lost``, ``terminal_miss``, ``q_exceeded`` (why: ``row["outcome_reason"]``)."""
        return self.row["outcome"]

    @property
    def fuel_kg(self):
        return self.row["fuel_kg"]


def _fly_law(scenario, spec, truth, model, reference, options, navigation, progress):
    """The closed loop of ``spec``'s law (and its estimator) from ``reference``, with the scenario's
    faults, plant and safe law (the tracking law, for a law that does not track itself)."""
    noise = None if navigation is None else navigation.noise_std
    guidance, estimator = assemble.make_law(spec, scenario, model, reference, navigation_std=noise)
    fallback = None if spec.tracks else (lambda: assemble.safe_law(scenario, model, reference))
    return fly(
        truth,
        model,
        guidance,
        reference,
        options,
        navigation=navigation,
        estimator=estimator,
        progress=progress,
        faults=scenario.faults,
        fallback=fallback,
        actuators=assemble.actuators(scenario),
        turbulence=assemble.turbulence(scenario),
    )


def _summary_row(case, name, truth, flight, record, recording_s):
    """A flight's row: its terminal errors, fuel, q_max, control extremes, cycles by status and
    wall times (the outcome is judged from it)."""
    ms = flight.cycle_ms()
    return {
        "case": case or "nominal",
        "guidance": name,
        "law": name,
        **flight.terminal_errors(truth),
        "fuel_kg": flight.fuel_kg,
        "q_max_pa": float(np.max(record["q_pa"])),
        "alpha_min_deg": float(np.min(record["alpha_deg"])),
        "alpha_max_deg": float(np.max(record["alpha_deg"])),
        "throttle_min": float(np.min(record["throttle"])),
        "throttle_max": float(np.max(record["throttle"])),
        "final_time_s": float(flight.t_s[-1]),
        "reached_final_energy": flight.reached_final_energy,
        "failure": flight.failure,
        "cycles": len(flight.cycles),
        "failed_steps": sum(1 for c in flight.cycles if c.get("accepted", True) is False),
        **{f"cycles_{s}": sum(1 for c in flight.cycles if c.get("status") == s) for s in STATUSES},
        "cycle_ms_median": float(np.median(ms)) if len(ms) else 0.0,
        "cycle_ms_max": float(np.max(ms)) if len(ms) else 0.0,
        "wall_time_s": {**{k: float(v) for k, v in flight.wall_time_s.items()}, "recording": recording_s},
    }


def fly_case(
    scenario, case, law=assemble.DEFAULT, reference=None, progress=None, navigation=None, flight_options=None
):
    """Fly the scenario's ``case`` with a guidance law, and judge it against the requirements.

    The scenario's ``[[faults]]`` are injected and its ``[plant]`` flown; with ``[guidance]
    fallback_after_cycles`` a law hands over to the tracking law when it keeps failing.

    Parameters
    ----------
    scenario : Scenario
    case : str or None
        A case's name, or None for the nominal vehicle.
    law : str, LawSpec or GuidanceLaw
        A registered law's name (:data:`ascentguide.LAWS`), a :class:`~ascentguide.LawSpec`, or
        a law object, flown as it is (no estimator, no end game).
    reference : Trajectory, optional
        The trajectory the law starts from or tracks; by default the scenario's reference
        (:func:`ascentguide.solve_reference`), or the tracking reference for a tracking law.
        Solving it takes a few seconds: pass it to fly several cases.
    progress : callable, optional
        Called with the fraction of the energy span flown after each cycle.
    navigation : Navigation, optional
        The navigation errors (perfect when omitted).
    flight_options : FlightOptions, optional
        Other than the scenario's (:func:`ascentguide.assemble.flight_options`).

    Returns
    -------
    CaseFlight
        The flight, its summary row (terminal errors, fuel, outcome) and its histories.

    Examples
    --------
    >>> import ascentguide as ag
    >>> scenario = ag.load_scenario()
    >>> flown = ag.fly_case(scenario, "case1", "tracking")
    >>> flown.outcome
    'pass'
    """
    name, spec = assemble.law_spec(law)
    if reference is None:
        reference = assemble.law_references(scenario, (law,))[law]
    model = assemble.problem(scenario)
    truth = assemble.problem(scenario, case)
    options = flight_options or assemble.flight_options(scenario, spec)
    flight = _fly_law(scenario, spec, truth, model, reference, options, navigation, progress)
    t0 = time.perf_counter()
    record = flight_record(truth, flight)
    row = _summary_row(case, name, truth, flight, record, time.perf_counter() - t0)
    row["outcome"], row["outcome_reason"] = outcome(row, scenario.requirements, model.u_lower, model.u_upper)
    return CaseFlight(flight=flight, row=row, record=record)
