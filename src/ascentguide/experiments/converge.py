"""Frozen-state convergence of the correction guidance: the eq. (30) monitor at work."""

from __future__ import annotations

from .. import assemble
from ..model.dynamics import si_from_normalised
from ..offline import solve_energy_domain


def converge(scenario, from_case=None, steps=20, scheme="simpson", law="paper"):
    """Apply ``steps`` corrections at the frozen nominal initial state.

    The first reference is the hindsight optimum of ``from_case`` (another
    case's vehicle and initial state): a wrong reference the guidance must
    correct. ``law``: a correction law that is not anchored (an anchored law
    takes its first reference for the optimum it corrects). Returns the
    records and the off-line optima to compare with.
    """
    from_case = from_case or scenario.cases[min(3, len(scenario.cases) - 1)].name
    if steps < 1:
        raise ValueError("converge needs at least one step")
    if assemble.correction_options(scenario, law).anchored:
        raise ValueError(f"converge needs a law that is not anchored; {law!r} is")
    nominal = assemble.problem(scenario)
    offline = assemble.solve_offline(scenario)
    wrong = assemble.solve_offline(scenario, from_case, nominal=offline)
    g = scenario.guidance
    same_n = solve_energy_domain(nominal, g.nodes, guess=offline.trajectory)
    guidance, _ = assemble.make_law(
        law, scenario, nominal, wrong.trajectory, scheme=scheme, condition_number=True
    )
    x0 = si_from_normalised(nominal.vehicle, nominal.x0)
    records = []
    for k in range(steps):
        st = guidance.step(x0).status
        record = {"step": k, "penalty": st.penalty_before, **st.as_dict()}
        record["time_ms"] = {k2: 1e3 * v for k2, v in record.pop("time_s").items()}
        records.append(record)
    # The theory (eqs. 22 to 38) holds eta fixed; the safeguards raise it a few
    # times. The sequence to judge is the penalty of every iterate at one eta.
    eta = max((r["eta"] for r in records), default=0.0)
    for r in records:
        r["penalty_common_eta"] = r["cost"] + eta * r["violation"]
    return {
        "law": law,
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
