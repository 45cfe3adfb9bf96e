"""A command schedule u(E) as data, so that compiled code can fly it.

A guidance law's command is a function of energy. As data it is

    u(E) = clip(clip(constant + sum of the tables' controls at E) + change(E)),

``clip`` the control bounds (a NaN becomes the bounds' middle, so no law
emits one). A table is a :class:`~.trajectory.Trajectory`, interpolated as
its :meth:`~.trajectory.Trajectory.control_at_energy` does (quadratic through
each interval's node, midpoint and node, or linear); the change is alpha
linear in energy from ``e0`` to ``ef`` and a constant throttle (the end
game's, :mod:`ascentguide.guidance.terminal`). The anchored correction's
command is its anchor's table plus the plan's change of it.

Called from Python it gives the same numbers as the closures it replaces, to
the bit; :class:`~.plant.Plant` flies it in generated C
(:func:`table_expression` is its symbolic form, for grids uniform in energy).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np


def clip_scalar(a, lo, hi):
    """Scalar clip to [lo, hi]; a NaN becomes the middle."""
    return 0.5 * (lo + hi) if a != a else (lo if a < lo else (hi if a > hi else a))


@dataclass(frozen=True)
class Schedule:
    """u(E) = clip(clip(constant + sum of ``tables`` at E) + change(E)); see the module's text.

    Attributes
    ----------
    tables : tuple of Trajectory
        Their controls are added.
    lower, upper : array_like
        The control bounds [alpha rad, throttle].
    constant : tuple
        Added to the tables' sum (a constant command has no tables).
    change : tuple or None
        ``(e0, ef, alpha change at e0, at ef, throttle change)``, applied after the first clip.
    """

    tables: tuple
    lower: tuple
    upper: tuple
    constant: tuple = (0.0, 0.0)
    change: tuple | None = None

    def __call__(self, energy):
        a, t = self.constant
        for table in self.tables:
            u = table.control_at_energy(energy)
            a, t = a + u[0], t + u[1]
        lo, hi = self.lower, self.upper
        a, t = clip_scalar(a, lo[0], hi[0]), clip_scalar(t, lo[1], hi[1])
        if self.change is not None:
            e0, ef, a0, a1, dt = self.change
            w = min(max((energy - e0) / (ef - e0), 0.0), 1.0)
            a, t = clip_scalar(a + (a0 + (a1 - a0) * w), lo[0], hi[0]), clip_scalar(t + dt, lo[1], hi[1])
        return np.array((a, t))

    def at(self, energies):
        """The command at each of ``energies``, shape (n, 2): calling it at each, vectorised, to the bit."""
        e = np.asarray(energies, float)
        u = np.asarray(self.constant, float)
        for table in self.tables:
            u = u + table.control_at(e)
        if not self.tables:
            u = np.tile(u, (e.size, 1))
        lo, hi = np.asarray(self.lower), np.asarray(self.upper)
        u = _clip_array(u, lo, hi)
        if self.change is not None:
            e0, ef, a0, a1, dt = self.change
            w = np.minimum(np.maximum((e - e0) / (ef - e0), 0.0), 1.0)
            u = _clip_array(u + np.stack([a0 + (a1 - a0) * w, np.full(e.size, dt)], axis=-1), lo, hi)
        return u

    @classmethod
    def of(cls, *trajectories, lower, upper):
        """The sum of trajectories' controls, within bounds."""
        return cls(trajectories, _floats(lower), _floats(upper))

    @classmethod
    def constant_command(cls, u, lower, upper):
        """The same command at every energy, within bounds."""
        return cls((), _floats(lower), _floats(upper), constant=_floats(u))

    def changed(self, e0, ef, alpha_e0, alpha_ef, throttle):
        """This schedule, alpha changed linearly in energy from ``e0`` to ``ef``, the throttle by a constant.

        None if it has a change already (it is then flown as a Python function).
        """
        if self.change is not None:
            return None
        values = (float(e0), float(ef), float(alpha_e0), float(alpha_ef), float(throttle))
        return Schedule(self.tables, self.lower, self.upper, self.constant, values)

    @cached_property
    def structure(self):
        """What its compiled form depends on: each table's size and kind, and whether it has a change.

        None if a table's grid is not uniform in energy (it is then flown as a Python function).
        """
        if not all(t.uniform_grid for t in self.tables):
            return None
        return tuple((len(t.energy), bool(t.midpoints)) for t in self.tables), self.change is not None

    def parameters(self):
        """Its numbers, in the order of :func:`table_expression`'s ``parameters`` (read-only)."""
        return self._parameters

    @cached_property
    def _parameters(self):
        parts = [np.concatenate([t.energy[[0, -1]], np.ravel(t.control)]) for t in self.tables]
        change = self.change if self.change is not None else ()
        numbers = np.concatenate([*parts, self.constant, self.lower, self.upper, change])
        numbers.flags.writeable = False  # a schedule is flown cycle after cycle: made once
        return numbers


