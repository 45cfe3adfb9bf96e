"""The tracking-guidance baseline: an energy-indexed time-varying LQR.

It tracks the off-line nominal reference and never re-optimises, the
"trajectory tracking guidance" the paper compares against.

At a given energy E the speed follows from the radius (E = V^2/2 - 1/R), so
the tracked state is the radius and flight-path errors at the current energy,
``y = [dz_R, dz_gamma]``, in the scaled units of :mod:`.correction` (radius
in 10 km / r0, flight-path angle in 0.05 rad, alpha in 0.1 rad), against
``s = E / (E_f - E_0)``. The throttle follows the reference (it rides its
upper bound) and the mass is not fed back. The linearised dynamics
``dy/ds = A(s) y + B(s) dw_alpha`` are CasADi's Jacobian of the one dynamics
model along the reference, with the speed column folded in along the energy
constraint; B keeps both of alpha's channels, lift on gamma and drag on
dR/dE (more drag, more time and so more climb per unit energy). The gain
``K(s) = R^-1 B^T P(s)`` comes from the Riccati equation integrated
backwards from ``P(s_f) = Q_f``. Each cycle the law commands
``u_ref(E) + [-K y, 0]``, saturated at the bounds.

Weights (:class:`TrackingOptions`, in the scenario's ``[tracking]``): the
law knows nothing of the q limit; it respects it by holding the reference's
radius at each energy (q is a function of altitude and speed only, so on the
reference's R(E) it equals the reference's q). The flight-path angle is left
nearly free along the way: a law that also holds gamma(E) under a drag bias
builds an error it must remove at the end with more alpha than the thrust
margin allows. The weight study is in ``docs/closed_loop.md``.

The reference may be the optimum re-solved with an alpha margin
(``[tracking] alpha_margin_deg``): where the optimum rides alpha's lower
bound the law has no authority left to pull the path down.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from ..model.constants import EARTH_RADIUS_M
from ..model.dynamics import energy, normalised_from_si
from ..model.problem import U_SCALE, X_OFFSET, X_SCALE
from .base import FixedModel, GuidanceResult, Status, command_schedule, within_bounds


@dataclass
class TrackingStatus(Status):
    """One tracking cycle: the tracked errors and the feedback's alpha correction."""

    altitude_error_m: float = 0.0
    flight_path_error_deg: float = 0.0
    alpha_correction_deg: float = 0.0


@dataclass
class TrackingOptions:
    """LQR weights in scaled units (see the module docstring) and the gain hold.

    ``gain_hold_s``: over the reference's last seconds the finite-horizon gain
    grows without bound (the terminal weight meets a vanishing horizon); it is
    held at its value this long before the end, as flight codes do.
    """

    state: tuple = (70.0, 0.01)
    alpha: float = 1.0
    terminal: tuple = (1e3, 1e3)
    gain_hold_s: float = 5.0


