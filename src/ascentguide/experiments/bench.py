"""Cost per guidance cycle, side by side in one run.

:func:`run` replays the navigation states of a closed-loop case-4 flight
(the states the correction guidance was given, latency included) through:

(a) the default correction law's cycle as the closed loop calls it, with
    backend "c" where a C compiler is found (the whole cycle in one call of
    compiled C, checked against the CasADi path at every cycle), and on the
    CasADi path beside it;
(b) the take-away step of ``ascentguide codegen``, compiled with the
    system's C compiler and loaded back with ``casadi.external``. Reported
    two ways: the C call alone on the law's inputs, and in a pure C loop
    (the generated example program);
(c) NLP guidance: IPOPT on the same problem and N, warm-started;
(d) the tracking law;
(e) real-time-iteration NMPC: one SQP step per cycle, HPIPM (:mod:`..guidance.rti`).

It also times the generated step in a pure C loop, splits the wall time of
closed-loop runs into plant, guidance, prediction and recording, and measures
how one step's cost grows with N. Every figure is measured in the same run.
"""

from __future__ import annotations

import os
import platform
import tempfile
import time

import numpy as np

from .. import assemble
from ..closedloop import fly
from ..guidance import codegen
from ..guidance.correction import CorrectionGuidance
from ..guidance.nlp import NLPGuidance
from ..guidance.rti import RTIGuidance, RTIOptions
from ..guidance.tracking import TrackingGuidance
from ..model.dynamics import si_from_normalised
from ..version import platform_fingerprint
from .campaign import fly_drawn
from .flight import fly_case
from .sampling import draw


def machine():
    """What the figures were measured on (the campaign's platform fingerprint, with the cores)."""
    here = platform_fingerprint()
    return {
        "cpu": here["cpu"],
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "python": here["python"],
        "casadi": here["casadi"],
    }


def _summary(ms):
    ms = np.asarray(ms, float)
    return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99)), "max": float(np.max(ms))}


def record_states(scenario, case):
    """The inputs the correction guidance was given over a closed-loop flight of ``case``."""
    nominal = assemble.problem(scenario)
    reference = _reference(scenario)
    law = Recording(CorrectionGuidance(nominal, reference, assemble.correction_options(scenario)))
    fly(
        assemble.problem(scenario, case),
        nominal,
        law,
        reference,
        assemble.flight_options(scenario),
    )
    return np.array(law.states)


class Recording:
    """A law that records the navigation states it is given, then steps the law it wraps."""

    def __init__(self, law):
        self.law, self.states = law, []

    def step(self, navigation_state_si, time_s=None):
        self.states.append(np.array(navigation_state_si, float))
        return self.law.step(navigation_state_si, time_s)

    def set_model_dispersion(self, dispersion, keep_anchor=False):
        self.law.set_model_dispersion(dispersion, keep_anchor)


_NOMINAL = {}


def _solved(scenario):
    """``(nominal optimum, reference the laws fly)`` of the scenario, solved once per benchmark run."""
    key = scenario.model_dump_json()
    if key not in _NOMINAL:
        nominal = assemble.solve_offline(scenario)
        _NOMINAL[key] = (nominal, assemble.solve_reference(scenario, nominal))
    return _NOMINAL[key]


def _reference(scenario):
    return _solved(scenario)[1].trajectory


def replay(law, states):
    """Wall time (ms) of every call and the results."""
    times, results = [], []
    for x in states:
        t0 = time.perf_counter()
        results.append(law.step(x))
        times.append(1e3 * (time.perf_counter() - t0))
    return np.array(times), results


def _phase_medians(results):
    """Median wall time (ms) of each phase of the correction steps."""
    return {
        k: float(np.median([1e3 * r.status.time_s[k] for r in results])) for k in results[0].status.time_s
    }


def _relative_difference(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1.0)))


def _take_away_replay(law, step, states):
    """The take-away C ``step`` on ``law``'s inputs at each state: its call times (ms) and the
    largest relative difference of its updated plan from the law's own cycle."""
    times, worst = [], 0.0
    for x in states:
        inputs = list(law.step_inputs(x).values())
        t0 = time.perf_counter()
        Z_new = np.asarray(step(*inputs)[0])
        times.append(1e3 * (time.perf_counter() - t0))
        result = law.step(x)
        if result.status.accepted:
            worst = max(worst, _relative_difference(Z_new, law.scaled_plan[1]))
    return times, worst


