"""The truth plant: eq. (1) in SI, integrated adaptively, ending exactly at E_f.

The plant flies a command given as a function of its own current energy, as
the paper's guidance outputs u(E). It uses the same dynamics as the
optimiser (:class:`ascentguide.dynamics.Dynamics`), with its own dispersion
vector.

A command given as data (a :class:`~.schedule.Schedule`) is flown in
compiled code: CasADi's ``erk`` integrator (the Dormand-Prince pair of order 5(4), adaptive,
rtol 1e-10), the whole arc generated as C with its right-hand side where a C compiler is found
(a library per schedule structure, cached on disk), the schedule's numbers as parameters; or,
with ``integrator="cvodes"``, SUNDIALS' CVODES (Adams) through CasADi on the same right-hand side.
The arc's samples are equal steps in time (:data:`SAMPLE_SPACING_S` at most), and the
last piece before E_f is integrated in the energy domain (eq. 7 divided by
dE/dt), so that the flight ends exactly at E_f. A ground or structural-q
stop is located between samples by linear interpolation. Any other
callable is flown by SciPy's DOP853 on a Python right-hand side, with exact
event location.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.interpolate import PPoly, make_interp_spline

from ..native import compiler, external
from .dynamics import (
    DISPERSION_NAMES,
    FAST_CFLAGS,
    FastCall,
    atmosphere_fast,
    compiled_call,
    energy_of_si,
    forces,
    rk4_step,
    shear_factor,
    si_from_normalised,
)
from .schedule import Schedule, table_expression

RTOL = 1e-10  # relative tolerance of the plant integrator
ATOL = np.array([1e-6, 1e-8, 1e-11, 1e-6])  # m, m/s, rad, kg
STRUCTURAL_Q_FACTOR = 3.0  # a flight beyond this many times q_max has broken the vehicle
CALLS_PER_SECOND = 20_000  # right-hand-side budget per second flown: a stiff, lost flight stops
MIN_CALLS_PER_ARC = 1_000  # the budget of a short arc (a normal 0.3 s arc takes about 100)
SAMPLE_SPACING_S = 0.075  # the samples of a compiled arc: equal steps in time, at most this far apart
GUST_SPACING_S = 0.05  # the gust's samples over an arc, at most this far apart: L_w / V is 0.18 to 0.3 s
#: the C compiler's flags for a time arc's right-hand side: -O3 takes twice as long to build for little
PLANT_CFLAGS = FAST_CFLAGS


@dataclass(frozen=True)
class Actuators:
    """How the true alpha and throttle follow their commands: first-order lags, alpha's rate limited.

    A time constant of 0 is an ideal actuator (the control jumps to the
    command, as in the paper); a rate limit of 0 is none.
    """

    alpha_time_constant_s: float = 0.0
    alpha_rate_limit_rad_s: float = 0.0
    throttle_time_constant_s: float = 0.0

    @property
    def ideal(self):
        return self.alpha_time_constant_s == 0 and self.throttle_time_constant_s == 0

    def flown(self, u, command):
        """The true controls: the lagged states, or the command itself on an ideal channel."""
        return np.array([u[j] if tau > 0 else command[j] for j, tau in enumerate(self._taus)])

    @property
    def _taus(self):
        return (self.alpha_time_constant_s, self.throttle_time_constant_s)

    def rate(self, u, command):
        """d(alpha, throttle)/dt towards ``command`` from ``u``."""
        out = np.zeros(2)
        for j, tau in enumerate((self.alpha_time_constant_s, self.throttle_time_constant_s)):
            out[j] = (command[j] - u[j]) / tau if tau > 0 else 0.0
        limit = self.alpha_rate_limit_rad_s
        if limit > 0:
            out[0] = min(max(out[0], -limit), limit)
        return out


#: why the plant ended a flight, by event (0 is E_f, not a stop)
STOPS = {1: "hit the ground", 2: f"q above {STRUCTURAL_Q_FACTOR:g} q_max (structural)"}


class _Budget(Exception):
    """The right-hand-side budget of one arc is spent."""


@dataclass
class Arc:
    """One integrated arc of the plant."""

    t_s: np.ndarray
    x_si: np.ndarray  # shape (4, n): altitude m, speed m/s, flight-path rad, mass kg
    reached_final_energy: bool
    stopped: str = ""  # why the plant ended the flight: the ground, a structural q
    u: np.ndarray | None = None  # shape (2, n): the true alpha rad and throttle, with lagged actuators
    #: shape (n - 1, 2): the command u(E) flown at each sample after the first, where the arc was
    #: flown in compiled code (as the compiled arc read it; None: read it from the command)
    command: np.ndarray | None = None

    @property
    def final(self):
        return self.x_si[:, -1]


class Plant:
    """Time-domain flight of a (dispersed) vehicle.

    Parameters
    ----------
    problem : AscentProblem
        Gives the vehicle, E_f and the dynamics.
    dispersion : array_like, optional
        The plant's true ``p``; the problem's by default.
    actuators : Actuators, optional
        Ideal by default. With lags, the true controls are states of the
        plant (:attr:`controls`), started at the first command.
    compiled : bool
        Fly a :class:`~.schedule.Schedule` in compiled code (``integrator``); False:
        every command by DOP853 on a Python right-hand side.
    gusts : GustStream, optional
        Vertical turbulence (:mod:`.turbulence`), sampled over each arc
        (:data:`GUST_SPACING_S` apart at most, the not-a-knot cubic spline through them); still air
        when omitted.
    integrator : {"erk", "cvodes"}
        The compiled arcs' integrator. "erk": the arc in one call of generated C (no call back per
        right-hand side: CasADi's CVODES interface times each of those with the process's
        processor clock, a system call); "cvodes": SUNDIALS' Adams method.
    fixed_steps : int
        0: a compiled time arc is the integrator's at ``rtol``. Else that many classical Runge-Kutta steps
        between the arc's samples, in compiled code: for a model's one-cycle prediction, which
        needs no adaptive step. The energy domain's last piece is ``integrator``'s either way.
    """

    def __init__(
        self,
        problem,
        dispersion=None,
        rtol=RTOL,
        atol=ATOL,
        actuators=None,
        compiled=True,
        gusts=None,
        fixed_steps=0,
        integrator="erk",
    ):
        self.problem = problem
        self.actuators = actuators or Actuators()
        self.controls = None  # the true [alpha rad, throttle], with lagged actuators
        self.dispersion = np.asarray(problem.dispersion if dispersion is None else dispersion, float)
        self.rtol, self.atol = rtol, atol
        self.fixed_steps = int(fixed_steps)
        if integrator not in ("erk", "cvodes"):
            raise ValueError(f"integrator must be 'erk' or 'cvodes', got {integrator!r}")
        self.integrator = integrator
        self._rhs = problem.dynamics.time_si_fast
        self._density = atmosphere_fast()
        self.final_energy = problem.ef
        #: fly a :class:`Schedule` in compiled code (False: DOP853 on a Python right-hand side)
        self.compiled = compiled
        self.gusts = gusts
        self._gust_rhs = FastCall(problem.dynamics.time_si_gust) if gusts is not None else None
        #: the energy the vehicle's computer reads a command ``u(E)`` at, less the true energy: the
        #: navigation's energy error (0: the command at the true energy, as with perfect navigation)
        self.energy_offset = 0.0
        self._arcs = {}  # the compiled integrators this plant flies, by schedule structure, lags, gusts

    def _gust(self, x_si, duration_s):
        """The gust (m/s) at equal steps over the next ``duration_s``, from its start to its end."""
        steps = max(3, int(np.ceil(duration_s / GUST_SPACING_S - 1e-9)))  # a cubic needs 4 values
        return self.gusts.samples(duration_s / steps, steps, x_si[0], x_si[1])

    def energy(self, x_si):
        """Normalised energy of an SI state."""
        return energy_of_si(x_si[0], x_si[1])

    def propagate(self, x_si, t0_s, duration_s, command):
        """Fly ``command(E) -> [alpha rad, throttle]`` for ``duration_s`` or until E_f.

        Returns
        -------
        Arc
            Dense samples at the integrator's steps; the last one is exactly at
            E = E_f when ``reached_final_energy``.
        """
        if isinstance(command, Schedule) and self.compiled and command.structure is not None:
            return self._propagate_compiled(x_si, t0_s, duration_s, command)
        return self._propagate_dop853(x_si, t0_s, duration_s, command)

    def _propagate_dop853(self, x_si, t0_s, duration_s, command):
        """:meth:`propagate` for any callable: DOP853 on a Python right-hand side, events located."""
        lagged = not self.actuators.ideal
        if self.energy_offset:
            command = _read_at_offset(command, self.energy_offset)
        if lagged and self.controls is None:
            self.controls = np.asarray(command(self.energy(x_si)), float)
        f = self._dop853_rhs(x_si, t0_s, duration_s, command)
        calls = {"n": 0}
        budget = max(MIN_CALLS_PER_ARC, CALLS_PER_SECOND * duration_s)

        def counted(t, x):
            calls["n"] += 1
            if calls["n"] > budget:
                raise _Budget
            return f(t, x)

        y0, atol = np.asarray(x_si, float), self.atol
        if lagged:
            y0, atol = np.concatenate([y0, self.controls]), np.concatenate([self.atol, [1e-10, 1e-10]])
        try:
            sol = solve_ivp(
                counted,
                (t0_s, t0_s + duration_s),
                y0,
                method="DOP853",
                rtol=self.rtol,
                atol=atol,
                events=self._events(),
            )
        except _Budget:
            raise RuntimeError(
                f"plant: over {budget:.0f} right-hand sides in {duration_s:g} s of flight"
            ) from None
        if sol.status == -1:
            raise RuntimeError(f"plant integration failed: {sol.message}")
        t, x = sol.t, sol.y
        which = next((i for i, te in enumerate(sol.t_events) if len(te)), None) if sol.status == 1 else None
        if which is not None:  # replace the last step by the located event
            t = np.append(t[:-1], sol.t_events[which][0])
            x = np.column_stack([x[:, :-1], sol.y_events[which][0]])
        stopped = STOPS.get(which, "")
        u = None
        if lagged:
            x, u = x[:4], x[4:]
            self.controls = u[:, -1].copy()
        return Arc(t_s=t, x_si=x, reached_final_energy=which == 0, stopped=stopped, u=u)

    def _dop853_rhs(self, x_si, t0_s, duration_s, command):
        """``f(t, y)`` of the DOP853 path: the gusts' spline over the arc, and the lagged controls
        as two more states (from :attr:`controls`)."""
        p = self.dispersion
        if self.gusts is not None:
            gust = gust_spline(self._gust(x_si, duration_s))  # the compiled path's

            def rhs(t, x, u):
                return self._gust_rhs(x, u, p, float(gust((t - t0_s) / duration_s)))
        else:

            def rhs(_t, x, u):
                return self._rhs(x, u, p)

        if self.actuators.ideal:
            return lambda t, x: rhs(t, x, command(self.energy(x)))

        def f(t, y):
            x, u = y[:4], y[4:]
            wanted = command(self.energy(x))
            return np.concatenate(
                [rhs(t, x, self.actuators.flown(u, wanted)), self.actuators.rate(u, wanted)]
            )

        return f

    def _events(self):
        """The terminal events of the DOP853 path: E_f reached, the ground, a structural q (in the order
        of :data:`STOPS`)."""
        q_limit = STRUCTURAL_Q_FACTOR * self.problem.q_max_pa

        def at_final_energy(_t, x):
            return self.energy(x) - self.final_energy

        def on_ground(_t, x):
            return x[0]

        def structural_q(_t, x):
            return q_limit - self.dynamic_pressure_pa(x)

        for event, direction in ((at_final_energy, 1), (on_ground, -1), (structural_q, -1)):
            event.terminal, event.direction = True, direction
        return (at_final_energy, on_ground, structural_q)

    def _propagate_compiled(self, x_si, t0_s, duration_s, schedule):
        """:meth:`propagate` for a :class:`Schedule`, in compiled code (see the module's text)."""
        act = self.actuators
        lagged = not act.ideal
        knots, gust = 0, np.zeros(0)
        if self.gusts is not None:
            values = self._gust(x_si, duration_s)
            knots, gust = values.size, np.append(gust_polynomials(values), [0.0, duration_s])
        key = (schedule.structure, lagged, self.rtol, knots, self.fixed_steps, self.integrator)
        if key not in self._arcs:
            self._arcs[key] = _compiled_arcs(self.problem, *key)
        arcs = self._arcs[key]
        y0 = np.asarray(x_si, float)
        if lagged:
            if self.controls is None:
                self.controls = np.asarray(schedule(self.energy(x_si) + self.energy_offset), float)
            y0 = np.concatenate([y0, self.controls])
        taus = (act.alpha_time_constant_s, act.alpha_rate_limit_rad_s, act.throttle_time_constant_s)
        base = np.concatenate([schedule.parameters(), self.dispersion, taus, [self.energy_offset], gust])
        budget = max(MIN_CALLS_PER_ARC, CALLS_PER_SECOND * duration_s)
        samples = max(1, int(np.ceil(duration_s / SAMPLE_SPACING_S - 1e-9)))
        params = np.append(base, duration_s)
        ys = arcs.time(y0, params, budget, samples)
        ys = np.column_stack([y0, ys])
        t = t0_s + duration_s * _fractions(samples)
        reached, stopped = False, ""
        # every sample's energy and margins at once: the first at E_f, the first on the ground or broken
        energies, q, command = arcs.at_samples(ys, params)
        at_end = np.flatnonzero(energies[1:] >= self.final_energy)
        q_margin = STRUCTURAL_Q_FACTOR * self.problem.q_max_pa - q
        down = np.flatnonzero((ys[0, 1:] < 0) | (q_margin[1:] < 0))
        k = 1 + min(at_end[0] if at_end.size else samples, down[0] if down.size else samples)
        command = command[:, 1:k]  # at the samples kept, after the first
        if at_end.size and k == 1 + at_end[0]:  # the last piece in the energy domain, to E_f exactly
            span = self.final_energy - self.energy(ys[:, k - 1])
            if knots:  # the gust over this last piece: the spline on from its start
                base[-2] = (t[k - 1] - t0_s) / duration_s
            y_f, dt = arcs.energy(ys[:, k - 1], np.append(base, span), budget)
            ys, t, reached = np.column_stack([ys[:, :k], y_f]), np.append(t[:k], t[k - 1] + dt), True
            command = np.column_stack([command, schedule.at([self.energy(y_f) + self.energy_offset]).T])
        elif down.size:  # on the ground or broken: located by linear interpolation
            margins = np.stack([ys[0], q_margin])
            before, after = margins[:, k - 1], margins[:, k]
            which = 0 if after[0] < 0 else 1
            w = before[which] / (before[which] - after[which])
            y_stop = (1 - w) * ys[:, k - 1] + w * ys[:, k]
            ys, t = np.column_stack([ys[:, :k], y_stop]), np.append(t[:k], (1 - w) * t[k - 1] + w * t[k])
            stopped = STOPS[which + 1]
            command = np.column_stack([command, schedule.at([self.energy(y_stop) + self.energy_offset]).T])
        u = None
        if lagged:
            ys, u = ys[:4], ys[4:]
            self.controls = u[:, -1].copy()
        return Arc(t_s=t, x_si=ys, reached_final_energy=reached, stopped=stopped, u=u, command=command.T)

    def dynamic_pressure_pa(self, x_si):
        """Dynamic pressure (Pa) of the true vehicle at an SI state, the density shear included."""
        scale = self.dispersion[2] * shear_factor(x_si[0], self.dispersion[5])
        return 0.5 * scale * float(self._density(x_si[0])[0]) * x_si[1] ** 2


class _Arcs:
    """The compiled integrators of one schedule structure: ``time`` over an arc, ``energy`` to E_f.

    With ``gust_knots``, the vertical gust over a time arc is the not-a-knot cubic spline through that
    many equally spaced values, given as its pieces' polynomials (:func:`gust_polynomials`), then
    the arc's fraction where the energy domain's last piece starts (its time is a state there) and
    the arc's duration.
    """

    def __init__(self, problem, structure, lagged, rtol, gust_knots=0, fixed_steps=0, method="erk"):
        import casadi as ca

        nx = 6 if lagged else 4
        y = ca.MX.sym("y", nx)
        x = y[:4]
        offset = ca.MX.sym("energy_offset")  # the command is read at the navigated energy
        e = energy_of_si(x[0], x[1])
        command, schedule = table_expression(structure, e + offset)
        p, act = ca.MX.sym("p", len(DISPERSION_NAMES)), ca.MX.sym("actuators", 3)
        u, rates = _lagged(command, y, act) if lagged else (command, ca.MX(0, 1))
        t_sym, s_sym, z, w = ca.MX.sym("t"), ca.MX.sym("s"), ca.MX.sym("z", 0), ca.MX.sym("u", 0)
        gust = ca.MX.sym("gust", _gust_size(gust_knots))  # the pieces' coefficients, the last piece's start
        elapsed = ca.MX.sym("elapsed")  # s, since the energy domain's last piece started
        rhs_time, rhs_energy = _gust_rhs(problem.dynamics, x, u, p, t_sym, gust, elapsed)
        xs = ca.MX.sym("x", 4)
        gradient = ca.Function("dE_dx", [xs], [ca.gradient(energy_of_si(xs[0], xs[1]), xs)])
        scale = ca.MX.sym("scale")  # the arc's duration, or the energy left to E_f
        params = [schedule, p, act, offset, gust, scale]
        ydot, ydot_e = ca.vertcat(rhs_time, rates), ca.vertcat(rhs_energy, rates)
        edot = ca.dot(gradient(x), ydot_e[:4])  # dE/dt along the flight
        none = ca.MX(0, 1)
        flat = ca.MX.sym("params", sum(v.numel() for v in params))
        # one parameter vector: its pieces substituted by slices of it
        pieces, at = [], 0
        for v in params:
            pieces.append(flat[at : at + v.numel()])
            at += v.numel()
        time_rhs = ca.Function("rhs", [t_sym, y, *params], [scale * ydot])
        energy_rhs = ca.Function(
            "rhs_e", [y, elapsed, *params], [ca.vertcat(scale * ydot_e / edot, scale / edot)]
        )
        ye_sym = ca.MX.sym("ye", nx + 1)  # in the energy domain, time is a state
        time_dae = ca.Function(
            "plant_time",
            [t_sym, y, z, flat, w],
            [time_rhs(t_sym, y, *pieces), none, none, none],
            ca.dyn_in(),
            ca.dyn_out(),
        )
        energy_dae = ca.Function(
            "plant_energy",
            [s_sym, ye_sym, z, flat, w],
            [energy_rhs(ye_sym[:nx], ye_sym[nx], *pieces), none, none, none],
            ca.dyn_in(),
            ca.dyn_out(),
        )
        # Expanded to SX: the same operations, so the same bits, at two thirds of a drawn flight's
        # CPU time of the MX graph (whose every node is a call); a time arc's is then compiled.
        self.nx, self.rtol, self.fixed_steps, self.method = nx, rtol, fixed_steps, method
        self._dae = {"time": time_dae.expand(), "energy": energy_dae.expand()}
        self._integrators = {}
        # at a sample: its energy and true q (the stop tests': the force model's q) and the command
        q = forces(problem.vehicle, x[0], x[1], command[0], command[1], p).dynamic_pressure_pa
        at_sample = ca.Function("at_sample", [y, *params], [e, q, command])
        self._at_sample = ca.Function("plant_at_sample", [y, flat], at_sample(y, *pieces)).expand()

    def _integrator(self, kind, budget, samples=1):
        import casadi as ca

        key = (kind, int(budget), samples)
        if key not in self._integrators:
            grid = np.linspace(0.0, 1.0, samples + 1)[1:]
            options = {
                "reltol": self.rtol,
                "abstol": 1e-11,  # m, m/s, rad, kg: the flight path's scale; rtol rules the others
            }
            if self.method == "erk":
                # the budget is right-hand sides; a step takes six, and it counts steps a sample
                options["max_num_steps"] = max(1, int(budget) // (6 * samples))
                function = ca.integrator(f"plant_{kind}_erk", "erk", self._dae[kind], 0.0, grid, options)
                if kind == "time" and compiler() is not None:  # the same bits as CasADi's machine
                    function = external(function, flags=PLANT_CFLAGS)
            else:
                options.update(linear_multistep_method="adams", nonlinear_solver_iteration="functional")
                options["max_num_steps"] = int(budget)
                rhs = self._right_hand_side(kind)
                function = ca.integrator(f"plant_{kind}", "cvodes", rhs, 0.0, grid, options)
            self._integrators[key] = FastCall(function)
        return self._integrators[key]

    def _right_hand_side(self, kind):
        """CVODES' DAE of ``kind``: a time arc's as generated C where a C compiler is found (built once
        a machine, with the Jacobian CVODES' set-up asks for), the same bits at half the time of
        CasADi's virtual machine; the energy domain's last piece, once a flight, in the machine."""
        if kind == "time" and compiler() is not None:
            return external(self._dae[kind], jacobian=True, flags=PLANT_CFLAGS)
        return self._dae[kind]

    def _run(self, integrator, y0, params):
        """The integrator's states at its grid; its failure as a one-line RuntimeError."""
        try:
            return integrator.first(y0, [], params, [], [], [], [])
        except RuntimeError as exc:
            raise RuntimeError(f"plant integration failed: {exc}".splitlines()[0]) from None

    def _fixed_step(self, samples):
        """``(y0, params) -> the states at the samples``: :attr:`fixed_steps` classical Runge-Kutta
        steps between samples on the time arc's right-hand side, as generated C where a C compiler
        is found (CasADi's virtual machine otherwise: the same numbers, slower)."""
        import casadi as ca

        key = ("fixed", samples)
        if key not in self._integrators:
            dae, nx, m = self._dae["time"], self.nx, self.fixed_steps
            params = ca.SX.sym("params", dae.size1_in(3))
            state = ca.SX.sym("y_tau", nx + 1)  # the arc's fraction tau is a state: dtau/dtau = 1

            def f(z):
                return ca.vertcat(dae(t=z[nx], x=z[:nx], p=params)["ode"], 1)

            n = samples * m
            step = ca.Function("plant_rk4_step", [state, params], [rk4_step(f, state, 1.0 / n)])
            y0, flat = ca.MX.sym("y0", nx), ca.MX.sym("params", params.numel())
            flown = step.mapaccum("plant_rk4_steps", n)(ca.vertcat(y0, 0), flat)
            arc = ca.Function("plant_rk4", [y0, flat], [flown[:nx, list(range(m - 1, n, m))]])
            self._integrators[key] = compiled_call(arc)
        return self._integrators[key]

    def at_samples(self, ys, params):
        """``(energy, q Pa, command (2, n))`` at each column of ``ys``: the stop tests' figures and
        the command the arc flew there, in one call of generated C (a function per column count)."""
        import casadi as ca

        key = ("at_samples", ys.shape[1])
        if key not in self._integrators:
            n, f = ys.shape[1], self._at_sample
            Y, flat = ca.SX.sym("ys", self.nx, n), ca.SX.sym("params", f.size1_in(1))
            mapped = ca.Function("plant_at_samples", [Y, flat], f.map(n)(Y, ca.repmat(flat, 1, n)))
            self._integrators[key] = compiled_call(mapped)
        energies, q, command = self._integrators[key].outputs(ys, params)
        return energies.ravel(), q.ravel(), command

    def time(self, y0, params, budget, samples):
        """The states at the arc's ``samples`` equal steps in time, shape (nx, samples)."""
        if self.fixed_steps:
            ys = self._fixed_step(samples).first(y0, params)
            if not np.all(np.isfinite(ys)):
                raise RuntimeError("plant integration failed: a fixed-step arc left the finite numbers")
            return ys
        return self._run(self._integrator("time", budget, samples), y0, params)

    def energy(self, y0, params, budget):
        """``(the state at E_f, the time it took)``."""
        out = self._run(self._integrator("energy", budget), np.append(y0, 0.0), params)
        return out[: self.nx, -1], float(out[self.nx, -1])


#: the compiled integrators built in this process, by problem, schedule structure, lags and rtol
_ARCS = {}
#: the fractions of an arc's samples, by their count
_FRACTIONS = {}


def _fractions(samples):
    """``np.linspace(0, 1, samples + 1)``, made once."""
    if samples not in _FRACTIONS:
        _FRACTIONS[samples] = np.linspace(0.0, 1.0, samples + 1)
    return _FRACTIONS[samples]


def _read_at_offset(command, offset):
    """``command`` read at the energy ``offset`` above the one it is given."""

    def read(energy):
        return command(energy + offset)

    return read


def _lagged(command, y, act):
    """``(the true controls, their rates)``: each channel lagged where its time constant (``act``'s
    first and third entries) is > 0, alpha's rate limited by the second where it is > 0."""
    import casadi as ca

    tau_a, limit, tau_t = act[0], act[1], act[2]
    rate_a = ca.if_else(tau_a > 0, (command[0] - y[4]) / ca.fmax(tau_a, 1e-300), 0)
    rate_a = ca.if_else(limit > 0, ca.fmin(ca.fmax(rate_a, -limit), limit), rate_a)
    rate_t = ca.if_else(tau_t > 0, (command[1] - y[5]) / ca.fmax(tau_t, 1e-300), 0)
    u = ca.vertcat(ca.if_else(tau_a > 0, y[4], command[0]), ca.if_else(tau_t > 0, y[5], command[1]))
    return u, ca.vertcat(rate_a, rate_t)


def _gust_rhs(dynamics, x, u, p, t_sym, gust, elapsed):
    """``(dx/dt over a time arc, dx/dt over the energy domain's last piece)``: with a gust, its spline
    (:func:`gust_polynomials`) at the arc's fraction: ``t_sym`` over the arc, the piece's start
    plus ``elapsed`` over the duration on the last piece; still air without."""
    if not gust.numel():
        rhs = dynamics.time_si(x, u, p)
        return rhs, rhs
    coefficients, start, duration = gust[:-2], gust[-2], gust[-1]
    on_last_piece = _spline_expression(start + elapsed / duration, coefficients)
    return (
        dynamics.time_si_gust(x, u, p, _spline_expression(t_sym, coefficients)),
        dynamics.time_si_gust(x, u, p, on_last_piece),
    )


def _spline_expression(fraction, coefficients):
    """The spline of :func:`gust_polynomials` at ``fraction``: Horner in its piece's own variable."""
    import casadi as ca

    breaks = gust_breaks(coefficients.numel() // 4 + 3)
    value = None
    for i in reversed(range(len(breaks) - 1)):
        c, s = coefficients[4 * i : 4 * i + 4], fraction - breaks[i]
        piece = ((c[0] * s + c[1]) * s + c[2]) * s + c[3]
        value = piece if value is None else ca.if_else(fraction < breaks[i + 1], piece, value)
    return value


def _gust_size(knots):
    """The gust parameters of an arc through ``knots`` values: four coefficients a piece, the last
    piece's start and the arc's duration."""
    return 0 if not knots else 4 * (knots - 3) + 2


def gust_breaks(knots):
    """The pieces' bounds (arc fractions) of the not-a-knot cubic through ``knots`` equal steps."""
    grid = np.linspace(0.0, 1.0, knots)
    return np.concatenate([[0.0], grid[2:-2], [1.0]])


def gust_spline(values):
    """The not-a-knot cubic spline through ``values`` at equal steps of an arc's fraction (0 to 1):
    the gust between its samples, on both of the plant's paths (SciPy's ``make_interp_spline``)."""
    return make_interp_spline(np.linspace(0.0, 1.0, len(values)), values, k=3)


def gust_polynomials(values):
    """:func:`gust_spline` as each piece's coefficients (highest power first, in the piece's own
    variable: the arc's fraction less the piece's start), flat: the compiled arc's gust.

    The map from the values to the coefficients is linear and fixed by their count: one matrix a
    count (:func:`_gust_map`, SciPy's fit of each unit vector), a product a call. SciPy's fit
    itself took 147 us a call, about a tenth of a turbulent flight.
    """
    values = np.asarray(values, float)
    return _gust_map(values.size) @ values


@functools.cache
def _gust_map(knots):
    """The matrix taking ``knots`` gust values to :func:`gust_polynomials`' coefficients: its
    columns are SciPy's spline through each unit vector, as pieces' polynomials."""
    breaks = gust_breaks(knots)
    columns = []
    for unit in np.eye(knots):
        spline = PPoly.from_spline(gust_spline(unit))
        starts = np.searchsorted(spline.x, breaks[:-1], side="right") - 1  # the pieces of nonzero length
        columns.append(spline.c[:, starts].ravel(order="F"))
    matrix = np.column_stack(columns)
    matrix.flags.writeable = False
    return matrix


def _compiled_arcs(problem, structure, lagged, rtol, gust_knots, fixed_steps, method):
    key = (problem.symbolic_key(), structure, lagged, rtol, gust_knots, fixed_steps, method)
    if key[0] is None:
        return _Arcs(problem, *key[1:])
    if key not in _ARCS:
        _ARCS[key] = _Arcs(problem, *key[1:])
    return _ARCS[key]


def reintegrate(problem, trajectory, max_time_factor=1.5):
    """Fly an optimum's controls u(E) explicitly, as dymos' ``simulate`` does.

    Returns
    -------
    arc : Arc
    mismatch : dict
        Final-state error at E = E_f against the optimum's own final state:
        ``altitude_m``, ``velocity_mps``, ``flight_path_deg``, ``mass_kg``, ``time_s``.
    """
    plant = Plant(problem)
    x0 = si_from_normalised(problem.vehicle, trajectory.state[0])

    def command(e):
        return trajectory.control_at_energy(e)

    arc = plant.propagate(x0, 0.0, max_time_factor * trajectory.time_s[-1], command)
    end = si_from_normalised(problem.vehicle, trajectory.state[-1])
    err = arc.final - end
    mismatch = {
        "altitude_m": float(err[0]),
        "velocity_mps": float(err[1]),
        "flight_path_deg": float(np.degrees(err[2])),
        "mass_kg": float(err[3]),
        "time_s": float(arc.t_s[-1] - trajectory.time_s[-1]),
        "reached_final_energy": arc.reached_final_energy,
    }
    return arc, mismatch
