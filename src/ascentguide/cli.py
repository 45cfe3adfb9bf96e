"""The ``ascentguide`` command line: argument parsing, and nothing else.

Exit status: 0 done; 1 a flight failed its requirements; 2 bad input (a
scenario field, an output path, an argument); 3 an off-line solve that did
not converge; 4 an internal error (a bug: its traceback is written to a
file the message names); 5 a replayed run that does not reproduce its
campaign's record. Every error is one line on stderr.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

from .errors import UserError
from .version import __version__

EXIT_FAILED, EXIT_INTERNAL, EXIT_NOT_REPRODUCED = 1, 4, 5


def positive_int(text):
    """An argparse type: an integer of at least 1."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}")
    return value


def seed(text):
    """An argparse type: a seed, an integer of at least 0 (NumPy's SeedSequence)."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text!r}")
    return value


def scheduler_address(text):
    """An argparse type: a Dask scheduler's address, ``[protocol://]host:port``."""
    protocol, _, rest = text.rpartition("://")
    host, _, port = rest.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536 or protocol not in ("", "tcp", "tls"):
        raise argparse.ArgumentTypeError(f"must be a scheduler address as tcp://host:port, got {text!r}")
    return text


def law_list(text):
    """An argparse type: comma-separated law names."""
    from .laws import LAWS

    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in LAWS]
    if not names or unknown:
        raise argparse.ArgumentTypeError(f"laws are {', '.join(LAWS)}; got {text!r}")
    if len(set(names)) < len(names):
        raise argparse.ArgumentTypeError(f"each law once; got {text!r}")
    return tuple(names)


def _say(args, *lines):
    """Print unless --quiet."""
    if not args.quiet:
        print(*lines, sep="\n")


def _emit(args, data, *lines):
    """``data`` as JSON with --json, else the human ``lines`` (unless --quiet)."""
    from .reporting.files import plain

    if args.json:
        print(json.dumps(plain(data), indent=2))
    else:
        _say(args, *lines)


# -- commands ---------------------------------------------------------------------
def _cmd_optimize(args, scenario):
    from .experiments.optimize import optimize_summary
    from .reporting.figures import plot_trajectory
    from .reporting.files import write_json

    if args.case:
        scenario.case(args.case)
    summary, problem, _, series = optimize_summary(scenario, args.case)
    r = summary["reintegration_error"]
    _say(
        args,
        f"{summary['case']}: fuel {summary['fuel_kg']:.2f} kg in {summary['final_time_s']:.2f} s, "
        f"q_max {summary['q_max_pa'] / 1e3:.3f} kPa ({summary['intervals']} intervals, "
        f"{summary['iterations']} IPOPT iterations, {summary['solve_time_s']:.2f} s)",
        f"  final state: {summary['final_altitude_m']:.1f} m, {summary['final_velocity_mps']:.3f} m/s, "
        f"{summary['final_flight_path_deg']:.4f} deg",
        f"  independent check (time domain, cold, {summary['time_domain_intervals']} intervals): "
        f"{summary['time_domain_fuel_kg']:.2f} kg ({summary['fuel_difference_percent']:+.3f} %), "
        f"{summary['time_domain_status']}, {summary['time_domain_solve_time_s']:.2f} s",
        f"  re-integration error at E_f: {r['altitude_m']:+.2f} m, {r['velocity_mps']:+.4f} m/s, "
        f"{r['flight_path_deg']:+.4f} deg",
    )
    if args.json:
        write_json(args.json, summary)
    if args.plot:
        plot_trajectory(args.plot, {summary["case"]: series}, problem.q_max_pa)
    return 0


def _cmd_scenario(args, scenario):
    from .scenario import default_scenario_text

    if args.scenario:
        with open(args.scenario, encoding="utf-8") as handle:
            sys.stdout.write(handle.read())
    else:
        sys.stdout.write(default_scenario_text())
    return 0


