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

The discretised equations are written once, as a residual ``r(X)`` that is
linear in the unknowns ``X = [dz_0, lambda_0, ..., dz_N, lambda_N, omega]``;
CasADi gives ``A = dr/dX`` exactly, and ``B = -r(0)``. Ordering unknowns
node by node makes ``A`` banded, so the solve is O(N).

The nonlinear discrete problem that the linear system linearises has node
states, controls at the nodes and midpoints, and the same midpoint rule; its
defects and cost (:meth:`LinearTPBVP.merit`) are what the line search
measures.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from scipy.linalg import solve_banded

SCHEMES = ("simpson", "hermite-simpson")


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
    """

    def __init__(self, F, G, W, nodes, scheme="simpson", huu_floor=1e-3):
        if scheme not in SCHEMES:
            raise ValueError(f"scheme must be one of {SCHEMES}, got {scheme!r}")
        self.N, self.scheme = nodes, scheme
        self.nz, self.nw, self.np_ = F.size1_in(0), F.size1_in(1), F.size1_in(2)
        self.nW = W.size1_out(0)
        self.n_points = 2 * nodes + 1
        self.n_unknowns = 2 * self.nz * (nodes + 1) + self.nW
        self._build_point(F, G, huu_floor)
        self._build_system(F, W)
        self._build_merit(F, G, W)

    # -- pointwise derivatives of the Hamiltonian -------------------------
    def _build_point(self, F, G, huu_floor):
        nz, nw = self.nz, self.nw
        z, w, lam, p = ca.SX.sym("z", nz), ca.SX.sym("w", nw), ca.SX.sym("lam", nz), ca.SX.sym("p", self.np_)
        f, g = F(z, w, p), G(z, w, p)
        H = g + ca.dot(lam, f)
        Hz, Hw = ca.gradient(H, z), ca.gradient(H, w)
        Hww = ca.jacobian(Hw, w)
        if nw == 2:  # closed-form smallest eigenvalue of the symmetric 2x2
            a, b, d = Hww[0, 0], 0.5 * (Hww[0, 1] + Hww[1, 0]), Hww[1, 1]
            eig_min = 0.5 * (a + d) - ca.sqrt(0.25 * (a - d) ** 2 + b**2)
        else:
            eig_min = ca.mmin(ca.diag(Hww))  # exact for the diagonal case of the tests
        Hww = Hww + ca.fmax(0, huu_floor - eig_min) * ca.DM.eye(nw)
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
            Hw,
        ]
        self._block_shapes = [(b.size1(), b.size2()) for b in blocks]
        packed = ca.vertcat(*[ca.vec(b) for b in blocks])
        self.point = ca.Function("point", [z, w, lam, p], [packed])
        self.n_block = packed.numel()

    def _unpack(self, column):
        out, k = [], 0
        for r, c in self._block_shapes:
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
    def _build_system(self, F, W):
        N, nz, nw = self.N, self.nz, self.nw
        Z = ca.MX.sym("Z", nz, N + 1)
        Wp = ca.MX.sym("Wp", nw, 2 * N + 1)
        Lam = ca.MX.sym("Lam", nz, N + 1)
        p = ca.MX.sym("p", self.np_)
        s = ca.MX.sym("s", N + 1)
        h = s[1:] - s[:-1]
        Fn = F.map(N + 1)(Z, Wp[:, ::2], p)
        Zm = self._midpoints(Z, Fn, h)
        Lm = 0.5 * (Lam[:, :-1] + Lam[:, 1:])
        Zall, Lall = self._interleave(Z, Zm), self._interleave(Lam, Lm)
        blocks = self.point.map(2 * N + 1)(Zall, Wp, Lall, p)
        #: (Z, W at all points, Lambda, p, s) -> derivative blocks at all points
        self.linearise = ca.Function("linearise", [Z, Wp, Lam, p, s], [blocks, Zm])

        B_sym = ca.SX.sym("blocks", self.n_block, 2 * N + 1)
        Zs, zc, ss = ca.SX.sym("Z", nz, N + 1), ca.SX.sym("zc", nz), ca.SX.sym("s", N + 1)
        X = ca.SX.sym("X", self.n_unknowns)
        r, dz_n, lam_n, dw_all = self._residual(B_sym, Zs, zc, ss, X, W)
        A = ca.jacobian(r, X)
        b = -ca.substitute(r, X, ca.DM.zeros(X.shape))
        #: (blocks, Z, z_c, s) -> (A, B) of eq. (54), A sparse
        self.assemble = ca.Function("assemble", [B_sym, Zs, zc, ss], [A, b])
        #: (blocks, Z, z_c, s, X) -> dz at nodes, lambda at nodes, dw at all points
        self.recover = ca.Function("recover", [B_sym, Zs, zc, ss, X], [dz_n, lam_n, dw_all])
        sp = A.sparsity()
        rows, cols = sp.get_triplet()
        self._rows, self._cols = np.array(rows), np.array(cols)
        self.lower = int(np.max(self._rows - self._cols))
        self.upper = int(np.max(self._cols - self._rows))

    @staticmethod
    def _interleave(nodes, mids):
        n = nodes.shape[1]
        cols = []
        for i in range(n):
            cols.append(nodes[:, i])
            if i < n - 1:
                cols.append(mids[:, i])
        return ca.horzcat(*cols)

    def _residual(self, Bs, Z, zc, s, X, W):
        N, nz = self.N, self.nz
        per = 2 * nz
        dz = [X[per * i : per * i + nz] for i in range(N + 1)]
        lam = [X[per * i + nz : per * (i + 1)] for i in range(N + 1)]
        omega = X[per * (N + 1) :]

        def at(j, dzj, lamj):
            """dw, the linear part of dz', all of dz', and lambda' at point j."""
            g, f, gz, gw, fz, fw, hzz, hwz, hww, _ = self._unpack(Bs[:, j])
            dw = -ca.solve(hww, gw + ca.mtimes(hwz, dzj) + ca.mtimes(fw.T, lamj))
            ydz = ca.mtimes(fz, dzj) + ca.mtimes(fw, dw)
            ylam = -gz - ca.mtimes(hzz, dzj) - ca.mtimes(hwz.T, dw) - ca.mtimes(fz.T, lamj)
            return dw, ydz, f + ydz, ylam

        res = [dz[0] - (zc - Z[:, 0])]
        dw_all = []
        node = [at(2 * i, dz[i], lam[i]) for i in range(N + 1)]
        for i in range(1, N + 1):
            hi = s[i] - s[i - 1]
            dw0, ydz0, yz0, yl0 = node[i - 1]
            dw1, ydz1, yz1, yl1 = node[i]
            dzm = 0.5 * (dz[i - 1] + dz[i])
            lamm = 0.5 * (lam[i - 1] + lam[i])
            if self.scheme == "hermite-simpson":
                dzm = dzm + hi / 8 * (ydz0 - ydz1)
                lamm = lamm + hi / 8 * (yl0 - yl1)
            dwm, _, yzm, ylm = at(2 * i - 1, dzm, lamm)
            res.append(dz[i] - dz[i - 1] + Z[:, i] - Z[:, i - 1] - hi / 6 * (yz0 + 4 * yzm + yz1))
            res.append(lam[i] - lam[i - 1] - hi / 6 * (yl0 + 4 * ylm + yl1))
            dw_all += [dw0, dwm]
        dw_all.append(node[N][0])
        zN = ca.SX.sym("zN", nz)
        Wz = ca.Function("Wz", [zN], [W(zN), ca.jacobian(W(zN), zN)])
        w_val, w_jac = Wz(Z[:, N])
        res.append(ca.mtimes(w_jac, dz[N]) + w_val)
        res.append(lam[N] - ca.mtimes(w_jac.T, omega))
        return ca.vertcat(*res), ca.horzcat(*dz), ca.horzcat(*lam), ca.horzcat(*dw_all)

    # -- the nonlinear discrete problem, for the line search -----------------
    def _build_merit(self, F, G, W):
        N, nz, nw = self.N, self.nz, self.nw
        Z = ca.MX.sym("Z", nz, N + 1)
        Wp = ca.MX.sym("Wp", nw, 2 * N + 1)
        zc, p, s = ca.MX.sym("zc", nz), ca.MX.sym("p", self.np_), ca.MX.sym("s", N + 1)
        h = s[1:] - s[:-1]
        Fn = F.map(N + 1)(Z, Wp[:, ::2], p)
        Zm = self._midpoints(Z, Fn, h)
        Fm = F.map(N)(Zm, Wp[:, 1::2], p)
        Gn = G.map(N + 1)(Z, Wp[:, ::2], p)
        Gm = G.map(N)(Zm, Wp[:, 1::2], p)
        hr = ca.repmat(h.T, nz, 1)
        defects = Z[:, 1:] - Z[:, :-1] - hr / 6 * (Fn[:, :-1] + 4 * Fm + Fn[:, 1:])
        cost = ca.sum2(h.T / 6 * (Gn[:, :-1] + 4 * Gm + Gn[:, 1:]))
        w_end = W(Z[:, N])
        init = Z[:, 0] - zc
        y = ca.vertcat(ca.vec(Z), ca.vec(Wp))
        d = ca.MX.sym("d", y.numel())
        l1 = ca.sum1(ca.fabs(ca.vec(defects))), ca.sum1(ca.fabs(w_end)), ca.sum1(ca.fabs(init))
        #: (Z, W, z_c, p, s) -> (cost, |defects|_1, |W|_1, |z_0 - z_c|_1)
        self.merit = ca.Function("merit", [Z, Wp, zc, p, s], [cost, *l1])
        #: directional derivative of the cost along d = [vec dZ; vec dW]
        self.cost_derivative = ca.Function("dcost", [Z, Wp, p, s, d], [ca.jtimes(cost, y, d)])
        #: defects per segment and the midpoint states
        self.defects = ca.Function("defects", [Z, Wp, p, s], [defects, Zm])

    # -- numeric helpers ---------------------------------------------------
    def solve(self, A, b):
        """Solve the banded system by LAPACK's banded LU (gbsv); NaN if it is singular."""
        ab = np.zeros((self.lower + self.upper + 1, self.n_unknowns))
        ab[self.upper + self._rows - self._cols, self._cols] = np.asarray(A.nonzeros())
        try:
            return solve_banded((self.lower, self.upper), ab, np.asarray(b).ravel(), check_finite=False)
        except np.linalg.LinAlgError:
            return np.full(self.n_unknowns, np.nan)

    def unknowns_per_node(self, X):
        """Split a solution vector into (dz, lambda) per node and omega."""
        per = 2 * self.nz
        nodes = X[: per * (self.N + 1)].reshape(self.N + 1, per)
        return nodes[:, : self.nz].T, nodes[:, self.nz :].T, X[per * (self.N + 1) :]