def _per_cycle_match(law_a, law_b, states):
    """Largest relative difference of ``law_b``'s plan and command from ``law_a``'s, cycle by cycle.

    Both start every cycle from ``law_a``'s state, so the figure is the step's
    own agreement, not rounding carried over hundreds of cycles.
    """
    worst = 0.0
    for x in states:
        law_b.restore(law_a.snapshot())
        ra, rb = law_a.step(x), law_b.step(x)
        worst = max(
            worst,
            _relative_difference(rb.plan.state, ra.plan.state),
            _relative_difference(rb.command.control, ra.command.control),
        )
    return worst


def n_scaling(scenario, nodes=(5, 10, 20, 40, 80), repeats=30):
    """Median cycle time (backend "casadi") at a frozen state for each N, and the fitted exponent."""
    nominal = assemble.problem(scenario)
    reference = _reference(scenario)
    x0 = si_from_normalised(nominal.vehicle, nominal.x0)
    rows = []
    for n in nodes:
        options = assemble.correction_options(scenario, nodes=n, backend="casadi")
        law = CorrectionGuidance(nominal, reference, options)
        for _ in range(5):  # converge first: the steady state of a cycle
            law.step(x0)
        ms, results = replay(law, [x0] * repeats)
        phases = _phase_medians(results)
        backtracks = float(np.median([r.status.backtracks for r in results]))
        rows.append(
            {
                "nodes": n,
                "step_ms_median": float(np.median(ms)),
                "backtracks_median": backtracks,
                "phases_ms_median": phases,
            }
        )

    # The line search's cost depends on how many trials each N needs at this state (backtracks_median).
    return {"rows": rows, "exponent": _exponent(rows, "step_ms_median")}


def rti_n_scaling(scenario, nodes=(5, 10, 20, 40), repeats=20):
    """Median RTI step at the initial state, converged first, for each N, and the fitted exponent."""
    nominal = assemble.problem(scenario)
    reference = _reference(scenario)
    x0 = si_from_normalised(nominal.vehicle, nominal.x0)
    rows = []
    for n in nodes:
        law = RTIGuidance(nominal, reference, RTIOptions(nodes=n))
        for _ in range(5):
            law.step(x0)
        # a converged plan returns before the QP; one moving state keeps every step a full iteration
        states = [x0 + [0.0, 0.0, 1e-4 * (k % 2), 0.0] for k in range(repeats)]
        ms, _ = replay(law, states)
        rows.append({"nodes": n, "step_ms_median": float(np.median(ms))})
    return {"rows": rows, "exponent": _exponent(rows, "step_ms_median")}


def _exponent(rows, key):
    """The fitted exponent of ``key`` against N (log-log), NaN with one row."""
    x, y = np.log([r["nodes"] for r in rows]), np.log([r[key] for r in rows])
    return float(np.polyfit(x, y, 1)[0]) if len(rows) > 1 else float("nan")


def closed_loop_breakdown(scenario, laws=("correction",)):
    """Where the wall time of closed-loop runs goes, per case: plant, guidance, prediction, recording."""
    reference = _reference(scenario)
    out = {}
    for case in (c.name for c in scenario.cases):
        for law in laws:
            out[f"{case}/{law}"] = fly_case(scenario, case, law, reference).row["wall_time_s"]
    return out


#: the seed of the envelope draws the throughput flies (a benchmark's, not a campaign's)
THROUGHPUT_SEED = 2026


