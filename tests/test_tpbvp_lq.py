"""The linear-TPBVP solver on a linear-quadratic problem with a closed-form solution.

Problem: z1' = z2, z2' = -0.5 z1 + w on s in [0, 1], cost 1/2 int(z1^2 + 0.1 z2^2 + w^2),
z(0) = [1, 0], terminal condition z1(1) = 0.5 (z2 free). The exact solution comes from
the matrix exponential of the Hamiltonian system [z; lambda]' = M [z; lambda], with
lambda(0) fixed by the two terminal conditions (z1(1) = 0.5, lambda2(1) = 0). For an LQ
problem one linear solve from any reference is the whole answer, so the error is the
discretisation error alone.
"""

import casadi as ca
import numpy as np
import pytest
from scipy.linalg import expm

from ascentguide import assemble
from ascentguide.guidance.correction.tpbvp import LinearTPBVP

A_LQ = np.array([[0.0, 1.0], [-0.5, 0.0]])
B_LQ = np.array([[0.0], [1.0]])
Q_LQ = np.diag([1.0, 0.1])
Z0, Z1_END = np.array([1.0, 0.0]), 0.5


def _exact(s):
    M = np.block([[A_LQ, -B_LQ @ B_LQ.T], [-Q_LQ, -A_LQ.T]])
    phi = expm(M)
    # rows of [z1(1); lambda2(1)] as functions of lambda(0)
    lhs = np.array([phi[0, 2:], phi[3, 2:]])
    rhs = np.array([Z1_END - phi[0, :2] @ Z0, -phi[3, :2] @ Z0])
    y0 = np.concatenate([Z0, np.linalg.solve(lhs, rhs)])
    y = np.array([expm(M * si) @ y0 for si in s])
    return y[:, :2], y[:, 2:], -(B_LQ.T @ y[:, 2:].T).T


def _lq_functions():
    z, w, p = ca.SX.sym("z", 2), ca.SX.sym("w", 1), ca.SX.sym("p", 0)
    F = ca.Function("F", [z, w, p], [ca.mtimes(A_LQ, z) + ca.mtimes(B_LQ, w)])
    G = ca.Function("G", [z, w, p], [0.5 * (ca.bilin(Q_LQ, z, z) + w**2)])
    W = ca.Function("W", [z], [z[0] - Z1_END])
    return F, G, W


def _solve(n, scheme):
    F, G, W = _lq_functions()
    tp = LinearTPBVP(F, G, W, n, scheme)
    s = np.linspace(0, 1, n + 1)
    Z, Wp, Lam = np.zeros((2, n + 1)), np.zeros((1, 2 * n + 1)), np.zeros((2, n + 1))
    tilt, shift = tp.no_offsets()
    blocks, _ = tp.linearise(Z, Wp, Lam, [], s, tilt)
    A, b = tp.assemble(blocks, Z, Z0, s, shift)
    X = tp.solve(A, b)
    dz, lam, dw = (np.asarray(v) for v in tp.recover(blocks, Z, Z0, s, shift, X))
    z_ex, lam_ex, w_ex = _exact(np.linspace(0, 1, 2 * n + 1))
    return (
        np.max(np.abs(dw.ravel() - w_ex.ravel())),
        np.max(np.abs(lam.T - lam_ex[::2])),
        np.max(np.abs(dz.T - z_ex[::2])),
    )


@pytest.mark.parametrize("scheme, min_order", [("simpson", 1.8), ("hermite-simpson", 3.5)])
def test_error_falls_at_the_expected_order(scheme, min_order):
    # Eq. (53) with the linear midpoint average is second order (issue 3 asks >= 1.8);
    # Hermite-Simpson's cubic midpoint is fourth order (measured 4.0; asserted >= 3.5).
    ns = [4, 8, 16, 32]
    errors = np.array([_solve(n, scheme) for n in ns])  # columns: control, costate, state
    orders = -np.diff(np.log(errors), axis=0) / np.log(2)
    assert np.all(orders[-1] >= min_order), orders
    # measured at N = 32: 3.0e-4 (simpson) and 3.0e-9 (hermite-simpson)
    assert errors[-1, 0] < (5e-4 if scheme == "simpson" else 1e-8)


