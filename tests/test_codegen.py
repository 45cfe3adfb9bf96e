"""The generated-C guidance step (issue 5): compiled with cc, checked against Python."""

import subprocess

import numpy as np
import pytest

from ascentguide import assemble
from ascentguide.assemble import solve_offline
from ascentguide.guidance import codegen
from ascentguide.guidance.correction import CorrectionGuidance
from ascentguide.model.dynamics import si_from_normalised
from ascentguide.scenario import load_scenario

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(codegen.compiler() is None, reason="no C compiler on PATH"),
]


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    scenario = load_scenario()
    nominal = assemble.problem(scenario)
    reference = solve_offline(scenario, "case4").trajectory  # a wrong reference: a real correction
    guidance = CorrectionGuidance(nominal, reference, assemble.correction_options(scenario))
    out = tmp_path_factory.mktemp("c")
    files = codegen.generate(out, guidance, si_from_normalised(nominal.vehicle, nominal.x0))
    return scenario, reference, files, out


def test_example_program_matches_python(generated):
    # The example compiled with cc, run as its own process: same outputs as the CasADi
    # function it was generated from (measured: identical to the last bit).
    _, _, files, out = generated
    printed = codegen.build_example(out, files["kernels"])
    Z, Wp, Lam, stats = (np.asarray(v) for v in files["function"](*files["inputs"]))
    assert printed["stats"][0] > 0  # the step was taken
    for key, want in (("Z_new", Z), ("Wp_new", Wp), ("Lam_new", Lam), ("stats", stats)):
        got, want = printed[key], want.ravel(order="F")
        assert np.max(np.abs(got - want) / np.maximum(np.abs(want), 1.0)) <= 1e-9


def test_take_away_step_is_the_laws_own_step(generated):
    # The shared library loaded back, called on the law's own inputs at five moving states:
    # its updated plan is the one the law's cycle gives (the cycle function wraps the same
    # step), to 1e-9.
    scenario, reference, files, _ = generated
    nominal = assemble.problem(scenario)
    step = codegen.load_step(codegen.compile_shared(files["source"], extra=files["kernels"]))
    law = CorrectionGuidance(nominal, reference, assemble.correction_options(scenario))
    x = si_from_normalised(nominal.vehicle, nominal.x0)
    for k in range(5):
        state = x + np.array([30.0 * k, 3.0 * k, 1e-4 * k, -10.0 * k])
        Z_new, _, _, stats = (np.asarray(v) for v in step(*law.step_inputs(state).values()))
        result = law.step(state)
        assert (stats[0, 0] > 0) == result.status.accepted
        assert result.status.accepted  # a real correction each cycle
        assert np.max(np.abs(Z_new - law.scaled_plan[1]) / np.maximum(np.abs(Z_new), 1.0)) <= 1e-9


@pytest.mark.parametrize("law", ["correction-adaptive", "correction"])
def test_c_and_casadi_backends_give_the_same_cycle(generated, law):
    # The cycle's one function, compiled C against CasADi's virtual machine: from the same
    # law state at moving states, the plan, command, q and time agree to 1e-9 (measured
    # 9e-15 on the 373 states of `bench`).
    scenario, reference, _, _ = generated
    nominal = assemble.problem(scenario)
    casadi, c = (
        CorrectionGuidance(nominal, reference, assemble.correction_options(scenario, law, backend=b))
        for b in ("casadi", "c")
    )
    x = si_from_normalised(nominal.vehicle, nominal.x0)
    for k in range(8):
        state = x + np.array([30.0 * k, 3.0 * k, 1e-4 * k, -10.0 * k]) * (k % 3 != 2)  # some repeat
        c.restore(casadi.snapshot())
        a, b = casadi.step(state), c.step(state)
        assert b.status.accepted == a.status.accepted
        assert np.max(np.abs(b.plan.state - a.plan.state) / np.maximum(np.abs(a.plan.state), 1.0)) <= 1e-9
        assert np.max(np.abs(b.command.control - a.command.control)) <= 1e-9
        assert b.status.q_max_pa == pytest.approx(a.status.q_max_pa, rel=1e-9)
        assert np.max(np.abs(b.plan.time_s - a.plan.time_s)) <= 1e-6  # s, over a 100 s plan


@pytest.mark.parametrize("backend", ["c", "casadi"])
@pytest.mark.parametrize(
    "fault, message", [("singular_system", "singular system"), ("line_search_failed", "line search failed")]
)
def test_forced_faults_act_on_either_backend(generated, backend, fault, message):
    # Fault injection is an input of the cycle function: a forced fault gives its status on
    # the compiled path as on CasADi's, the plan is kept (not stepped), and the next cycle
    # steps again.
    scenario, reference, _, _ = generated
    nominal = assemble.problem(scenario)
    law = CorrectionGuidance(nominal, reference, assemble.correction_options(scenario, backend=backend))
    x = si_from_normalised(nominal.vehicle, nominal.x0) + np.array([30.0, 3.0, 1e-4, -10.0])
    law.inject(fault)
    law.step_inputs(x)  # re-based on the state's nodes: what the forced cycle keeps
    before = law.plan().state.copy()
    forced = law.step(x)
    assert forced.status.message == message and not forced.status.accepted
    assert np.array_equal(forced.plan.state, before)
    assert law.step(x).status.accepted


def test_an_object_is_compiled_afresh_when_a_header_it_includes_changes(tmp_path):
    # The example's recorded input is a header: objects are cached by their source, and an
    # earlier input once stayed compiled in (the example printed another input's step).
    from ascentguide.native import compile_objects

    (tmp_path / "main.c").write_text(
        '#include <stdio.h>\n#include "data.h"\nint main(void) { printf("%d", V); return 0; }\n'
    )
    printed = []
    for value in (1, 2):
        (tmp_path / "data.h").write_text(f"#define V {value}\n")
        objects = compile_objects([tmp_path / "main.c"], codegen.CFLAGS)
        exe = tmp_path / "main"
        subprocess.run([codegen.require_compiler(), "-o", str(exe), *objects], check=True)
        printed.append(subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout)
    assert printed == ["1", "2"]
