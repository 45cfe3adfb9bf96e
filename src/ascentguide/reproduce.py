"""The paper's Table 2 and Figures 4 to 8: every case, every guidance law, and the hindsight optimum.

:func:`run_case` flies one case with one law; :func:`reproduce` runs them
all, caching each flight in ``DIR/runs/`` (written atomically, keyed by the
scenario, the laws and a hash of the package source), so an interrupted run
resumes where it stopped, and changed code never serves a stale flight.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import time
from pathlib import Path

import numpy as np

from .closedloop import fly
from .dynamics import energy_of_si, normalised_from_si
from .offline import OptimalSolution
from .report import write_atomic, write_json
from .trajectory import Trajectory

LAWS = ("correction", "correction-adaptive", "tracking")
SHORT = {"correction": "corr", "correction-adaptive": "adapt", "tracking": "track"}
LAW_HELP = {
    "correction": "the paper's optimal trajectory correction guidance, anchored, nominal model",
    "correction-adaptive": "the same, with the in-flight estimate of the lift and drag scale factors",
    "tracking": "energy-indexed LQR tracking of the off-line nominal optimum",
}


def make_law(name, scenario, nominal, reference):
    """A guidance law by name, and the estimator it flies with (or None)."""
    from .guidance.correction import CorrectionGuidance
    from .guidance.estimation import AeroEstimator
    from .guidance.tracking import TrackingGuidance

    if name == "tracking":
        return TrackingGuidance(nominal, reference, scenario.tracking.options()), None
    options = scenario.guidance.options()
    if name == "correction-adaptive":
        # The anchor is the nominal optimum; an estimate that moves the model far
        # from nominal leaves it behind (anchored with the estimator: 1 of the 5
        # paper's cases lost by kilometres), so the adaptive law solves the paper's problem.
        options = dataclasses.replace(options, anchored=False)
    law = CorrectionGuidance(nominal, reference, options)
    return law, (AeroEstimator(nominal) if name == "correction-adaptive" else None)


def flight_record(truth, flight):
    """Time histories (SI) and per-cycle status of a flight, as plain arrays."""
    x = np.asarray(normalised_from_si(truth.vehicle, flight.x_si.T))
    n = x.shape[1]
    q, mach = (
        np.asarray(v).ravel()
        for v in truth.dynamics.outputs.map(n)(x, flight.command.T, truth.dispersion)[:2]
    )
    cycles = flight.cycles
    keys = sorted({k for c in cycles for k, v in c.items() if np.isscalar(v) and not isinstance(v, str)})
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


def run_case(scenario, case, law_name, reference, hindsight_fuel_kg, progress=None):
    """Fly one case with one law; the Table 2 row and the time histories."""
    nominal = scenario.problem()
    truth = scenario.problem(case)
    law, estimator = make_law(law_name, scenario, nominal, reference)
    flight = fly(
        truth,
        nominal,
        law,
        reference.control_at_energy,
        scenario.guidance.flight_options(),
        estimator=estimator,
        progress=progress,
    )
    t0 = time.perf_counter()
    record = flight_record(truth, flight)
    recording_s = time.perf_counter() - t0
    ms = flight.cycle_ms()
    row = {
        "case": case,
        "guidance": law_name,
        **flight.terminal_errors(truth),
        "fuel_kg": flight.fuel_kg,
        "q_max_pa": float(np.max(record["q_pa"])),
        "hindsight_fuel_kg": hindsight_fuel_kg,
        "gap_percent": 100 * (flight.fuel_kg / hindsight_fuel_kg - 1),
        "final_time_s": float(flight.t_s[-1]),
        "reached_final_energy": flight.reached_final_energy,
        "cycles": len(flight.cycles),
        "cycle_ms_median": float(np.median(ms)) if len(ms) else 0.0,
        "cycle_ms_max": float(np.max(ms)) if len(ms) else 0.0,
        "wall_time_s": {**{k: float(v) for k, v in flight.wall_time_s.items()}, "recording": recording_s},
    }
    return row, record


def equal_terms(scenario, case, row, seeds):
    """The hindsight optimum on a flight's own terms, and the flight's gap to it.

    The target becomes the flight's landing and the q limit its q_max (if
    above the limit): a law that lands looser than asked, or rides above
    the q limit, is not credited for it. The flight is feasible for this
    problem, so its fuel is at least this optimum's (up to discretisation).
    IPOPT finds local optima: it is solved from each of ``seeds`` (off-line
    solutions, e.g. the case's hindsight optimum and the nominal one, or
    flights, see :func:`flown_seed`) and the lowest fuel is kept. NaN if
    the flight missed E_f or no solve converged.
    """
    from .cli import solve_offline

    nan = {"equal_terms_fuel_kg": float("nan"), "equal_terms_gap_percent": float("nan")}
    if not row["reached_final_energy"]:
        return nan
    t, c = scenario.target, scenario.constraints
    target = t.model_copy(
        update={
            "altitude_m": t.altitude_m + row["dr_f_m"],
            "velocity_mps": t.velocity_mps + row["dv_f_mps"],
            "flight_path_deg": t.flight_path_deg + row["dgamma_f_deg"],
        }
    )
    limits = c.model_copy(update={"q_max_pa": max(c.q_max_pa, row["q_max_pa"])})
    # Continuation: the q limit first, then the target; both at once from the
    # hindsight optimum failed to converge for a flight 4.8 % above the q limit.
    stages = [scenario.model_copy(update={"constraints": limits})] if limits.q_max_pa > c.q_max_pa else []
    stages.append(scenario.model_copy(update={"target": target, "constraints": limits}))

    def solved(solution):
        for stage in stages:
            solution = solve_offline(stage, case, nominal=solution)
        return solution

    found = _lowest(solved, dict(enumerate(seeds)))
    if found is None:
        return nan
    fuel = found[1].fuel_kg
    return {"equal_terms_fuel_kg": fuel, "equal_terms_gap_percent": 100 * (row["fuel_kg"] / fuel - 1)}


def _lowest(solve, seeds):
    """``(label, solution)`` of the lowest fuel of ``solve(seed)`` over ``seeds`` (label -> seed).

    IPOPT finds local optima; a seed it fails from is skipped. None if it failed from all.
    """
    best = None
    for label, seed in seeds.items():
        try:
            found = solve(seed)
        except RuntimeError:
            continue
        if best is None or found.fuel_kg < best[1].fuel_kg:
            best = (label, found)
    return best


def flown_seed(truth, record):
    """A flight's own trajectory (normalised, against energy) as a seed for :func:`solve_offline`.

    An :class:`~ascentguide.offline.OptimalSolution` whose status is "flown".

    The flight is feasible for its equal-terms problem, so it is a natural
    start: IPOPT converged from it where both optimal seeds failed (the
    speed -30 m/s correction flight of ``examples/other_cases.toml``), and
    for the case-1 correction flight it found an optimum 0.07 kg lower.
    """
    x_si = np.stack([record["altitude_m"], record["velocity_mps"], np.radians(record["flight_path_deg"])])
    x = np.asarray(normalised_from_si(truth.vehicle, np.vstack([x_si, record["mass_kg"]]))).T
    e = np.asarray(record["energy"])
    rising = np.concatenate([[True], np.diff(e) > 0])  # interpolation wants increasing energy
    control = np.stack([np.radians(record["alpha_deg"]), record["throttle"]], axis=1)
    trajectory = Trajectory(
        energy=e[rising],
        state=x[rising],
        control=control[rising],
        time_s=np.asarray(record["time_s"])[rising],
        mass_ref_kg=truth.vehicle.initial_mass_kg,
    )
    return OptimalSolution(
        trajectory=trajectory,
        fuel_kg=trajectory.fuel_kg,
        final_time_s=float(trajectory.time_s[-1]),
        solve_time_s=0.0,
        iterations=0,
        success=True,
        status="flown",
        intervals=0,  # plant samples, not a mesh
    )


def best_hindsight(scenario, case, solution, flown, reference, cache_path, fresh=False):
    """The lowest hindsight optimum found: from the nominal optima and from every flight of the case.

    IPOPT finds local optima, and a flight is a start near a good one: in the
    cl +10 % case of ``examples/other_cases.toml`` the adaptive flight's
    trajectory led to an optimum 1.40 kg below the one from the nominal
    seed. ``solution`` is the nominal-seeded optimum (None if that solve
    failed), ``flown`` the flights
    as seeds (:func:`flown_seed`) by law, both on the search mesh; the case
    is also solved on the reference mesh from ``reference`` (the nominal
    optimum the laws fly), the mesh the laws' reference has. Local optima and
    the two meshes differ by up to 0.6 kg (case 3: 5457.27 and 5457.91 kg),
    so the lowest is kept. The result is cached at ``cache_path``.
    """
    from .cli import SolveError, refine, solve_offline

    if cache_path.exists() and not fresh:
        return json.loads(cache_path.read_text())
    first = {} if solution is None else {"nominal": solution}  # None: the nominal-seeded solve failed
    seeds = {**first, **flown, "reference": reference}

    def solved(seed):
        if seed is solution:
            return solution
        if seed is reference:
            return refine(scenario, reference, case)
        return solve_offline(scenario, case, nominal=seed)

    found = _lowest(solved, seeds)
    if found is None:
        raise SolveError(f"{scenario.source}: no hindsight optimum of case {case!r} from any seed")
    seed, best = found
    record = {
        "fuel_kg": best.fuel_kg,
        "final_time_s": best.final_time_s,
        "status": best.status,
        "seed": seed,
        "intervals": best.intervals,
        "nominal_seed_fuel_kg": float("nan") if solution is None else solution.fuel_kg,
    }
    write_json(cache_path, record)
    return record


def _source_hash():
    """A hash of the package's own source: a changed model or law invalidates cached flights."""
    digest = hashlib.sha256()
    for path in sorted(Path(__file__).parent.rglob("*.py")):
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def fingerprint(scenario, laws):
    """A key of everything a cached flight depends on: scenario, laws and the code itself."""
    from . import __version__

    text = json.dumps(
        {
            "scenario": scenario.model_dump(mode="json"),
            "laws": list(laws),
            "version": __version__,
            "source": _source_hash(),
        },
        sort_keys=True,
    )
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _save_run(path, row, record):
    data = {
        "row": row,
        "record": {k: v for k, v in record.items() if k != "cycles"},
        "cycles": record["cycles"],
    }
    write_json(path, data)