def _cmd_converge(args, scenario):
    from .experiments.converge import converge
    from .reporting.files import write_json

    if args.from_case:
        scenario.case(args.from_case)
    out = converge(scenario, args.from_case, args.steps, args.scheme, args.law)
    lines = [
        f"frozen nominal initial state, law {out['law']}, reference: hindsight optimum of {out['from_case']} "
        f"({out['start_fuel_kg']:.2f} kg), N = {out['nodes']}, {out['scheme']}",
        f"{'step':>4} {'penalty':>15} {'at eta*':>15} {'l_k':>9} {'fuel kg':>10} {'|H_u|':>9} "
        f"{'defect':>9} {'|W|':>9} {'delta p':>10} {'eq30':>7}",
    ]
    for r in out["steps"]:
        lines.append(
            f"{r['step']:4d} {r['penalty']:15.10f} {r['penalty_common_eta']:15.10f} {r['step_size']:9.3g} "
            f"{r['fuel_kg']:10.2f} {r['hu_norm']:9.2e} {r['defect_norm']:9.2e} {r['w_norm']:9.2e} "
            f"{r['delta_p']:10.2e} {r['eq30_ratio']:7.2g}"
        )
    fuel = out["final_fuel_kg"]
    lines += [
        f"penalty: at the eta in force per step; 'at eta*': every iterate at eta* = {out['common_eta']:.4g}",
        f"off-line optimum: {out['offline_fuel_kg']:.2f} kg at {out['offline_intervals']} intervals "
        f"(guidance {100 * (fuel / out['offline_fuel_kg'] - 1):+.3f} %), "
        f"{out['offline_same_n_fuel_kg']:.2f} kg at N = {out['nodes']} "
        f"(guidance {100 * (fuel / out['offline_same_n_fuel_kg'] - 1):+.3f} %)",
    ]
    _say(args, *lines)
    if args.json:
        write_json(args.json, out)
    return 0


def _cmd_reproduce(args, scenario):
    from .experiments.table2 import LAWS, reproduce
    from .reporting.tables import format_table

    if args.latency is not None:
        scenario.guidance.latency_cycles = args.latency
    result = reproduce(
        scenario,
        args.out,
        laws=args.laws or LAWS,
        fresh=args.fresh,
        show_progress=not args.quiet,  # on stderr: --json keeps stdout for the JSON
        workers=args.workers,
        verbose=args.verbose,
    )
    _emit(
        args,
        result,
        format_table(result),
        f"\nlatency {scenario.guidance.latency_cycles} cycle(s), cycle {scenario.guidance.cycle_s} s; "
        f"wrote {args.out}/table2.csv, table2.json, histories.nc, figure4-8 PNGs "
        f"({result['wall_time_s']:.1f} s)",
    )
    return 0 if result["passed"] else EXIT_FAILED


def format_campaign(summary):
    """A campaign's summary as a table: outcomes, the success bound, worst and 99 %/90 % figures, fuel."""
    conf = int(100 * summary["confidence"])
    head = (
        f"{'law':<21}{'flown':>6}{'pass':>6}{'lost':>6}{'miss':>6}{'q>':>5}{'bad':>5}{'err':>5}{'excused':>8}"
        f"{'P(pass) >=':>11}{'worst dr m':>11}{'dv m/s':>8}{'dgam deg':>9}{'q kPa':>8}"
        f"{'99% dr m':>10}{'dgam deg':>9}{'q kPa':>8}{'fuel med':>10}{'p95':>9}"
    )
    lines = [
        f"{summary['runs']} runs of seed {summary['seed']} ({summary['sampler']}); P(pass): one-sided "
        f"Clopper-Pearson at {conf} %; 99 %: the order statistic covering 99 % at {conf} % (inf: a lost "
        "flight among them)",
        head,
    ]
    for law, e in summary["laws"].items():
        o, w, b = e["outcomes"], e["worst"], e["tolerance_bounds"]
        lines.append(
            f"{law:<21}{e['flown']:6d}{o['pass']:6d}{o['lost']:6d}{o['terminal_miss']:6d}{o['q_exceeded']:5d}"
            f"{o['bad_command']:5d}{o['error']:5d}{e['excused']:8d}"
            f"{e['success_lower_bound']:11.4f}{w['dr_f_m']:11.1f}"
            f"{w['dv_f_mps']:8.3f}{w['dgamma_f_deg']:9.3f}{w['q_max_pa'] / 1e3:8.1f}"
            f"{b['dr_f_m']['bound']:10.1f}{b['dgamma_f_deg']['bound']:9.3f}"
            f"{b['q_max_pa']['bound'] / 1e3:8.1f}"
            f"{e['fuel_kg']['median']:10.1f}{e['fuel_kg']['p95']:9.1f}"
        )
    z = summary["zero_failure_runs"]
    lines.append(
        f"zero-failure rule: {z['0.99']} runs all passing show 99 % at {conf} %, {z['0.999']} show 99.9 %; "
        f"default law: {summary['default_law']}"
    )
    return "\n".join(lines)


