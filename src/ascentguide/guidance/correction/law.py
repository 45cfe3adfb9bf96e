"""The correction guidance's cycle (the paper's Sections 3 to 6.1).

Each call of :meth:`CorrectionGuidance.step` is one guidance cycle:

1. re-base the plan on the remaining interval [Ec_k, E_f], N segments;
2. linearise the optimality conditions of the smoothed problem about it;
3. solve the discretised linear TPBVP (eq. 54) once, a banded LU;
4. backtracking line search on the exact L1 penalty (eqs. 22 to 25);
5. return the command u(E), the updated plan and a :class:`StepStatus`.

Re-basing: the new nodes are uniform in E on [Ec_k, E_f]; the old plan is
sampled there by its own interpolant (quadratic through each segment's
node-midpoint-node values for states and controls, linear for the costate).
When the grid is unchanged (frozen navigation state) the sampling is the
identity.

Steps 2 to 4 are one CasADi function (:mod:`.compiled`), the cycle's one
definition: compiled C where a C compiler is found (``backend = "auto"``,
the default, or ``"c"``), CasADi's virtual machine otherwise (``"casadi"``).
Its linear solve is the banded LU with static pivots; a singular matrix
shows as a non-finite direction.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from ...model.dynamics import energy, normalised_from_si
from ...model.problem import U_SCALE, X_OFFSET, X_SCALE
from ...model.schedule import Schedule
from ...model.trajectory import Trajectory, interleave, time_along_energy
from ...offline.collocation import solve_energy_domain
from ...offline.landing import best_landing
from .. import codegen
from ..base import CycleStatus, GuidanceResult, Health, Status, command_schedule, within_bounds
from ..estimation import THRUST
from ..terminal import TerminalGuidance, TerminalOptions
from .anchor import Anchor
from .compiled import cycle
from .options import CorrectionOptions
from .smoothed import COST_SCALE, scaled_samples, smoothed_problem
from .tpbvp import plain_map

#: names of the compiled step's inputs, in order (see :meth:`CorrectionGuidance.step_inputs`)
STEP_INPUTS = ("Z", "Wp", "Lam", "z_c", "p", "s", "eta_prev", "tilt", "shift")


@dataclass
class StepStatus(Status):
    """What one correction cycle did, in the spirit of acados' statistics."""

    step_size: float = 0.0
    cost: float = 0.0
    violation: float = 0.0
    penalty_before: float = 0.0
    penalty_after: float = 0.0
    delta_p: float = 0.0
    eta: float = 0.0
    eq30_ratio: float = 0.0
    hu_norm: float = 0.0
    defect_norm: float = 0.0
    w_norm: float = 0.0
    initial_error_norm: float = 0.0
    fuel_kg: float = 0.0
    q_max_pa: float = 0.0
    system_size: int = 0
    bandwidth: tuple = (0, 0)
    condition_number: float = float("nan")
    backtracks: int = 0
    accepted: bool = False
    message: str = ""


def _message(finite, linearised, accepted, delta_p):
    """The cycle's message: a non-finite direction from a finite linearisation is a singular system."""
    if accepted:
        return "ok"
    if not finite:
        return "singular system" if linearised else "non-finite direction"
    return "no descent direction" if delta_p >= 0 else "line search failed"


