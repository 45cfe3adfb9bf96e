"""The paper's Table 2 and Figures 4 to 8: every case, every named law, and the hindsight optimum.

:func:`reproduce` flies every case of a scenario with every law, finds each
case's hindsight optimum and each flight's optimum on its own terms, and
writes the table, the histories and the figures. Each flight and each optimum is
a job of its own, after the jobs that seed it, so that two workers share five cases
evenly. Flights are cached (:mod:`.cache`), so an interrupted run resumes.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from .. import assemble
from ..reporting.figures import plot_figures
from ..reporting.files import write_atomic, write_json
from ..reporting.netcdf import write_histories
from ..reporting.progress import Progress
from ..reporting.tables import table_csv
from ..scenario import ScenarioError
from .cache import fingerprint, load_run, save_run
from .flight import fly_case
from .hindsight import best_hindsight, equal_terms, flown_seed, gap_percent
from .runner import After, run_here, run_on_dask

LAWS = assemble.TABLE2_LAWS


def _nominal_seeded(scenario, case, nominal):
    """The case's hindsight optimum from the nominal optimum; None where IPOPT fails from there (the
    flights and the reference seed the hindsight then)."""
    try:
        return assemble.solve_offline(scenario, case, nominal=nominal, search=True)
    except assemble.SolveError:
        return None


def _flown_or_cached(scenario, case, law_name, reference, path, fresh):
    """``(row, record)`` of one flight of the case: from ``path`` where it was flown before (and not
    ``fresh``), else flown and saved there at once (its optimum on equal terms follows)."""
    if path.exists() and not fresh:
        return load_run(path)
    flown = fly_case(scenario, case, law_name, reference)
    save_run(path, flown.row, flown.record)
    return flown.row, flown.record


def _seeds(scenario, case, flights):
    """The case's flights as seeds of its optima (:func:`.hindsight.flown_seed`), by law."""
    truth = assemble.problem(scenario, case)
    return {row["law"]: flown_seed(truth, record) for row, record in flights}


def _equal_terms_of(scenario, case, k, path, nominal, h, *flights):
    """Flight ``k`` of the case's row with its optimum on equal terms, seeded by the case's hindsight
    optimum ``h``, the nominal one and every flight of the case; saved with it to ``path``."""
    row, record = flights[k]
    if "equal_terms_fuel_kg" not in row:
        seeds = tuple(x for x in (h, nominal, *_seeds(scenario, case, flights).values()) if x is not None)
        row = {**row, **equal_terms(scenario, case, row, seeds)}
        save_run(path, row, record)
    return row


def _hindsight_of(scenario, case, reference, path, fresh, h, *flights):
    """The case's hindsight optimum: the lowest from ``h``, every flight and the reference (cached)."""
    return best_hindsight(scenario, case, h, _seeds(scenario, case, flights), reference, path, fresh)


def reproduce(
    scenario, out_dir="results", laws=LAWS, fresh=False, show_progress=True, workers=None, verbose=False
):
    """Run every case with every law and the hindsight optimum; write Table 2, figures, histories.

    Parameters
    ----------
    scenario : Scenario
    out_dir : str or Path
        Where ``table2.csv``, ``table2.md``, ``summary.json``, ``histories.nc`` and the figures go.
    laws : sequence of str
        Registered laws' names.
    fresh : bool
        Fly again and solve the optima again instead of reading them from the on-disk cache.
    workers : int, optional
        Local Dask processes sharing the flights and the optima (default: the cores); 1: here.
    show_progress, verbose : bool
        Progress (a bar on a terminal, else log lines); Dask's logs too.

    Returns
    -------
    dict
        ``rows`` (a case and law each, with its ``outcome``), ``hindsight`` (per case),
        ``default_law``, ``passed`` (every row), the nominal optimum's fuel, the wall time.

    Raises
    ------
    OutputError
        If ``out_dir`` cannot be written (checked before any work).
    SolveError
        If the nominal problem has no off-line optimum.

    Examples
    --------
    >>> import ascentguide as ag
    >>> summary = ag.reproduce(ag.load_scenario(), "results", laws=("tracking",))
    >>> summary["passed"]
    True

    """
    _check(scenario, laws)
    t_start = time.perf_counter()
    out = Path(out_dir)
    nominal, reference, tracking = _solutions(scenario, laws)
    runs = out / "runs" / fingerprint(scenario, laws)
    cases = [c.name for c in scenario.cases]
    jobs, at = _jobs(scenario, cases, laws, (nominal, reference, tracking), runs, fresh)
    results = _run_jobs(jobs, at, laws, workers, show_progress, verbose)
    per_case = []
    for case in cases:
        hindsight = results[at["hindsight", case]]
        rows = [results[at["terms", case, law]] for law in laws]
        for row in rows:
            row["hindsight_fuel_kg"] = hindsight["fuel_kg"]
            row["gap_percent"] = gap_percent(row["fuel_kg"], row["hindsight_fuel_kg"])
        records = {law: results[at["flight", case, law]][1] for law in laws}
        per_case.append((rows, records, hindsight))
    result = _write_results(out, scenario, laws, cases, per_case, (nominal, reference, tracking))
    result["wall_time_s"] = time.perf_counter() - t_start
    return result


