"""What every guidance law shares: the protocol, the one result type, bounded commands.

A law is an object with ``step(navigation_state_si, time_s) -> GuidanceResult``.
The closed loop reads only the result: the command schedule u(E), a status
record for the histories, and the law's :class:`Health`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from enum import StrEnum
from typing import Protocol, runtime_checkable

import numpy as np

from ..model.schedule import Schedule, clip_scalar
from ..model.trajectory import Trajectory


class CycleStatus(StrEnum):
    """How a guidance cycle ended (docs/robustness.md has what the closed loop does on each)."""

    OK = "ok"
    STEP_REJECTED = "step_rejected"  # no descent direction: the plan is kept
    LINE_SEARCH_FAILED = "line_search_failed"  # no trial step accepted: the plan is kept
    SINGULAR_SYSTEM = "singular_system"  # the linear TPBVP could not be solved: the plan is kept
    NON_FINITE = "non_finite"  # a non-finite linearisation or direction: the plan is kept
    NAVIGATION_INVALID = "navigation_invalid"  # the input was rejected: the law coasts on its plan
    OVERRUN = "overrun"  # the step took longer than the cycle (the law says so): its command is not flown
    FALLBACK = "fallback"  # the safe law flies (the primary failed, or raised)


@dataclass(frozen=True)
class Health:
    """How the law judges its own last cycle.

    Parameters
    ----------
    step_accepted : bool
        False when the law's correction was rejected (a failed line search, a rejected input).
    penalty_weight : float
        The exact penalty's weight eta of a correction law, NaN for laws without one; a weight
        that blows up says the plan has stopped converging.
    status : CycleStatus
        How the cycle ended; the closed loop counts the bad ones (``docs/robustness.md``).
    """

    step_accepted: bool = True
    penalty_weight: float = float("nan")
    status: CycleStatus = CycleStatus.OK


@dataclass
class Status:
    """Base of the laws' per-cycle status records: named fields, flattened for the histories.

    Parameters
    ----------
    time_s : dict
        Processor time of the cycle's phases (s), by name.
    """

    time_s: dict = field(default_factory=dict)

    def as_dict(self):
        return {f.name: getattr(self, f.name) for f in fields(self)}  # shallow: asdict deep-copies

    def scalars(self):
        """The record's numeric and text scalars, as the flight histories keep them."""
        return {k: v for k, v in vars(self).items() if np.isscalar(v)}  # vars: the fields, in order


@dataclass
class GuidanceResult:
    """The output of one guidance cycle.

    Attributes
    ----------
    command : Trajectory
        The command schedule's nodes, within the control bounds.
    status : Status
        What the cycle did (a law's own subclass of :class:`Status`).
    health : Health
    plan : Trajectory or None
        The law's current plan (the correction's updated reference), if it has one.
    schedule : callable or None
        u(E) where it is finer than interpolating ``command`` (the anchored correction).
    """

    command: Trajectory
    status: Status
    health: Health = Health()
    plan: Trajectory | None = None
    schedule: object = None

    def command_at(self, energy):
        """The command [alpha rad, throttle] at a normalised energy, within bounds."""
        if self.schedule is not None:
            return self.schedule(energy)
        return self.command.control_at_energy(energy)


@runtime_checkable
class GuidanceLaw(Protocol):
    """What the closed loop calls of a guidance law (:func:`ascentguide.fly`).

    A law of one's own implements both methods (``docs/own_law.md``); one that plans with no
    model, or only the one it was built with, inherits :class:`FixedModel`'s.

    Two attributes the loop also reads where a law has them (False where it does not):
    ``engine_fault``, True once the law has re-planned for a step in the thrust (the loop's end
    game is then tried earlier), and ``lands_itself``, True while the law flies a landing of its
    own to E_f (the loop's end game, energy recovery and terminal backstop then stand aside).
    """

    def step(self, navigation_state_si, time_s=None) -> GuidanceResult:
        """One cycle: the command from the navigation state ``[h m, v m/s, gamma rad, m kg]``."""

    def set_model_dispersion(self, dispersion, keep_anchor=False) -> None:
        """Plan with the model's dispersion ``p`` from the next cycle (an in-flight estimate, the air
        data's density); ``keep_anchor``: the estimate has not yet left the nominal model."""


class FixedModel:
    """The :meth:`GuidanceLaw.set_model_dispersion` of a law that plans with the model it was built with.

    The in-flight estimate and the air data still reach the loop's own predictions (the latency's,
    the navigation gate's); the law's plan does not take them.
    """

    def set_model_dispersion(self, dispersion, keep_anchor=False):
        """Ignored: this law's plan does not take another model."""


def within_bounds(u, lower, upper):
    """Controls clipped to their bounds; a NaN becomes the bounds' middle, so no law emits one.

    Parameters
    ----------
    u : ndarray, shape (n, 2)
        Controls ``[alpha rad, throttle]``.
    lower, upper : array_like, shape (2,)
        Their bounds (:attr:`AscentProblem.u_lower`, :attr:`AscentProblem.u_upper`).

    Returns
    -------
    ndarray, shape (n, 2)

    Examples
    --------
    >>> import numpy as np
    >>> from ascentguide import within_bounds
    >>> within_bounds(np.array([[0.3, np.nan]]), np.array([0.0, 0.0]), np.array([0.2, 1.0]))
    array([[0.2, 0.5]])
    """
    u = np.minimum(np.maximum(u, lower), upper)  # NaN passes through the clip
    if np.isnan(u).any():
        u = np.where(np.isnan(u), 0.5 * (lower + upper), u)
    return u


def bounded(schedule, lower, upper):
    """``schedule`` (u(E)) clamped to the bounds, as the plant flies it; a NaN becomes the bounds' middle.

    A command that is data (a :class:`~ascentguide.model.schedule.Schedule`,
    a :class:`Trajectory`'s controls, a :class:`GuidanceResult`'s command)
    comes back as a Schedule, which the plant flies in compiled code; any
    other callable as a function of scalar arithmetic (the plant calls it at
    every right-hand side).
    """
    if isinstance(schedule, GuidanceResult):
        schedule = schedule.schedule if schedule.schedule is not None else schedule.command
    if isinstance(schedule, Trajectory):
        return Schedule.of(schedule, lower=lower, upper=upper)
    same_bounds = isinstance(schedule, Schedule) and np.array_equal(schedule.lower, lower)
    if same_bounds and np.array_equal(schedule.upper, upper):
        return schedule
    lo0, lo1, hi0, hi1 = float(lower[0]), float(lower[1]), float(upper[0]), float(upper[1])

    def command(energy):
        a, t = schedule(energy)
        return np.array((clip_scalar(a, lo0, hi0), clip_scalar(t, lo1, hi1)))

    return command


def command_schedule(reference, control):
    """A command schedule: ``reference``'s grid with other controls.

    Parameters
    ----------
    reference : Trajectory
        The grid in energy (and the states, kept for the record).
    control : ndarray, shape (n, 2)
        The controls at the grid's points, within their bounds (:func:`within_bounds`).

    Returns
    -------
    Trajectory
        What a law returns as :attr:`GuidanceResult.command`; the plant flies u(E) from it.
    """
    return Trajectory(
        energy=reference.energy,
        state=reference.state,
        control=control,
        time_s=reference.time_s,
        mass_ref_kg=reference.mass_ref_kg,
        midpoints=reference.midpoints,
    )
