"""The reference trajectory: states, controls and costates on an energy grid."""

from __future__ import annotations

import bisect
import json
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .constants import EARTH_RADIUS_M, TIME_UNIT_S, VELOCITY_UNIT_MPS


def interleave(nodes, mids):
    """Columns of interval ends and midpoints in grid order: n + 1 and n -> 2 n + 1.

    NumPy arrays, or CasADi matrices (then symbolic: CasADi has no strided assignment).
    """
    if isinstance(nodes, np.ndarray) and isinstance(mids, np.ndarray):
        out = np.empty((nodes.shape[0], nodes.shape[1] + mids.shape[1]))
        out[:, ::2], out[:, 1::2] = nodes, mids
        return out
    import casadi as ca

    cols = []
    for k in range(mids.shape[1]):
        cols += [nodes[:, k], mids[:, k]]
    return ca.horzcat(*cols, nodes[:, -1])


_MAPPED = {}


def mapped(function, n):
    """``function.map(n)``, built once (building a map costs more than calling it)."""
    key = (id(function), n)
    if key not in _MAPPED:
        _MAPPED[key] = (function, function.map(n))  # holding function keeps its id unique
    return _MAPPED[key][1]


def simpson(h, start, mid, end):
    """Simpson's rule over a segment of length ``h`` (eq. 53): h/6 (y_0 + 4 y_m + y_1).

    Written once for NumPy and CasADi alike: the off-line NLP, the on-line
    TPBVP and its merit all integrate with it.
    """
    return h / 6 * (start + 4 * mid + end)


def simpson_first_half(h, start, mid, end):
    """The integral over a segment's first half of the quadratic through its three points."""
    return h / 24 * (5 * start + 8 * mid - end)


def time_along_energy(problem, grid_e, state, control, dispersion=None):
    """Time (s) along an energy grid with midpoints: Simpson's rule on dtau/dE."""
    p = problem.dispersion if dispersion is None else dispersion
    rate = np.asarray(mapped(problem.energy_rate, len(grid_e))(state.T, control.T, p)).ravel()
    return time_from_energy_rate(grid_e, rate)


def time_from_energy_rate(grid_e, rate):
    """Time (s) along an energy grid with midpoints, from dE/dtau at its points: Simpson's rule."""
    y = 1.0 / rate
    h = grid_e[2] - grid_e[0]
    y0, ym, y1 = y[:-1:2], y[1::2], y[2::2]
    whole = simpson(h, y0, ym, y1)
    half = simpson_first_half(h, y0, ym, y1)
    tau = np.zeros_like(grid_e)
    tau[2::2] = np.cumsum(whole)
    tau[1::2] = tau[:-1:2] + half
    return tau * TIME_UNIT_S


