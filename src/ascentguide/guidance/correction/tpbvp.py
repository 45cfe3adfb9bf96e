"""The linearised optimality conditions (eq. 21) as one linear system (eq. 54).

For a problem ``dz/ds = F(z, w; p)``, running cost ``G(z, w; p)``, terminal
conditions ``W(z(s_f)) = 0`` and fixed initial state, linearised about a
reference ``(z_k, w_k, lambda_k)`` on ``N`` segments:

    lambda'  = -G_z - H_zz dz - H_zw dw - F_z^T lambda
    dz'      =  F_z dz + F_w dw + F - z_k'
    0        =  G_w + H_wz dz + H_ww dw + F_w^T lambda         (eliminates dw)
    dz(s_0)  =  z_c - z_k(s_0)
    W_z dz(s_f) + W = 0,    lambda(s_f) = W_z^T omega

Each segment is discretised by the Simpson rule (eq. 53). The midpoint value
of ``X = [dz, lambda]`` is either the paper's linear average (``"simpson"``,
second order: for a linear ODE it is the trapezoidal rule) or the cubic
Hermite interpolant (``"hermite-simpson"``, fourth order). ``dw`` is
eliminated at the nodes and at the midpoints.

The discretised equations are written once, segment by segment, as a
residual that is linear in the unknowns ``X = [dz_0, lambda_0, ..., dz_N,
lambda_N, omega]``; CasADi gives each segment's rows of ``A = dr/dX``
exactly, and ``B = -r(0)``, from one segment function mapped over the
segments. Ordering unknowns node by node makes ``A`` banded, so the solve
is O(N).

The nonlinear discrete problem that the linear system linearises has node
states, controls at the nodes and midpoints, and the same midpoint rule; its
defects and cost (:meth:`LinearTPBVP.merit`) are what the line search
measures.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from scipy.linalg import solve_banded

from ...model.trajectory import interleave, simpson
from .linesearch import backtrack, peak_filter, penalty_weight

SCHEMES = ("simpson", "hermite-simpson")


def plain_map(function, n, shared=(), windows=None):
    """CasADi's own ``function.map(n)``; inputs in ``shared`` may be given once (one column).

    ``windows`` maps an input to a stride: that input is then one column
    in which point k's values are the ``nnz_in`` starting at ``stride * k``
    (overlapping windows: a segment's three point blocks, say). The default
    of the ``mapper`` arguments below; :func:`ascentguide.guidance.codegen.lanes_map`
    is the vectorised C alternative for compiled steps, where a window is
    read in place instead of copied out.
    """
    mapped = function.map(n)
    if not windows:
        return mapped
    inputs, args = [], []
    for i in range(function.n_in()):
        if i in windows:
            m, stride = function.nnz_in(i), windows[i]
            x = ca.MX.sym(function.name_in(i), m + stride * (n - 1))
            args.append(ca.horzcat(*[x[stride * k : stride * k + m] for k in range(n)]))
        else:
            x = ca.MX.sym(function.name_in(i), mapped.sparsity_in(i))
            args.append(x)
        inputs.append(x)
    return ca.Function(f"{function.name()}_windows", inputs, mapped.call(args))


class LinearTPBVP:
    """Compiled functions of the discretised linear TPBVP for one N and scheme.

    Parameters
    ----------
    F, G : casadi.Function
        ``(z, w, p) -> dz/ds`` and ``(z, w, p) -> running cost``.
    W : casadi.Function
        ``z -> terminal conditions``.
    nodes : int
        N, the number of Simpson segments.
    scheme : {"simpson", "hermite-simpson"}
    huu_floor : float
        Smallest eigenvalue allowed in H_ww: an indefinite H_ww is shifted up
        so that dw is a descent direction. The shift changes the direction,
        not the fixed point (dw = 0 needs H_w = 0 whatever H_ww is).
    pin : casadi.Function, optional
        ``(w, H_w) -> (mask, dw_pinned)``, both of size nw: the active set of
        hard control bounds at one point. Where ``mask`` is 1 the control's
        stationarity row is replaced by ``dw = dw_pinned`` (the step onto its
        bound) and its H_w, then a bound multiplier, leaves the convergence
        measure. Without it every control is free (the paper's smoothing).
    curvature : casadi.Function, optional
        ``w -> nw x nw``, added to H_ww before the floor: a curvature the
        exact Hessian lacks (see :class:`.options.CorrectionOptions`). Like
        the floor it changes the direction, not the fixed point.
    path_ratio : casadi.Function, optional
        ``(z, p) -> a path constraint's ratio`` at one point (``q / q_max - 1``):
        given, the line search filters its trials on its largest value at the
        nodes, :attr:`peak` (:func:`.linesearch.peak_filter`).
    peak_margin : float
        The ratio up to which the filter lets a trial lift the peak.
    """

    def __init__(
        self,
        F,
        G,
        W,
        nodes,
        scheme="simpson",
        huu_floor=1e-3,
        pin=None,
        curvature=None,
        path_ratio=None,
        peak_margin=0.0,
    ):
        if scheme not in SCHEMES:
            raise ValueError(f"scheme must be one of {SCHEMES}, got {scheme!r}")
        self.N, self.scheme = nodes, scheme
        self.nz, self.nw, self.np_ = F.size1_in(0), F.size1_in(1), F.size1_in(2)
        self.nW = W.size1_out(0)
        self.n_points = 2 * nodes + 1
        self.n_unknowns = 2 * self.nz * (nodes + 1) + self.nW
        self.F, self.G, self.path_ratio, self.peak_margin = F, G, path_ratio, peak_margin
        #: (Z, p) -> the largest path-constraint ratio at the nodes, or None
        self.peak = None if path_ratio is None else self._peak_function(plain_map)
        zN = ca.SX.sym("zN", self.nz)
        #: z(s_f) -> (W, W_z): the terminal conditions and their Jacobian
        self._terminal = ca.Function("terminal", [zN], [W(zN), ca.jacobian(W(zN), zN)])
        self._build_point(F, G, huu_floor, pin, curvature)
        self._build_system(F)
        self._build_merit(F, G, W)
        self._build_base_merit(W)

    # -- pointwise derivatives of the Hamiltonian -------------------------
    def _build_point(self, F, G, huu_floor, pin, curvature=None):
        nz, nw = self.nz, self.nw
        z, w, lam, p = ca.SX.sym("z", nz), ca.SX.sym("w", nw), ca.SX.sym("lam", nz), ca.SX.sym("p", self.np_)
        tilt = ca.SX.sym("tilt", nz + nw)
        f, g = F(z, w, p), G(z, w, p) - ca.dot(tilt, ca.vertcat(z, w))
        H = g + ca.dot(lam, f)
        Hz, Hw = ca.gradient(H, z), ca.gradient(H, w)
        Hww = ca.jacobian(Hw, w)
        if curvature is not None:
            Hww = Hww + curvature(w)
        if nw == 2:  # closed-form smallest eigenvalue of the symmetric 2x2
            a, b, d = Hww[0, 0], 0.5 * (Hww[0, 1] + Hww[1, 0]), Hww[1, 1]
            eig_min = 0.5 * (a + d) - ca.sqrt(0.25 * (a - d) ** 2 + b**2)
        else:
            eig_min = ca.mmin(ca.diag(Hww))  # exact for the diagonal case of the tests
        Hww = Hww + ca.fmax(0, huu_floor - eig_min) * ca.DM.eye(nw)
        mask, dw_pin = pin(w, Hw) if pin is not None else (ca.SX.zeros(nw), ca.SX.zeros(nw))
        blocks = [
            g,
            f,
            ca.gradient(g, z),
            ca.gradient(g, w),
            ca.jacobian(f, z),
            ca.jacobian(f, w),
            ca.jacobian(Hz, z),
            ca.jacobian(Hw, z),
            Hww,
            mask,
            dw_pin,
            (1 - mask) * Hw,  # last: the stationarity residual of the free controls
        ]
        self._block_shapes = [(b.size1(), b.size2()) for b in blocks]
        # Common subexpressions (the atmosphere, the aerodynamic polynomials) are
        # shared by f, g and their derivatives: eliminating them halves the cost.
        # Dense, structural zeros included: every consumer takes the blocks dense, and a sparse
        # output would be scattered into a cleared dense copy at each use (15 % of the C step).
        packed = ca.densify(ca.cse(ca.vertcat(*[ca.vec(b) for b in blocks])))
        self.point = ca.Function("point", [z, w, lam, p, tilt], [packed])
        self.n_block = packed.numel()
        # First derivatives only, for the offsets: f, g_z, f_z, mask, dw_pin, free H_w, untilted
        light = [f, ca.gradient(g, z), ca.jacobian(f, z), mask, dw_pin, (1 - mask) * Hw]
        self._light_shapes = [(b.size1(), b.size2()) for b in light]
        untilted = ca.substitute(ca.vertcat(*[ca.vec(b) for b in light]), tilt, ca.SX.zeros(nz + nw))
        self.point_light = ca.Function("point_light", [z, w, lam, p], [ca.densify(ca.cse(untilted))])

    def _linearise_function(self, mapper):
        """``linearise``, the point function mapped over the points by ``mapper`` (:func:`plain_map`)."""
        N, nz, nw = self.N, self.nz, self.nw
        Z, Wp, Lam = ca.MX.sym("Z", nz, N + 1), ca.MX.sym("Wp", nw, 2 * N + 1), ca.MX.sym("Lam", nz, N + 1)
        p, s, T = ca.MX.sym("p", self.np_), ca.MX.sym("s", N + 1), ca.MX.sym("tilt", nz + nw, 2 * N + 1)
        Zall, Lall, Zm = self._all_points(Z, Wp, Lam, p, s)
        blocks = mapper(self.point, 2 * N + 1, (3,))(Zall, Wp, Lall, p, T)
        return ca.Function("linearise", [Z, Wp, Lam, p, s, T], [blocks, Zm])

    def _peak_function(self, mapper):
        """``peak``, the path ratio mapped over the nodes by ``mapper`` (:func:`plain_map`)."""
        Z, p = ca.MX.sym("Z", self.nz, self.N + 1), ca.MX.sym("p", self.np_)
        ratios = mapper(self.path_ratio, self.N + 1, (1,))(Z, p)
        return ca.Function("q_peak", [Z, p], [ca.mmax(ratios)])

    def _all_points(self, Z, Wp, Lam, p, s):
        """States and costates at the nodes and midpoints, interleaved; and the midpoint states."""
        Zm = self._midpoints(Z, self.F.map(self.N + 1)(Z, Wp[:, ::2], p), s[1:] - s[:-1])
        Lm = 0.5 * (Lam[:, :-1] + Lam[:, 1:])
        return interleave(Z, Zm), interleave(Lam, Lm), Zm

    def unpack(self, column, shapes=None):
        """The point function's packed column as its blocks (f, g, their derivatives, ...)."""
        out, k = [], 0
        for r, c in shapes or self._block_shapes:
            out.append(ca.reshape(column[k : k + r * c], r, c))
            k += r * c
        return out

    def _midpoints(self, Z, Fn, h):
        """Reference states at the segment midpoints, by the scheme's rule."""
        avg = 0.5 * (Z[:, :-1] + Z[:, 1:])
        if self.scheme == "simpson":
            return avg
        return avg + ca.repmat(h.T, self.nz, 1) / 8 * (Fn[:, :-1] - Fn[:, 1:])

    # -- linearise, assemble, recover -------------------------------------
    def _build_system(self, F):
        N, nz, nw = self.N, self.nz, self.nw
        Z = ca.MX.sym("Z", nz, N + 1)
        Wp = ca.MX.sym("Wp", nw, 2 * N + 1)
        Lam = ca.MX.sym("Lam", nz, N + 1)
        p = ca.MX.sym("p", self.np_)
        s = ca.MX.sym("s", N + 1)
        #: (Z, W at all points, Lambda, p, s, tilt) -> derivative blocks at all points
        self.linearise = self._linearise_function(plain_map)
        Zall, Lall, _ = self._all_points(Z, Wp, Lam, p, s)
        #: (Z, W, Lambda, p, s) -> f, g_z, f_z, mask, dw_pin, free H_w at all points, untilted
        self.first_derivatives = ca.Function(
            "first_derivatives",
            [Z, Wp, Lam, p, s],
            [self.point_light.map(2 * N + 1)(Zall, Wp, Lall, p)],
        )

        #: (blocks at a segment's start, midpoint and end, Z at its ends, h, shift) -> its rows of eq. (54)
        self.segment, segment_sparsity = self._segment_function()
        self._pattern, self._sources = self._system_pattern(segment_sparsity)
        #: (blocks, Z, z_c, s, shift) -> (A, B) of eq. (54), A sparse
        self.assemble = self._assemble_function(plain_map)
        B_sym = ca.SX.sym("blocks", self.n_block, 2 * N + 1)
        Zs, zc, ss = ca.SX.sym("Z", nz, N + 1), ca.SX.sym("zc", nz), ca.SX.sym("s", N + 1)
        X = ca.SX.sym("X", self.n_unknowns)
        #: (blocks, Z, z_c, s, shift, X) -> dz at nodes, lambda at nodes, dw at all points
        shift = ca.SX.sym("shift", nz, N + 1)
        recovered = list(self._recover(B_sym, ss, X))
        self.recover = ca.Function("recover", [B_sym, Zs, zc, ss, shift, X], recovered)
        self._build_offsets(Z, Wp, Lam, p, s)
        sp = self._pattern
        rows, cols = sp.get_triplet()
        self._rows, self._cols = np.array(rows), np.array(cols)
        self.lower = int(np.max(self._rows - self._cols))
        self.upper = int(np.max(self._cols - self._rows))
        #: (A, B) -> X by the banded LU with static pivots (:func:`static_pivot_solve`), for C
        self.linear_solve = static_pivot_solve(sp, self._pivot_rows())

    def _pivot_rows(self):
        """The rows of eq. (54) in pivot order: each unknown's pivot is a row near the identity in it.

        ``dz_0`` the initial condition; ``lambda_{i-1}`` segment i's costate
        rows and ``dz_i`` its state rows (each ``-I`` and ``I`` plus O(h));
        ``lambda_N`` the transversality rows; ``omega`` the terminal
        conditions, whose pivot is their Schur complement (the terminal
        controllability), once the rest is eliminated. Eliminating in this
        order sweeps the segments like a Riccati recursion.
        """
        nz, per, N = self.nz, 2 * self.nz, self.N
        order = list(range(nz))
        for i in range(N):
            first = nz + per * i  # segment i + 1: its nz state rows, then its nz costate rows
            order += list(range(first + nz, first + per)) + list(range(first, first + nz))
        last = nz + per * N
        return order + list(range(last + self.nW, last + self.nW + nz)) + list(range(last, last + self.nW))

    def _build_offsets(self, Z, Wp, Lam, p, s):
        """The tilt and shift that make a given trajectory an exact solution.

        Evaluated at an accurate optimum (the off-line one, sampled on this
        mesh), the discrete conditions leave residuals: the mesh's defects,
        the costate equations' errors and the smoothed bounds' stationarity
        bias. A running cost tilted by ``-tilt . (z, w)`` at each point and
        defects shifted by ``shift`` cancel them (the tau correction of a
        full-approximation multigrid scheme), so that the coarse on-line
        problem solves for the optimum's change, with the accuracy of the
        off-line mesh where nothing is dispersed.
        """
        N, nz = self.N, self.nz
        blocks = self.first_derivatives(Z, Wp, Lam, p, s)
        Lm = 0.5 * (Lam[:, :-1] + Lam[:, 1:])
        Lall = interleave(Lam, Lm)
        pts = [self.unpack(blocks[:, j], self._light_shapes) for j in range(2 * N + 1)]
        # the free controls' stationarity residual (pinned ones keep their multiplier)
        tilt_w = ca.horzcat(*[pt[-1] for pt in pts])
        # -H_z at each point, with dw = 0 once tilt_w holds
        ylam = [-pt[1] - ca.mtimes(pt[2].T, Lall[:, j]) for j, pt in enumerate(pts)]
        tilt_z, shift = [], []
        for i in range(1, N + 1):
            h = s[i] - s[i - 1]
            j0, jm, j1 = 2 * i - 2, 2 * i - 1, 2 * i
            r_lam = Lam[:, i] - Lam[:, i - 1] - simpson(h, ylam[j0], ylam[jm], ylam[j1])
            tilt_z += [ca.MX.zeros(nz), 1.5 * r_lam / h]  # put on the midpoint: weight 4 h / 6
            f0, fm, f1 = pts[j0][0], pts[jm][0], pts[j1][0]
            shift.append(Z[:, i] - Z[:, i - 1] - simpson(h, f0, fm, f1))
        tilt_z.append(ca.MX.zeros(nz))
        # transversality: the part of lambda(s_f) that no omega explains
        _, w_jac = self._terminal(Z[:, N])
        omega = ca.solve(ca.mtimes(w_jac, w_jac.T), ca.mtimes(w_jac, Lam[:, N]))
        shift.append(Lam[:, N] - ca.mtimes(w_jac.T, omega))
        tilt = ca.vertcat(ca.horzcat(*tilt_z), tilt_w)
        #: (Z, W, Lambda, p, s) -> (tilt, shift) that make (Z, W, Lambda) a fixed point
        self.offsets = ca.Function("offsets", [Z, Wp, Lam, p, s], [tilt, ca.horzcat(*shift)])

    def _point_rows(self, Bj, dzj, lamj):
        """dw, the linear part of dz', all of dz', and lambda' at a point with blocks ``Bj``."""
        g, f, gz, gw, fz, fw, hzz, hwz, hww, mask, dw_pin, _ = self.unpack(Bj)
        # free rows: H_ww dw = -(H_w + H_wz dz + F_w^T lambda); pinned rows: dw = dw_pin
        free = ca.diag(1 - mask)
        kkt = free @ hww + ca.diag(mask)
        dw = ca.solve(kkt, mask * dw_pin - free @ (gw + ca.mtimes(hwz, dzj) + ca.mtimes(fw.T, lamj)))
        ydz = ca.mtimes(fz, dzj) + ca.mtimes(fw, dw)
        ylam = -gz - ca.mtimes(hzz, dzj) - ca.mtimes(hwz.T, dw) - ca.mtimes(fz.T, lamj)
        return dw, ydz, f + ydz, ylam

    def _midpoint_rows(self, Bm, h, start, end):
        """``_point_rows`` at a segment's midpoint, where (dz, lambda) is the scheme's interpolant."""
        (dz0, lam0, ydz0, yl0), (dz1, lam1, ydz1, yl1) = start, end
        dzm, lamm = 0.5 * (dz0 + dz1), 0.5 * (lam0 + lam1)
        if self.scheme == "hermite-simpson":
            dzm = dzm + h / 8 * (ydz0 - ydz1)
            lamm = lamm + h / 8 * (yl0 - yl1)
        return self._point_rows(Bm, dzm, lamm)

    def _segment_function(self):
        """One segment's 2 nz rows of eq. (54): ``(B, z_0, z_1, h, shift) -> (A_i, B_i)``.

        ``B``: the point blocks at its start, midpoint and end, one after the other.

        ``A_i`` (dense, 2 nz x 4 nz) multiplies the segment's end unknowns
        ``[dz_0, lambda_0, dz_1, lambda_1]``: the state defect, then the
        costate defect, by the Simpson rule. Segments share no rows, so
        ``A`` is these blocks side by side; mapped over the segments, they
        vectorise like the point function. Also returns ``A_i``'s structural
        sparsity.
        """
        nz, nb = self.nz, self.n_block
        B = ca.SX.sym("B", 3 * nb)  # the blocks at the start, the midpoint and the end: adjacent columns
        B0, Bm, B1 = ca.vertsplit(B, [0, nb, 2 * nb, 3 * nb])
        Z0, Z1, h, shift = ca.SX.sym("Z0", nz), ca.SX.sym("Z1", nz), ca.SX.sym("h"), ca.SX.sym("shift", nz)
        X = ca.SX.sym("X", 4 * nz)
        dz0, lam0, dz1, lam1 = ca.vertsplit(X, [0, nz, 2 * nz, 3 * nz, 4 * nz])
        _, ydz0, yz0, yl0 = self._point_rows(B0, dz0, lam0)
        _, ydz1, yz1, yl1 = self._point_rows(B1, dz1, lam1)
        _, _, yzm, ylm = self._midpoint_rows(Bm, h, (dz0, lam0, ydz0, yl0), (dz1, lam1, ydz1, yl1))
        r = ca.vertcat(
            dz1 - dz0 + Z1 - Z0 - simpson(h, yz0, yzm, yz1) - shift,
            lam1 - lam0 - simpson(h, yl0, ylm, yl1),
        )
        A_i, B_i = ca.jacobian(r, X), -ca.substitute(r, X, ca.DM.zeros(X.shape))
        segment = ca.Function("segment", [B, Z0, Z1, h, shift], [ca.densify(A_i), B_i])
        return segment, A_i.sparsity()

    def _system_pattern(self, segment_sparsity):
        """``A``'s sparsity, and for each of its nonzeros the entry of :meth:`_assemble_function`'s values.

        The values are the segments' dense blocks (column-major, segment by
        segment), then ``W_z`` and ``-W_z`` (dense), then the constant 1. Rows: ``dz_0``
        (the initial condition, identity), the segments, the terminal
        conditions ``W_z dz_N``, and ``lambda_N - W_z^T omega`` (transversality).
        """
        N, nz, nW, per = self.N, self.nz, self.nW, 2 * self.nz
        rows, cols, src = [], [], []
        seg_rows, seg_cols = segment_sparsity.get_triplet()
        size = segment_sparsity.numel()  # a segment's dense block
        for i in range(N):
            rows += [nz + per * i + r for r in seg_rows]
            cols += [per * i + c for c in seg_cols]
            src += [size * i + c * 2 * nz + r for r, c in zip(seg_rows, seg_cols)]
        jac_rows, jac_cols = self._terminal.sparsity_out(1).get_triplet()
        terminal, transversality, one = nz + per * N, nz + per * N + nW, size * N + 2 * nW * nz
        rows += [terminal + a for a in jac_rows] + [transversality + c for c in jac_cols]
        cols += [per * N + c for c in jac_cols] + [per * (N + 1) + a for a in jac_rows]
        for copy in (size * N, size * N + nW * nz):  # W_z, then -W_z (transposed)
            src += [copy + c * nW + a for a, c in zip(jac_rows, jac_cols)]
        identity = list(range(nz)) + [transversality + k for k in range(nz)]
        rows += identity
        cols += list(range(nz)) + [per * N + nz + k for k in range(nz)]
        src += [one] * (2 * nz)
        n = self.n_unknowns
        order = np.lexsort((rows, cols))  # compressed columns: by column, then row
        pattern = ca.Sparsity.triplet(n, n, list(np.array(rows)[order]), list(np.array(cols)[order]))
        if pattern.nnz() != len(rows):
            raise RuntimeError("eq. (54): two entries of A fall on one position")
        return pattern, np.array(src)[order]

    def _assembly(self, mapper, Bs, Z, zc, s, shift):
        """eq. (54) in pieces: the segments' dense blocks, ``W_z`` (dense) and ``B``."""
        N, nb = self.N, self.n_block
        h = (s[1:] - s[:-1]).T
        segments = mapper(self.segment, N, windows={0: 2 * nb})  # segment i reads columns 2i .. 2i + 2
        A_seg, B_seg = segments(ca.vec(Bs), Z[:, :-1], Z[:, 1:], h, shift[:, :-1])
        A_seg = ca.reshape(A_seg, self.segment.nnz_out(0), N)  # a segment's block per column, either map
        w_val, w_jac = self._terminal(Z[:, N])
        b = ca.vertcat(zc - Z[:, 0], ca.vec(B_seg), -w_val, shift[:, N])
        return A_seg, ca.vec(ca.densify(w_jac)), b

    def _entries(self, A_seg, w_jac):
        """``A``'s nonzeros, in its sparsity's order, from the pieces of :meth:`_assembly`."""
        values = ca.vertcat(ca.vec(A_seg), w_jac, -w_jac, 1.0)
        return ca.sparsity_cast(values[list(self._sources)], self._pattern)

    def _assemble_function(self, mapper):
        """``assemble``, the segment rows mapped over the segments by ``mapper`` (:func:`plain_map`)."""
        N, nz, nb = self.N, self.nz, self.n_block
        Bs, Z, zc = ca.MX.sym("blocks", nb, 2 * N + 1), ca.MX.sym("Z", nz, N + 1), ca.MX.sym("zc", nz)
        s, shift = ca.MX.sym("s", N + 1), ca.MX.sym("shift", nz, N + 1)
        A_seg, w_jac, b = self._assembly(mapper, Bs, Z, zc, s, shift)
        return ca.Function("assemble", [Bs, Z, zc, s, shift], [self._entries(A_seg, w_jac), b])

    def _pieces_solve_function(self):
        """``(A_seg, W_z, B) -> X``: the banded LU reading the pieces where they lie, for the C step.

        The same elimination as :attr:`linear_solve`, with ``A``'s entries
        taken from the segments' blocks directly: no gathered copy of ``A``.
        """
        A_seg = ca.SX.sym("A_seg", self.segment.nnz_out(0), self.N)
        w_jac, b = ca.SX.sym("W_z", self.nW * self.nz), ca.SX.sym("b", self.n_unknowns)
        X = self.linear_solve(self._entries(A_seg, w_jac), b)
        return ca.Function("pieces_solve", [A_seg, w_jac, b], [X])

    def _recover(self, Bs, s, X):
        """dz and lambda at the nodes, and dw at every point, from the solution ``X`` of eq. (54)."""
        N, nz, per = self.N, self.nz, 2 * self.nz
        dz = [X[per * i : per * i + nz] for i in range(N + 1)]
        lam = [X[per * i + nz : per * (i + 1)] for i in range(N + 1)]
        node = [self._point_rows(Bs[:, 2 * i], dz[i], lam[i]) for i in range(N + 1)]
        dw_all = []
        for i in range(1, N + 1):
            start = (dz[i - 1], lam[i - 1], node[i - 1][1], node[i - 1][3])
            end = (dz[i], lam[i], node[i][1], node[i][3])
            dwm = self._midpoint_rows(Bs[:, 2 * i - 1], s[i] - s[i - 1], start, end)[0]
            dw_all += [node[i - 1][0], dwm]
        dw_all.append(node[N][0])
        return ca.horzcat(*dz), ca.horzcat(*lam), ca.horzcat(*dw_all)

    def _build_base_merit(self, W):
        """Merit terms at the reference and the cost's derivative along (dz, dw), from the blocks.

        The linearisation already evaluated f, g and their gradients at every
        node and midpoint; the line search's first evaluation reuses them.
        """
        N, nz, nw = self.N, self.nz, self.nw
        Bs = ca.SX.sym("blocks", self.n_block, 2 * N + 1)
        Z, zc, s = ca.SX.sym("Z", nz, N + 1), ca.SX.sym("zc", nz), ca.SX.sym("s", N + 1)
        dZ, dW = ca.SX.sym("dZ", nz, N + 1), ca.SX.sym("dW", nw, 2 * N + 1)
        shift = ca.SX.sym("shift", nz, N + 1)
        pts = [self.unpack(Bs[:, j]) for j in range(2 * N + 1)]
        # the terminal cost shift(s_f) . z(s_f) that the transversality shift stands for
        cost, dcost, defects = ca.dot(shift[:, N], Z[:, N]), ca.dot(shift[:, N], dZ[:, N]), []
        for i in range(1, N + 1):
            h = s[i] - s[i - 1]
            j0, jm, j1 = 2 * i - 2, 2 * i - 1, 2 * i
            (g0, f0, gz0, gw0, fz0, fw0, *_), (gm, fm, gzm, gwm, *_), (g1, f1, gz1, gw1, fz1, fw1, *_) = (
                pts[j0],
                pts[jm],
                pts[j1],
            )
            dzm = 0.5 * (dZ[:, i - 1] + dZ[:, i])
            if self.scheme == "hermite-simpson":
                dzm = dzm + h / 8 * (fz0 @ dZ[:, i - 1] + fw0 @ dW[:, j0] - fz1 @ dZ[:, i] - fw1 @ dW[:, j1])
            cost += simpson(h, g0, gm, g1)
            dg = [
                ca.dot(gz0, dZ[:, i - 1]) + ca.dot(gw0, dW[:, j0]),
                ca.dot(gzm, dzm) + ca.dot(gwm, dW[:, jm]),
                ca.dot(gz1, dZ[:, i]) + ca.dot(gw1, dW[:, j1]),
            ]
            dcost += simpson(h, *dg)
            defects.append(Z[:, i] - Z[:, i - 1] - simpson(h, f0, fm, f1) - shift[:, i - 1])
        l1 = (
            ca.sum1(ca.fabs(ca.vertcat(*defects))),
            ca.sum1(ca.fabs(W(Z[:, N]))),
            ca.sum1(ca.fabs(Z[:, 0] - zc)),
        )
        #: (blocks, Z, z_c, s, shift, dZ, dW) -> (cost, |defects|_1, |W|_1, |z_0 - z_c|_1, dcost along d)
        self.base_merit = ca.Function("base_merit", [Bs, Z, zc, s, shift, dZ, dW], [cost, *l1, dcost])

    # -- the nonlinear discrete problem, for the line search -----------------
    def _build_merit(self, F, G, W):
        N, nz, nw = self.N, self.nz, self.nw
        z, w, pp = ca.SX.sym("z", nz), ca.SX.sym("w", nw), ca.SX.sym("p", self.np_)
        tilt = ca.SX.sym("tilt", nz + nw)
        # f and g share the atmosphere and the aerodynamics: one function, CSE'd
        g = G(z, w, pp) - ca.dot(tilt, ca.vertcat(z, w))
        self._fg = ca.Function("FG", [z, w, pp, tilt], [ca.cse(ca.vertcat(F(z, w, pp), g))])
        self._W = W
        Z, Wp = ca.MX.sym("Z", nz, N + 1), ca.MX.sym("Wp", nw, 2 * N + 1)
        zc, p, s = ca.MX.sym("zc", nz), ca.MX.sym("p", self.np_), ca.MX.sym("s", N + 1)
        T, shift = ca.MX.sym("tilt", nz + nw, 2 * N + 1), ca.MX.sym("shift", nz, N + 1)
        h = s[1:] - s[:-1]
        cost, *l1 = self._merit_terms(Z, Wp, zc, p, s, T, shift, plain_map)
        #: (Z, W, z_c, p, s, tilt, shift) -> (cost, |defects|_1, |W|_1, |z_0 - z_c|_1)
        self.merit = ca.Function("merit", [Z, Wp, zc, p, s, T, shift], [cost, *l1])
        y = ca.vertcat(ca.vec(Z), ca.vec(Wp))
        d = ca.MX.sym("d", y.numel())
        #: directional derivative of the cost along d = [vec dZ; vec dW]
        self.cost_derivative = ca.Function("dcost", [Z, Wp, p, s, T, shift, d], [ca.jtimes(cost, y, d)])
        hr = ca.repmat(h.T, nz, 1)

        def simpson_defects(Fn, Fm):  # per segment
            return Z[:, 1:] - Z[:, :-1] - simpson(hr, Fn[:, :-1], Fm, Fn[:, 1:])

        # the same defects from F alone, unshifted, with the midpoint states
        Fn_only = F.map(N + 1)(Z, Wp[:, ::2], p)
        Zm_only = self._midpoints(Z, Fn_only, h)
        Fm_only = F.map(N)(Zm_only, Wp[:, 1::2], p)
        #: defects per segment (unshifted) and the midpoint states
        self.defects = ca.Function("defects", [Z, Wp, p, s], [simpson_defects(Fn_only, Fm_only), Zm_only])

    def _merit_function(self, mapper):
        """``merit`` with f and g mapped over the points by ``mapper`` (see :func:`plain_map`)."""
        N, nz, nw = self.N, self.nz, self.nw
        Z, Wp = ca.MX.sym("Z", nz, N + 1), ca.MX.sym("Wp", nw, 2 * N + 1)
        zc, p, s = ca.MX.sym("zc", nz), ca.MX.sym("p", self.np_), ca.MX.sym("s", N + 1)
        T, shift = ca.MX.sym("tilt", nz + nw, 2 * N + 1), ca.MX.sym("shift", nz, N + 1)
        terms = self._merit_terms(Z, Wp, zc, p, s, T, shift, mapper)
        return ca.Function("merit", [Z, Wp, zc, p, s, T, shift], list(terms))

    def _merit_terms(self, Z, Wp, zc, p, s, T, shift, mapper):
        """The merit's cost and L1 norms as expressions of its inputs."""
        N, nz = self.N, self.nz
        h = s[1:] - s[:-1]
        FGn = mapper(self._fg, N + 1, (2,))(Z, Wp[:, ::2], p, T[:, ::2])
        Fn, Gn = FGn[:nz, :], FGn[nz:, :]
        Zm = self._midpoints(Z, Fn, h)
        FGm = mapper(self._fg, N, (2,))(Zm, Wp[:, 1::2], p, T[:, 1::2])
        Fm, Gm = FGm[:nz, :], FGm[nz:, :]
        hr = ca.repmat(h.T, nz, 1)
        defects = Z[:, 1:] - Z[:, :-1] - simpson(hr, Fn[:, :-1], Fm, Fn[:, 1:]) - shift[:, :N]
        cost = ca.sum2(simpson(h.T, Gn[:, :-1], Gm, Gn[:, 1:])) + ca.dot(shift[:, N], Z[:, N])
        l1 = (
            ca.sum1(ca.fabs(ca.vec(defects))),
            ca.sum1(ca.fabs(self._W(Z[:, N]))),
            ca.sum1(ca.fabs(Z[:, 0] - zc)),
        )
        return (cost, *l1)

    # -- the whole correction step as one function (for code generation) ---
    def step_function(self, options, solver="lu", mapper=plain_map, faults=False):
        """One correction step, linearise to update, as a single CasADi function.

        The same algorithm as :meth:`CorrectionGuidance.step`, the same eta
        rule and Armijo backtracking (:mod:`.linesearch`, whose symbolic
        trials short-circuit: trial m is evaluated only if trial m - 1
        failed). The linear solve: ``"lu"``, the banded LU with static pivots
        (:attr:`linear_solve`, straight-line C), or a CasADi linear solver
        plugin that generates C, such as ``"qr"`` (its sparse QR). ``mapper``
        maps the pointwise functions over the points (:func:`plain_map`, or
        the vectorised C of :func:`ascentguide.guidance.codegen.lanes_map`).

        Inputs ``(Z, Wp, Lam, z_c, p, s, eta_prev, tilt, shift)``, and with
        ``faults`` a last input ``fault`` = (singular system, failed line
        search), 1 to force it (fault injection); outputs ``(Z_new, Wp_new,
        Lam_new, stats)`` with ``stats = [step, eta, penalty, trial_penalty,
        delta_p, cost, violation, defect, w_err, init, hu_norm, finite]``:
        ``hu_norm`` is max |H_w| of the linearisation, ``finite`` 1 if the
        direction is finite (a finite linearisation with a non-finite
        direction is a singular system).
        """
        N, nz, nw = self.N, self.nz, self.nw
        Z, Wp = ca.MX.sym("Z", nz, N + 1), ca.MX.sym("Wp", nw, 2 * N + 1)
        Lam, zc = ca.MX.sym("Lam", nz, N + 1), ca.MX.sym("zc", nz)
        p, s, eta_prev = ca.MX.sym("p", self.np_), ca.MX.sym("s", N + 1), ca.MX.sym("eta_prev")
        T, shift = ca.MX.sym("tilt", nz + nw, 2 * N + 1), ca.MX.sym("shift", nz, N + 1)
        blocks, X = self._solved(solver, mapper, Z, Wp, Lam, zc, p, s, T, shift)
        fault = ca.MX.sym("fault", 2) if faults else ca.MX.zeros(2)
        if faults:  # a forced singular system: what the LU gives for one, a NaN direction
            X = ca.if_else(fault[0], ca.MX(ca.DM.nan(*X.shape)), X)
        dz, lam_new, dw = self.recover(blocks, Z, zc, s, shift, X)
        cost, defect, w_err, init, dcost = self.base_merit(blocks, Z, zc, s, shift, dz, dw)
        violation = defect + w_err + init
        total = ca.sum1(ca.fabs(X))  # a sum, not mmax: C's fmax drops NaNs
        finite = ca.logic_and(total == total, total < ca.inf)
        lam_max = ca.if_else(finite, ca.mmax(ca.fabs(lam_new)), 0.0)
        eta = penalty_weight(eta_prev, lam_max, violation, dcost)
        penalty = cost + eta * violation
        delta_p = dcost - eta * violation
        descent = ca.logic_and(delta_p < 0, finite)
        search = self._line_search_function(options, *self._merits(mapper))
        chosen = search(Z, Wp, dz, dw, zc, p, s, T, shift, eta, penalty, delta_p, descent)
        if faults:  # a forced failed line search: every trial rejected
            chosen = ca.if_else(ca.logic_and(fault[1], descent), ca.vertcat(0.0, penalty, 0.0), chosen)
        step = chosen[0]
        hu = ca.mmax(ca.fabs(blocks[-nw:, :]))
        stats = ca.vertcat(
            step, eta, penalty, chosen[1], delta_p, cost, violation, defect, w_err, init, hu, finite
        )
        inputs = [Z, Wp, Lam, zc, p, s, eta_prev, T, shift] + ([fault] if faults else [])
        names = ["Z", "Wp", "Lam", "z_c", "p", "s", "eta_prev", "tilt", "shift"]
        names += ["fault"] if faults else []
        return ca.Function(
            "correction_step",
            inputs,
            [Z + step * dz, Wp + step * dw, Lam + step * (lam_new - Lam), stats],
            names,
            ["Z_new", "Wp_new", "Lam_new", "stats"],
        )

    def _solved(self, solver, mapper, Z, Wp, Lam, zc, p, s, T, shift):
        """``(blocks, X)``: the step's linearisation (inlined, so its output is the step's own work,
        not copied out of a call) and the linear TPBVP's solution by ``solver``."""
        linearise = self.linearise if mapper is plain_map else self._linearise_function(mapper)
        blocks, _ = linearise.call([Z, Wp, Lam, p, s, T], True, False)
        A_seg, w_jac, b = self._assembly(mapper, blocks, Z, zc, s, shift)
        if solver == "lu":
            return blocks, self._pieces_solve_function()(A_seg, w_jac, b)
        return blocks, ca.solve(self._entries(A_seg, w_jac), b, solver)

    def _merits(self, mapper):
        """``(merit, peak)``: the line search's merit and q-filter functions, mapped by ``mapper``."""
        if mapper is plain_map:
            return self.merit, self.peak
        return self._merit_function(mapper), None if self.peak is None else self._peak_function(mapper)

    def _line_search_function(self, options, merit, peak):
        """The step's line search as a function of its own inputs (the direction among them).

        CasADi's short-circuiting ``if_else`` builds each branch as a function
        of the free symbols it depends on. Written inline in the step, those
        are the step's inputs, so every branch taken would linearise, assemble
        and solve again (three times a step, measured); here they are the
        direction and the penalty's terms, so a branch evaluates only its
        trial. Returns ``[step, trial penalty, backtracks]``; ``[0, penalty,
        0]`` without descent.
        """
        N, nz, nw = self.N, self.nz, self.nw
        Z, dz = ca.MX.sym("Z", nz, N + 1), ca.MX.sym("dZ", nz, N + 1)
        Wp, dw = ca.MX.sym("Wp", nw, 2 * N + 1), ca.MX.sym("dW", nw, 2 * N + 1)
        zc, p, s = ca.MX.sym("zc", nz), ca.MX.sym("p", self.np_), ca.MX.sym("s", N + 1)
        T, shift = ca.MX.sym("tilt", nz + nw, 2 * N + 1), ca.MX.sym("shift", nz, N + 1)
        eta, penalty, delta_p, descent = (ca.MX.sym(n) for n in ("eta", "penalty", "delta_p", "descent"))

        def trial_penalty(step):
            c_t, d_t, w_t, i_t = merit(Z + step * dz, Wp + step * dw, zc, p, s, T, shift)
            return c_t + eta * (d_t + w_t + i_t)

        admissible = None
        if peak is not None:
            admissible = peak_filter(peak(Z, p), lambda l: peak(Z + l * dz, p), self.peak_margin)
        searched = backtrack(penalty, delta_p, trial_penalty, options, admissible)
        chosen = ca.if_else(descent, searched, ca.vertcat(0.0, penalty, 0.0), True)
        inputs = [Z, Wp, dz, dw, zc, p, s, T, shift, eta, penalty, delta_p, descent]
        return ca.Function("line_search", inputs, [chosen])

    # -- numeric helpers ---------------------------------------------------
    def no_offsets(self):
        """``(tilt, shift)`` of zeros: the problem as posed, with no anchor."""
        return np.zeros((self.nz + self.nw, self.n_points)), np.zeros((self.nz, self.N + 1))

    def solve(self, A, b):
        """Solve the banded system by LAPACK's banded LU (gbsv); NaN if it is singular."""
        ab = np.zeros((self.lower + self.upper + 1, self.n_unknowns))
        ab[self.upper + self._rows - self._cols, self._cols] = np.asarray(A.nonzeros())
        try:
            return solve_banded((self.lower, self.upper), ab, np.asarray(b).ravel(), check_finite=False)
        except (np.linalg.LinAlgError, ValueError):
            return np.full(self.n_unknowns, np.nan)


def static_pivot_solve(sparsity, order):
    """``(A, b) -> x`` for a sparse ``A`` by Gaussian elimination with pivots fixed in advance.

    Row ``order[k]`` is the pivot of unknown k. The elimination is unrolled
    over ``A``'s sparsity, fill-in included, into one SX function: no
    pivoting, no index arithmetic, so its generated C is straight-line
    code. Stable only where each pivot dominates its column once the
    earlier ones are eliminated, as :meth:`LinearTPBVP._pivot_rows`
    arranges; a zero pivot gives inf or NaN, which the step treats as a
    singular system.
    """
    n = sparsity.size1()
    A, b = ca.SX.sym("A", sparsity), ca.SX.sym("b", n)
    position = {row: k for k, row in enumerate(order)}
    rows = [{} for _ in range(n)]  # rows[k]: column -> entry of the k-th pivot row
    for k, (r, c) in enumerate(zip(*sparsity.get_triplet())):
        rows[position[r]][c] = A.nz[k]
    rhs = [b[r] for r in order]
    below = [{i for i in range(k + 1, n) if k in rows[i]} for k in range(n)]
    for k in range(n):
        if k not in rows[k]:
            raise ValueError(f"pivot {k} (row {order[k]}) is structurally zero")
        inverse = 1 / rows[k][k]
        upper = [(j, v) for j, v in rows[k].items() if j > k]
        for i in sorted(below[k]):
            factor = rows[i].pop(k) * inverse
            for j, v in upper:
                if j in rows[i]:
                    rows[i][j] = rows[i][j] - factor * v
                else:
                    rows[i][j] = -factor * v
                    if j < i:
                        below[j].add(i)
            rhs[i] = rhs[i] - factor * rhs[k]
    x = [None] * n
    for k in range(n - 1, -1, -1):
        x[k] = (rhs[k] - sum((v * x[j] for j, v in rows[k].items() if j > k), ca.SX(0))) / rows[k][k]
    return ca.Function("static_pivot_solve", [A, b], [ca.vertcat(*x)])