def test_solution_is_exact_at_machine_precision_for_a_fine_mesh():
    # At N = 64, Hermite-Simpson reproduces control and costate to < 1e-8.
    err_w, err_lam, err_z = _solve(64, "hermite-simpson")
    assert max(err_w, err_lam, err_z) < 1e-8


@pytest.mark.parametrize("scheme", ["simpson", "hermite-simpson"])
def test_base_merit_reuses_the_linearisation_exactly(scheme):
    # The line search's first evaluation comes from the linearisation's blocks; it must
    # equal the merit function and the AD directional derivative of the cost (to rounding).
    from ascentguide.assemble import solve_offline
    from ascentguide.guidance.correction import CorrectionGuidance, CorrectionOptions
    from ascentguide.scenario import load_scenario

    scenario = load_scenario()
    g = CorrectionGuidance(
        assemble.problem(scenario),
        solve_offline(scenario).trajectory,
        CorrectionOptions(scheme=scheme, anchored=False),
    )
    tp, (s, Z, Wp, Lam), p = g.tpbvp, g.scaled_plan, g.dispersion
    zc = Z[:, 0] + 0.01
    tilt, shift = tp.no_offsets()
    blocks, _ = tp.linearise(Z, Wp, Lam, p, s, tilt)
    rng = np.random.default_rng(0)
    dZ, dW = rng.standard_normal(Z.shape), rng.standard_normal(Wp.shape)
    d = np.concatenate([dZ.ravel(order="F"), dW.ravel(order="F")])
    direct = [float(v) for v in tp.merit(Z, Wp, zc, p, s, tilt, shift)]
    direct.append(float(tp.cost_derivative(Z, Wp, p, s, tilt, shift, d)))
    reused = [float(v) for v in tp.base_merit(blocks, Z, zc, s, shift, dZ, dW)]
    assert np.allclose(reused, direct, rtol=1e-12, atol=1e-12)  # measured 4e-14


def test_pinned_control_gives_the_lq_solution_with_that_input():
    # A second control w2 in the same channel, pinned by the active-set hook to
    # w2 = 0.3 at every point: the free w1 must be the closed-form LQ control of
    # the affine system z' = A z + B (w1 + 0.3) (augmented matrix exponential),
    # and w2 must sit on its pin exactly. Hermite-Simpson at N = 64: < 1e-8.
    c, n = 0.3, 64
    z, w, p = ca.SX.sym("z", 2), ca.SX.sym("w", 2), ca.SX.sym("p", 0)
    F = ca.Function("F", [z, w, p], [ca.mtimes(A_LQ, z) + ca.mtimes(B_LQ, w[0] + w[1])])
    G = ca.Function("G", [z, w, p], [0.5 * (ca.bilin(Q_LQ, z, z) + ca.sumsqr(w))])
    W = ca.Function("W", [z], [z[0] - Z1_END])
    hw = ca.SX.sym("hw", 2)
    pin = ca.Function("pin", [w, hw], [ca.vertcat(0, 1), ca.vertcat(0, c - w[1])])
    tp = LinearTPBVP(F, G, W, n, "hermite-simpson", pin=pin)
    s = np.linspace(0, 1, n + 1)
    Z, Wp, Lam = np.zeros((2, n + 1)), np.zeros((2, 2 * n + 1)), np.zeros((2, n + 1))
    tilt, shift = tp.no_offsets()
    blocks, _ = tp.linearise(Z, Wp, Lam, [], s, tilt)
    A, b = tp.assemble(blocks, Z, Z0, s, shift)
    dz, lam, dw = (np.asarray(v) for v in tp.recover(blocks, Z, Z0, s, shift, tp.solve(A, b)))

    M = np.zeros((5, 5))  # [z; lambda; 1]
    M[:4, :4] = np.block([[A_LQ, -B_LQ @ B_LQ.T], [-Q_LQ, -A_LQ.T]])
    M[:2, 4] = (B_LQ * c).ravel()
    phi = expm(M)
    lhs = np.array([phi[0, 2:4], phi[3, 2:4]])
    rhs = np.array([Z1_END - phi[0, :2] @ Z0 - phi[0, 4], -phi[3, :2] @ Z0 - phi[3, 4]])
    y0 = np.concatenate([Z0, np.linalg.solve(lhs, rhs), [1.0]])
    y = np.array([expm(M * si) @ y0 for si in np.linspace(0, 1, 2 * n + 1)])
    w1_exact = -(B_LQ.T @ y[:, 2:4].T).ravel()
    assert np.max(np.abs(dw[0] - w1_exact)) < 1e-8
    assert np.max(np.abs(dw[1] - c)) < 1e-14
    assert np.max(np.abs(dz.T - y[::2, :2])) < 1e-8


