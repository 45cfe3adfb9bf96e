"""The tracking-guidance baseline: an energy-indexed time-varying LQR.

It tracks the off-line nominal reference and never re-optimises, the
"tracking guidance method" the paper compares against. The linearised
energy-domain dynamics ``dz/ds = A(s) z + B(s) w`` (scaled state and control,
``s = E / (E_f - E_0)``, as in :mod:`.correction`) come from CasADi's
Jacobians of the one dynamics model. The gain is
``K(s) = R^-1 B^T P(s)``, with ``P`` from the Riccati equation integrated
backwards from ``P(s_f) = Q_f``. Each cycle the law samples the navigation
state and commands ``u_ref(E) - K (z - z_ref)``, saturated at the bounds.

Weights (scaled units: altitude in 10 km, speed in 0.1 of the velocity unit,
flight-path angle in 0.05 rad, alpha in 0.1 rad, throttle in 1):

* ``Q = diag(1, 1, 1, 0)``: track radius, speed and flight-path angle;
  mass is not tracked (fuel is what is left to the law, not a target).
* ``R = diag(1, 1)``.
* ``Q_f = diag(1e3, 0, 1e3, 0)``: the terminal conditions W.  At a fixed
  energy the speed error follows from the radius error, so it takes no
  terminal weight of its own.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from ..dynamics import normalised_from_si
from ..problem import U_SCALE, X_OFFSET, X_SCALE
from ..trajectory import Trajectory


@dataclass
class TrackingWeights:
    """LQR weights in scaled units (see the module docstring)."""

    state: tuple = (1.0, 1.0, 1.0, 0.0)
    alpha: float = 1.0
    terminal: tuple = (1e3, 0.0, 1e3, 0.0)


@dataclass
class TrackingResult:
    """One cycle of the tracking law: a command schedule and a status record."""

    command: Trajectory
    status: dict = field(default_factory=dict)

    def command_at(self, energy):
        """The command [alpha rad, throttle] at a normalised energy, within bounds."""
        return self.command.control_at(np.atleast_1d(energy))[0]


class TrackingGuidance:
    """Energy-indexed LQR tracking of a fixed reference.

    Parameters
    ----------
    problem : AscentProblem
        The guidance model (nominal vehicle); gives the dynamics and bounds.
    reference : Trajectory
        The off-line nominal optimum to track.
    weights : TrackingWeights, optional
    """

    def __init__(self, problem, reference, weights=None):
        self.problem = problem
        self.reference = reference
        self.weights = weights or TrackingWeights()
        span = problem.ef - problem.e0
        z, w = ca.SX.sym("z", 4), ca.SX.sym("w", 2)
        x, u = X_OFFSET + X_SCALE * z, U_SCALE * w
        rhs = span * problem.f(x, u, problem.dispersion) / X_SCALE
        jac = ca.Function("AB", [z, w], [ca.jacobian(rhs, z), ca.jacobian(rhs, w)])
        self.s = reference.energy / span
        Z = (reference.state - X_OFFSET) / X_SCALE
        Wr = reference.control / U_SCALE
        n = len(self.s)
        A, B = (np.asarray(m) for m in jac.map(n)(Z.T, Wr.T))
        self._A = A.reshape(4, n, 4).transpose(1, 0, 2)  # (n, 4, 4)
        self._B = B.reshape(4, n, 2).transpose(1, 0, 2)[:, :, :1]  # (n, 4, 1): alpha only
        self.gains = self._riccati()

    def _riccati(self):
        """K(s) at the reference points, from dP/ds = -(A'P + PA - PBR^-1B'P + Q)."""
        q = np.diag(self.weights.state)
        r_inv = np.array([[1.0 / self.weights.alpha]])
        s = self.s

        def matrices(si):
            k = int(np.clip(np.searchsorted(s, si) - 1, 0, len(s) - 2))
            f = (si - s[k]) / (s[k + 1] - s[k])
            return (1 - f) * self._A[k] + f * self._A[k + 1], (1 - f) * self._B[k] + f * self._B[k + 1]

        def rhs(si, p_flat):
            P = p_flat.reshape(4, 4)
            A, B = matrices(si)
            dP = -(A.T @ P + P @ A - P @ B @ r_inv @ B.T @ P + q)
            return (0.5 * (dP + dP.T)).ravel()

        sol = solve_ivp(
            rhs,
            (s[-1], s[0]),
            np.diag(self.weights.terminal).ravel(),
            t_eval=s[::-1],
            rtol=1e-8,
            atol=1e-10,
        )
        if not sol.success:
            raise RuntimeError(f"the tracking Riccati equation failed: {sol.message}")
        P = sol.y.T[::-1].reshape(-1, 4, 4)
        return np.einsum("ij,nkj,nkl->nil", r_inv, self._B, P)  # R^-1 B^T P, (n, 1, 4)

    def gain_at(self, energy):
        """K at a normalised energy, linearly interpolated."""
        si = np.clip(energy / (self.problem.ef - self.problem.e0), self.s[0], self.s[-1])
        flat = self.gains.reshape(len(self.s), -1)
        return np.array([np.interp(si, self.s, col) for col in flat.T]).reshape(1, 4)

    def step(self, navigation_state_si):
        """One cycle: the feedback correction, held as an offset on u_ref(E) until the next."""
        t0 = time.perf_counter()
        ref = self.reference
        x_c = np.asarray(normalised_from_si(self.problem.vehicle, np.asarray(navigation_state_si, float)))
        energy_c = float(x_c[1] ** 2 / 2 - 1 / x_c[0])
        z_err = (x_c - ref.state_at(np.array([energy_c]))[0]) / X_SCALE
        du = np.array([-U_SCALE[0] * (self.gain_at(energy_c) @ z_err)[0], 0.0])
        control = np.clip(ref.control + du, self.problem.u_lower, self.problem.u_upper)
        command = Trajectory(
            energy=ref.energy,
            state=ref.state,
            control=control,
            time_s=ref.time_s,
            mass_ref_kg=ref.mass_ref_kg,
            midpoints=ref.midpoints,
        )
        status = {
            "state_error_norm": float(np.max(np.abs(z_err))),
            "alpha_correction_deg": float(np.degrees(du[0])),
            "throttle_correction": float(du[1]),
            "time_s": {"total": time.perf_counter() - t0},
        }
        return TrackingResult(command=command, status=status)