def _load_run(path):
    data = json.loads(Path(path).read_text())
    row = {k: float("nan") if v is None else v for k, v in data["row"].items()}  # null was NaN
    record = {k: np.asarray(v, float) for k, v in data["record"].items()}
    record["cycles"] = {k: np.asarray(v, float) for k, v in data["cycles"].items()}
    return row, record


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
    from .cli import SolveError, solve_offline

    reference = reference_solution.trajectory
    try:
        h = solve_offline(scenario, case, nominal=nominal_solution)
    except SolveError:
        h = None  # the flights and the reference seed the hindsight below
    provisional = float("nan") if h is None else h.fuel_kg
    rows, records, paths = [], {}, []
    for k, law_name in enumerate(laws):
        path = runs_dir / f"{case}-{law_name}.json"
        if path.exists() and not fresh:
            row, record = _load_run(path)
        else:
            on_flight = None if progress is None else (lambda fraction, k=k: progress(k + fraction))
            own = (
                tracking_reference if law_name == "tracking" and tracking_reference is not None else reference
            )
            row, record = run_case(scenario, case, law_name, own, provisional, on_flight)
            _save_run(path, row, record)  # saved at once; its optimum on equal terms follows
        if progress is not None:
            progress(k + 1)
        rows.append(row)
        paths.append(path)
        records[law_name] = record
    # IPOPT finds local optima; every flight of the case seeds both optima below
    truth = scenario.problem(case)
    flown = {law: flown_seed(truth, records[law]) for law in laws}
    hindsight = best_hindsight(
        scenario, case, h, flown, reference_solution, runs_dir / f"{case}-hindsight.json", fresh
    )
    seeds = tuple(x for x in (h, nominal_solution, *flown.values()) if x is not None)
    for path, row, law_name in zip(paths, rows, laws):
        if "equal_terms_fuel_kg" not in row:
            row.update(equal_terms(scenario, case, row, seeds))
            _save_run(path, row, records[law_name])
        row["hindsight_fuel_kg"] = hindsight["fuel_kg"]
        row["gap_percent"] = 100 * (row["fuel_kg"] / row["hindsight_fuel_kg"] - 1)
    return rows, records, hindsight