@pytest.mark.parametrize("scheme", ["simpson", "hermite-simpson"])
def test_the_static_pivot_lu_of_the_c_step_solves_like_lapack(scheme):
    # The C step's banded LU with pivots fixed in advance (LinearTPBVP.linear_solve) against
    # LAPACK's gbsv with partial pivoting, on the vehicle's eq. (54) about the off-line optimum
    # for navigation errors up to 10 % of the scaled state, and on the LQ problem's exact answer.
    # Measured: 2.3e-14 (vehicle) and 4.3e-16 (LQ); over the 1082 cycles of closed-loop flights
    # (cases 1, 4, 5, the default law) at most 9.4e-13 relative.
    from ascentguide.assemble import solve_offline
    from ascentguide.guidance.correction import CorrectionGuidance, CorrectionOptions
    from ascentguide.scenario import load_scenario

    g = CorrectionGuidance(
        assemble.problem(load_scenario()),
        solve_offline(load_scenario()).trajectory,
        CorrectionOptions(scheme=scheme, anchored=False),
    )
    tp, (s, Z, Wp, Lam), p = g.tpbvp, g.scaled_plan, g.dispersion
    tilt, shift = tp.no_offsets()
    blocks, _ = tp.linearise(Z, Wp, Lam, p, s, tilt)
    rng = np.random.default_rng(1)
    for _ in range(5):
        A, b = tp.assemble(blocks, Z, Z[:, 0] + 0.1 * rng.standard_normal(4), s, shift)
        X = tp.solve(A, b)
        assert np.max(np.abs(np.asarray(tp.linear_solve(A, b)).ravel() - X)) <= 1e-11 * np.max(np.abs(X))
    F, G, W = _lq_functions()
    lq = LinearTPBVP(F, G, W, 16, scheme)
    z, wp, lam = np.zeros((2, 17)), np.zeros((1, 33)), np.zeros((2, 17))
    tilt, shift = lq.no_offsets()
    blocks, _ = lq.linearise(z, wp, lam, [], np.linspace(0, 1, 17), tilt)
    A, b = lq.assemble(blocks, z, Z0, np.linspace(0, 1, 17), shift)
    X = lq.solve(A, b)
    assert np.max(np.abs(np.asarray(lq.linear_solve(A, b)).ravel() - X)) <= 1e-12 * np.max(np.abs(X))


def test_a_structurally_zero_pivot_is_refused():
    from ascentguide.guidance.correction.tpbvp import static_pivot_solve

    with pytest.raises(ValueError, match="pivot 0"):
        static_pivot_solve(ca.Sparsity.triplet(2, 2, [0, 1], [1, 0]), [0, 1])  # [[0, x], [x, 0]]
    solve = static_pivot_solve(ca.Sparsity.triplet(2, 2, [0, 1], [1, 0]), [1, 0])  # rows swapped
    assert np.allclose(np.asarray(solve(ca.DM([[0, 2.0], [4.0, 0]]), [2.0, 8.0])).ravel(), [2.0, 1.0])