def flight_throughput(scenario, case="case1", draws=3, laws=(assemble.DEFAULT, "tracking")):
    """Whole flights end to end on one core: ``case`` and ``draws`` draws of the scenario's envelope.

    Each flight as a user flies it (law and estimator built, flown, recorded),
    every law on the same flights in this run, warm: each law first flies the first draw (or
    the case) once untimed, since what a process builds or loads at its first flight of a
    kind (the compiled arcs of a lagged, gusty plant, loaded and built) is paid
    once a process, once a worker in a campaign (``warm_up_s``, that flight's wall time).
    Returns each flight's wall and CPU time and where its wall time went (plant, guidance,
    prediction, the rest: building the law, the estimator, recording), and the medians.
    """
    references = assemble.law_references(scenario, laws, _solved(scenario)[1])
    drawn = draw(scenario.dispersions, draws, THROUGHPUT_SEED) if draws else []
    out = {"flights": [case] + [f"run {k}" for k in range(draws)], "seed": THROUGHPUT_SEED}

    def fly_one(k, law):  # k = -1: the case, else run k of the draws, with its navigation noise
        if k < 0:
            return fly_case(scenario, case, law, references[law])
        return fly_drawn(scenario, k, drawn[k], law, THROUGHPUT_SEED, references[law])

    for law in laws:
        w0 = time.perf_counter()
        fly_one(0 if draws else -1, law)
        warm_up_s = time.perf_counter() - w0
        rows = []
        for k in range(-1, draws):
            w0, c0 = time.perf_counter(), time.process_time()
            flown = fly_one(k, law)
            wall, cpu = time.perf_counter() - w0, time.process_time() - c0
            parts = dict(flown.row["wall_time_s"])
            parts["other"] = max(0.0, wall - sum(parts.values()))
            rows.append({"wall_s": wall, "cpu_s": cpu, "outcome": flown.outcome, "parts_s": parts})
        wall = np.array([r["wall_s"] for r in rows])
        shares = {k: float(sum(r["parts_s"][k] for r in rows) / wall.sum()) for k in rows[0]["parts_s"]}
        out[law] = {
            "warm_up_s": warm_up_s,
            "rows": rows,
            "flight_s_median": float(np.median(wall)),
            "flight_cpu_s_median": float(np.median([r["cpu_s"] for r in rows])),
            "shares": shares,
        }
    default, tracking = out[laws[0]], out[laws[-1]]
    out["flight_s_median"] = default["flight_s_median"]
    out["flights_per_core_second"] = 1.0 / default["flight_cpu_s_median"]
    out["ratio_flight_over_tracking_flight"] = default["flight_s_median"] / tracking["flight_s_median"]
    out["time_shares"] = default["shares"]
    return out


def run(scenario, case="case4", quick=False, with_c=True, progress=print):
    """Run the whole benchmark; returns the JSON-ready figures.

    The correction cycle on each backend and the take-away C step, its peers (IPOPT, tracking,
    RTI) on the same recorded states, whole flights, and the cost's scaling in N.
    """
    t_start = time.perf_counter()
    progress(f"recording the navigation states of a closed-loop {case} flight")
    states = record_states(scenario, case)
    if quick:
        states = states[::40]
    result = {"machine": machine(), "case": case, "cycles": len(states), "nodes": scenario.guidance.nodes}
    laws = _Laws(scenario)
    result.update(_correction_costs(laws, states, with_c, progress))
    if with_c and codegen.compiler() is not None:
        result.update(_take_away_costs(laws, states, progress))
    result.update(_peer_costs(scenario, laws, states, progress))
    result.update(_flat_ratios(result))
    progress("whole flights: case 1 and three envelope draws (quick: case 1), default law and tracking")
    throughput = flight_throughput(scenario, draws=0 if quick else 3)
    result["throughput"] = throughput
    for key in ("flight_s_median", "flights_per_core_second", "ratio_flight_over_tracking_flight"):
        result[key] = throughput[key]
    result["flight_time_shares"] = throughput["time_shares"]
    progress("N scaling of one step (Python path), correction and RTI")
    result["n_scaling"] = n_scaling(scenario, nodes=(5, 10) if quick else (5, 10, 20, 40, 80))
    result["rti_n_scaling"] = rti_n_scaling(scenario, nodes=(5, 10) if quick else (5, 10, 20, 40))
    if not quick:
        progress("closed-loop time breakdown per case")
        result["closed_loop_wall_time_s"] = closed_loop_breakdown(scenario)
    result["wall_time_s"] = time.perf_counter() - t_start
    return result


class _Laws:
    """The laws the benchmark replays, built on the scenario's nominal problem and reference."""

    def __init__(self, scenario):
        self.scenario = scenario
        self.nominal, self.reference = assemble.problem(scenario), _reference(scenario)

    def correction(self, law=assemble.DEFAULT, **changes):
        options = assemble.correction_options(self.scenario, law, **changes)
        return CorrectionGuidance(self.nominal, self.reference, options)