def _reproduction(changed):
    """The replay's line on its campaign's record (``changed``: :func:`record_differences`)."""
    if changed is None:
        return "  the campaign kept no record of this run to compare with"
    if not changed:
        return "  reproduces the campaign's record to the bit"
    first = sorted(changed, key=lambda k: (k not in ("outcome", "fuel_kg"), k != "outcome"))[:4]

    def value(v):
        return f"{v:.10g}" if isinstance(v, float) else "[...]" if isinstance(v, list) else str(v)

    shown = ", ".join(f"{k} {value(changed[k][0])} here {value(changed[k][1])}" for k in first)
    fields = f"{len(changed)} field" + "s" * (len(changed) > 1)
    return f"  differs from the campaign's record in {fields}: {shown}"


def _cmd_montecarlo(args, scenario):
    from .experiments.campaign import platform_differences, record_differences, replay, run_campaign

    if args.action == "replay":
        record, flown = replay(args.dir, args.run_number, args.law)
        changed = record_differences(args.dir, record)
        differs = platform_differences(args.dir)
        if differs:  # the record may differ in its last bits, or more (docs/montecarlo.md)
            print(
                "note: flown on another platform ("
                + ", ".join(f"{k} {was} here {now}" for k, (was, now) in differs.items())
                + "): the replay may not match the campaign's record",
                file=sys.stderr,
            )
        if changed:  # a record the campaign cannot stand by: said even with --quiet
            print(f"ascentguide: run {record['run']}:{_reproduction(changed)[1:]}", file=sys.stderr)
        reproduced = None if changed is None else not changed
        _emit(
            args,
            {**record, "reproduces_record": reproduced, "record_differences": changed or {}},
            f"run {record['run']} ({record['law']}): {record['outcome']}"
            + (f" ({record['reason']})" if record["reason"] else ""),
            "  "
            + ", ".join(f"{k} {v:+.4g}" for k, v in flown.terminal_errors.items())
            + f", q_max {record['q_max_pa'] / 1e3:.2f} kPa, fuel {record['fuel_kg']:.2f} kg",
            f"  wrote {args.dir}/replay/run{record['run']:05d}-{record['law']}.nc and .png",
            *([] if changed else [_reproduction(changed)]),
        )
        return EXIT_NOT_REPRODUCED if changed else 0
    summary = run_campaign(
        scenario,
        args.out,
        args.runs,
        args.seed,
        args.sampler,
        args.laws,
        args.hindsight,
        args.workers,
        args.scheduler,
        show_progress=not args.quiet,  # on stderr: --json keeps stdout for the JSON
        verbose=args.verbose,
    )
    _emit(
        args,
        summary,
        format_campaign(summary),
        f"wrote {args.out}/runs.parquet, summary.json and figures ({summary['wall_time_s']:.0f} s)",
    )
    return 0


def _cmd_bench(args, scenario):
    import logging

    from .experiments.bench import format_report, run
    from .reporting.files import write_json

    progress = logging.getLogger("ascentguide.bench").info
    result = run(scenario, quick=args.quick, with_c=not args.no_c, progress=progress)
    _say(args, format_report(result))
    if args.json:
        write_json(args.json, result)
    return 0


def _cmd_codegen(args, scenario):
    from . import assemble
    from .guidance import codegen
    from .model.dynamics import si_from_normalised

    nominal = assemble.problem(scenario)
    law, _ = assemble.make_law(
        assemble.DEFAULT, scenario, nominal, assemble.solve_reference(scenario).trajectory
    )
    files = codegen.generate(args.out, law, si_from_normalised(nominal.vehicle, nominal.x0))
    _say(
        args,
        f"wrote {files['source']}, {files['header']}, {len(files['kernels'])} vectorised kernels, "
        f"{files['example']}, example_data.h and Makefile",
        f"build and run the example: cd {args.out} && make && ./example",
    )
    return 0


