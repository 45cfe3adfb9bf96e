"""The ``ascentguide`` command line."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from .scenario import ScenarioError, default_scenario_text, load_scenario


def _scenario_arg(parser):
    parser.add_argument("--scenario", metavar="FILE", help="scenario TOML (default: the paper's)")


def trajectory_series(problem, trajectory):
    """Named time histories of a trajectory, for plots and JSON."""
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


class SolveError(RuntimeError):
    """An off-line NLP that did not converge; the message says which problem and IPOPT's status."""


def _not_converged(scenario, problem, n, solution):
    """The error of an off-line NLP that failed: which problem, which mesh, IPOPT's status."""
    return SolveError(
        f"{scenario.source}: the off-line NLP of {problem} did not converge"
        f" on {n} intervals ({solution.status})"
    )


def solve_offline(scenario, case=None, nominal=None):
    """The off-line optimum of the nominal problem, or of a case's hindsight problem.

    A hindsight problem is seeded with the nominal optimum: its cold start is
    fragile (the alpha arcs on the bound), its warm start takes ~20 iterations.
    Pass ``nominal`` (a solution already computed) to solve several cases
    without solving the nominal problem again for each. Raises
    :class:`SolveError` if IPOPT fails.
    """
    from .offline import solve_energy_domain

    n = scenario.optimizer.intervals
    sol = nominal if nominal is not None else solve_energy_domain(scenario.problem(), n)
    if not sol.success:
        raise _not_converged(scenario, "the nominal problem", n, sol)
    if case is not None:
        nominal_time = sol.solve_time_s
        sol = solve_energy_domain(scenario.problem(case), n, guess=sol.trajectory)
        sol.extra["nominal_seed_solve_time_s"] = nominal_time
        if not sol.success:
            raise _not_converged(scenario, f"case {case!r}", n, sol)
    return sol


def refine(scenario, seed, case=None):
    """The nominal problem, or a case's hindsight problem, solved on the reference mesh from ``seed``.

    The reference mesh is ``[optimizer] reference_intervals``. The fuel of
    the 40-interval optimum is within 0.3 kg of the finer meshes' (nominal:
    5212.71 kg; 5212.72, 5212.43 and 5212.26 kg on 80, 120 and 160), but its
    trajectory is not as close: the control's corners where alpha leaves its
    bound fall inside intervals, and a law that follows the reference follows
    their error (replayed open loop, the 40-interval optimum misses the target
    by 10 m and 0.04 deg). Measured: the anchored correction's nominal loss
    against the reference's fuel is 0.037 % on 40 intervals, 0.012 % on 120.
    """
    from .offline import solve_energy_domain

    n = scenario.optimizer.reference_intervals
    if case is None and n == seed.intervals:
        return seed
    sol = solve_energy_domain(scenario.problem(case), n, guess=seed.trajectory)
    if not sol.success:
        raise _not_converged(scenario, "the nominal problem" if case is None else f"case {case!r}", n, sol)
    return sol


def solve_reference(scenario, nominal=None):
    """The reference the guidance laws fly: the nominal optimum on the reference mesh.

    ``nominal``: the nominal optimum on the search mesh, if already solved.
    """
    return refine(scenario, nominal if nominal is not None else solve_offline(scenario))


def solve_tracking_reference(scenario, reference):
    """The reference the tracking law follows: ``reference`` re-solved with alpha's margin.

    With ``[tracking] alpha_margin_deg`` > 0 the nominal problem is solved on
    the reference mesh, warm from ``reference``, with alpha's lower bound
    raised by the margin; the law's commands may still use the whole range.
    A tracking law whose reference rides a control bound has no authority in
    that direction (with cl +10 % the reference's last 23 s on alpha's 0 deg
    bound leave it 521 m high at E_f; with a 1 deg margin, 33 m).
    """
    from .offline import solve_energy_domain

    if scenario.tracking.alpha_margin_deg == 0:
        return reference
    n = scenario.optimizer.reference_intervals
    problem = scenario.problem(constraints=scenario.tracking_constraints())
    sol = solve_energy_domain(problem, n, guess=reference.trajectory)
    if not sol.success:
        margin = scenario.tracking.alpha_margin_deg
        raise _not_converged(
            scenario, f"the tracking reference ([tracking] alpha_margin_deg = {margin})", n, sol
        )
    return sol