def _correction_costs(laws, states, with_c, progress):
    """(a) The correction cycle as the closed loop calls it, on its backend and on CasADi's."""
    backend = "c" if with_c and codegen.compiler() is not None else "casadi"
    progress(f"(a) correction cycle as the closed loop calls it, backend {backend!r}, {len(states)} cycles")
    t0 = time.perf_counter()
    law = laws.correction(backend=backend)
    out = {"correction_backend": backend, "correction_build_s": time.perf_counter() - t0}
    ms, results = replay(law, states)
    out["correction_ms"], out["correction_phases_ms_median"] = _summary(ms), _phase_medians(results)
    progress("(a) the same law on the CasADi path, and the paper's law")
    ms, results = replay(laws.correction(backend="casadi"), states)
    out["correction_casadi_ms"] = _summary(ms)
    out["correction_casadi_phases_ms_median"] = _phase_medians(results)
    # the anchor's offsets cost a little: the paper's law beside it, on the same states
    out["correction_paper_problem_ms"] = _summary(replay(laws.correction("paper"), states)[0])
    if backend == "c":
        out["c_backend_matches_casadi_per_cycle_max_relative"] = _per_cycle_match(
            laws.correction(backend="casadi"), laws.correction(backend="c"), states
        )
    return out


def _take_away_costs(laws, states, progress):
    """(b) The generated take-away C step: built, called from Python, and in a C loop."""
    progress("(b) generating and compiling the take-away C step")
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        files = codegen.generate(tmp, laws.correction(), states[0])
        library = codegen.compile_shared(files["source"], extra=files["kernels"])
        out["c_build_s"] = time.perf_counter() - t0
        compiled = codegen.load_step(library)
        example = codegen.build_example(tmp, files["kernels"])
    c_ms, worst = _take_away_replay(laws.correction(), compiled, states)
    # The C call itself (one casadi.external call) on the law's own inputs, cycle by cycle.
    out["correction_c_ms"] = _summary(c_ms)
    out["correction_c_in_c_loop_ms"] = {
        key: float(example[f"microseconds_per_step{suffix}"][0]) / 1e3
        for key, suffix in (("median", "_median"), ("mean", ""), ("min", "_min"))
    }
    out["c_matches_python_per_cycle_max_relative"] = worst
    return out


def _peer_costs(scenario, laws, states, progress):
    """(c) to (e): full re-optimisation by IPOPT, tracking and RTI on the same states."""
    n, nominal, reference = scenario.guidance.nodes, laws.nominal, laws.reference
    progress(f"(c) NLP guidance: IPOPT, N = {n}, warm-started")
    ms, results = replay(NLPGuidance(nominal, reference, n), states)
    out = {
        "ipopt_ms": _summary(ms),
        "ipopt_success_fraction": float(np.mean([r.status.success for r in results])),
        "ipopt_iterations_median": float(np.median([r.status.iterations for r in results])),
    }
    progress("(d) tracking law")
    out["tracking_ms"] = _summary(
        replay(TrackingGuidance(nominal, reference, assemble.tracking_options(scenario)), states)[0]
    )
    progress(f"(e) RTI: one SQP step, HPIPM, N = {n}")
    ms, results = replay(RTIGuidance(nominal, reference, RTIOptions(nodes=n)), states)
    out["rti_ms"] = _summary(ms)
    out["rti_qp_success_fraction"] = float(np.mean([r.status.success for r in results]))
    return out


def _flat_ratios(result):
    """The headline medians and ratios, as flat keys, measured side by side in one run."""
    median = {k: result[k]["median"] for k in ("correction_ms", "correction_casadi_ms", "ipopt_ms", "rti_ms")}
    flat = {
        "correction_ms_median": median["correction_ms"],
        "correction_ms_p99": result["correction_ms"]["p99"],
        "ipopt_ms_median": median["ipopt_ms"],
        "ratio_ipopt_over_correction": median["ipopt_ms"] / median["correction_ms"],
        "rti_ms_median": median["rti_ms"],
        "ratio_rti_over_correction": median["rti_ms"] / median["correction_ms"],
        "correction_casadi_ms_median": median["correction_casadi_ms"],
        "ratio_ipopt_over_correction_casadi": median["ipopt_ms"] / median["correction_casadi_ms"],
        "ratio_rti_over_correction_casadi": median["rti_ms"] / median["correction_casadi_ms"],
    }
    if "correction_c_ms" in result:
        flat["correction_c_ms_median"] = result["correction_c_ms"]["median"]
        flat["correction_c_loop_ms_median"] = result["correction_c_in_c_loop_ms"]["median"]
        flat["ratio_ipopt_over_correction_c"] = median["ipopt_ms"] / result["correction_c_ms"]["median"]
    return flat


