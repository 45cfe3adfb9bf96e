"""The anchor: the off-line optimum made an exact solution of the N-node problem (beyond the paper).

Sampled on each cycle's mesh, the accurate off-line optimum leaves residuals
in the coarse discrete conditions: the mesh's defects, the costate
equations' errors and the smoothed bounds' stationarity bias. A running cost
tilted by ``-tilt . (z, w)`` and defects shifted by ``shift``
(:meth:`LinearTPBVP.offsets`) cancel them, so each cycle solves for the
optimum's change, with the off-line mesh's accuracy where nothing is
dispersed. The command is the anchor's own u(E) plus the plan's change.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ...model.problem import U_SCALE, X_OFFSET, X_SCALE
from ...model.trajectory import mapped
from .smoothed import scaled_samples
from .smoothing import sigmoid


class Anchor:
    """The off-line optimum a plan is a change of, and its offsets on any mesh.

    Parameters
    ----------
    smoothed : SmoothedProblem
    trajectory : Trajectory
        The off-line optimum, with costates.
    dispersion : array_like
        The model ``p`` the optimum was solved for.
    options : CorrectionOptions
    """

    def __init__(self, smoothed, trajectory, dispersion, options):
        self.smoothed, self.trajectory, self.options = smoothed, trajectory, options
        self.dispersion = np.asarray(dispersion, float).copy()
        #: ``(Z, Wp, Lambda, p, s) -> (Wp lifted, tilt, shift)``, one call per cycle
        self.offsets_function = self._build_offsets()

    def on_grid(self, s, dispersion):
        """``((Z, Wp, Lambda), tilt, shift)``: the anchor on the nodes ``s`` and its offsets under ``p``."""
        sm = self.smoothed
        Z, Wp, Lam = scaled_samples(self.trajectory, s, sm.span)
        Wp, tilt, shift = (np.asarray(v) for v in self.offsets_function(Z, Wp, Lam, self.dispersion, s))
        anchor = (Z, Wp, Lam)
        if not np.array_equal(dispersion, self.dispersion):
            # The shift is the coarse rule's error along the anchor. Under another
            # model p it is not the anchor's defect under p (that holds the
            # dispersion's own effect, which the plan must see): move it by the
            # change of the coarse rule less that of an accurate quadrature.
            shift_p = np.asarray(sm.tpbvp.offsets(*anchor, dispersion, s)[1])
            shift[:, :-1] = shift_p[:, :-1] + self._quadrature(s, dispersion)
        return anchor, tilt, shift

    def _quadrature(self, s, dispersion, points=8):
        """Per segment, the integral of F(p) - F(p_anchor) along the anchor (Gauss-Legendre)."""
        x, weights = np.polynomial.legendre.leggauss(points)
        h = np.diff(s)
        at = (s[:-1, None] + 0.5 * h[:, None] * (x + 1)).ravel() * self.smoothed.span
        Z = ((self.trajectory.state_at(at) - X_OFFSET) / X_SCALE).T
        W = (self.trajectory.control_at(at) / U_SCALE).T
        F = mapped(self.smoothed.tpbvp.F, at.size)
        dF = np.asarray(F(Z, W, dispersion)) - np.asarray(F(Z, W, self.dispersion))
        return np.einsum("ink,k,n->in", dF.reshape(len(dF), len(h), points), 0.5 * weights, h)

    def _build_offsets(self):
        """The anchor's lifted controls and offsets in one function.

        The lift: on an arc where the optimum rides alpha's lower bound, the
        bound's multiplier q is what the softplus must supply, and it does so
        at ln(mu / q - 1) / a above the bound (the paper's smoothing bias).
        Cancelling the bias by the tilt instead would centre the plan on the
        softplus's kink, where a Newton step is good for 1/a only. The lift
        keeps the plan on the smooth side; the command subtracts it again. A
        pinned throttle goes where the active set puts it.
        """
        o, tp = self.options, self.smoothed.tpbvp
        N, nz, nw = o.nodes, tp.nz, tp.nw
        Z, Wp = ca.MX.sym("Z", nz, N + 1), ca.MX.sym("Wp", nw, 2 * N + 1)
        Lam, p, s = ca.MX.sym("Lam", nz, N + 1), ca.MX.sym("p", tp.np_), ca.MX.sym("s", N + 1)
        blocks = tp.first_derivatives(Z, Wp, Lam, p, s)  # ends with mask, dw_pin, free H_w
        Wp_pinned = Wp + blocks[-3 * nw : -2 * nw, :] * blocks[-2 * nw : -nw, :]
        mu, a = o.control_weight, o.sharpness
        lo = self.smoothed.alpha_lower
        alpha = Wp_pinned[0, :]
        q = blocks[-nw, :] + mu * sigmoid(lo - alpha, a)  # dH/d alpha without the bound's softplus
        held = ca.logic_and(ca.logic_and(alpha - lo < 1 / a, q > 0), q < 0.5 * mu)
        lift = lo + ca.log(mu / ca.if_else(held, q, 0.5 * mu) - 1) / a
        Wp_lifted = ca.vertcat(ca.if_else(held, ca.fmax(alpha, lift), alpha), Wp_pinned[1:, :])
        tilt, shift = tp.offsets(Z, Wp_lifted, Lam, p, s)
        return ca.Function("anchor_offsets", [Z, Wp, Lam, p, s], [Wp_lifted, tilt, shift])