#: the cycle status of each message of :func:`_message` (a rejected input: navigation_invalid)
STATUS_OF = {
    "ok": CycleStatus.OK,
    "non-finite direction": CycleStatus.NON_FINITE,
    "singular system": CycleStatus.SINGULAR_SYSTEM,
    "no descent direction": CycleStatus.STEP_REJECTED,
    "line search failed": CycleStatus.LINE_SEARCH_FAILED,
    "re-planned": CycleStatus.OK,
}
#: the least weighted miss found beyond which the target is out of reach: three requirement scales.
#: Far from the end the end game's change of a schedule (alpha linear in energy, a constant
#: throttle) is a narrow family: after thrust -15 % at 26 s its least miss was 1.4 while the law
#: landed; after a late loss it is 7 to 15 (docs/robustness.md)
OUT_OF_REACH_MISS = 3.0
#: how many cycles' Newton iterations of the end game the decision may take from each candidate
DECISION_CYCLES = 5
#: the largest q / q_max of a least-miss landing flown by the end game, which does not hold q
LEAST_MISS_Q_FRACTION = 0.9
#: IPOPT's tolerance of the least-miss NLP flown out of reach: its solution is the end game's start
LANDING_TOLERANCE = 1e-6
#: the thrust change from the plan's (a fraction of ``replan_thrust_change``) within which a model is
#: still the one before a thrust fault, the energy-rate test's reference. The estimate follows a loss
#: over seconds (stress envelope run 159 of seed 6202: 3 % in the first cycle, 5 % within 2 s, the
#: drag estimate rising with it); at half the change the reference had taken half the loss, and the
#: energy rate against it moved 8 % at most, under the test's 10 %: the law never re-planned
BEFORE_FAULT_FRACTION = 0.25
#: faults a test or a campaign may force on the next cycles (:meth:`CorrectionGuidance.inject`)
FAULTS = ("singular_system", "line_search_failed")