class TrackingGuidance(FixedModel):
    """Energy-indexed LQR tracking of a fixed reference.

    Parameters
    ----------
    problem : AscentProblem
        The guidance model (nominal vehicle); gives the dynamics and bounds.
    reference : Trajectory
        The off-line nominal optimum to track.
    options : TrackingOptions, optional
    gain_points : int
        Points of the energy grid on which the gain is tabulated.
    """

    def __init__(self, problem, reference, options=None, gain_points=400):
        self.problem = problem
        self.reference = reference
        self.options = options or TrackingOptions()
        self.span = problem.ef - problem.e0
        key = _gains_key(problem, reference, self.options, gain_points)
        built = _GAINS.get(key) if key is not None else None
        if built is None:
            self._linearise(gain_points)
            built = (self.s, self._A, self._B, self._riccati())
            if key is not None:
                _GAINS[key] = built
        self.s, self._A, self._B, self.gains = built
        end = reference.time_s[-1] - self.options.gain_hold_s
        self.hold_s = np.interp(end, reference.time_s, reference.energy) / self.span

    def _linearise(self, gain_points):
        """The R and gamma error dynamics along the reference, on the gain grid ``self.s``."""
        problem, reference = self.problem, self.reference
        z, w = ca.SX.sym("z", 4), ca.SX.sym("w", 2)
        x, u = X_OFFSET + X_SCALE * z, U_SCALE * w
        rhs = self.span * problem.f(x, u, problem.dispersion) / X_SCALE
        jac = ca.Function("AB", [z, w], [ca.jacobian(rhs, z), ca.jacobian(rhs, w)[:, 0]])
        self.s = np.linspace(reference.energy[0], reference.energy[-1], gain_points) / self.span
        e = self.s * self.span
        Z = ((reference.state_at(e) - X_OFFSET) / X_SCALE).T
        Wr = (reference.control_at(e) / U_SCALE).T
        A, B = (np.asarray(m) for m in jac.map(gain_points)(Z, Wr))
        A = A.reshape(4, gain_points, 4).transpose(1, 0, 2)
        rows = [0, 2]  # R and gamma
        # dz_V = c dz_R at a fixed energy: V dV + dR / R^2 = 0
        x_ref = reference.state_at(e)
        c = -X_SCALE[0] / (X_SCALE[1] * x_ref[:, 1] * x_ref[:, 0] ** 2)
        self._A = np.stack([A[:, rows, 0] + A[:, rows, 1] * c[:, None], A[:, rows, 2]], axis=-1)
        self._B = B.reshape(4, gain_points)[rows].T[:, :, None]  # (n, 2, 1)

    def _riccati(self):
        """K(s) on the gain grid, from dP/ds = -(A'P + PA - PBR^-1B'P + Q)."""
        q = np.diag(self.options.state)
        r_inv = 1.0 / self.options.alpha
        s = self.s

        def rhs(si, p_flat):
            k = int(np.clip(np.searchsorted(s, si) - 1, 0, len(s) - 2))
            f = (si - s[k]) / (s[k + 1] - s[k])
            A = (1 - f) * self._A[k] + f * self._A[k + 1]
            B = (1 - f) * self._B[k] + f * self._B[k + 1]
            P = p_flat.reshape(2, 2)
            dP = -(A.T @ P + P @ A - r_inv * P @ B @ B.T @ P + q)
            return (0.5 * (dP + dP.T)).ravel()

        p_final = np.diag(self.options.terminal).ravel()
        sol = solve_ivp(rhs, (s[-1], s[0]), p_final, t_eval=s[::-1], rtol=1e-8, atol=1e-10)
        if not sol.success:
            raise RuntimeError(f"the tracking Riccati equation failed: {sol.message}")
        P = sol.y.T[::-1].reshape(-1, 2, 2)
        return r_inv * np.einsum("nki,nkl->nil", self._B, P)  # R^-1 B^T P, (n, 1, 2)

    def gain_at(self, energy):
        """K at a normalised energy, linearly interpolated, held over the last seconds."""
        si = np.clip(energy / self.span, self.s[0], self.hold_s)
        flat = self.gains.reshape(len(self.s), -1)
        return np.array([np.interp(si, self.s, col) for col in flat.T])

    def step(self, navigation_state_si, time_s=None):
        """One cycle: the feedback correction, held as an offset on u_ref(E) until the next.

        ``time_s`` is not used: the law is indexed by energy.
        """
        t0 = time.perf_counter()
        ref = self.reference
        x_c = np.asarray(normalised_from_si(self.problem.vehicle, np.asarray(navigation_state_si, float)))
        energy_c = float(energy(x_c))
        z_err = (x_c - ref.state_at(np.array([energy_c]))[0]) / X_SCALE
        y = z_err[[0, 2]]
        du = -U_SCALE[0] * float(self.gain_at(energy_c) @ y)
        control = within_bounds(ref.control + [du, 0.0], self.problem.u_lower, self.problem.u_upper)
        status = TrackingStatus(
            altitude_error_m=float(z_err[0] * X_SCALE[0] * EARTH_RADIUS_M),
            flight_path_error_deg=float(np.degrees(z_err[2] * X_SCALE[2])),
            alpha_correction_deg=float(np.degrees(du)),
            time_s={"total": time.perf_counter() - t0},
        )
        return GuidanceResult(command=command_schedule(ref, control), status=status)


#: the gain tables built in this process, by problem, reference and options: a campaign builds a
#: tracking law for every flight, on the same reference (0.6 s of Riccati integration each)
_GAINS = {}


def _gains_key(problem, reference, options, gain_points):
    """What the gains depend on, hashable; None where the problem has no signature."""
    signature = problem.signature()
    if signature is None:
        return None
    digest = hashlib.sha256()
    for values in (reference.energy, reference.state, reference.control, reference.time_s):
        digest.update(np.ascontiguousarray(values, float).tobytes())
    return (signature, tuple(map(float, problem.dispersion)), digest.hexdigest(), repr(options), gain_points)