# -- the parser ---------------------------------------------------------------------
def parser():
    """The argument parser of every sub-command."""
    top = argparse.ArgumentParser(
        prog="ascentguide", description="Optimal ascent guidance of scramjet vehicles."
    )
    top.add_argument("--version", action="version", version=f"ascentguide {__version__}")
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--scenario", metavar="FILE", help="scenario TOML (default: the paper's)")
    loud = common.add_mutually_exclusive_group()
    loud.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    loud.add_argument("-v", "--verbose", action="store_true", help="also debug logs and Dask's")
    sub = top.add_subparsers(dest="command", required=True)

    def command(name, run, help_text):
        p = sub.add_parser(name, parents=[common], help=help_text)
        p.set_defaults(run=run, dirs=(), files=())
        return p

    for add in (_optimize_parser, _converge_parser, _reproduce_parser, _montecarlo_parser, _tool_parsers):
        add(command)
    return top


def _optimize_parser(command):
    p = command("optimize", _cmd_optimize, "solve the off-line fuel-optimal problem")
    p.add_argument("--case", metavar="NAME", help="solve this case's hindsight problem")
    p.add_argument("--json", metavar="FILE", help="write the summary as JSON")
    p.add_argument("--plot", metavar="FILE", help="draw the optimum against time (.png, .pdf or .svg)")
    p.set_defaults(files=(("--json", "json", None), ("--plot", "plot", "figure")))
    command("scenario", _cmd_scenario, "print the scenario (default: the paper's)")


def _converge_parser(command):
    p = command("converge", _cmd_converge, "frozen-state convergence of a correction law")
    p.add_argument(
        "--from-case", metavar="NAME", help="start from this case's hindsight optimum (default: the 4th)"
    )
    p.add_argument(
        "--steps", type=positive_int, default=20, metavar="K", help="correction steps (default 20)"
    )
    p.add_argument("--scheme", choices=("simpson", "hermite-simpson"), default="simpson")
    p.add_argument("--law", choices=("paper", "correction-adaptive"), default="paper", help="default: paper")
    p.add_argument("--json", metavar="FILE", help="write the iteration records as JSON")
    p.set_defaults(files=(("--json", "json", None),))


def _reproduce_parser(command):
    p = command("reproduce", _cmd_reproduce, "Table 2 and Figures 4-8: every case with every law")
    p.add_argument("--out", metavar="DIR", default="results", help="output directory (default results/)")
    p.add_argument("--json", action="store_true", help="print the results as JSON instead of the table")
    p.add_argument("--laws", type=law_list, metavar="A,B", help="laws to fly (default: all)")
    p.add_argument("--latency", type=int, choices=(0, 1), help="override the scenario's latency_cycles")
    p.add_argument("--fresh", action="store_true", help="ignore flights cached in DIR/runs/")
    p.add_argument(
        "--workers",
        type=positive_int,
        metavar="N",
        help="processes of a local Dask cluster (default: the cores)",
    )
    p.set_defaults(dirs=(("--out", "out"),))


def _montecarlo_parser(command):
    p = command(
        "montecarlo", _cmd_montecarlo, "a Monte Carlo campaign over the scenario's dispersion envelope"
    )
    p.add_argument("--runs", type=positive_int, default=230, metavar="N", help="draws (default 230)")
    p.add_argument("--seed", type=seed, default=1, metavar="S", help="seed of the draws (default 1)")
    p.add_argument("--sampler", choices=("random", "lhs", "sobol"), default="random")
    p.add_argument(
        "--laws", type=law_list, metavar="A,B", help="laws to fly (default: the default law, tracking)"
    )
    p.add_argument("--out", metavar="DIR", default="campaign", help="output directory (default campaign/)")
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--workers", type=positive_int, metavar="N", help="local Dask workers (default: the cores)"
    )
    where.add_argument(
        "--scheduler",
        type=scheduler_address,
        metavar="ADDRESS",
        help="a running Dask scheduler, tcp://host:port",
    )
    p.add_argument("--hindsight", action="store_true", help="also each run's hindsight optimum and gap")
    p.add_argument("--json", action="store_true", help="print the summary as JSON instead of the table")
    p.set_defaults(dirs=(("--out", "out"),), action=None)
    actions = p.add_subparsers(dest="action")
    r = actions.add_parser("replay", help="re-fly one run of a campaign exactly")
    r.add_argument("dir", metavar="DIR", help="the campaign's directory")
    r.add_argument("run_number", type=int, metavar="RUN", help="the run's number")
    r.add_argument("--law", help="one of the campaign's laws (default: its first)")
    r.add_argument("--json", action="store_true", help="print the flight's record as JSON")
    r.set_defaults(dirs=())


