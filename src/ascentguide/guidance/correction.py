"""The paper's optimal trajectory correction guidance (Sections 3 to 6.1).

Each call of :meth:`CorrectionGuidance.step` is one guidance cycle:

1. re-base the reference on the remaining interval [Ec_k, E_f], N segments;
2. linearise the optimality conditions of the smoothed problem about it;
3. solve the discretised linear TPBVP (eq. 54) once, a banded LU;
4. backtracking line search on the exact L1 penalty (eqs. 22 to 25);
5. return the command u(E), the updated reference and a :class:`StepStatus`.

The smoothed problem (Section 5) adds to the fuel integrand:

* softplus penalties ``mu_u f_p(C, a)`` of the control bounds (eq. 45), in
  scaled controls (alpha / 0.1 rad, throttle);
* the sigmoid-weighted penalty ``mu_q C s(a C)`` of ``C = q / q_max - 1``
  (eqs. 49 to 50, on C itself: see :func:`.smoothing.sigmoid_weighted`).

Everything is in the problem's scaled state ``z`` and against
``s = E / (E_f - E_0)`` of the nominal problem, so all unknowns are O(1).

Re-basing: the new nodes are uniform in E on [Ec_k, E_f]; the old
reference is sampled there by its own interpolant (quadratic through each
segment's node-midpoint-node values for states and controls, linear for the
costate). When the grid is unchanged (frozen navigation state) the sampling
is the identity.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import casadi as ca
import numpy as np

from ..dynamics import energy, normalised_from_si
from ..problem import U_SCALE, X_OFFSET, X_SCALE
from ..trajectory import Trajectory, interleave, mapped, time_along_energy
from .smoothing import sigmoid, sigmoid_weighted, softplus, softplus_curvature_deficit
from .tpbvp import LinearTPBVP

COST_SCALE = X_SCALE[3]  # cost unit: the fuel scale, in mu


@dataclass
class GuidanceOptions:
    """Options of the correction guidance.

    Attributes
    ----------
    nodes : int
        N, Simpson segments on the remaining interval (paper: 10).
    scheme : {"simpson", "hermite-simpson"}
        Midpoint rule of eq. (53): the paper's linear average, or cubic.
    sharpness : float
        a of eqs. (43) to (50), in scaled constraint units, for alpha and q.
    throttle_sharpness : float
        a of the throttle bounds. The throttle rides its upper bound; the
        softplus holds it about ln(mu/nu)/a inside, which costs fuel, and as
        it enters H almost linearly it takes a sharper a than alpha does.
    throttle_bounds : {"active-set", "smooth"}
        "smooth": the paper's softplus alone. "active-set" (beyond the
        paper): a throttle within ``active_set_band`` of a bound is pinned,
        on the bound while its multiplier holds it there (then alpha alone
        is solved at that point), else at the band's edge (see ``_pin``).
        With the softplus alone the plan sits ln(mu/nu)/a inside the bound
        (0.9975 at a = 3000), which costs fuel, and sharpening a stalls the
        line search near the end.
    active_set_band : float
        Width of that band, in throttle units; wider than the softplus
        offset ln(mu/nu)/a, so that a free point near the bound enters it.
    active_set_release : float
        How far the bound's multiplier must pull inward (scaled H per unit
        scaled throttle; along these flights it is -0.1 to -1 on the bound)
        before a throttle leaves its bound. 0.03 released too early in the
        cl +10 % case (0.20 deg), 0.1 and 0.3 gave the same flights.
    alpha_bound_offset_deg : float
        Centre the softplus of alpha's lower bound this far below the bound
        (beyond the paper; 0, the paper's, by default). The softplus holds
        the plan ln(mu/nu)/a inside a bound; the nominal optimum rides
        alpha = 0 for about a third of the flight, where the plan then holds
        0.15 to 0.17 deg, and a nominal flight burns 0.11 % more than the
        optimum (tracking: 0.01 %). 0.17 deg puts the plan on the bound
        (commands are clipped to it) and nearly halves that loss, but the
        plan may then sit below the bound it is flown at: on 30 random
        dispersions it missed the paper's tolerances once (878 m) and failed
        105 line searches against 16 (``benchmarks/alpha_bound_study.py``).
    held_bound_curvature : bool
        Beyond the paper. The softplus's curvature a s (1 - s) peaks at a/4 on
        its bound and vanishes outside it, where its gradient saturates at mu:
        a control that a step or the re-basing leaves outside a bound gets a
        Newton step as long as mu over the model's own curvature, and the
        line search fails cycle after cycle (a N = 20 flight with cl +7.5 %
        was lost that way). True holds the peak curvature outside the bounds
        in H_ww; like ``huu_floor`` it changes the direction, not the fixed
        point. On 30 random dispersions it cut the failed line searches from
        74 to 16 and saved 0.6 kg (median); on 20 others from 76 to 0.
    control_weight, q_weight : float
        Penalty weights mu of the control bounds and of the q limit.
    armijo, backtrack, convergence_margin : float
        eps1, eps2 and eps3 (< eps1) of eqs. (24) and (30).
    max_backtracks : int
        Largest m in l = eps2^m.
    huu_floor : float
        Smallest eigenvalue kept in H_uu (see :class:`LinearTPBVP`).
    condition_number : bool
        Compute the 1-norm condition number of A each step (costs ~1 ms).
    anchored : bool
        Beyond the paper. Solve each cycle for the change of the off-line
        optimum rather than for the coarse smoothed problem's own optimum:
        the first reference, sampled on each cycle's mesh, is made an exact
        solution by a tilt of the running cost and a shift of the defects
        (:meth:`LinearTPBVP.offsets`), the plan is carried from cycle to
        cycle as its difference from that reference, and the command is the
        reference's own u(E) plus the plan's difference. Without a
        dispersion the guidance then flies the off-line optimum; the N = 10
        mesh and the softplus decide only the correction.
    """

    nodes: int = 10
    scheme: str = "simpson"
    sharpness: float = 300.0
    throttle_sharpness: float = 3000.0
    throttle_bounds: str = "active-set"
    active_set_band: float = 5e-3
    active_set_release: float = 0.1
    alpha_bound_offset_deg: float = 0.0
    held_bound_curvature: bool = True
    control_weight: float = 1000.0
    q_weight: float = 10.0
    armijo: float = 0.1
    backtrack: float = 0.5
    convergence_margin: float = 0.05
    max_backtracks: int = 12
    huu_floor: float = 1.0
    condition_number: bool = True
    anchored: bool = False


@dataclass
class StepStatus:
    """What one guidance cycle did, in the spirit of acados' statistics."""

    step_size: float
    cost: float
    violation: float
    penalty_before: float
    penalty_after: float
    delta_p: float
    eta: float
    eq30_ratio: float
    hu_norm: float
    defect_norm: float
    w_norm: float
    initial_error_norm: float
    fuel_kg: float
    q_max_pa: float
    system_size: int
    bandwidth: tuple
    condition_number: float
    backtracks: int
    accepted: bool
    message: str
    time_s: dict = field(default_factory=dict)

    def as_dict(self):
        return asdict(self)


@dataclass
class GuidanceResult:
    """The output of one cycle: command schedule, reference and status."""

    command: Trajectory
    reference: Trajectory
    status: StepStatus
    schedule: object = None  # u(E), when it is finer than the command's points

    def command_at(self, energy):
        """The command [alpha rad, throttle] at a normalised energy, within bounds."""
        if self.schedule is not None:
            return self.schedule(energy)
        return self.command.control_at_energy(energy)


def within_bounds(u, lower, upper):
    """Controls clipped to their bounds; guidance never emits NaN: it becomes the bounds' middle."""
    u = np.minimum(np.maximum(u, lower), upper)  # NaN passes through the clip
    if np.isnan(u).any():
        u = np.where(np.isnan(u), 0.5 * (lower + upper), u)
    return u


class CorrectedSchedule:
    """u(E) = the anchor's control plus the plan's change of it, within bounds."""

    def __init__(self, anchor, change, lower, upper):
        self.anchor, self.change, self.lower, self.upper = anchor, change, lower, upper

    def __call__(self, energy):
        u = self.anchor.control_at_energy(energy) + self.change.control_at_energy(energy)
        return within_bounds(u, self.lower, self.upper)


def _message(accepted, finite, delta_p):
    if accepted:
        return "ok"
    if not finite:
        return "non-finite direction"
    return "no descent direction" if delta_p >= 0 else "line search failed"


class CorrectionGuidance:
    """Optimal trajectory correction guidance for one problem.

    Parameters
    ----------
    problem : AscentProblem
        The guidance model: nominal vehicle, targets, constraints. Its
        ``dispersion`` is what the guidance believes, not the truth.
    reference : Trajectory
        The first reference, usually the off-line optimum with costates.
    options : GuidanceOptions, optional
    """

    def __init__(self, problem, reference, options=None):
        self.problem = problem
        self.options = options or GuidanceOptions()
        self.span = problem.ef - problem.e0  # E per unit s
        #: the dispersion p the guidance model uses; an estimator may update it
        self.dispersion = np.asarray(problem.dispersion, float)
        self._build()
        self._ref = None  # (s grid, Z, W at all points, Lambda), scaled
        self._reference = None  # (the _ref it was built from, its Trajectory)
        self._last = None  # previous cycle, for eq. (30)
        self._compiled = None  # the core step as one compiled function, if attached
        self.eta = 0.0
        #: the off-line optimum the plan is a change of (``anchored``), and its dispersion
        self._anchor = reference if self.options.anchored else None
        self._anchor_p = self.dispersion.copy()
        self._anchor_ref = None  # the anchor sampled on the current grid
        self._anchor_offsets = self._build_anchor_offsets() if self._anchor is not None else None
        self._offsets = self.tpbvp.no_offsets()  # (tilt, shift)
        self._set_reference_from(reference, reference.energy[0])

    # -- the smoothed problem in scaled variables --------------------------
    def _build(self):
        pr, o = self.problem, self.options
        z, w, p = ca.SX.sym("z", 4), ca.SX.sym("w", 2), ca.SX.sym("p", 4)
        x, u = X_OFFSET + X_SCALE * z, U_SCALE * w
        F = ca.Function("F", [z, w, p], [self.span * pr.f(x, u, p) / X_SCALE])
        fuel = self.span * pr.g(x, u, p) / COST_SCALE
        w_lo, w_hi = pr.u_lower / U_SCALE, pr.u_upper / U_SCALE
        a = o.sharpness
        sharp = (a, o.throttle_sharpness)
        # the softplus of alpha's lower bound centred alpha_bound_offset_deg below it
        lo_smooth = w_lo - np.array([np.radians(o.alpha_bound_offset_deg) / U_SCALE[0], 0.0])
        self._alpha_softplus_centre = float(lo_smooth[0])  # the anchor's lift is measured from it
        # each bound as (y, a), penalised by softplus(y, a): y > 0 is outside
        outside = [[(w[j] - w_hi[j], sharp[j]), (lo_smooth[j] - w[j], sharp[j])] for j in range(2)]
        bounds = sum(softplus(y, aj) for pair in outside for y, aj in pair)
        c_q = pr.c(x, p)
        smooth = fuel + o.control_weight * bounds + o.q_weight * sigmoid_weighted(c_q, a)
        G = ca.Function("G", [z, w, p], [smooth])
        self.q_ratio = ca.Function("cq", [z, p], [c_q])
        self._q_nodes = self.q_ratio.map(o.nodes + 1)
        Wf = ca.Function("W", [z], [pr.w(X_OFFSET + X_SCALE * z)])
        pin = None
        if o.throttle_bounds == "active-set":
            pin = self._pin(w, o.control_weight * ca.gradient(bounds, w), w_lo, w_hi, controls=(1,))
        elif o.throttle_bounds != "smooth":
            raise ValueError(f"throttle_bounds must be 'active-set' or 'smooth', got {o.throttle_bounds!r}")
        curvature = None
        if o.held_bound_curvature:
            held = [sum(softplus_curvature_deficit(y, aj) for y, aj in pair) for pair in outside]
            curvature = ca.Function("held", [w], [o.control_weight * ca.diag(ca.vertcat(*held))])
        self.tpbvp = LinearTPBVP(F, G, Wf, o.nodes, o.scheme, o.huu_floor, pin, curvature)

    def _pin(self, w, bound_gradient, lo, hi, controls):
        """The active set of the bounds of ``controls`` at one point, ``(w, H_w) -> (mask, dw)``.

        Every point within the band of a bound is pinned: on the bound while
        the bound's multiplier (dH/dw without the softplus) holds it there,
        else, once the multiplier pulls it inside by more than
        ``active_set_release``, at the band's inner edge, off the softplus's
        kink, from where it moves freely next cycle. Measured alternatives:
        releasing a point on the bound itself leaves its Newton step at the
        kink of a stiff penalty (99 failed line searches in the cl +10 %,
        cd -10 % case); releasing at the edge as soon as the multiplier turns
        (threshold 0) chattered in the adaptive case 5 (27 failed, 9.8 m);
        never releasing leaves no throttle to shed when the plan must climb
        less (cl +10 %: 0.257 deg). Only the throttle is pinned: alpha's lower
        bound by the same kind of rule broke the line search mid-flight
        (cases 3 to 5 landed 20 to 40 m short), so alpha keeps the softplus.
        """
        hw = ca.SX.sym("hw", 2)
        band, release = self.options.active_set_band / U_SCALE, self.options.active_set_release
        mask, step = [], []
        for j in range(2):
            if j not in controls:
                mask.append(0)
                step.append(0)
                continue
            nu = hw[j] - bound_gradient[j]  # < 0: H falls as w_j rises
            # the band's edge itself is outside: a point put there is free next cycle
            near_hi, near_lo = w[j] > hi[j] - 0.999 * band[j], w[j] < lo[j] + 0.999 * band[j]
            to_hi = ca.if_else(nu < release, hi[j], hi[j] - band[j])
            to_lo = ca.if_else(nu > -release, lo[j], lo[j] + band[j])
            mask.append(ca.logic_or(near_hi, near_lo))
            step.append(ca.if_else(near_hi, to_hi - w[j], ca.if_else(near_lo, to_lo - w[j], 0)))
        return ca.Function("pin", [w, hw], [ca.vertcat(*mask), ca.vertcat(*step)])

    # -- reference handling ---------------------------------------------------
    def _grid(self, energy_c):
        return np.linspace(energy_c, self.problem.ef, self.options.nodes + 1) / self.span

    def _samples(self, traj, s):
        """``(Z, Wp, Lambda)`` of a trajectory on the nodes ``s``, scaled."""
        e = s * self.span
        e_all = np.linspace(e[0], e[-1], 2 * len(e) - 1)
        Z = ((traj.state_at(e) - X_OFFSET) / X_SCALE).T
        Wp = (traj.control_at(e_all) / U_SCALE).T
        lam = traj.costate_at(e) * X_SCALE / COST_SCALE if traj.costate is not None else np.zeros_like(Z.T)
        return Z, Wp, lam.T

    def _set_reference_from(self, traj, energy_c):
        s = self._grid(energy_c)
        if self._anchor is None:
            self._ref = (s, *self._samples(traj, s))
            return
        Z, Wp, Lam = self._samples(self._anchor, s)
        Wp, tilt, shift = (np.asarray(v) for v in self._anchor_offsets(Z, Wp, Lam, self._anchor_p, s))
        anchor = (Z, Wp, Lam)
        plan = anchor
        if self._ref is not None:  # carry the plan's change of the anchor to the new grid
            change = self._samples(self._change(), s)
            plan = tuple(a + d for a, d in zip(anchor, change))
        if not np.array_equal(self.dispersion, self._anchor_p):
            # The shift is the coarse rule's error along the anchor. Under another
            # model p it is not the anchor's defect under p (that holds the
            # dispersion's own effect, which the plan must see): move it by the
            # change of the coarse rule less that of an accurate quadrature.
            shift_p = np.asarray(self.tpbvp.offsets(*anchor, self.dispersion, s)[1])
            shift[:, :-1] = shift_p[:, :-1] + self._anchor_quadrature(s)
        self._offsets = (tilt, shift)
        self._anchor_ref = anchor
        self._ref = (s, *plan)

    def _anchor_quadrature(self, s, points=8):
        """Per segment, the integral of F(p) - F(p_anchor) along the anchor (Gauss-Legendre)."""
        x, weights = np.polynomial.legendre.leggauss(points)
        h = np.diff(s)
        at = (s[:-1, None] + 0.5 * h[:, None] * (x + 1)).ravel() * self.span
        Z = ((self._anchor.state_at(at) - X_OFFSET) / X_SCALE).T
        W = (self._anchor.control_at(at) / U_SCALE).T
        F = mapped(self.tpbvp._F, at.size)
        dF = np.asarray(F(Z, W, self.dispersion)) - np.asarray(F(Z, W, self._anchor_p))
        return np.einsum("ink,k,n->in", dF.reshape(len(dF), len(h), points), 0.5 * weights, h)

    def _build_anchor_offsets(self):
        """``(Z, Wp, Lambda, p, s) -> (Wp lifted, tilt, shift)`` of the anchor, in one call.

        The lift: on an arc where the optimum rides alpha's lower bound, the
        bound's multiplier q is what the softplus must supply, and it does so
        at ln(mu / q - 1) / a above the bound (the paper's smoothing bias).
        Cancelling the bias by the tilt instead would centre the plan on the
        softplus's kink, where a Newton step is good for 1/a only. The lift
        keeps the plan on the smooth side; the command subtracts it again. A
        pinned throttle goes where the active set puts it.
        """
        o, tp = self.options, self.tpbvp
        N, nz, nw = o.nodes, tp.nz, tp.nw
        Z, Wp = ca.MX.sym("Z", nz, N + 1), ca.MX.sym("Wp", nw, 2 * N + 1)
        Lam, p, s = ca.MX.sym("Lam", nz, N + 1), ca.MX.sym("p", tp.np_), ca.MX.sym("s", N + 1)
        blocks = tp.first_derivatives(Z, Wp, Lam, p, s)  # ends with mask, dw_pin, free H_w
        Wp_pinned = Wp + blocks[-3 * nw : -2 * nw, :] * blocks[-2 * nw : -nw, :]
        mu, a = o.control_weight, o.sharpness
        lo = self._alpha_softplus_centre
        alpha = Wp_pinned[0, :]
        q = blocks[-nw, :] + mu * sigmoid(lo - alpha, a)  # dH/d alpha without the bound's softplus
        held = ca.logic_and(ca.logic_and(alpha - lo < 1 / a, q > 0), q < 0.5 * mu)
        lift = lo + ca.log(mu / ca.if_else(held, q, 0.5 * mu) - 1) / a
        Wp_lifted = ca.vertcat(ca.if_else(held, ca.fmax(alpha, lift), alpha), Wp_pinned[1:, :])
        tilt, shift = tp.offsets(Z, Wp_lifted, Lam, p, s)
        return ca.Function("anchor_offsets", [Z, Wp, Lam, p, s], [Wp_lifted, tilt, shift])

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

    def _change(self):
        """The plan minus the anchor on the current grid, as a trajectory ``_samples`` reads."""
        s, *plan = self._ref
        dZ, dW, dL = (p - a for p, a in zip(plan, self._anchor_ref))
        return self._trajectory(s, dZ, 0.5 * (dZ[:, :-1] + dZ[:, 1:]), dW, dL, np.zeros(2 * len(s) - 1))

    def _schedule(self):
        """The command u(E) of an anchored plan (None for the paper's plan)."""
        if self._anchor is None:
            return None
        pr = self.problem
        return CorrectedSchedule(self._anchor, self._change(), pr.u_lower, pr.u_upper)

    def reference(self):
        """The current reference as a :class:`Trajectory` (normalised units)."""
        if self._reference is not None and self._reference[0] is self._ref:
            return self._reference[1]  # built at the end of the last step, reused to re-base
        s, Z, Wp, Lam = self._ref
        if self.options.scheme == "simpson":
            Zm = 0.5 * (Z[:, :-1] + Z[:, 1:])  # eq. (53)'s midpoint rule, no model call needed
        else:
            _, Zm = (np.asarray(v) for v in self.tpbvp.defects(Z, Wp, self.dispersion, s))
        traj = self._trajectory(s, Z, Zm, Wp, Lam)
        self._reference = (self._ref, traj)
        return traj

    def scaled_state(self, navigation_state_si):
        """The scaled state ``z_c`` and normalised energy of an SI navigation state."""
        x_c = np.asarray(normalised_from_si(self.problem.vehicle, np.asarray(navigation_state_si, float)))
        return (x_c - X_OFFSET) / X_SCALE, float(energy(x_c))

    def rebase(self, energy_c):
        """Re-sample the reference on the nodes of [energy_c, E_f] (identity if unchanged)."""
        if not np.array_equal(self._grid(energy_c), self._ref[0]):
            self._set_reference_from(self.reference(), energy_c)

    # -- one guidance cycle ----------------------------------------------------
    def use_compiled_step(self, function):
        """Run the core of every step through ``function`` (see :mod:`ascentguide.codegen`).

        ``function`` has the signature of :meth:`LinearTPBVP.step_function`,
        e.g. the generated C loaded back with ``casadi.external``. Pass None
        to return to the phase-by-phase CasADi path.
        """
        self._compiled = function

    def step(self, navigation_state_si, time_s=None):
        """One guidance cycle from the navigation state ``[h m, v m/s, gamma rad, m kg]``.

        ``time_s`` is not used: the guidance is indexed by energy.

        Returns
        -------
        GuidanceResult
        """
        times = {}
        t0 = time.perf_counter()
        x_si = np.asarray(navigation_state_si, float)
        if x_si.shape != (4,) or not np.all(np.isfinite(x_si)):
            return self._hold("rejected: navigation state not four finite numbers", times)
        z_c, energy_c = self.scaled_state(x_si)
        if not energy_c < self.problem.ef - 1e-9 * abs(self.problem.ef):
            return self._hold("rejected: at or past the final energy", times)
        self.rebase(energy_c)
        times["rebase"] = time.perf_counter() - t0
        if self._compiled is None:
            record, A = self._correct(z_c, times)
        else:
            record, A = self._correct_compiled(z_c, times), None
        ref = self.reference()
        status = self._status(A, times, z_c, energy_c, ref, **record)
        self._last = (z_c, ref, energy_c)  # eq. (30) compares the next cycle with this one
        return GuidanceResult(self._command(ref), ref, status, self._schedule())

    def _hold(self, message, times):
        """Keep the reference and its command: the input cannot be corrected from."""
        ref = self.reference()
        z = self._ref[1][:, 0]
        record = dict.fromkeys(
            ("step_size", "cost", "violation", "penalty_before", "penalty_after", "delta_p"), 0.0
        )
        record.update(
            eta=self.eta,
            defect_norm=0.0,
            w_norm=0.0,
            initial_error_norm=0.0,
            hu_norm=0.0,
            backtracks=0,
            accepted=False,
            message=message,
        )
        status = self._status(None, times, z, ref.energy[0], ref, **record)
        return GuidanceResult(self._command(ref), ref, status, self._schedule())

    def _correct(self, z_c, times):
        """Linearise, assemble, solve and line-search, phase by phase; update the reference."""
        o, tp, p = self.options, self.tpbvp, self.dispersion
        s, Z, Wp, Lam = self._ref
        tilt, shift = self._offsets
        t0 = time.perf_counter()
        blocks, _ = tp.linearise(Z, Wp, Lam, p, s, tilt)
        times["linearise"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        A, b = tp.assemble(blocks, Z, z_c, s, shift)
        times["assemble"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        X = tp.solve(A, b)
        dz, lam_new, dw = (np.asarray(v) for v in tp.recover(blocks, Z, z_c, s, shift, X))
        times["solve"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        merit0 = tp.base_merit(blocks, Z, z_c, s, shift, dz, dw)
        cost, defect, w_err, init, dcost = (float(v) for v in merit0)
        violation = defect + w_err + init
        finite = np.all(np.isfinite(X))
        # eta > max|lambda| makes the L1 penalty exact. It is raised only when the
        # margin gets thin, and then well above, so it stays fixed between rare
        # updates; and raised further if needed for d to descend while infeasible.
        lam_max = float(np.max(np.abs(lam_new))) if finite else 0.0
        eta = self.eta if self.eta >= 1.1 * lam_max else 1.5 * lam_max
        if violation > 1e-14 and dcost > 0:
            eta = max(eta, 2.0 * dcost / violation)
        self.eta = eta
        penalty = cost + eta * violation
        delta_p = dcost - eta * violation
        step, backtracks, accepted, trial_penalty = 0.0, 0, False, penalty
        if finite and delta_p < 0:
            step = 1.0
            for m in range(o.max_backtracks + 1):  # l = eps2^m
                backtracks = m
                Zt, Wt = Z + step * dz, Wp + step * dw
                c_t, d_t, w_t, i_t = (float(v) for v in tp.merit(Zt, Wt, z_c, p, s, tilt, shift))
                trial_penalty = c_t + eta * (d_t + w_t + i_t)
                if np.isfinite(trial_penalty) and trial_penalty <= penalty + o.armijo * step * delta_p:
                    accepted = True
                    break
                step *= o.backtrack
        if accepted:
            self._ref = (s, Z + step * dz, Wp + step * dw, Lam + step * (lam_new - Lam))
        else:
            step, trial_penalty = 0.0, penalty
        times["line_search"] = time.perf_counter() - t0
        record = dict(
            step_size=step,
            cost=cost,
            violation=violation,
            penalty_before=penalty,
            penalty_after=trial_penalty,
            delta_p=delta_p,
            eta=eta,
            defect_norm=defect,
            w_norm=w_err,
            initial_error_norm=init,
            hu_norm=float(np.max(np.abs(np.asarray(blocks)[-tp.nw :, :]))),  # free H_w: the last block
            backtracks=backtracks,
            accepted=accepted,
            message=_message(accepted, finite, delta_p),
        )
        return record, A

    def _correct_compiled(self, z_c, times):
        """The same correction as :meth:`_correct`, in one call of the compiled step."""
        s, Z, Wp, Lam = self._ref
        t0 = time.perf_counter()
        Z_new, W_new, L_new, stats = self._compiled(
            Z, Wp, Lam, z_c, self.dispersion, s, self.eta, *self._offsets
        )
        times["compiled_step"] = time.perf_counter() - t0
        step, eta, penalty, trial, delta_p, cost, violation, defect, w_err, init, hu = np.asarray(
            stats
        ).ravel()
        self.eta = float(eta)
        accepted = step > 0
        if accepted:
            self._ref = (s, np.asarray(Z_new), np.asarray(W_new), np.asarray(L_new))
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
            message=_message(accepted, np.isfinite(hu), delta_p),
        )

    def _status(self, A, times, z_c, energy_c, ref, **record):
        """The step's record; ``record`` holds what the correction measured."""
        o, tp, p = self.options, self.tpbvp, self.dispersion
        Z = self._ref[1]
        # Eq. (30): the state's departure from the previous reference over one cycle.
        step, delta_p, eta = (record[k] for k in ("step_size", "delta_p", "eta"))
        ratio = 0.0
        if self._last is not None and step > 0 and delta_p < 0:
            z_prev, traj_prev, e_prev = self._last
            drift = traj_prev.state_at(np.array([energy_c, e_prev]))
            moved = (drift[0] - drift[1]) / X_SCALE
            ratio = (
                eta * float(np.sum(np.abs(z_c - z_prev - moved))) / (-delta_p * step * o.convergence_margin)
            )
        q_all = np.asarray(self._q_nodes(Z, p)).ravel()
        with_cond = o.condition_number and A is not None
        cond = float(np.linalg.cond(np.asarray(ca.densify(A)), 1)) if with_cond else float("nan")
        times["total"] = sum(times.values())
        return StepStatus(
            **record,
            eq30_ratio=ratio,
            fuel_kg=ref.fuel_kg,
            q_max_pa=float((1 + q_all.max()) * self.problem.q_max_pa),
            system_size=tp.n_unknowns,
            bandwidth=(tp.lower, tp.upper),
            condition_number=cond,
            time_s=dict(times),
        )

    def _command(self, ref):
        """The command schedule: the reference controls, clipped to their bounds."""
        control = within_bounds(ref.control, self.problem.u_lower, self.problem.u_upper)
        return Trajectory(
            energy=ref.energy,
            state=ref.state,
            control=control,
            time_s=ref.time_s,
            mass_ref_kg=ref.mass_ref_kg,
            midpoints=True,
        )