@dataclass
class Trajectory:
    """A trajectory on a grid of normalised energy.

    The grid alternates interval ends and midpoints (``2 n + 1`` points for
    ``n`` intervals) when ``midpoints`` is true, as Hermite-Simpson gives it;
    states and controls are then interpolated by the quadratic through each
    interval's three points. Otherwise interpolation is linear.

    Attributes
    ----------
    energy : ndarray, shape (n,)
        Normalised energy E, increasing.
    state : ndarray, shape (n, 4)
        ``[R, V, gamma rad, mu]``.
    control : ndarray, shape (n, 2)
        ``[alpha rad, throttle]``.
    time_s : ndarray, shape (n,)
        Time from the first point.
    costate : ndarray, shape (n, 4) or None
        Costate of the energy-domain problem, from the NLP multipliers.
    mass_ref_kg : float
        Mass unit of ``mu``.
    midpoints : bool
        The grid alternates interval ends and midpoints (quadratic interpolation).
    """

    energy: np.ndarray
    state: np.ndarray
    control: np.ndarray
    time_s: np.ndarray
    mass_ref_kg: float
    costate: np.ndarray | None = None
    midpoints: bool = False

    @classmethod
    def of_samples(cls, energy, state, control, time_s, mass_ref_kg):
        """A flight's samples (a plant's or a record's) as a trajectory: those where the energy rises
        past the sample before, since the trajectory is read against energy."""
        energy = np.asarray(energy, float)
        rising = np.concatenate([[True], np.diff(energy) > 0])
        return cls(
            energy=energy[rising],
            state=np.asarray(state)[rising],
            control=np.asarray(control)[rising],
            time_s=np.asarray(time_s)[rising],
            mass_ref_kg=mass_ref_kg,
        )

    # -- SI views ------------------------------------------------------------
    @property
    def altitude_m(self):
        return (self.state[:, 0] - 1.0) * EARTH_RADIUS_M

    @property
    def velocity_mps(self):
        return self.state[:, 1] * VELOCITY_UNIT_MPS

    @property
    def flight_path_deg(self):
        return np.degrees(self.state[:, 2])

    @property
    def mass_kg(self):
        return self.state[:, 3] * self.mass_ref_kg

    @property
    def alpha_deg(self):
        return np.degrees(self.control[:, 0])

    @property
    def throttle(self):
        return self.control[:, 1]

    @property
    def fuel_kg(self):
        return float(self.mass_kg[0] - self.mass_kg[-1])

    @cached_property
    def uniform_grid(self):
        """True when the energy grid's steps are equal (to 1e-9): compiled schedules need it."""
        steps = np.diff(self.energy)
        return bool(np.all(np.abs(steps - steps[0]) <= 1e-9 * np.abs(steps[0])))  # np.allclose's test

    # -- interpolation ---------------------------------------------------------
    def _basis(self, energy):
        """The interpolation at ``energy``: ``(first row, its weight, the next's, the one after's)``
        of each value, or ``(None, energy)`` on a linear grid. The last two sets of energies asked
        for are remembered: the state, the costate and the control are read at the same ones."""
        energy = np.asarray(energy, float)
        key = (energy.shape, energy.tobytes())
        cache = self.__dict__.setdefault("_bases", {})
        if key in cache:
            return cache[key]
        grid = self.energy
        energy = np.minimum(np.maximum(energy, grid[0]), grid[-1])  # np.clip's numbers, cheaper
        if not self.midpoints:
            basis = (None, energy)
        else:
            ends, e0, em, e1, d0, dm, d1 = self._intervals
            j = np.searchsorted(ends, energy, side="right") - 1
            j = np.minimum(np.maximum(j, 0), len(e0) - 1)
            a0, am, a1 = energy - e0[j], energy - em[j], energy - e1[j]
            # the Lagrange basis on the interval's three points
            basis = (
                2 * j,
                (am * a1 / d0[j])[..., None],
                (a0 * a1 / dm[j])[..., None],
                (a0 * am / d1[j])[..., None],
            )
        if len(cache) > 1:
            cache.clear()
        cache[key] = basis
        return basis

    @cached_property
    def _intervals(self):
        """Each interval's ends, midpoint and Lagrange denominators, for :meth:`_basis`."""
        grid = self.energy
        e0, em, e1 = grid[:-2:2], grid[1::2], grid[2::2]
        return grid[::2], e0, em, e1, (e0 - em) * (e0 - e1), (em - e0) * (em - e1), (e1 - e0) * (e1 - em)

    def _interpolate(self, values, energy):
        basis = self._basis(energy)
        if basis[0] is None:  # linear
            return np.stack([np.interp(basis[1], self.energy, v) for v in values.T], axis=-1)
        k, l0, lm, l1 = basis
        return l0 * values[k] + lm * values[k + 1] + l1 * values[k + 2]

    def state_at(self, energy):
        """State at normalised energies (clipped to the grid)."""
        return self._interpolate(self.state, energy)

    def control_at(self, energy):
        """Control at normalised energies (clipped to the grid)."""
        return self._interpolate(self.control, energy)

    def control_at_energy(self, energy):
        """The control at one normalised energy, as :meth:`control_at` gives it, to the bit.

        The plant calls this at every right-hand side; plain floats make it about
        ten times cheaper than the array path, with the same operations in the same order.
        """
        if not self.midpoints:
            return self.control_at(np.array([energy]))[0]
        if getattr(self, "_scalar", None) is None:
            self._scalar = (self.energy.tolist(), self.energy[::2].tolist(), self.control)
        grid, ends, values = self._scalar
        e = min(max(float(energy), grid[0]), grid[-1])
        k = min(max(bisect.bisect_right(ends, e) - 1, 0), len(ends) - 2)
        e0, em, e1 = grid[2 * k], grid[2 * k + 1], grid[2 * k + 2]
        l0 = (e - em) * (e - e1) / ((e0 - em) * (e0 - e1))
        lm = (e - e0) * (e - e1) / ((em - e0) * (em - e1))
        l1 = (e - e0) * (e - em) / ((e1 - e0) * (e1 - em))
        return l0 * values[2 * k] + lm * values[2 * k + 1] + l1 * values[2 * k + 2]

    def costate_at(self, energy):
        """Costate at normalised energies (clipped to the grid)."""
        return self._interpolate(self.costate, energy)


def trajectory_to_json(trajectory):
    """A trajectory as plain lists (what ``optimize --json`` writes under ``"trajectory"``)."""
    return {
        "energy": trajectory.energy.tolist(),
        "state": trajectory.state.tolist(),
        "control": trajectory.control.tolist(),
        "time_s": trajectory.time_s.tolist(),
        "midpoints": trajectory.midpoints,
    }


def trajectory_from_json(path, mass_ref_kg):
    """The trajectory in a JSON file of ``optimize --json`` (its ``"trajectory"``), for an initial guess."""
    with open(path, encoding="utf-8") as handle:
        data = json.load(handle)["trajectory"]
    energy = np.asarray(data["energy"], float)
    if energy.ndim != 1 or energy.size < 3 or np.any(np.diff(energy) <= 0):
        raise ValueError("its trajectory's energy must be an increasing list of at least 3 values")
    state, control = np.asarray(data["state"], float), np.asarray(data["control"], float)
    if state.shape != (energy.size, 4) or control.shape != (energy.size, 2):
        raise ValueError("its trajectory's state and control must have 4 and 2 columns, a row per energy")
    return Trajectory(
        energy=energy,
        state=state,
        control=control,
        time_s=np.asarray(data["time_s"], float),
        mass_ref_kg=mass_ref_kg,
        midpoints=bool(data.get("midpoints", False)),
    )
