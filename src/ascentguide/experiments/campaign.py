"""Monte Carlo campaigns: every law over the scenario's dispersion envelope, records that survive anything.

A campaign is ``runs`` draws of seed ``seed`` (:mod:`.sampling`), each flown
by every law with the same draw and the same navigation noise (common random
numbers). Each finished (run, law) is written atomically to
``DIR/records/`` the moment the client learns of it, so a campaign killed
and started again with the same arguments flies only what is missing. At the
end ``DIR/runs.parquet`` holds one row per run and law, ``DIR/summary.json``
the statistics (:func:`summarise`), and ``DIR/*.png`` the figures.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from .. import assemble
from ..closedloop import STATUSES, Navigation
from ..errors import CampaignError
from ..laws import LAWS
from ..model.dynamics import energy_of_si
from ..reporting.files import write_json
from ..reporting.progress import Progress
from ..reporting.statistics import (
    rank_correlations,
    success_lower_bound,
    upper_tolerance_bound,
    zero_failure_runs,
)
from ..scenario import OUTCOMES, PLANT_DISPERSED, REACHED, CaseSpec, PlantSpec, ScenarioError
from ..version import __version__, platform_fingerprint
from .flight import fly_case
from .runner import run_on_dask
from .sampling import SAMPLERS, draw, navigation_seed

#: the columns of ``runs.parquet`` beside the dispersed parameters (``hindsight_*`` and ``gap`` on request)
RECORD_KEYS = (
    "run",
    "law",
    "outcome",
    "reason",
    "dr_f_m",
    "dv_f_mps",
    "dgamma_f_deg",
    "q_max_pa",
    "fuel_kg",
    "alpha_min_deg",
    "alpha_max_deg",
    "throttle_min",
    "throttle_max",
    "cycles",
    "failed_steps",
    "wall_s",
)
#: a flight's fault-known hindsight (:func:`fault_hindsight`), in ``runs.parquet`` with ``--hindsight``
FAULT_KEYS = ("fault_reachable", "fault_best_weighted_miss", "fault_best_converged", "law_weighted_miss")
_log = logging.getLogger(__name__)
TERMINAL = ("dr_f_m", "dv_f_mps", "dgamma_f_deg")
COVERAGE, CONFIDENCE = 0.99, 0.9


def run_case(scenario, run, parameters):
    """The case of run ``run``: the drawn case parameters as a scenario case."""
    return CaseSpec(name=f"run{run:05d}", **{k: v for k, v in parameters.items() if k not in PLANT_DISPERSED})


def run_scenario(scenario, run, parameters):
    """``(scenario, case name)``: the scenario with run ``run``'s case as its only case, and its plant:
    the drawn plant parameters and the envelope's turbulence over the scenario's ``[plant]``."""
    case = run_case(scenario, run, parameters)
    plant = {k: v for k, v in parameters.items() if k in PLANT_DISPERSED}
    if scenario.dispersions.turbulence is not None:
        plant["turbulence"] = scenario.dispersions.turbulence
    update = {"cases": [case]}
    if plant:
        update["plant"] = PlantSpec(**{**scenario.plant.model_dump(), **plant})
    return scenario.model_copy(update=update), case.name


def fly_drawn(scenario, run, parameters, law, seed, reference, flight_options=None):
    """Fly run ``run`` of seed ``seed`` (its draw ``parameters`` and its navigation noise) with ``law``."""
    single, name = run_scenario(scenario, run, parameters)
    nav = navigation(scenario, seed, run)
    # the guidance models the nominal vehicle's lags: the envelope's centre, not the run's draw
    nominal = scenario.dispersions.nominal_plant(scenario.plant)
    options = flight_options or assemble.flight_options(scenario, law, nominal_plant=nominal)
    return fly_case(single, name, law, reference, navigation=nav, flight_options=options)


def navigation(scenario, seed, run):
    """Run ``run``'s navigation errors: the scenario's bias and noise, its own noise stream."""
    nav = scenario.navigation
    order = ("altitude_m", "velocity_mps", "flight_path_deg", "mass_kg")
    to_si = np.array([1.0, 1.0, np.pi / 180, 1.0])  # the angle is given in degrees
    bias = np.array([getattr(nav.bias, k) for k in order]) * to_si
    noise = np.array([getattr(nav.noise_std, k) for k in order]) * to_si
    m = nav.markov
    return Navigation(
        bias=tuple(bias),
        noise_std=tuple(noise),
        seed=navigation_seed(seed, run),
        air_data_q_std=nav.air_data_q_std,
        markov_std=tuple(np.array([getattr(m.sigma, k) for k in order]) * to_si),
        markov_time_s=tuple(getattr(m.correlation_time_s, k.rsplit("_", 1)[0]) for k in order),
        air_data_q_bias=nav.air_data_q_bias,
        air_data_q_bias_std=nav.air_data_q_bias_std,
        altitude_bias_std_m=nav.altitude_bias_std_m,
    )


def fly_run(scenario, run, parameters, law, seed, references, spec=None, hindsight=False):
    """One (run, law) of a campaign as its record; an exception becomes the outcome ``error``.

    ``spec``: the law's :class:`~ascentguide.laws.LawSpec`, registered here if this process does not
    know the name (a Dask worker does not run the script that registered a law of one's own).
    ``hindsight``: a flight that lost thrust and did not pass also gets its fault-known hindsight
    (:func:`fault_hindsight`).
    """
    if spec is not None:
        LAWS.setdefault(law, spec)
    t0 = time.perf_counter()
    record = {"run": run, "law": law, **parameters}
    try:
        flown = fly_drawn(scenario, run, parameters, law, seed, references[law])
    except Exception as exc:  # a failed flight is data, never lost
        record.update(dict.fromkeys(RECORD_KEYS[4:], float("nan")), outcome="error")
        record.update(reason=f"{type(exc).__name__}: {exc}", cycles=0, failed_steps=0)
        record.update({f"cycles_{s}": 0 for s in STATUSES})
    else:
        record = fly_record(run, law, parameters, flown, final_energy(scenario))
        if hindsight and flown.outcome != "pass" and flown.flight.thrust_losses:
            record.update(fault_hindsight(*run_scenario(scenario, run, parameters), flown))
    record["wall_s"] = time.perf_counter() - t0
    return record


def fault_hindsight(scenario, case, flown):
    """The hindsight of a flight after its first thrust loss: from the truth's state then, the loss
    (and the flight's density shear) known (:func:`.hindsight.best_landing_after`).

    Returns ``fault_reachable`` (a converged landing, the off-line optimum to the target or the
    least-miss one, whose controls flown from there meet the requirements:
    :func:`.hindsight.landing_passes`), ``fault_best_weighted_miss`` (the least weighted miss
    found, as flown), ``fault_best_converged`` (IPOPT converged on that best: an unconverged
    iterate's miss is a yardstick, not a proof) and ``law_weighted_miss`` (the flight's own);
    empty where the loss came after the flight ended.
    """
    from ..offline.landing import weighted_miss
    from .hindsight import best_landing_after, landing_passes

    time_s, fraction = flown.flight.thrust_losses[0]
    if not time_s < flown.flight.t_s[-1]:
        return {}
    p = assemble.problem(scenario, case).dispersion.copy()
    p[3] *= 1 - fraction
    p[5] = 1 + flown.flight.density_shear_per_km
    best = best_landing_after(scenario, case, flown.record, time_s, p)
    return {
        "fault_reachable": landing_passes(scenario, best),
        "fault_best_weighted_miss": best.weighted_miss,
        "fault_best_converged": bool(best.success),
        "law_weighted_miss": weighted_miss(flown.row["dr_f_m"], flown.row["dgamma_f_deg"]),
    }


def hindsight_run(scenario, run, parameters, nominal, reference):
    """Run ``run``'s hindsight optimum, from the nominal optimum (search mesh) and the reference (its mesh).

    ``hindsight_feasible`` is False when neither converges: no law can be blamed for such a draw.
    """
    single, name = run_scenario(scenario, run, parameters)
    found = []
    for solve in (
        lambda: assemble.solve_offline(single, name, nominal=nominal, search=True),
        lambda: assemble.refine(single, reference, name, search=True),
    ):
        try:
            found.append(solve().fuel_kg)
        except assemble.SolveError:
            continue
    fuel = min(found) if found else float("nan")
    return {"run": run, "law": "hindsight", "hindsight_fuel_kg": fuel, "hindsight_feasible": bool(found)}


def _task_name(run, law):
    return f"run{run:05d}-{law}.json"


def _identity(scenario, runs, seed, sampler, laws, hindsight):
    return {
        "runs": runs,
        "seed": seed,
        "sampler": sampler,
        "laws": list(laws),
        "hindsight": hindsight,
        "scenario": scenario.model_dump(mode="json"),
        "version": __version__,
        "platform": platform_fingerprint(),
    }


def _read_json(path):
    """The JSON in ``path``, or CampaignError naming the file."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise CampaignError(f"{path}: not readable as JSON ({err}); move it away, or another --out") from None


def _existing_record(path):
    """The record in ``path``, or None if there is none.

    A damaged one (truncated, not JSON) is named in a warning and moved aside to
    ``<name>.corrupt`` (kept for a look, out of the campaign's way), and its run is flown again.
    """
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError):
        aside = path.with_name(path.name + ".corrupt")
        path.replace(aside)
        _log.warning("%s: not a readable record; moved to %s, and that run is flown again", path, aside.name)
        return None


def _check_directory(out, identity):
    """Refuse a directory of another campaign; write this one's identity if new.

    A campaign may be resumed on another platform: the first one stays its
    ``platform``, and the others are listed under ``resumed_on``.
    """
    path = out / "campaign.json"
    if path.exists():
        old = _read_json(path)
        changed = [k for k in identity if old.get(k) != identity[k] and k not in ("runs", "platform")]
        if changed:
            raise CampaignError(
                f"{out}: holds a campaign of other {', '.join(changed)}; use its arguments or another --out"
            )
        if old.get("runs", 0) > identity["runs"] and identity["sampler"] == "lhs":
            raise CampaignError(
                f"{out}: a Latin hypercube of {old['runs']} runs cannot be cut to {identity['runs']}"
            )
        here, first = identity["platform"], old.get("platform", identity["platform"])
        others = old.get("resumed_on", [])
        identity = {**identity, "platform": first}
        if here != first and here not in others:
            others = [*others, here]
        if others:
            identity["resumed_on"] = others
    write_json(path, identity)


def run_campaign(
    scenario,
    out_dir,
    runs,
    seed,
    sampler="random",
    laws=None,
    hindsight=False,
    workers=None,
    scheduler=None,
    show_progress=True,
    verbose=False,
):
    """Fly (or finish) a Monte Carlo campaign of the scenario's ``[dispersions]`` in ``out_dir``.

    Each record is written as it lands (``DIR/records``), so a stopped campaign resumes; then
    ``runs.parquet``, ``summary.json``, the figures and ``report.html``.

    Parameters
    ----------
    scenario : Scenario
    out_dir : str or Path
    runs, seed : int
        Draws of the envelope; the seed of the draws and of each run's navigation and gusts.
    sampler : {"random", "lhs", "sobol"}
        How the envelope is drawn (``scipy.stats.qmc`` for the last two).
    laws : sequence of str, optional
        Registered laws' names, each once (default: the default law and tracking).
    hindsight : bool
        Also each run's hindsight optimum and fuel gap, and a failed flight's after its thrust loss.
    workers, scheduler : int, str, optional
        Processes of a local Dask cluster (default: the cores; 1 runs in this process), or
        the address of a running Dask scheduler (``tcp://host:port``) to run on instead.
    show_progress, verbose : bool
        A progress bar on a terminal (log lines elsewhere); Dask's logs too.

    Returns
    -------
    dict
        Per law its outcomes, Clopper-Pearson success bound, tolerance bounds, quantiles (``summary.json``).

    Raises
    ------
    CampaignError
        If ``out_dir`` holds another campaign, or a law is unknown or named twice.
    ScenarioError
        If the scenario has no ``[dispersions]``.

    Examples
    --------
    >>> import ascentguide as ag
    >>> summary = ag.run_campaign(ag.load_scenario(), "campaign", 20, seed=7, laws=["tracking"])
    >>> sum(summary["laws"]["tracking"]["outcomes"].values())
    20
    """
    laws, out = tuple(laws or (assemble.DEFAULT, "tracking")), Path(out_dir)
    draws, wanted = _planned(scenario, out, (runs, seed, sampler), laws, hindsight)
    runner = (workers, scheduler, verbose)
    rows, t_start = _flown_records(out, scenario, laws, wanted, (draws, seed), show_progress, runner)
    return _report(out, scenario, laws, rows, (draws, hindsight), (runs, seed, sampler), t_start)


def _report(out, scenario, laws, rows, drawn, campaign, t_start):
    """The campaign's table, ``runs.parquet``, ``summary.json``, figures and ``report.html`` from its
    records (``drawn``: the draws and whether hindsight flew); the summary."""
    table = _table(rows, *drawn)
    summary = _write_summary(out, table, scenario, laws, campaign, t_start)
    _write_figures(out, scenario, laws, rows, table, summary)
    return summary


def _planned(scenario, out, campaign, laws, hindsight):
    """``(draws, wanted)``: the campaign (runs, seed, sampler) checked, its directory checked
    against it before any work, the envelope's draws and every (run, law) it flies."""
    runs, seed, sampler = campaign
    _check_arguments(scenario, laws, sampler)
    _check_directory(out, _identity(scenario, runs, seed, sampler, laws, hindsight))
    draws = draw(scenario.dispersions, runs, seed, sampler)
    return draws, [(k, law) for k in range(runs) for law in laws + (("hindsight",) if hindsight else ())]


def _flown_records(out, scenario, laws, wanted, drawn, show_progress, runner):
    """Every wanted (run, law)'s record, in order: read from ``out/records`` where it was written
    before, else flown there now (``drawn``: the draws and their seed); and when the flying began
    (``time.perf_counter``)."""
    records, (draws, seed) = out / "records", drawn
    found = {key: _existing_record(records / _task_name(*key)) for key in wanted}
    missing = [key for key in wanted if found[key] is None]
    t_start = time.perf_counter()
    if missing:
        progress = Progress(len(wanted), len(wanted) - len(missing), show=show_progress)
        with_hindsight = any(law == "hindsight" for _, law in wanted)
        jobs = _jobs(scenario, laws, missing, draws, seed, with_hindsight)
        _fly_jobs(jobs, records, progress, *runner)
        progress.close()
    # each record as read back from its file (flown now, or found above)
    rows = [found[key] or _read_json(records / _task_name(*key)) for key in wanted]
    return rows, t_start


def _write_summary(out, table, scenario, laws, campaign, t_start):
    """``runs.parquet`` and ``summary.json`` (``campaign``: runs, seed, sampler); the summary."""
    _write_parquet(out / "runs.parquet", table)
    summary = summarise(table, laws, *campaign, list(scenario.dispersions.parameters()))
    summary["default_law"], summary["wall_time_s"] = assemble.DEFAULT, time.perf_counter() - t_start
    write_json(out / "summary.json", summary)
    return summary


def _write_figures(out, scenario, laws, rows, table, summary):
    """The campaign's figures (outcomes, q envelopes) and ``report.html``, into ``out``."""
    from ..reporting.figures import plot_campaign, plot_q_envelope
    from ..reporting.report import write_report

    plot_campaign(out, table, laws, scenario.requirements, list(scenario.dispersions.parameters()), laws[0])
    histories = {
        law: [r["q_history_kpa"] for r in rows if r["law"] == law and "q_history_kpa" in r] for law in laws
    }
    plot_q_envelope(out, histories, scenario.constraints.q_max_pa, scenario.requirements.q_max_pa)
    write_report(out, summary, table, scenario.requirements)


def _check_arguments(scenario, laws, sampler):
    """One-line errors for laws, a sampler or an envelope a campaign cannot fly."""
    unknown = [law for law in laws if law not in LAWS]
    if unknown or len(set(laws)) < len(laws):
        raise CampaignError(f"laws must be registered names, each once ({', '.join(LAWS)}); got {laws}")
    if sampler not in SAMPLERS:
        raise CampaignError(f"--sampler must be one of {', '.join(SAMPLERS)}")
    if not scenario.dispersions.parameters():
        raise ScenarioError(f"{scenario.source}: no [dispersions] to draw from")


def _jobs(scenario, laws, missing, draws, seed, hindsight=False):
    """``(function, args)`` of each missing (run, law): a flight, or a run's hindsight optimum
    (``hindsight``: a flight's fault-known hindsight too, :func:`fault_hindsight`)."""
    nominal = assemble.solve_offline(scenario)
    reference_solution = assemble.solve_reference(scenario, nominal)
    references = assemble.law_references(scenario, laws, reference_solution)

    def job(k, law):
        if law == "hindsight":
            return hindsight_run, (scenario, k, draws[k], nominal, reference_solution)
        return fly_run, (scenario, k, draws[k], law, seed, references, LAWS[law], hindsight)

    return [job(k, law) for k, law in missing]


def _fly_jobs(jobs, records, progress, workers, scheduler, verbose):
    """Run the jobs (on Dask where there are workers), each record written atomically as it lands."""
    import os

    def done(record):
        write_json(records / _task_name(record["run"], record["law"]), record)
        progress.update(failed=record.get("outcome", "pass") != "pass")

    workers = workers or os.cpu_count() or 1
    parallel = scheduler is not None or (workers > 1 and len(jobs) > 1)
    if not (parallel and run_on_dask(jobs, lambda _, record: done(record), workers, scheduler, verbose)):
        for function, args in jobs:
            done(function(*args))


def _table(rows, draws, hindsight):
    """The records as a DataFrame: one row per run and law, the hindsight joined on the run."""
    import pandas as pd

    flights = pd.DataFrame([r for r in rows if r["law"] != "hindsight"])
    parameters = list(draws[0]) if draws else []
    columns = ["run", "law", *parameters, *RECORD_KEYS[2:], *(f"cycles_{s}" for s in STATUSES)]
    flights = flights[columns]
    if hindsight:
        best = pd.DataFrame([r for r in rows if r["law"] == "hindsight"])[
            ["run", "hindsight_fuel_kg", "hindsight_feasible"]
        ]
        flights = flights.merge(best, on="run", how="left")
        flights["gap"] = 100 * (flights["fuel_kg"] / flights["hindsight_fuel_kg"] - 1)
        fault = pd.DataFrame([{k: r.get(k) for k in FAULT_KEYS} for r in rows if r["law"] != "hindsight"])
        for key in FAULT_KEYS:  # a flight's fault-known hindsight, where it has one
            flights[key] = fault[key].to_numpy()
        for key in ("fault_reachable", "fault_best_converged"):
            flights[key] = flights[key].astype("boolean")
    return flights.sort_values(["run", "law"], kind="stable").reset_index(drop=True)


def _write_parquet(path, table):
    from ..reporting.files import replace_atomic

    replace_atomic(path, lambda tmp: table.to_parquet(tmp, index=False))


def _quantiles(values):
    values = np.asarray(values, float)
    values = values[np.isfinite(values)]
    if not len(values):
        return {"median": float("nan"), "p95": float("nan")}
    return {"median": float(np.median(values)), "p95": float(np.percentile(values, 95))}


def summarise(table, laws, runs, seed, sampler, parameters):
    """The campaign's statistics per law, as the field reports them.

    Per law: counts per outcome, the one-sided Clopper-Pearson lower bound on
    success at 90 %, the worst terminal errors and q_max, the order-statistic
    upper bounds that cover 99 % at 90 % (a lost flight counts as infinite),
    median and P95 fuel (and gap), and the rank correlation of each parameter
    with failing. Runs whose hindsight problem has no solution are counted
    apart (``excused``) and left out of the bound; with fault-known hindsights,
    how many out-of-reach runs the law lands within twice the best found.
    """
    out = {
        "runs": runs,
        "seed": seed,
        "sampler": sampler,
        "confidence": CONFIDENCE,
        "coverage": COVERAGE,
        "zero_failure_runs": {
            "0.99": zero_failure_runs(0.99, CONFIDENCE),
            "0.999": zero_failure_runs(0.999, CONFIDENCE),
        },
        "laws": {},
    }
    for law in laws:
        out["laws"][law] = _law_summary(table[table["law"] == law], parameters)
    return out


def _law_summary(mine, parameters):
    """:func:`summarise`'s entry of one law, from its rows ``mine``."""
    excused, out_of_reach = _excused(mine)
    judged = mine[~excused]
    passed = int((judged["outcome"] == "pass").sum())
    landed = mine["outcome"].isin(REACHED)
    reached = mine[landed]
    entry = {
        "flown": int(len(mine)),
        "passed": passed,
        "excused": int(excused.sum()),
        "outcomes": {o: int((mine["outcome"] == o).sum()) for o in OUTCOMES},
        "success_lower_bound": success_lower_bound(passed, len(judged), CONFIDENCE),
        "worst": {k: float(reached[k].abs().max()) if len(reached) else float("nan") for k in TERMINAL}
        | {"q_max_pa": float(reached["q_max_pa"].max()) if len(reached) else float("nan")},
        "tolerance_bounds": {},
        "fuel_kg": _quantiles(reached["fuel_kg"]),
    }
    for key in (*TERMINAL, "q_max_pa"):
        values = np.where(landed, mine[key].abs(), np.inf)
        bound, k = upper_tolerance_bound(values, COVERAGE, CONFIDENCE)
        entry["tolerance_bounds"][key] = {"bound": bound, "order_statistic": k}
    if "gap" in mine:
        entry["gap_percent"] = _quantiles(reached["gap"])
    if out_of_reach is not None:  # the law against the best landing found after the loss
        beyond = mine[out_of_reach]
        best = beyond["fault_best_weighted_miss"]
        within = beyond["law_weighted_miss"] <= 2 * best  # no landing that flies (NaN): not within
        entry["out_of_reach"] = {
            "runs": int(len(beyond)),
            "best_flown": int(np.isfinite(best.to_numpy(float)).sum()),
            "within_twice_best": int(within.sum()),
        }
        if "fault_best_converged" in beyond:  # the yardsticks IPOPT converged on
            converged = beyond["fault_best_converged"].eq(True)
            entry["out_of_reach"] |= {
                "best_converged": int(converged.sum()),
                "within_twice_converged_best": int((within & converged).sum()),
            }
    entry["drivers"] = _drivers(mine, parameters)
    return entry


def _excused(mine):
    """``(excused, out_of_reach)``: the runs whose hindsight problem has no solution, counted apart
    (the run's case, or the flight after its thrust loss, the fault known, where the target was
    out of reach), and the second alone (None without fault-known hindsights)."""
    excused = np.zeros(len(mine), bool)
    if "hindsight_feasible" in mine:
        excused |= mine["hindsight_feasible"].eq(False).to_numpy()
    out_of_reach = mine["fault_reachable"].eq(False).fillna(False) if "fault_reachable" in mine else None
    if out_of_reach is not None:
        excused |= out_of_reach.to_numpy()
    return excused, out_of_reach


def _drivers(mine, parameters):
    """Spearman's rank correlation of each parameter with failing, and with each failure class."""
    failed = (mine["outcome"] != "pass").to_numpy(float)
    by_class = {"any": failed} | {o: (mine["outcome"] == o).to_numpy(float) for o in OUTCOMES[1:]}
    return {
        name: rank_correlations({p: mine[p].to_numpy() for p in parameters}, indicator)
        for name, indicator in by_class.items()
        if indicator.any() and parameters
    }


def replay(out_dir, run, law=None, write=True):
    """Re-fly run ``run`` of the campaign in ``out_dir`` exactly: its record, and its flight.

    ``law``: one of the campaign's laws (default: its first). With ``write``,
    the flight's histories go to ``DIR/replay/run<k>-<law>.nc`` and its
    figure to ``DIR/replay/run<k>-<law>.png``.
    """
    from ..reporting.figures import plot_trajectory
    from ..reporting.netcdf import write_histories
    from ..scenario import Scenario

    out = Path(out_dir)
    path = out / "campaign.json"
    if not path.exists():
        raise CampaignError(f"{out}: no campaign here (no campaign.json)")
    identity = json.loads(path.read_text())
    try:
        scenario = Scenario.model_validate(identity["scenario"])
    except ValidationError as err:  # written by another version of ascentguide
        first = err.errors()[0]
        field = ".".join(str(k) for k in first["loc"])
        raise CampaignError(
            f"{out}: its scenario does not load in ascentguide {__version__} (it was written by "
            f"{identity.get('version', 'an unknown version')}): {field}: {first['msg']}"
        ) from None
    law = law or identity["laws"][0]
    if law not in identity["laws"]:
        raise CampaignError(f"law {law!r} was not flown in {out}; its laws are {', '.join(identity['laws'])}")
    if not 0 <= run < identity["runs"]:
        raise CampaignError(f"run {run} is not in {out}: runs are 0 to {identity['runs'] - 1}")
    parameters = draw(scenario.dispersions, identity["runs"], identity["seed"], identity["sampler"])[run]
    reference = assemble.law_references(scenario, (law,))[law]
    flown = fly_drawn(scenario, run, parameters, law, identity["seed"], reference)
    record = fly_record(run, law, parameters, flown, final_energy(scenario))
    if write:
        stem = out / "replay" / f"run{run:05d}-{law}"
        records = {(flown.row["case"], law): flown.record}
        write_histories(stem.with_suffix(".nc"), records, [flown.row], scenario.model_dump_json())
        plot_trajectory(
            stem.with_suffix(".png"), {f"run {run}, {law}": flown.record}, scenario.constraints.q_max_pa
        )
    return record, flown


def record_differences(out_dir, record):
    """Where ``record``, a replay's (:func:`replay`), differs from the campaign's own record of its
    run and law: ``{key: (recorded, replayed)}``, empty where it reproduces every field to the bit
    but the flight's wall time; None where the campaign kept no record of it."""
    path = Path(out_dir) / "records" / _task_name(record["run"], record["law"])
    if not path.exists():
        return None
    kept = _read_json(path)

    def same(a, b):
        if isinstance(a, list) and isinstance(b, list):
            return len(a) == len(b) and all(map(same, a, b))
        both_nan = isinstance(a, float) and isinstance(b, float) and np.isnan(a) and np.isnan(b)
        return a == b or both_nan

    return {k: (kept.get(k), v) for k, v in record.items() if k != "wall_s" and not same(kept.get(k), v)}


def platform_differences(out_dir):
    """The fields of this platform that differ from the one that flew the campaign in ``out_dir``.

    A run re-flown where any differs may not reproduce its record to the bit
    (:func:`ascentguide.version.platform_fingerprint`). Empty for a campaign
    written before platforms were recorded.
    """
    identity = json.loads((Path(out_dir) / "campaign.json").read_text())
    flown_on, here = identity.get("platform"), platform_fingerprint()
    if flown_on is None:
        return {}
    return {k: (flown_on.get(k), v) for k, v in here.items() if flown_on.get(k) != v}


#: the fractions of its energy span to E_f at which a campaign record keeps a flight's q
Q_HISTORY_FRACTIONS = np.linspace(0.0, 1.0, 51)


def q_history_kpa(histories, final_energy):
    """A flight's q (kPa) at :data:`Q_HISTORY_FRACTIONS` of its own energy span to ``final_energy``;
    NaN past where it ended (a flight that did not reach E_f)."""
    energy = np.maximum.accumulate(np.asarray(histories["energy"], float))  # interp wants it sorted
    q = np.asarray(histories["q_pa"], float) / 1e3
    at = energy[0] + Q_HISTORY_FRACTIONS * (final_energy - energy[0])
    return np.where(at <= energy[-1] + 1e-12, np.interp(at, energy, q), np.nan)


def final_energy(scenario):
    """The scenario's E_f (normalised): its target's altitude and speed fix it."""
    return float(energy_of_si(scenario.target.altitude_m, scenario.target.velocity_mps))


def fly_record(run, law, parameters, flown, ef):
    """A flown case as a campaign record (the keys of ``runs.parquet``, and its q history against
    the energy span to ``ef``, the scenario's E_f: :func:`final_energy`)."""
    row = flown.row
    record = {"run": run, "law": law, **parameters}
    record.update(
        {k: row[k] for k in RECORD_KEYS[4:-1]}, outcome=row["outcome"], reason=row["outcome_reason"]
    )
    record["wall_s"] = sum(row["wall_time_s"].values())
    record.update({f"cycles_{s}": row[f"cycles_{s}"] for s in STATUSES})
    history = q_history_kpa(flown.record, ef)
    record["q_history_kpa"] = [None if np.isnan(v) else float(v) for v in history]
    return record