def _tool_parsers(command):
    p = command("bench", _cmd_bench, "cost per guidance cycle: correction (Python, C), IPOPT, tracking")
    p.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    p.add_argument(
        "--quick", action="store_true", help="a tiny run (smoke test): every 40th cycle, N = 5, 10"
    )
    p.add_argument("--no-c", action="store_true", help="skip the generated-C step")
    p.set_defaults(files=(("--json", "json", None),))
    p = command("codegen", _cmd_codegen, "write the correction step as C, with a header and an example")
    p.add_argument(
        "--out", metavar="DIR", default="ascentguide_c", help="output directory (default ascentguide_c/)"
    )
    p.set_defaults(dirs=(("--out", "out"),))


def _check_outputs(args):
    from .reporting.files import FIGURE_SUFFIXES, check_directory, check_file

    for option, name in args.dirs:
        check_directory(getattr(args, name), option)
    for option, name, kind in args.files:
        if getattr(args, name):
            check_file(getattr(args, name), option, FIGURE_SUFFIXES if kind == "figure" else None)


#: the BLAS and OpenMP thread counts a command sets, unless the user has set them
BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def single_threaded_blas():
    """One BLAS thread per process, before NumPy loads, unless the environment says otherwise.

    A flight's linear algebra is of 2 to 80 unknowns: OpenBLAS's second thread only spins
    (measured on a drawn flight of the default envelope: 2.55 s of CPU for 1.28 s of wall time,
    1.28 s with one thread, the same wall time), and a campaign's workers already fill the cores.
    Local Dask workers inherit it.
    """
    for name in BLAS_THREADS:
        os.environ.setdefault(name, "1")


def main(argv=None):
    """Run the command line; returns the exit status.

    The output paths are checked before the scenario loads, and before any
    heavy module (CasADi, SciPy, Dask) is imported.
    """
    args = parser().parse_args(argv)
    single_threaded_blas()
    _log_to_stderr(args)
    t0 = time.perf_counter()
    try:
        _check_outputs(args)
        from .scenario import load_scenario

        scenario = load_scenario(args.scenario)
        status = args.run(args, scenario)
    except UserError as err:
        print(f"ascentguide: {err}", file=sys.stderr)
        return err.exit_status
    except BrokenPipeError:  # the reader went away (| head): not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        print(f"ascentguide: interrupted after {time.perf_counter() - t0:.0f} s", file=sys.stderr)
        return 130
    except Exception as err:  # a bug: one line, the traceback kept, and not a failed flight's status
        print(
            f"ascentguide: internal error: {type(err).__name__}: {err} ({_keep_traceback()})", file=sys.stderr
        )
        return EXIT_INTERNAL
    return status


def _log_to_stderr(args):
    """The package's logger to stderr, one ``ascentguide: message`` line a record: warnings and
    progress (INFO) by default, errors only with --quiet, everything with --verbose."""
    import logging

    class Stderr(logging.StreamHandler):
        """Writes to ``sys.stderr`` as it is when a record comes (a redirect, a test's capture)."""

        ascentguide_cli = True

        @property
        def stream(self):
            return sys.stderr

        @stream.setter
        def stream(self, _value):
            pass

    logger = logging.getLogger("ascentguide")
    if not any(getattr(h, "ascentguide_cli", False) for h in logger.handlers):
        handler = Stderr()
        handler.setFormatter(logging.Formatter("ascentguide: %(message)s"))
        logger.addHandler(handler)
    logger.setLevel(logging.ERROR if args.quiet else logging.DEBUG if args.verbose else logging.INFO)


def _keep_traceback():
    """Write the exception being handled to a file; returns where, for the one-line message."""
    import tempfile
    import traceback

    try:
        with tempfile.NamedTemporaryFile(
            "w", prefix="ascentguide-traceback-", suffix=".txt", delete=False
        ) as f:
            traceback.print_exc(file=f)
        return f"traceback in {f.name}"
    except OSError:
        return "no traceback file could be written"


if __name__ == "__main__":
    sys.exit(main())