def _on_dask(cases, run, workers, bar, n_laws):
    """``run(case)`` for every case on a local Dask cluster of ``workers`` processes, in case order.

    None if the cluster cannot start (no local sockets, say): the caller runs the cases itself.
    """
    import logging
    import sys

    from dask.distributed import Client, LocalCluster, as_completed

    try:
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.ERROR,
        )
    except (OSError, TimeoutError) as err:
        print(f"reproduce: no local Dask cluster ({err}); running the cases in this process", file=sys.stderr)
        return None
    with cluster, Client(cluster) as client:
        futures = {client.submit(run, case, pure=False): case for case in cases}
        done = {}
        for future in as_completed(futures):
            done[futures[future]] = future.result()  # a worker's exception is raised here
            bar.update(n_laws)
    return [done[case] for case in cases]


def reproduce(scenario, out_dir="results", laws=LAWS, fresh=False, show_progress=True, workers=None):
    """Run every case with every law and the hindsight optimum; write Table 2, figures, histories.

    ``workers``: processes of a local Dask cluster, one case each at a time
    (default: the machine's cores, at most one per case); 1 runs in this
    process, with a progress bar per flight.

    Returns
    -------
    dict
        ``rows`` (one per case and law), ``hindsight`` (per case), the
        nominal off-line optimum and the wall time.
    """
    from functools import partial

    from tqdm import tqdm

    from .cli import solve_offline, solve_reference, solve_tracking_reference

    t_start = time.perf_counter()
    out = Path(out_dir)
    runs_dir = out / "runs" / fingerprint(scenario, laws)
    nominal_solution = solve_offline(scenario)
    reference_solution = solve_reference(scenario, nominal_solution)
    reference = reference_solution.trajectory
    tracking_solution = solve_tracking_reference(scenario, reference_solution) if "tracking" in laws else None
    cases = [c.name for c in scenario.cases]
    workers = min(len(cases), workers or os.cpu_count() or 1)
    bar = tqdm(total=len(cases) * len(laws), unit="flight", disable=not show_progress, leave=False)
    run = partial(
        reproduce_case,
        scenario,
        laws=laws,
        nominal_solution=nominal_solution,
        reference_solution=reference_solution,
        runs_dir=runs_dir,
        fresh=fresh,
        tracking_reference=None if tracking_solution is None else tracking_solution.trajectory,
    )
    per_case = _on_dask(cases, run, workers, bar, len(laws)) if workers > 1 else None
    if per_case is None:
        per_case = []
        for n, case in enumerate(cases):
            bar.set_description(case)

            def progress(flights, n=n):
                bar.n = n * len(laws) + flights
                bar.refresh()

            per_case.append(run(case, progress=progress))
    rows = [row for case_rows, _, _ in per_case for row in case_rows]
    records = {(case, law): rec for case, (_, recs, _) in zip(cases, per_case) for law, rec in recs.items()}
    hindsight = {case: h for case, (_, _, h) in zip(cases, per_case)}
    bar.close()
    result = {
        "rows": rows,
        "hindsight": hindsight,
        "nominal_offline_fuel_kg": nominal_solution.fuel_kg,
        "reference_fuel_kg": reference.fuel_kg,
        "tracking_reference_fuel_kg": None
        if tracking_solution is None
        else tracking_solution.trajectory.fuel_kg,
        "q_limit_pa": scenario.constraints.q_max_pa,
        "latency_cycles": scenario.guidance.latency_cycles,
        "laws": {k: LAW_HELP[k] for k in laws},
    }
    write_json(out / "table2.json", result)
    write_atomic(out / "table2.csv", table_csv(rows))
    write_histories(out / "histories.nc", records, scenario)
    plot_figures(out, records, scenario.constraints.q_max_pa, cases, laws)
    result["wall_time_s"] = time.perf_counter() - t_start
    return result


