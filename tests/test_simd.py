"""The vectorised C map (guidance.simd, codegen.lanes_map) against CasADi's own map."""

import casadi as ca
import numpy as np
import pytest

from ascentguide.guidance import codegen

pytestmark = pytest.mark.skipif(codegen.compiler() is None, reason="no C compiler on PATH")


def every_operation():
    """An SX function using each operation the kernel writes, on a shared and a mapped input."""
    x, y = ca.SX.sym("x", 3), ca.SX.sym("y", 2)
    a, b, c = x[0], x[1], x[2]
    out = [
        a + b - c * y[0] / y[1],
        -a,
        a**2,
        2 * b,
        1 / c,
        ca.if_else(a < b, c, 0.0),
        ca.if_else(a <= y[0], 1.0, 2.0),
        ca.logic_and(a == b, c != 0),
        ca.logic_or(a > 1, ca.logic_not(b)),
        ca.exp(a),
        ca.log(ca.fabs(b) + 1),
        ca.log1p(ca.fabs(c)),
        ca.expm1(a),
        ca.sqrt(ca.fabs(a)),
        ca.sin(a) * ca.cos(b) + ca.tan(c / 10),
        ca.tanh(b) + ca.atan(c),
        ca.sign(a - b),
        ca.fabs(b) ** y[0],
        ca.fabs(a) ** 2.5,
        ca.fmax(a, b) + ca.fmin(b, c),
        ca.atan2(a, b) + ca.hypot(b, c),
    ]
    return ca.Function("every", [x, y], [ca.vertcat(*out), a * y[1]])


def edge_inputs(n=7):
    """Random points with the comparisons' edges, zeros and a NaN among them."""
    rng = np.random.default_rng(3)
    x = rng.normal(size=(3, n))
    x[:, 2] = [1.0, 1.0, 0.0]  # equal entries: the comparisons' edge
    x[1, 3] = 0.0  # log1p, division and logic at zero
    x[0, 4] = np.nan
    return x, np.array([[1.5], [-0.5]])


def test_the_exact_kernel_is_bit_identical_to_casadis_map(tmp_path):
    # Each lane runs the scalar code's operations in the same order and libm's own functions,
    # so the results agree to the bit (0.0 difference) with CasADi's virtual machine,
    # including NaN and inf where the inputs make them; n = 7 leaves a part-filled vector.
    f, n = every_operation(), 7
    kernel = codegen.lanes_map(f, n, shared=(1,), cache_dir=tmp_path, exact=True)
    x, y = edge_inputs(n)
    want = [np.asarray(v) for v in f.map(n)(x, y)]
    got = [np.asarray(v) for v in kernel(x, y)]
    for w, g in zip(want, got):
        assert w.shape == g.shape
        assert np.array_equal(w, g, equal_nan=True)
    assert np.isnan(want[0][:, 4]).any()  # the NaN went through


#: rows of every_operation that call a libm function libmvec serves (exp ... atan2, hypot)
VECTOR_LIBM_ROWS = {9, 10, 11, 12, 14, 15, 17, 18, 20}


def test_the_vector_libm_kernel_is_within_libmvecs_ulps_of_casadis_map(tmp_path):
    # The default kernel calls glibc's libmvec where it can (x86-64, AVX2, glibc >= 2.35):
    # each of its functions is within 4 ulp of libm's (glibc manual, "Errors in Math
    # Functions"); a row here calls at most two, so at most 8 ulp (measured: 3). Everything
    # else, sqrt and fabs included, stays bit-identical, and NaN lands where libm puts it.
    f, n = every_operation(), 7
    kernel = codegen.lanes_map(f, n, shared=(1,), cache_dir=tmp_path)
    x, y = edge_inputs(n)
    want = [np.asarray(v) for v in f.map(n)(x, y)]
    got = [np.asarray(v) for v in kernel(x, y)]
    assert np.array_equal(want[1], got[1], equal_nan=True)
    for row, (w, g) in enumerate(zip(want[0], got[0])):
        assert np.array_equal(np.isnan(w), np.isnan(g))
        if row not in VECTOR_LIBM_ROWS:
            assert np.array_equal(w, g, equal_nan=True), row
        finite = np.isfinite(w)
        ulps = np.abs(w[finite] - g[finite]) / np.spacing(np.abs(w[finite]))
        assert ulps.max(initial=0.0) <= 8.0, row


def test_a_step_with_kernels_links_them_into_its_library(tmp_path):
    # codegen.compiled finds the kernels an MX function calls and compiles them into its
    # library; the loaded function equals the virtual machine's evaluation to the bit.
    f = every_operation()
    kernel = codegen.lanes_map(f, 5, shared=(1,), cache_dir=tmp_path, exact=True)
    X, y = ca.MX.sym("X", 3, 5), ca.MX.sym("y", 2)
    outer = ca.Function("outer_with_kernel", [X, y], [2 * kernel(X, y)[0] + 1])
    assert list(codegen.kernels_of(outer)) == [kernel.name()]
    library = codegen.compiled(outer, cache_dir=tmp_path)
    x = np.random.default_rng(4).normal(size=(3, 5))
    yv = np.array([0.3, 0.7])
    (got,) = library.outputs(x, yv)
    want = np.asarray(outer(x, yv))
    assert np.array_equal(np.asarray(got).reshape(want.shape, order="F"), want)


def test_a_windowed_input_is_read_in_place_like_slices_of_it(tmp_path):
    # windows={0: stride}: point k reads the nnz_in values starting at stride * k of one column,
    # overlapping its neighbours (a segment reads its start, midpoint and end blocks). Both
    # mappers must equal CasADi's map of the slices taken by hand, to the bit.
    from ascentguide.guidance.correction.tpbvp import plain_map

    x, y = ca.SX.sym("x", 3), ca.SX.sym("y")
    f = ca.Function("window", [x, y], [ca.vertcat(x[0] * x[2] - y, ca.exp(x[1]))])
    n, stride = 5, 2
    column = np.random.default_rng(5).normal(size=3 + stride * (n - 1))
    yv = np.arange(n, dtype=float)
    slices = np.stack([column[stride * k : stride * k + 3] for k in range(n)], axis=1)
    want = np.asarray(f.map(n)(slices, yv[None, :]))
    for mapped in (
        plain_map(f, n, windows={0: stride}),
        codegen.lanes_map(f, n, windows={0: stride}, cache_dir=tmp_path, exact=True),
    ):
        assert np.array_equal(np.asarray(mapped(column, yv[None, :])), want)


def test_a_sparse_function_is_refused():
    # The kernel indexes each input and output as a dense column: a sparse pattern would be
    # read wrongly, so it is refused in one line rather than miscompiled.
    from ascentguide.guidance.simd import lanes_source

    x = ca.SX.sym("x", 2)
    sparse = ca.Function("sparse", [x], [ca.diag(x)])  # a 2 x 2 output with 2 nonzeros
    with pytest.raises(ValueError, match="dense inputs and outputs"):
        lanes_source(sparse, "k", 3)
