"""The generated-C guidance step (issue 5): compiled with cc, checked against Python."""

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


def test_compiled_step_drives_the_guidance_like_python(generated):
    # The shared library loaded back into CorrectionGuidance: five cycles at moving
    # states give the same references as the phase-by-phase Python path, to 1e-9.
    scenario, reference, files, _ = generated
    nominal = assemble.problem(scenario)
    library = codegen.compile_shared(files["source"], extra=files["kernels"])
    python = CorrectionGuidance(nominal, reference, assemble.correction_options(scenario))
    compiled = CorrectionGuidance(nominal, reference, assemble.correction_options(scenario))
    compiled.use_compiled_step(codegen.load_step(library))
    x = si_from_normalised(nominal.vehicle, nominal.x0)
    for k in range(5):
        state = x + np.array([30.0 * k, 3.0 * k, 1e-4 * k, -10.0 * k])
        a, b = python.step(state), compiled.step(state)
        assert b.status.accepted == a.status.accepted
        scale = np.maximum(np.abs(a.plan.state), 1.0)
        assert np.max(np.abs(b.plan.state - a.plan.state) / scale) <= 1e-9
        assert np.max(np.abs(b.command.control - a.command.control)) <= 1e-9


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:
        path = tmp_path_factory.mktemp("cache")
        mp.setattr(codegen, "CACHE_DIR", path)
        yield path


@pytest.mark.parametrize("law", ["correction-adaptive", "correction"])
def test_c_backend_cycle_matches_python(generated, law, cache):
    # backend "c": the whole cycle (re-basing, step, q, time) in one call of compiled C.
    # From the same law state at moving states, the plan, command, q and time agree with
    # the phase-by-phase path to 1e-9 (measured 9e-15 on the 373 states of `bench`); the
    # re-basing replicates scaled_samples' arithmetic because the active-set throttle is
    # not continuous one ulp above its bound.
    scenario, reference, _, _ = generated
    nominal = assemble.problem(scenario)
    options = assemble.correction_options(scenario, law)
    python = CorrectionGuidance(nominal, reference, options)
    c = CorrectionGuidance(nominal, reference, assemble.correction_options(scenario, law, backend="c"))
    assert len(list(cache.glob("correction_cycle_*.so"))) == 1  # both laws have the same cycle: compiled once
    x = si_from_normalised(nominal.vehicle, nominal.x0)
    for k in range(8):
        state = x + np.array([30.0 * k, 3.0 * k, 1e-4 * k, -10.0 * k]) * (k % 3 != 2)  # some repeat
        c.restore(python.snapshot())
        a, b = python.step(state), c.step(state)
        assert "compiled_step" in b.status.time_s
        assert b.status.accepted == a.status.accepted
        assert np.max(np.abs(b.plan.state - a.plan.state) / np.maximum(np.abs(a.plan.state), 1.0)) <= 1e-9
        assert np.max(np.abs(b.command.control - a.command.control)) <= 1e-9
        assert b.status.q_max_pa == pytest.approx(a.status.q_max_pa, rel=1e-9)
        assert np.max(np.abs(b.plan.time_s - a.plan.time_s)) <= 1e-6  # s, over a 100 s plan