class CorrectionGuidance:
    """Optimal trajectory correction guidance for one problem.

    Parameters
    ----------
    problem : AscentProblem
        The guidance model: nominal vehicle, targets, constraints. Its
        ``dispersion`` is what the guidance believes, not the truth.
    reference : Trajectory
        The first reference, usually the off-line optimum with costates.
    options : CorrectionOptions, optional
    """

    def __init__(self, problem, reference, options=None):
        self.problem = problem
        self.options = options or CorrectionOptions()
        self.smoothed = smoothed_problem(problem, self.options)
        self.tpbvp = self.smoothed.tpbvp
        self.span = self.smoothed.span
        #: the dispersion p the guidance model uses (see :meth:`set_model_dispersion`)
        self.dispersion = np.asarray(problem.dispersion, float).copy()
        self.eta = 0.0
        self._plan = None  # (s grid, Z, W at all points, Lambda), scaled
        self._plan_trajectory = None  # (the _plan it was built from, its Trajectory)
        self._last = None  # previous cycle, for eq. (30)
        self._plan_time = None  # (the _plan, its time at every point) when the cycle gave it
        self.anchor = (
            Anchor(self.smoothed, reference, self.dispersion, self.options) if self.options.anchored else None
        )
        self._anchor_plan = None  # the anchor sampled on the current grid
        self._made_change = None  # (the plan, the anchor's, :meth:`_change` of them)
        self._offsets = self.tpbvp.no_offsets()  # (tilt, shift)
        self._forced = {}  # fault -> cycles left (fault injection)
        self._first_reference = reference  # a re-plan's initial guess
        #: the energy where the first reference leaves the q-limited arc for good (its last point
        #: above LEAST_MISS_Q_FRACTION of q_max; -inf where it has none): no least-miss landing before
        self._q_arc_end = _q_arc_end(problem, reference)
        self.replans = 0  # full re-plans made (see CorrectionOptions.replan_after_cycles)
        #: True once the law has re-planned for a step in the engine's thrust (:meth:`_thrust_fault`)
        self.engine_fault = False
        self._violated = 0  # cycles in a row whose plan violates more than replan_violation
        self._planned_thrust = float(self.dispersion[THRUST])  # the thrust the plan was made with
        self._moved = 0  # cycles in a row of a thrust fault (_thrust_fault)
        self._before_fault = self.dispersion.copy()  # the last model whose thrust was near the plan's
        self._failed_replans = 0  # re-plans in a row that found no optimum (they alternate guesses)
        #: where the target is out of reach: the least-miss landing (its command schedule, the end
        #: game that corrects it); None while the target is the law's
        self.landing = None
        self._set_plan_from(reference, self._grid(reference.energy[0]))
        #: the cycle's steps 2 to 4 as one function (:func:`.compiled.cycle`)
        self._cycle = cycle(self.smoothed, problem, self.options, self.options.backend)

    # -- the law's public interface -------------------------------------------
    @property
    def lands_itself(self):
        """True while the law flies its own least-miss landing (the target out of reach, :attr:`landing`)."""
        return self.landing is not None

    def set_model_dispersion(self, dispersion, keep_anchor=False):
        """Plan with another model ``p`` from the next cycle on (an in-flight estimate).

        With ``release_anchor``, a model other than the anchor's drops the
        anchor for the rest of the flight, unless ``keep_anchor`` (an estimate
        that has not yet departed from the anchor's model): the off-line
        optimum is the optimum of its own model only, and the plan, which is
        the anchor plus its change, goes on as the N-node problem's own.
        """
        self.dispersion = np.asarray(dispersion, float).copy()
        anchor = self.anchor
        if anchor is not None and self.options.release_anchor and not keep_anchor:
            if not np.array_equal(self.dispersion, anchor.dispersion):
                self.release_anchor()

    def release_anchor(self):
        """Go on unanchored: the plan stays, the offsets go, the command is the plan's own."""
        self.anchor, self._anchor_plan = None, None
        self._offsets = self.tpbvp.no_offsets()

    def inject(self, fault, cycles=1):
        """Force ``fault`` (one of :data:`FAULTS`) on the next ``cycles`` cycles: fault injection."""
        if fault not in FAULTS:
            raise ValueError(f"fault must be one of {', '.join(FAULTS)}, got {fault!r}")
        self._forced[fault] = cycles

    def _forcing(self, fault):
        left = self._forced.get(fault, 0)
        if left:
            self._forced[fault] = left - 1
        return left > 0

    def snapshot(self):
        """The law's state between cycles; :meth:`restore` returns to it (replays, forensics)."""
        anchored = self.anchor is not None
        counts = (self.replans, self._violated, self._planned_thrust, self._moved, self._before_fault.copy())
        counts += (self._landing_state(), self.engine_fault, self._failed_replans)
        p = self.dispersion.copy()
        return self._plan, self._plan_trajectory, self._last, self.eta, p, anchored, counts

    def restore(self, snapshot):
        """Return to a state taken by :meth:`snapshot` (of this law or of one built alike)."""
        self._plan, self._plan_trajectory, self._last, self.eta, p, anchored, counts = snapshot
        self.replans, self._violated, self._planned_thrust, self._moved, before, *rest = counts
        landing, self.engine_fault, self._failed_replans = rest
        self._before_fault = before.copy()
        self._restore_landing(landing)
        if not anchored:
            self.release_anchor()
        self.set_model_dispersion(p)
        if self.anchor is not None:
            self._anchor_plan, *self._offsets = self.anchor.on_grid(self._plan[0], self.dispersion)

    @property
    def scaled_plan(self):
        """The plan as the step sees it: ``(s, Z, Wp, Lambda)``, scaled (read it, do not change it)."""
        return self._plan

    def plan(self):
        """The current plan as a :class:`Trajectory` (normalised units)."""
        if self._plan_trajectory is not None and self._plan_trajectory[0] is self._plan:
            return self._plan_trajectory[1]  # built at the end of the last step, reused to re-base
        s, Z, Wp, Lam = self._plan
        if self.options.scheme == "simpson":
            Zm = 0.5 * (Z[:, :-1] + Z[:, 1:])  # eq. (53)'s midpoint rule, no model call needed
        else:
            _, Zm = (np.asarray(v) for v in self.tpbvp.defects(Z, Wp, self.dispersion, s))
        time_s = self._plan_time[1] if self._plan_time and self._plan_time[0] is self._plan else None
        traj = self._trajectory(s, Z, Zm, Wp, Lam, time_s)
        self._plan_trajectory = (self._plan, traj)
        return traj

    def step_function(self, vectorised=None):
        """The whole correction step as one CasADi function, inputs :data:`STEP_INPUTS`.

        ``vectorised``: its pointwise functions as the vectorised C kernels of
        :func:`~ascentguide.guidance.codegen.lanes_map` (equal to CasADi's
        map to rounding: glibc's vector libm where the CPU has AVX2); by
        default wherever a C compiler is found.
        """
        if vectorised is None:
            vectorised = codegen.compiler() is not None
        return self.tpbvp.step_function(self.options, mapper=codegen.lanes_map if vectorised else plain_map)

    def step_inputs(self, navigation_state_si):
        """The step function's inputs at a navigation state (the plan re-based there), by name."""
        z_c, energy_c = self.scaled_state(navigation_state_si)
        self.rebase(energy_c)
        s, Z, Wp, Lam = self._plan
        values = (Z, Wp, Lam, z_c, self.dispersion, s, self.eta, *self._offsets)
        return dict(zip(STEP_INPUTS, values))

    def scaled_state(self, navigation_state_si):
        """The scaled state ``z_c`` and normalised energy of an SI navigation state."""
        x_c = np.asarray(normalised_from_si(self.problem.vehicle, np.asarray(navigation_state_si, float)))
        return (x_c - X_OFFSET) / X_SCALE, float(energy(x_c))

    def rebase(self, energy_c):
        """Re-sample the plan on the nodes of [energy_c, E_f] (identity if unchanged)."""
        s = self._grid(energy_c)
        if not np.array_equal(s, self._plan[0]):
            self._set_plan_from(self.plan(), s)

    # -- one guidance cycle ----------------------------------------------------
    def step(self, navigation_state_si, time_s=None):
        """One guidance cycle from the navigation state ``[h m, v m/s, gamma rad, m kg]``.

        ``time_s`` is not used: the guidance is indexed by energy.
        """
        times = {}
        t0 = time.perf_counter()
        x_si = np.asarray(navigation_state_si, float)
        if x_si.shape != (4,) or not np.all(np.isfinite(x_si)):
            return self._hold("rejected: navigation state not four finite numbers", times)
        z_c, energy_c = self.scaled_state(x_si)
        if not energy_c < self.problem.ef - 1e-9 * abs(self.problem.ef):
            return self._hold("rejected: at or past the final energy", times)
        if self.landing is not None:
            return self._least_miss(x_si, times)
        self.rebase(energy_c)
        times["rebase"] = time.perf_counter() - t0
        record, q = self._correct(z_c, times)
        plan = self.plan()
        status = self._status(times, z_c, energy_c, plan, q, **record)
        self._last = (z_c, plan, energy_c)  # eq. (30) compares the next cycle with this one
        if self._replan_due(status.violation, x_si):
            replanned = self._replan(x_si, energy_c)
            if replanned == "out of reach":
                return self._least_miss(x_si, times, late=True)
            if replanned:
                plan, self._last = self.plan(), None
                status = replace(status, message="re-planned", accepted=True, fuel_kg=plan.fuel_kg)
        return self._result(plan, status)

    def _replan_due(self, violation, x_si):
        """Count the cycles in a row whose plan violates more than ``replan_violation`` and those of a
        thrust fault (:meth:`_thrust_fault`); True when a re-plan is due (``replan_after_cycles`` of
        the first, or ``replan_settle_cycles`` of the second, and re-plans left)."""
        o = self.options
        self._violated = self._violated + 1 if violation > o.replan_violation else 0
        self._moved = self._moved + 1 if self._thrust_fault(x_si) else 0
        stopped = 0 < o.replan_after_cycles <= self._violated
        faulted = self._moved > o.replan_settle_cycles
        return (stopped or faulted) and self.replans < o.max_replans

    def _thrust_fault(self, x_si):
        """True where the model's thrust has moved beyond ``replan_thrust_change`` from the plan's and
        the model's energy rate here, under the command the plan flies now (within its bounds), has
        moved beyond ``replan_energy_rate_change`` from the last model whose thrust was within
        :data:`BEFORE_FAULT_FRACTION` of that change: a step in the net force. The thrust alone is
        not enough: where thrust and drag act alike, the estimate may trade one for the other by
        10 % and more (measured: air data on a perfect navigation) while the net force, and so the
        energy rate, stays within 5 %."""
        o = self.options
        change = abs(float(self.dispersion[THRUST]) / self._planned_thrust - 1.0)
        if change <= BEFORE_FAULT_FRACTION * o.replan_thrust_change:
            self._before_fault = self.dispersion.copy()
        if not 0 < o.replan_thrust_change < change:
            return False
        pr = self.problem
        x = normalised_from_si(pr.vehicle, x_si)
        # the plan's own control may lie beyond a bound (the smoothing's penalty allows it: alpha
        # -2 rad after a thrust loss); the command flown is the bounded one
        u = within_bounds(U_SCALE * self._plan[2][:, :1].T, pr.u_lower, pr.u_upper)[0]
        outputs = pr.dynamics.outputs_fast.outputs
        now, before = (float(outputs(x, u, p)[2][0, 0]) for p in (self.dispersion, self._before_fault))
        return abs(now / before - 1.0) > o.replan_energy_rate_change

    def _replan(self, x_si, energy_c):
        """Re-plan from the navigated state ``x_si``: eq. (11) solved on the N nodes with the model the
        law plans with, warm from the plan after a thrust fault, from the first reference after a
        violation; after a re-plan that found no optimum, the next one (the plan and its thrust
        kept, so the test that called it fires again) starts from the other, and they alternate.
        One solve a cycle: within the cycle's time.

        Returns "re-planned" where IPOPT converged (the plan is then its optimum, with its
        costates, unanchored); after a thrust fault past the q-limited arc (the plan's q below
        :data:`LEAST_MISS_Q_FRACTION` of q_max), "out of reach" where it did not and the target
        is out of reach (:meth:`_out_of_reach`; after the last re-plan, wherever a landing is
        found); None where the plan stays. Stress envelope run
        136 of seed 6202 lost 14 % of its thrust at 31 s: declared out of reach at 33 s (a
        predicted least miss of 116 scales from the end game's family), it stalled; the law
        alone lands it.
        """
        o = self.options
        faulted = self._moved > o.replan_settle_cycles
        self.engine_fault = self.engine_fault or faulted
        self.replans, self._violated, self._moved = self.replans + 1, 0, 0
        planned = self._planned_thrust, self._before_fault
        self._planned_thrust, self._before_fault = float(self.dispersion[THRUST]), self.dispersion.copy()
        here = self.problem.starting_at(x_si[0], x_si[1], np.degrees(x_si[2]), x_si[3], self.dispersion)
        # after a thrust fault the plan is sound and its model has moved: start from it; a plan
        # whose violation has stayed high has left its solution: start from the first reference
        # (from the knocked-off plan of tests/test_guidance.py IPOPT ends 0.34 kg above the optimum)
        guesses = (self.plan(), self._first_reference) if faulted else (self._first_reference, self.plan())
        guess = guesses[self._failed_replans % 2]
        solution = solve_energy_domain(
            here, o.nodes, guess=guess, max_iterations=o.replan_iterations, fallback=False
        )
        if solution.success:
            self._failed_replans = 0
            self.release_anchor()  # the plan is no longer the off-line optimum plus a change
            s = self._grid(energy_c)
            self._plan, self.eta = (s, *scaled_samples(solution.trajectory, s, self.span)), 0.0
            return "re-planned"
        # before or on the q-limited arc (the plan's q still peaks near q_max) the end game's family
        # is too narrow to tell a target out of reach, and it does not hold q: the law goes on
        late = energy_c > self._q_arc_end and self._q_peak(self.plan()) <= LEAST_MISS_Q_FRACTION
        # with no re-plan left, the best landing found flies, however near the target: the plan no
        # re-plan could replace has not converged since the fault (stress seed 6211's run 100: kept
        # after three failed re-plans at 67 to 69 s, it ended -6.9 km; its landing: -17.9 m)
        beyond = OUT_OF_REACH_MISS if self.replans < o.max_replans else -np.inf
        if faulted and late and self._out_of_reach(here, x_si, beyond):
            return "out of reach"
        # the plan stays, and so does the thrust it was made with: the fault test fires again, and
        # the next re-plan (while re-plans are left) starts from the other guess
        self._failed_replans += 1
        self._planned_thrust, self._before_fault = planned
        return None

    # -- out of reach: the least-miss landing ------------------------------------
    def _out_of_reach(self, here, x_si, beyond=OUT_OF_REACH_MISS):
        """True where the least weighted miss found from ``x_si`` is beyond ``beyond`` (by default
        :data:`OUT_OF_REACH_MISS`); :attr:`landing` is then the schedule that reaches it, and its
        end game.

        The candidates: the least-miss NLP's solution from ``here`` (:func:`best_landing`, on
        twice the N nodes, capped like the re-plan; its last iterate where it did not converge)
        and the plan; each corrected by the end game's Newton iterations under the model, its
        miss predicted to E_f; the smaller miss is kept. The end game does not hold q: a candidate
        whose own q peak is above :data:`LEAST_MISS_Q_FRACTION` of q_max (a loss before or on
        the q-limited arc) is not flown, and with none the law goes on as before (thrust -15 %
        at 26 s in the stress envelope: out of reach declared from a failed re-plan, the least
        miss flown at 19 km to 176 kPa and -13.6 km; the law alone passed).
        """
        o, pr = self.options, self.problem
        landing = best_landing(
            here, 2 * o.nodes, self.plan(), max_iterations=o.replan_iterations, tolerance=LANDING_TOLERANCE
        )
        reference = self._first_reference.time_s
        horizon_s = 60.0 * np.ceil((reference[-1] - reference[0]) / 60.0)  # the whole ascent, in minutes
        end_game = TerminalGuidance(pr, TerminalOptions(horizon_s=horizon_s))
        end_game.set_model_dispersion(self.dispersion)
        best = (np.inf, None)
        for trajectory in (landing.trajectory, self.plan()):
            if self._q_peak(trajectory) > LEAST_MISS_Q_FRACTION:
                continue
            command = command_schedule(trajectory, within_bounds(trajectory.control, pr.u_lower, pr.u_upper))
            end_game.reset()
            base = Schedule.of(command, lower=pr.u_lower, upper=pr.u_upper)
            miss = np.inf
            for _ in range(DECISION_CYCLES):  # a cycle's Newton iterations, again while they help
                end_game.command(x_si, base)
                last, miss = miss, float(np.hypot(*end_game.residual))
                if not miss < last - 1e-3:
                    break
            if miss < best[0]:  # a NaN or an unreachable E_f (inf) is never kept
                best = (miss, (trajectory, command, end_game.state()))
        if best[1] is None or not best[0] > beyond:  # no finite candidate, or one near enough
            return False
        trajectory, command, state = best[1]
        end_game.set_state(state)
        self.landing = (trajectory, command, end_game)
        return True

    def _q_peak(self, trajectory):
        """The largest q / q_max on ``trajectory``'s points under the model the law plans with."""
        return float(np.max(_q_ratios(self.problem, trajectory, self.dispersion)))

    def _landing_state(self):
        return None if self.landing is None else (self.landing, self.landing[2].state())

    def _restore_landing(self, state):
        self.landing = None if state is None else state[0]
        if state is not None:
            self.landing[2].set_state(state[1])

    def _least_miss(self, x_si, times, late=False):
        """One cycle out of reach: the landing's schedule changed to the least weighted miss at E_f
        from ``x_si``, by the end game's predictor under the model the law plans with.

        ``late``: the cycle that decided (a re-plan, the least-miss NLP and up to ten end-game
        predictions: 0.56 and 0.82 s of processor time here, against the 0.3 s cycle) says it is
        an overrun, so its command is not flown and the next cycle flies the landing. Declared,
        not timed, so that the flight is the same on every machine (a re-plan alone, 0.15 to
        0.21 s, is on time)."""
        t0 = time.perf_counter()
        trajectory, command, end_game = self.landing
        end_game.set_model_dispersion(self.dispersion)
        schedule = end_game.command(x_si, end_game.base)  # it goes on from the changes it chose
        times["least_miss"] = time.perf_counter() - t0
        miss = end_game.residual * np.asarray(end_game.options.scale)
        message = f"out of reach: predicted miss {miss[0]:.1f} m, {np.degrees(miss[1]):.3f} deg"
        status = StepStatus(
            message=message, accepted=True, eta=self.eta, fuel_kg=trajectory.fuel_kg, time_s=dict(times)
        )
        cycle = CycleStatus.OVERRUN if late else CycleStatus.OK
        health = Health(step_accepted=True, penalty_weight=self.eta, status=cycle)
        return GuidanceResult(
            command=command, status=status, health=health, plan=trajectory, schedule=schedule
        )

    def _result(self, plan, status):
        pr = self.problem
        command = command_schedule(plan, within_bounds(plan.control, pr.u_lower, pr.u_upper))
        schedule = None
        if self.anchor is not None:
            schedule = Schedule.of(self.anchor.trajectory, self._change(), lower=pr.u_lower, upper=pr.u_upper)
        cycle = STATUS_OF.get(status.message, CycleStatus.NAVIGATION_INVALID)
        health = Health(step_accepted=status.accepted, penalty_weight=status.eta, status=cycle)
        return GuidanceResult(command=command, status=status, health=health, plan=plan, schedule=schedule)

    def _hold(self, message, times):
        """Keep the plan and its command: the input cannot be corrected from."""
        plan = self.plan()
        record = {"eta": self.eta, "accepted": False, "message": message}
        return self._result(
            plan, self._status(times, self._plan[1][:, 0], plan.energy[0], plan, None, **record)
        )

    def _correct(self, z_c, times):
        """Linearise, solve and line-search in one call of the cycle function; update the plan.

        Returns the cycle's record and q / q_max - 1 at the nodes of the plan.
        """
        s, Z, Wp, Lam = self._plan
        fault = [float(self._forcing(name)) for name in FAULTS]
        cond = self._condition_number(z_c) if self.options.condition_number else np.nan
        t0 = time.perf_counter()
        Z, Wp, Lam, stats, q, time_s = self._cycle.outputs(
            Z, Wp, Lam, z_c, self.dispersion, s, self.eta, *self._offsets, fault
        )
        times["cycle"] = time.perf_counter() - t0
        self._plan = (s, Z, Wp, Lam)
        self._plan_time = (self._plan, time_s.ravel())
        return dict(self._record(stats), condition_number=cond), q.ravel()

    def _condition_number(self, z_c):
        """The 1-norm condition number of this cycle's matrix A (eq. 54), a diagnostic (about 1 ms)."""
        s, Z, Wp, Lam = self._plan
        tilt, shift = self._offsets
        blocks, _ = self.tpbvp.linearise(Z, Wp, Lam, self.dispersion, s, tilt)
        A, _ = self.tpbvp.assemble(blocks, Z, z_c, s, shift)
        return float(np.linalg.cond(np.asarray(ca.densify(A)), 1))

    def _record(self, stats):
        """A compiled step's ``stats`` as the record of :meth:`_correct`; sets the penalty weight."""
        step, eta, penalty, trial, delta_p, cost, violation, defect, w_err, init, hu, finite = np.asarray(
            stats
        ).ravel()
        self.eta = float(eta)
        accepted = step > 0
        backtracks = int(round(np.log(step) / np.log(self.options.backtrack))) if accepted else 0
        return dict(
            step_size=float(step),
            cost=float(cost),
            violation=float(violation),
            penalty_before=float(penalty),
            penalty_after=float(trial),
            delta_p=float(delta_p),
            eta=float(eta),
            defect_norm=float(defect),
            w_norm=float(w_err),
            initial_error_norm=float(init),
            hu_norm=float(hu),
            backtracks=backtracks,
            accepted=bool(accepted),
            message=_message(bool(finite), np.isfinite(hu), accepted, delta_p),
        )

    def _status(self, times, z_c, energy_c, plan, q=None, **record):
        """The step's record; ``record`` holds what the correction measured, ``q`` q/q_max - 1 if known."""
        o, tp = self.options, self.tpbvp
        # Eq. (30): the state's departure from the previous plan over one cycle.
        step, delta_p, eta = (record.get(k, 0.0) for k in ("step_size", "delta_p", "eta"))
        ratio = 0.0
        if self._last is not None and step > 0 and delta_p < 0:
            z_prev, plan_prev, e_prev = self._last
            drift = plan_prev.state_at(np.array([energy_c, e_prev]))
            moved = (drift[0] - drift[1]) / X_SCALE
            ratio = (
                eta * float(np.sum(np.abs(z_c - z_prev - moved))) / (-delta_p * step * o.convergence_margin)
            )
        q_all = np.asarray(self.smoothed.q_nodes(self._plan[1], self.dispersion)).ravel() if q is None else q
        times["total"] = sum(times.values())
        return StepStatus(
            **record,
            eq30_ratio=ratio,
            fuel_kg=plan.fuel_kg,
            q_max_pa=float((1 + q_all.max()) * self.problem.q_max_pa),
            system_size=tp.n_unknowns,
            bandwidth=(tp.lower, tp.upper),
            time_s=dict(times),
        )

    # -- the plan on its grid ------------------------------------------------------
    def _grid(self, energy_c):
        return np.linspace(energy_c, self.problem.ef, self.options.nodes + 1) / self.span

    def _set_plan_from(self, trajectory, s):
        """The plan: ``trajectory`` sampled on the nodes ``s`` (the anchor's plus the plan's change)."""
        if self.anchor is None:
            self._plan = (s, *scaled_samples(trajectory, s, self.span))
            return
        anchor, tilt, shift = self.anchor.on_grid(s, self.dispersion)
        plan = anchor
        if self._plan is not None:  # carry the plan's change of the anchor to the new grid
            change = scaled_samples(self._change(), s, self.span)
            plan = tuple(a + d for a, d in zip(anchor, change))
        self._offsets = (tilt, shift)
        self._anchor_plan = anchor
        self._plan = (s, *plan)

    def _change(self):
        """The plan minus the anchor on the current grid, as a trajectory ``scaled_samples`` reads;
        made once a plan (a step's schedule and the next cycle's re-basing read the same)."""
        made = self._made_change
        if made is not None and made[0] is self._plan and made[1] is self._anchor_plan:
            return made[2]
        s, *plan = self._plan
        dZ, dW, dL = (p - a for p, a in zip(plan, self._anchor_plan))
        change = self._trajectory(s, dZ, 0.5 * (dZ[:, :-1] + dZ[:, 1:]), dW, dL, np.zeros(2 * len(s) - 1))
        self._made_change = (self._plan, self._anchor_plan, change)
        return change

    def _trajectory(self, s, Z, Zm, Wp, Lam, time_s=None):
        """Scaled node and midpoint arrays on the nodes ``s`` as a :class:`Trajectory`.

        The costate's midpoints are the nodes' average; ``time_s`` defaults to
        the time along the energy grid under the guidance model.
        """
        e_all = np.linspace(s[0], s[-1], 2 * len(s) - 1) * self.span
        state = (X_OFFSET[:, None] + X_SCALE[:, None] * interleave(Z, Zm)).T
        control = (U_SCALE[:, None] * Wp).T
        lam_all = interleave(Lam, 0.5 * (Lam[:, :-1] + Lam[:, 1:]))
        if time_s is None:
            time_s = time_along_energy(self.problem, e_all, state, control, self.dispersion)
        return Trajectory(
            energy=e_all,
            state=state,
            control=control,
            time_s=time_s,
            mass_ref_kg=self.problem.vehicle.initial_mass_kg,
            costate=(lam_all * COST_SCALE / X_SCALE[:, None]).T,
            midpoints=True,
        )


def _q_ratios(problem, trajectory, dispersion):
    """q / q_max at each of ``trajectory``'s points under ``dispersion``."""
    x = np.asarray(trajectory.state, float).T
    return 1.0 + np.asarray(problem.c.map(x.shape[1])(x, dispersion)).ravel()


def _q_arc_end(problem, reference):
    """The energy of ``reference``'s last point above :data:`LEAST_MISS_Q_FRACTION` of q_max under
    the problem's model; -inf where none is. A plan that has not converged may keep q low early on
    (shear -2 %/km with air data: a failed re-plan at 16.5 s judged past the arc by its plan's q,
    the least miss flown to 160 kPa), so the law's own reference says where the arc ends."""
    above = np.flatnonzero(_q_ratios(problem, reference, problem.dispersion) > LEAST_MISS_Q_FRACTION)
    return float(np.asarray(reference.energy)[above[-1]]) if above.size else -np.inf