def format_report(r):
    """A short human-readable report of :func:`run`'s figures."""
    return "\n".join(_cycle_lines(r) + _scaling_and_flight_lines(r))


def _cycle_lines(r):
    """The report's lines of the cost per cycle, law by law, and their ratios."""

    def line(name, s):
        return f"  {name:<34} median {s['median']:8.3f}  p99 {s['p99']:8.3f}  max {s['max']:8.3f} ms"

    out = [
        f"cost per guidance cycle, {r['cycles']} cycles of a closed-loop {r['case']} flight, N = {r['nodes']}"
    ]
    out.append(line(f"(a) correction, backend {r['correction_backend']!r}", r["correction_ms"]))
    if "c_backend_matches_casadi_per_cycle_max_relative" in r:
        out.append(
            f"      matches the CasADi path per cycle to "
            f"{r['c_backend_matches_casadi_per_cycle_max_relative']:.1e} relative"
        )
    out.append(line("    on the CasADi path", r["correction_casadi_ms"]))
    out.append(line("    the paper's law, CasADi path", r["correction_paper_problem_ms"]))
    if "correction_c_ms" in r:
        out.append(line("(b) correction, generated C call", r["correction_c_ms"]))
        out.append(
            f"      in a pure C loop: {1e3 * r['correction_c_in_c_loop_ms']['median']:.1f} us per step "
            f"(median of 2000 calls; min {1e3 * r['correction_c_in_c_loop_ms']['min']:.1f}); "
            f"matches (a) per cycle to {r['c_matches_python_per_cycle_max_relative']:.1e} relative"
        )
    out.append(line("(c) NLP guidance, IPOPT", r["ipopt_ms"]))
    out.append(
        f"      {100 * r['ipopt_success_fraction']:.0f} % converged, "
        f"median {r['ipopt_iterations_median']:.0f} iterations"
    )
    out.append(line("(d) tracking LQR", r["tracking_ms"]))
    out.append(line("(e) RTI, one SQP step, HPIPM", r["rti_ms"]))
    out.append(
        f"  ratio (c)/(a) = {r['ratio_ipopt_over_correction']:.1f} "
        f"(on the CasADi path {r['ratio_ipopt_over_correction_casadi']:.1f})"
    )
    out.append(
        f"  ratio (e)/(a) = {r['ratio_rti_over_correction']:.1f} "
        f"(on the CasADi path {r['ratio_rti_over_correction_casadi']:.1f})"
    )
    if "ratio_ipopt_over_correction_c" in r:
        out.append(f"  ratio (c)/(b) = {r['ratio_ipopt_over_correction_c']:.1f}")
    return out


def _scaling_and_flight_lines(r):
    """The report's lines of the phases, the scaling in N and the whole flights."""
    out = []
    for name, key in (
        ("(a)", "correction_phases_ms_median"),
        ("CasADi path", "correction_casadi_phases_ms_median"),
    ):
        phases = ", ".join(f"{k} {v:.3f}" for k, v in r[key].items())
        out.append(f"  {name} by phase, median ms: {phases}")
    ns = r["n_scaling"]
    out.append(
        "  N scaling: "
        + ", ".join(f"N={x['nodes']}: {x['step_ms_median']:.2f} ms" for x in ns["rows"])
        + f"; exponent {ns['exponent']:.2f}"
    )
    rs = r["rti_n_scaling"]
    out.append(
        "  RTI N scaling: "
        + ", ".join(f"N={x['nodes']}: {x['step_ms_median']:.2f} ms" for x in rs["rows"])
        + f"; exponent {rs['exponent']:.2f}"
    )
    shares = ", ".join(f"{k} {100 * v:.0f} %" for k, v in r["flight_time_shares"].items())
    out.append(
        f"  whole flights, default law: median {r['flight_s_median']:.2f} s a flight, "
        f"{r['flights_per_core_second']:.3f} flights per core-second, "
        f"{r['ratio_flight_over_tracking_flight']:.1f} x a tracking flight; time: {shares}"
    )
    for run_name, t in r.get("closed_loop_wall_time_s", {}).items():
        out.append(f"  {run_name}: " + ", ".join(f"{k} {v:.2f} s" for k, v in t.items()))
    out.append(f"  benchmark wall time {r['wall_time_s']:.0f} s")
    return out
