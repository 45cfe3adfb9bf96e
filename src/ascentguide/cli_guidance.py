"""Guidance sub-commands: ``converge`` and ``reproduce``."""

from __future__ import annotations

import argparse


def positive_int(text):
    """An argparse type: an integer of at least 1."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}")
    return value


def register(sub, scenario_arg):
    """Add the guidance sub-commands to the parser."""
    p = sub.add_parser("converge", help="frozen-state convergence of the correction guidance")
    scenario_arg(p)
    p.add_argument(
        "--from-case",
        metavar="NAME",
        default=None,
        help="start from this case's hindsight optimum (default: the 4th case)",
    )
    p.add_argument("--steps", type=int, default=20, metavar="K", help="correction steps (default 20)")
    p.add_argument("--scheme", choices=("simpson", "hermite-simpson"), default="simpson")
    p.add_argument("--json", metavar="FILE", help="write the iteration records as JSON")
    p.set_defaults(run=_cmd_converge)

    p = sub.add_parser(
        "reproduce",
        help="Table 2 and Figures 4-8: every case with every guidance law, and the hindsight optimum",
    )
    scenario_arg(p)
    p.add_argument("--out", metavar="DIR", default="results", help="output directory (default results/)")
    p.add_argument("--json", action="store_true", help="print the results as JSON instead of the table")
    p.add_argument("--latency", type=int, choices=(0, 1), help="override the scenario's latency_cycles")
    p.add_argument("--fresh", action="store_true", help="ignore flights cached in DIR/runs/")
    p.add_argument(
        "--workers",
        type=positive_int,
        metavar="N",
        help="cases in parallel on a local Dask cluster (default: the cores; 1: in this process)",
    )
    p.set_defaults(run=_cmd_reproduce)

    p = sub.add_parser(
        "bench", help="cost per guidance cycle: correction (Python, C), IPOPT re-optimisation, tracking"
    )
    scenario_arg(p)
    p.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    p.add_argument(
        "--quick", action="store_true", help="a tiny run (smoke test): every 40th cycle, N = 5, 10"
    )
    p.add_argument("--no-c", action="store_true", help="skip the generated-C step")
    p.set_defaults(run=_cmd_bench)

    p = sub.add_parser("codegen", help="write the correction step as C, with a header and an example")
    scenario_arg(p)
    p.add_argument(
        "--out", metavar="DIR", default="ascentguide_c", help="output directory (default ascentguide_c/)"
    )
    p.set_defaults(run=_cmd_codegen)


def converge(scenario, from_case=None, steps=20, scheme="simpson"):
    """Apply ``steps`` corrections at the frozen nominal initial state.

    The first reference is the hindsight optimum of ``from_case`` (another
    case's vehicle and initial state): a wrong reference the guidance must
    correct. Returns the records and the off-line optima to compare with.
    """
    from .cli import solve_offline
    from .dynamics import si_from_normalised
    from .guidance.correction import CorrectionGuidance, GuidanceOptions
    from .offline import solve_energy_domain

    from_case = from_case or scenario.cases[min(3, len(scenario.cases) - 1)].name
    nominal = scenario.problem()
    offline = solve_offline(scenario)
    wrong = solve_offline(scenario, from_case, nominal=offline)
    g = scenario.guidance
    options = GuidanceOptions(
        nodes=g.nodes, sharpness=g.sharpness, throttle_sharpness=g.throttle_sharpness, scheme=scheme
    )
    same_n = solve_energy_domain(nominal, g.nodes, guess=offline.trajectory)
    guidance = CorrectionGuidance(nominal, wrong.trajectory, options)
    x0 = si_from_normalised(nominal.vehicle, nominal.x0)
    records = []
    for k in range(steps):
        st = guidance.step(x0).status
        records.append(
            {
                "step": k,
                "penalty": st.penalty_before,
                "cost": st.cost,
                "violation": st.violation,
                "penalty_after": st.penalty_after,
                "step_size": st.step_size,
                "fuel_kg": st.fuel_kg,
                "hu_norm": st.hu_norm,
                "defect_norm": st.defect_norm,
                "w_norm": st.w_norm,
                "delta_p": st.delta_p,
                "eta": st.eta,
                "eq30_ratio": st.eq30_ratio,
                "q_max_pa": st.q_max_pa,
                "condition_number": st.condition_number,
                "message": st.message,
                "time_ms": {k2: 1e3 * v for k2, v in st.time_s.items()},
            }
        )
    # The theory (eqs. 22 to 38) holds eta fixed; the safeguards raise it a few
    # times. The sequence to judge is the penalty of every iterate at one eta.
    eta = max((r["eta"] for r in records), default=0.0)
    for r in records:
        r["penalty_common_eta"] = r["cost"] + eta * r["violation"]
    return {
        "from_case": from_case,
        "common_eta": eta,
        "nodes": g.nodes,
        "scheme": scheme,
        "steps": records,
        "offline_fuel_kg": offline.fuel_kg,
        "offline_intervals": offline.intervals,
        "offline_same_n_fuel_kg": same_n.fuel_kg,
        "start_fuel_kg": wrong.fuel_kg,
        "final_fuel_kg": records[-1]["fuel_kg"] if records else wrong.fuel_kg,
    }


def _cmd_converge(args):
    from .scenario import load_scenario

    scenario = load_scenario(args.scenario)
    if args.from_case:
        scenario.case(args.from_case)
    out = converge(scenario, args.from_case, args.steps, args.scheme)
    print(
        f"frozen nominal initial state, reference: hindsight optimum of {out['from_case']} "
        f"({out['start_fuel_kg']:.2f} kg), N = {out['nodes']}, {out['scheme']}"
    )
    print(
        f"{'step':>4} {'penalty':>15} {'at eta*':>15} {'l_k':>9} {'fuel kg':>10} {'|H_u|':>9} "
        f"{'defect':>9} {'|W|':>9} {'delta p':>10} {'eq30':>7}"
    )
    for r in out["steps"]:
        print(
            f"{r['step']:4d} {r['penalty']:15.10f} {r['penalty_common_eta']:15.10f} {r['step_size']:9.3g} "
            f"{r['fuel_kg']:10.2f} {r['hu_norm']:9.2e} {r['defect_norm']:9.2e} {r['w_norm']:9.2e} "
            f"{r['delta_p']:10.2e} {r['eq30_ratio']:7.2g}"
        )
    fuel = out["final_fuel_kg"]
    print(
        f"penalty: at the eta in force per step; 'at eta*': every iterate at eta* = {out['common_eta']:.4g}"
    )
    print(
        f"off-line optimum: {out['offline_fuel_kg']:.2f} kg at {out['offline_intervals']} intervals "
        f"(guidance {100 * (fuel / out['offline_fuel_kg'] - 1):+.3f} %), "
        f"{out['offline_same_n_fuel_kg']:.2f} kg at N = {out['nodes']} "
        f"(guidance {100 * (fuel / out['offline_same_n_fuel_kg'] - 1):+.3f} %)"
    )
    if args.json:
        from .report import write_json

        write_json(args.json, out)
    return 0


def _cmd_reproduce(args):
    import json
    import sys

    from .report import _plain
    from .reproduce import format_table, reproduce
    from .scenario import load_scenario

    scenario = load_scenario(args.scenario)
    if args.latency is not None:
        scenario.guidance.latency_cycles = args.latency
    result = reproduce(
        scenario,
        args.out,
        fresh=args.fresh,
        show_progress=not args.json and sys.stderr.isatty(),
        workers=args.workers,
    )
    if args.json:
        print(json.dumps(_plain(result), indent=2))
        return 0
    print(format_table(result))
    print(
        f"\nlatency {scenario.guidance.latency_cycles} cycle(s), cycle {scenario.guidance.cycle_s} s; "
        f"wrote {args.out}/table2.csv, table2.json, histories.nc, figure4-8 PNGs "
        f"({result['wall_time_s']:.1f} s)"
    )
    return 0


def _cmd_bench(args):
    import sys

    from .bench import format_report, run
    from .report import write_json
    from .scenario import load_scenario

    scenario = load_scenario(args.scenario)
    result = run(
        scenario, quick=args.quick, with_c=not args.no_c, progress=lambda m: print(m, file=sys.stderr)
    )
    print(format_report(result))
    if args.json:
        write_json(args.json, result)
    return 0


def _cmd_codegen(args):
    from . import codegen
    from .cli import solve_reference
    from .dynamics import si_from_normalised
    from .guidance.correction import CorrectionGuidance
    from .scenario import load_scenario

    scenario = load_scenario(args.scenario)
    nominal = scenario.problem()
    guidance = CorrectionGuidance(nominal, solve_reference(scenario).trajectory, scenario.guidance.options())
    files = codegen.generate(args.out, guidance, si_from_normalised(nominal.vehicle, nominal.x0))
    print(f"wrote {files['source']}, {files['header']}, {files['example']}, example_data.h and Makefile")
    print(f"build and run the example: cd {args.out} && make && ./example")
    return 0
