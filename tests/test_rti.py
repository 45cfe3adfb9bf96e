"""The real-time-iteration peer (guidance/rti.py): its fixed point is the NLP's optimum."""

import casadi as ca
import numpy as np
import pytest

from ascentguide import assemble
from ascentguide.assemble import solve_reference
from ascentguide.guidance.rti import RTIGuidance
from ascentguide.model.dynamics import si_from_normalised
from ascentguide.model.problem import X_OFFSET, X_SCALE
from ascentguide.offline import WARM_START_OPTIONS, ipopt_options
from ascentguide.scenario import load_scenario


@pytest.fixture(scope="module")
def setup():
    scenario = load_scenario()
    return assemble.problem(scenario), solve_reference(scenario).trajectory


def test_repeated_real_time_iterations_converge_to_ipopts_optimum(setup):
    # From a frozen state, SQP steps (one per call) reach a fixed point. It must be the optimum
    # IPOPT finds for the same multiple-shooting NLP (an independent solver, tol 1e-10, started
    # from it): the same cost (measured: 4 RTI steps to converge, 5225.29 kg).
    problem, reference = setup
    law = RTIGuidance(problem, reference)
    x0 = si_from_normalised(problem.vehicle, problem.x0)
    for _ in range(12):
        result = law.step(x0)
    assert result.status.qp_status == "Solve_Succeeded" and result.status.step_norm < 1e-8
    options = ipopt_options(0, **WARM_START_OPTIONS)
    ipopt = ca.nlpsol("check", "ipopt", law.nlp, {**options, "expand": True})
    z0 = (np.asarray(problem.x0) - X_OFFSET) / X_SCALE
    lbx, ubx = law.bounds(z0)
    sol = ipopt(
        x0=np.clip(law.last_vector, lbx, ubx),
        lbx=lbx,
        ubx=ubx,
        lbg=law.lbg,
        ubg=law.ubg,
        p=problem.ef - problem.e0,
    )
    assert ipopt.stats()["success"]
    v = np.asarray(sol["x"]).ravel()
    f_rti = float(
        ca.Function("f", [law.nlp["x"], law.nlp["p"]], [law.nlp["f"]])(
            law.last_vector, problem.ef - problem.e0
        )
    )
    assert abs(f_rti - float(sol["f"])) < 1e-7 * abs(float(sol["f"]))  # measured 5e-9 relative
    # the plans agree to 1e-3 in scaled units (measured 4e-4: a direction the fuel barely sees)
    assert np.max(np.abs(v - law.last_vector)) < 1e-3
    assert abs(result.plan.fuel_kg - result.status.fuel_kg) < 1e-9


@pytest.mark.slow
def test_rti_flies_the_nominal_vehicle_to_the_target(setup):
    # With the end game of the correction laws, on the nominal vehicle: measured 0.06 m,
    # 1e-4 m/s, 1e-4 deg, 5234.45 kg (the off-line optimum: 5212.43 kg on 40 intervals).
    from ascentguide.experiments.flight import fly_case

    scenario = load_scenario()
    problem, reference = setup
    row = fly_case(scenario, None, "rti", reference).row
    assert row["outcome"] == "pass"
    assert abs(row["dr_f_m"]) < 10.0 and abs(row["dgamma_f_deg"]) < 0.02
    assert 5212.0 < row["fuel_kg"] < 5240.0