CSV_KEYS = (
    "case",
    "guidance",
    "dr_f_m",
    "dv_f_mps",
    "dgamma_f_deg",
    "fuel_kg",
    "hindsight_fuel_kg",
    "gap_percent",
    "equal_terms_fuel_kg",
    "equal_terms_gap_percent",
    "q_max_pa",
    "final_time_s",
    "reached_final_energy",
    "cycles",
    "cycle_ms_median",
)


def table_csv(rows):
    """Table 2 as CSV text, one row per case and law."""
    lines = [",".join(CSV_KEYS)]
    for r in rows:
        lines.append(
            ",".join(str(r[k]) if isinstance(r[k], (str, bool)) else f"{r[k]:.6g}" for k in CSV_KEYS)
        )
    return "\n".join(lines) + "\n"


def format_table(result):
    """The printed Table 2: the paper's layout, then every law's terminal errors."""
    rows = {(r["case"], r["guidance"]): r for r in result["rows"]}
    laws = list(result["laws"])
    cases = list(result["hindsight"])
    w = max(8, 2 + max(len(c) for c in cases))
    head = f"{'case':<{w}}{'dr_f m':>9}{'dv_f m/s':>10}{'dgam_f deg':>11}"
    head += "".join(f"{'fuel ' + SHORT.get(law, law):>12}" for law in laws)
    head += f"{'hindsight':>11}" + "".join(f"{'gap ' + SHORT.get(law, law):>11}" for law in laws)
    head += f"{'q_max kPa':>11}"
    lines = [
        "Table 2: terminal errors and q_max of the correction guidance (corr); fuel in kg, gaps in % "
        "against the hindsight optimum",
        head,
    ]
    for case in cases:
        c = rows[(case, laws[0])]
        line = f"{case:<{w}}{c['dr_f_m']:9.2f}{c['dv_f_mps']:10.4f}{c['dgamma_f_deg']:11.4f}"
        line += "".join(f"{rows[(case, law)]['fuel_kg']:12.2f}" for law in laws)
        line += f"{result['hindsight'][case]['fuel_kg']:11.2f}"
        line += "".join(f"{rows[(case, law)]['gap_percent']:+11.3f}" for law in laws)
        line += f"{c['q_max_pa'] / 1e3:11.3f}"
        lines.append(line)
    lines += [
        "",
        "Every law at E = E_f (gap=: against the hindsight optimum on the flight's own terms,"
        " its landing as the target and its q_max as the limit):",
    ]
    lines.append(
        f"{'case':<{w}}{'guidance':<21}{'dr_f m':>9}{'dv_f m/s':>10}{'dgam_f deg':>11}{'fuel kg':>10}"
        f"{'gap %':>8}{'gap= %':>8}{'q_max kPa':>11}{'t_f s':>8}{'cycles':>7}{'ms/cycle':>9}"
    )
    for r in result["rows"]:
        flag = "" if r["reached_final_energy"] else "  E_f NOT REACHED"
        lines.append(
            f"{r['case']:<{w}}{r['guidance']:<21}{r['dr_f_m']:9.2f}{r['dv_f_mps']:10.4f}{r['dgamma_f_deg']:11.4f}"
            f"{r['fuel_kg']:10.2f}{r['gap_percent']:+8.3f}{r['equal_terms_gap_percent']:+8.3f}"
            f"{r['q_max_pa'] / 1e3:11.3f}{r['final_time_s']:8.2f}"
            f"{r['cycles']:7d}{r['cycle_ms_median']:9.2f}{flag}"
        )
    margin_fuel = result.get("tracking_reference_fuel_kg")
    if margin_fuel is not None and margin_fuel != result["reference_fuel_kg"]:
        lines.append(
            f"The tracking law follows a reference with alpha's margin ([tracking] alpha_margin_deg): "
            f"{margin_fuel:.2f} kg nominal, against {result['reference_fuel_kg']:.2f} kg."
        )
    return "\n".join(lines)


