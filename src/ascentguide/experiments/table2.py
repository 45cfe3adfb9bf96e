"""The paper's Table 2 and Figures 4 to 8: every case, every named law, and the hindsight optimum.

:func:`reproduce` flies every case of a scenario with every law, finds each
case's hindsight optimum and each flight's optimum on its own terms, and
writes the table, the histories and the figures. Flights are cached
(:mod:`.cache`), so an interrupted run resumes.
"""

from __future__ import annotations

import os
import time
from functools import partial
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
from .runner import run_on_dask

LAWS = assemble.TABLE2_LAWS


def reproduce_case(
    scenario,
    case,
    laws,
    nominal_solution,
    reference_solution,
    runs_dir,
    fresh,
    progress=None,
    tracking_reference=None,
):
    """One case: every law's flight, the hindsight optimum and each flight's equal-terms optimum.

    ``tracking_reference``: the trajectory the tracking law follows, if not
    the reference (``[tracking] alpha_margin_deg``).

    Each flight is cached in ``runs_dir`` as soon as it is flown. ``progress``
    is called with the number of flights done (a float, within a flight).

    Returns
    -------
    rows : list of dict
    records : dict
        Time histories by law.
    hindsight : dict
    """
    reference = reference_solution.trajectory
    try:
        h = assemble.solve_offline(scenario, case, nominal=nominal_solution)
    except assemble.SolveError:
        h = None  # the flights and the reference seed the hindsight below
    provisional = float("nan") if h is None else h.fuel_kg
    rows, records, paths = [], {}, []
    for k, law_name in enumerate(laws):
        path = runs_dir / f"{case}-{law_name}.json"
        own = reference
        if assemble.LAWS[law_name].tracks and tracking_reference is not None:
            own = tracking_reference
        row, record = _flown_or_cached(scenario, case, law_name, own, path, fresh, provisional, progress, k)
        rows.append(row)
        paths.append(path)
        records[law_name] = record
    # IPOPT finds local optima; every flight of the case seeds both optima below
    truth = assemble.problem(scenario, case)
    flown = {law: flown_seed(truth, records[law]) for law in laws}
    hindsight = best_hindsight(
        scenario, case, h, flown, reference_solution, runs_dir / f"{case}-hindsight.json", fresh
    )
    seeds = tuple(x for x in (h, nominal_solution, *flown.values()) if x is not None)
    for path, row, law_name in zip(paths, rows, laws):
        if "equal_terms_fuel_kg" not in row:
            row.update(equal_terms(scenario, case, row, seeds))
            save_run(path, row, records[law_name])
        row["hindsight_fuel_kg"] = hindsight["fuel_kg"]
        row["gap_percent"] = gap_percent(row["fuel_kg"], row["hindsight_fuel_kg"])
    return rows, records, hindsight


def _flown_or_cached(scenario, case, law_name, reference, path, fresh, provisional, progress, k):
    """``(row, record)`` of one flight of the case: from ``path`` where it was flown before (and not
    ``fresh``), else flown and saved there at once (its optimum on equal terms follows)."""
    if path.exists() and not fresh:
        row, record = load_run(path)
    else:
        on_flight = None if progress is None else (lambda fraction: progress(k + fraction))
        flown = fly_case(scenario, case, law_name, reference, on_flight)
        row, record = flown.row, flown.record
        row["hindsight_fuel_kg"] = provisional
        save_run(path, row, record)
    if progress is not None:
        progress(k + 1)
    return row, record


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
        Solve the hindsight optima again instead of reading them from the on-disk cache.
    workers : int, optional
        Local Dask processes, a case each (default: the cores, at most one a case); 1: here.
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
    run = partial(
        reproduce_case,
        scenario,
        laws=laws,
        nominal_solution=nominal,
        reference_solution=reference,
        runs_dir=out / "runs" / fingerprint(scenario, laws),
        fresh=fresh,
        tracking_reference=None if tracking is None else tracking.trajectory,
    )
    cases = [c.name for c in scenario.cases]
    per_case = _fly_cases(run, cases, laws, workers, show_progress, verbose)
    result = _write_results(out, scenario, laws, cases, per_case, (nominal, reference, tracking))
    result["wall_time_s"] = time.perf_counter() - t_start
    return result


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


def _fly_cases(run, cases, laws, workers, show_progress, verbose):
    """``run(case)`` for every case: a case a Dask worker (a case's laws in one process), or all here
    with a progress bar per flight; in the cases' order."""
    workers = min(len(cases), workers or os.cpu_count() or 1)
    bar, results = Progress(len(cases) * len(laws), show=show_progress), {}

    def done(index, result):
        results[index] = result
        bar.update(len(laws), failed=sum(row["outcome"] != "pass" for row in result[0]))

    if workers > 1 and run_on_dask([(run, (case,)) for case in cases], done, workers, verbose=verbose):
        bar.close()
        return [results[i] for i in range(len(cases))]
    per_case = []
    for n, case in enumerate(cases):

        def progress(flights, n=n):
            bar.update(n * len(laws) + flights - bar.done)

        per_case.append(run(case, progress=progress))
    bar.close()
    return per_case