def _jobs(scenario, cases, laws, solutions, runs, fresh):
    """Table 2's jobs, each after the jobs it needs (:class:`.runner.After`), and where each is.

    Every case's nominal-seeded optimum and flights first; then each flight's optimum on equal
    terms and each case's hindsight optimum, seeded by them. Small jobs, so that two workers
    share five cases evenly. ``at[kind, case(, law)]``: a job's index.
    """
    nominal, reference, tracking = solutions
    runs.mkdir(parents=True, exist_ok=True)
    jobs, at = [], {}

    def add(key, function, *args):
        at[key] = len(jobs)
        jobs.append((function, args))

    for case in cases:
        add(("seed", case), _nominal_seeded, scenario, case, nominal)
        for law in laws:
            own = tracking.trajectory if assemble.LAWS[law].tracks and tracking is not None else None
            path = runs / f"{case}-{law}.json"
            add(
                ("flight", case, law),
                _flown_or_cached,
                scenario,
                case,
                law,
                own or reference.trajectory,
                path,
                fresh,
            )
    for case in cases:
        h, flights = After(at["seed", case]), [After(at["flight", case, law]) for law in laws]
        for k, law in enumerate(laws):
            add(
                ("terms", case, law),
                _equal_terms_of,
                scenario,
                case,
                k,
                runs / f"{case}-{law}.json",
                nominal,
                h,
                *flights,
            )
        path = runs / f"{case}-hindsight.json"
        add(("hindsight", case), _hindsight_of, scenario, case, reference, path, fresh, h, *flights)
    return jobs, at


def _check(scenario, laws):
    """A one-line ScenarioError where there is nothing to fly or a law is not registered."""
    if not scenario.cases:
        raise ScenarioError(f"{scenario.source}: no [[cases]] to fly; reproduce needs at least one")
    unknown = [law for law in laws if law not in assemble.LAWS]
    if unknown:
        raise ScenarioError(f"unknown law {unknown[0]!r}; laws are " + ", ".join(assemble.LAWS))


def _solutions(scenario, laws):
    """The nominal off-line optimum, the reference the laws fly, and the tracking law's own (None
    unless a tracking law flies)."""
    nominal = assemble.solve_offline(scenario)
    reference = assemble.solve_reference(scenario, nominal)
    tracks = any(assemble.LAWS[law].tracks for law in laws)
    return nominal, reference, assemble.solve_tracking_reference(scenario, reference) if tracks else None


def _write_results(out, scenario, laws, cases, per_case, solutions):
    """Table 2's result (the rows, the hindsight optima, the solutions' fuel, the requirements),
    written with the histories and Figures 4 to 8 into ``out``; returned."""
    nominal, reference, tracking = solutions
    rows = [row for case_rows, _, _ in per_case for row in case_rows]
    records = {(case, law): rec for case, (_, recs, _) in zip(cases, per_case) for law, rec in recs.items()}
    hindsight = {case: h for case, (_, _, h) in zip(cases, per_case)}
    series = {case: h.pop("series", None) for case, h in hindsight.items()}
    default = scenario.guidance.law if scenario.guidance.law in laws else laws[0]
    result = {
        "rows": rows,
        "hindsight": hindsight,
        "default_law": default,
        "passed": all(r["outcome"] == "pass" for r in rows),
        "nominal_offline_fuel_kg": nominal.fuel_kg,
        "reference_fuel_kg": reference.trajectory.fuel_kg,
        "tracking_reference_fuel_kg": None if tracking is None else tracking.trajectory.fuel_kg,
        "q_limit_pa": scenario.constraints.q_max_pa,
        "requirements": scenario.requirements.model_dump(),
        "latency_cycles": scenario.guidance.latency_cycles,
        "laws": {k: assemble.LAWS[k].description for k in laws},
        "law_labels": {k: assemble.LAWS[k].short for k in laws},
    }
    write_json(out / "table2.json", result)
    write_atomic(out / "table2.csv", table_csv(rows))
    write_histories(out / "histories.nc", records, rows, scenario.model_dump_json())
    plot_figures(
        out, records, rows, series, scenario.constraints.q_max_pa, default, scenario.requirements.q_max_pa
    )
    return result


def _run_jobs(jobs, at, laws, workers, show_progress, verbose):
    """Every job's result, by index: on a local Dask cluster of ``workers`` processes (default: the
    cores), else here in order; with a progress bar over the jobs, a flight that does not pass
    counted as it lands."""
    flights = {i for key, i in at.items() if key[0] == "flight"}
    bar, results = Progress(len(jobs), unit="job", show=show_progress), {}

    def done(index, result):
        results[index] = result
        bar.update(1, failed=int(index in flights and result[0]["outcome"] != "pass"))

    workers = workers or os.cpu_count() or 1
    if workers == 1 or not run_on_dask(jobs, done, workers, verbose=verbose):
        run_here(jobs, done)
    bar.close()
    return results