def sample(command, energies):
    """A command ``u(E)`` at each of ``energies``, shape (n, 2): a :class:`Schedule` vectorised, any
    other callable point by point."""
    if isinstance(command, Schedule):
        return command.at(energies)
    return np.array([np.asarray(command(e), float) for e in np.ravel(energies)]).reshape(-1, 2)


def _clip_array(u, lo, hi):
    """:func:`clip_scalar` of each row of ``u``."""
    return np.where(np.isnan(u), 0.5 * (lo + hi), np.minimum(np.maximum(u, lo), hi))  # np.clip's, cheaper


def _floats(values):
    return tuple(float(v) for v in values)


def _table_value(size, midpoints, ends, values, energy):
    """A table's value at ``energy`` (clipped to its grid), symbolically: CasADi's linear interpolants.

    ``ends``: the grid's first and last energy (the grid is uniform); ``values``
    the controls, point by point. With midpoints, the quadratic through each
    interval's node, midpoint and node is the nodes' linear interpolant plus
    ``M (2 - H)``: ``M`` interpolates linearly the midpoint's departure from
    the nodes' mean (0 at the nodes) and ``H`` is the hat 0 at the nodes, 1 at
    the midpoints. Both are exact for equally spaced midpoints.
    """
    s = ca.fmin(ca.fmax((energy - ends[0]) / (ends[1] - ends[0]), 0.0), 1.0)
    points = ca.reshape(values, 2, size)
    if not midpoints:
        return ca.interpolant("table", "linear", [np.linspace(0, 1, size).tolist()], 2)(s, values)
    n = (size - 1) // 2
    nodes, mids = points[:, 0::2], points[:, 1::2]
    bump = mids - 0.5 * (nodes[:, :-1] + nodes[:, 1:])
    zeros = ca.MX.zeros(2, n + 1)
    fine = ca.horzcat(*[c for k in range(n) for c in (zeros[:, k], bump[:, k])], zeros[:, n])
    fine_grid = [np.linspace(0, 1, size).tolist()]
    linear = ca.interpolant("nodes", "linear", [np.linspace(0, 1, n + 1).tolist()], 2)(s, ca.vec(nodes))
    bumps = ca.interpolant("bumps", "linear", fine_grid, 2)(s, ca.vec(fine))
    hat = ca.interpolant("hat", "linear", fine_grid, [float(k % 2) for k in range(size)])(s)
    return linear + bumps * (2 - hat)


def _clip_symbolic(u, lo, hi):
    clipped = ca.fmin(ca.fmax(u, lo), hi)
    return ca.if_else(u == u, clipped, 0.5 * (lo + hi))


def table_expression(structure, energy):
    """``(u, parameters)``: a schedule of ``structure`` at the symbolic (MX) ``energy``, and its parameters.

    ``parameters`` (one MX symbol) takes :meth:`Schedule.parameters` of a schedule of that structure.
    """
    tables, changed = structure
    count = sum(2 + 2 * size for size, _ in tables) + 6 + (5 if changed else 0)
    parameters = ca.MX.sym("schedule", count)
    at, u = 0, ca.MX.zeros(2)
    for size, midpoints in tables:
        ends, values = parameters[at : at + 2], parameters[at + 2 : at + 2 + 2 * size]
        at += 2 + 2 * size
        u = u + _table_value(size, midpoints, ends, values, energy)
    constant, lo, hi = parameters[at : at + 2], parameters[at + 2 : at + 4], parameters[at + 4 : at + 6]
    u = _clip_symbolic(constant + u, lo, hi)
    if changed:
        change = parameters[at + 6 : at + 11]
        w = ca.fmin(ca.fmax((energy - change[0]) / (change[1] - change[0]), 0.0), 1.0)
        u = _clip_symbolic(u + ca.vertcat(change[2] + (change[3] - change[2]) * w, change[4]), lo, hi)
    return u, parameters