def write_histories(path, records, scenario):
    """One self-describing NetCDF file of every flight's time histories and cycle status."""
    import xarray as xr

    runs = [f"{case}/{law}" for case, law in records]
    n_samples = max(len(r["time_s"]) for r in records.values())
    cycle_keys = sorted({k for r in records.values() for k in r["cycles"]})
    n_cycles = max((len(v) for r in records.values() for v in r["cycles"].values()), default=0)

    def padded(values, n):
        out = np.full(n, np.nan)
        out[: len(values)] = values
        return out

    units = {
        "time_s": "s",
        "altitude_m": "m",
        "velocity_mps": "m/s",
        "flight_path_deg": "deg",
        "mass_kg": "kg",
        "alpha_deg": "deg",
        "throttle": "1",
        "q_pa": "Pa",
        "mach": "1",
        "energy": "normalised (V^2/2 - 1/R, units sqrt(g0 r0) and r0)",
        "fuel_kg": "kg",
    }
    data = {
        k: (("run", "sample"), np.stack([padded(r[k], n_samples) for r in records.values()]), {"units": u})
        for k, u in units.items()
    }
    for k in cycle_keys:
        data[f"cycle_{k}"] = (
            ("run", "cycle"),
            np.stack([padded(r["cycles"].get(k, []), n_cycles) for r in records.values()]),
            {"description": f"guidance status per cycle: {k}"},
        )
    ds = xr.Dataset(
        data,
        coords={"run": runs},
        attrs={
            "title": "ascentguide closed-loop flights (Table 2 runs)",
            "scenario": json.dumps(scenario.model_dump(mode="json")),
            "padding": "NaN after the end of each run",
        },
    )
    path = Path(path)
    tmp = path.with_suffix(".nc.tmp")
    ds.to_netcdf(tmp, engine="scipy")
    tmp.replace(path)