def optimize_summary(scenario, case=None):
    """Solve, cross-check and re-integrate one problem; the ``optimize`` JSON."""
    from .offline import solve_time_domain
    from .plant import reintegrate

    problem = scenario.problem(case)
    sol = solve_offline(scenario, case)
    cross = solve_time_domain(problem, scenario.optimizer.intervals, guess=sol.trajectory)
    _, mismatch = reintegrate(problem, sol.trajectory)
    traj = sol.trajectory
    series = trajectory_series(problem, traj)
    summary = {
        "case": case or "nominal",
        "fuel_kg": sol.fuel_kg,
        "final_time_s": sol.final_time_s,
        "q_max_pa": float(np.max(series["q_pa"])),
        "final_altitude_m": float(traj.altitude_m[-1]),
        "final_velocity_mps": float(traj.velocity_mps[-1]),
        "final_flight_path_deg": float(traj.flight_path_deg[-1]),
        "solve_time_s": sol.solve_time_s,
        "iterations": sol.iterations,
        "status": sol.status,
        "nodes": 2 * sol.intervals + 1,
        "intervals": sol.intervals,
        "time_domain_fuel_kg": cross.fuel_kg,
        "time_domain_final_time_s": cross.final_time_s,
        "time_domain_solve_time_s": cross.solve_time_s,
        "time_domain_status": cross.status,
        "fuel_difference_percent": 100 * (cross.fuel_kg / sol.fuel_kg - 1),
        "reintegration_error": mismatch,
    }
    return summary, problem, traj, series


def _cmd_optimize(args):
    scenario = load_scenario(args.scenario)
    if args.case:
        scenario.case(args.case)
    summary, problem, _, series = optimize_summary(scenario, args.case)
    r = summary["reintegration_error"]
    print(
        f"{summary['case']}: fuel {summary['fuel_kg']:.2f} kg in {summary['final_time_s']:.2f} s, "
        f"q_max {summary['q_max_pa'] / 1e3:.3f} kPa "
        f"({summary['intervals']} intervals, {summary['iterations']} IPOPT iterations, "
        f"{summary['solve_time_s']:.2f} s)"
    )
    print(
        f"  final state: {summary['final_altitude_m']:.1f} m, {summary['final_velocity_mps']:.3f} m/s, "
        f"{summary['final_flight_path_deg']:.4f} deg"
    )
    print(
        f"  time-domain cross-check: {summary['time_domain_fuel_kg']:.2f} kg "
        f"({summary['fuel_difference_percent']:+.3f} %), {summary['time_domain_solve_time_s']:.2f} s"
    )
    print(
        f"  re-integration error at E_f: {r['altitude_m']:+.2f} m, {r['velocity_mps']:+.4f} m/s, "
        f"{r['flight_path_deg']:+.4f} deg"
    )
    if args.json:
        from .report import write_json

        write_json(args.json, summary)
    if args.plot:
        from .report import plot_trajectory

        plot_trajectory(args.plot, {summary["case"]: series}, problem.q_max_pa)
    return 0


def _cmd_scenario(args):
    if args.scenario:
        load_scenario(args.scenario)  # validate
        with open(args.scenario) as handle:
            sys.stdout.write(handle.read())
    else:
        sys.stdout.write(default_scenario_text())
    return 0


def main(argv=None):
    parser = argparse.ArgumentParser(prog="ascentguide", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("optimize", help="solve the off-line fuel-optimal problem")
    _scenario_arg(p)
    p.add_argument("--case", metavar="NAME", help="solve this case's hindsight problem")
    p.add_argument("--json", metavar="FILE", help="write the summary as JSON")
    p.add_argument("--plot", metavar="FILE", help="draw the optimum against time")
    p.set_defaults(run=_cmd_optimize)

    p = sub.add_parser("scenario", help="print the scenario (default: the paper's)")
    _scenario_arg(p)
    p.set_defaults(run=_cmd_scenario)

    from . import cli_guidance

    cli_guidance.register(sub, _scenario_arg)

    args = parser.parse_args(argv)
    try:
        return args.run(args)
    except ScenarioError as err:
        print(f"ascentguide: {err}", file=sys.stderr)
        return 2
    except SolveError as err:
        print(f"ascentguide: {err}", file=sys.stderr)
        return 3


if __name__ == "__main__":
    sys.exit(main())