FIGURES = (
    ("figure4_altitude.png", "altitude_m", "altitude (km)", 1e-3),
    ("figure5_velocity.png", "velocity_mps", "speed (m/s)", 1.0),
    ("figure6_flight_path.png", "flight_path_deg", "flight-path angle (deg)", 1.0),
    ("figure7_alpha.png", "alpha_deg", "angle of attack (deg)", 1.0),
    ("figure8_dynamic_pressure.png", "q_pa", "dynamic pressure (kPa)", 1e-3),
)


def plot_figures(out, records, q_max_pa, cases, laws):
    """Figures 4 to 8: one quantity against time, all cases; correction solid, tracking dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    styles = {"correction": "-", "correction-adaptive": ":", "tracking": "--"}
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for name, key, label, scale in FIGURES:
        fig, ax = plt.subplots(figsize=(7.5, 4.5))
        for i, case in enumerate(cases):
            for law in laws:
                r = records[(case, law)]
                ax.plot(
                    r["time_s"],
                    np.asarray(r[key]) * scale,
                    styles.get(law, "-"),
                    color=colours[i % len(colours)],
                    lw=1.2 if law == "correction" else 0.9,
                    label=f"{case} {law}",
                )
        if key == "q_pa":
            ax.axhline(q_max_pa * scale, color="k", lw=1, ls="-.", label="q limit")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, ncol=3)
        fig.tight_layout()
        fig.savefig(Path(out) / name, dpi=120)
        plt.close(fig)
