"""The truth plant: eq. (1) in SI, integrated adaptively, ending exactly at E_f.

The plant flies a command given as a function of its own current energy, as
the paper's guidance outputs u(E). It uses the same compiled dynamics as the
optimiser (:class:`ascentguide.dynamics.Dynamics`), with its own dispersion
vector.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from .atmosphere import atmosphere_function
from .dynamics import FastCall, energy_of_si, si_from_normalised

RTOL = 1e-10  # relative tolerance of the plant integrator
ATOL = np.array([1e-6, 1e-8, 1e-11, 1e-6])  # m, m/s, rad, kg
STRUCTURAL_Q_FACTOR = 3.0  # a flight beyond this many times q_max has broken the vehicle
CALLS_PER_SECOND = 20_000  # right-hand-side budget per second flown: a stiff, lost flight stops
MIN_CALLS_PER_ARC = 1_000  # the budget of a short arc (a normal 0.3 s arc takes about 100)
SHEAR_BASE_ALTITUDE_M = 20_000.0  # where a density shear leaves the density scale unchanged


def shear_factor(altitude_m, per_km):
    """The factor a density shear of ``per_km`` puts on the density scale at ``altitude_m``."""
    return 1.0 + per_km * (altitude_m - SHEAR_BASE_ALTITUDE_M) / 1000.0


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

    def rate(self, u, command):
        """d(alpha, throttle)/dt towards ``command`` from ``u``."""
        out = np.zeros(2)
        for j, tau in enumerate((self.alpha_time_constant_s, self.throttle_time_constant_s)):
            out[j] = (command[j] - u[j]) / tau if tau > 0 else 0.0
        limit = self.alpha_rate_limit_rad_s
        if limit > 0:
            out[0] = min(max(out[0], -limit), limit)
        return out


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
    """

    def __init__(self, problem, dispersion=None, rtol=RTOL, atol=ATOL, actuators=None):
        self.problem = problem
        self.actuators = actuators or Actuators()
        self.controls = None  # the true [alpha rad, throttle], with lagged actuators
        self.dispersion = np.asarray(problem.dispersion if dispersion is None else dispersion, float)
        self.rtol, self.atol = rtol, atol
        self._rhs = problem.dynamics.time_si_fast
        self._density = FastCall(atmosphere_function)
        #: a density bias that changes with altitude: the density scale changes by this per km from 20 km
        self.density_shear_per_km = 0.0
        self.final_energy = problem.ef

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
        p = self.dispersion
        rhs = self._rhs
        shear = self.density_shear_per_km

        def vehicle(x, u):
            if shear:
                sheared = p.copy()
                sheared[2] = p[2] * shear_factor(x[0], shear)
                return rhs(x, u, sheared)
            return rhs(x, u, p)

        lagged = not self.actuators.ideal
        if lagged:
            if self.controls is None:
                self.controls = np.asarray(command(self.energy(x_si)), float)

            def f(_t, y):
                x, u = y[:4], y[4:]
                return np.concatenate([vehicle(x, u), self.actuators.rate(u, command(self.energy(x)))])

        else:

            def f(_t, x):
                return vehicle(x, command(self.energy(x)))

        def at_final_energy(_t, x):
            return self.energy(x) - self.final_energy

        q_limit = STRUCTURAL_Q_FACTOR * self.problem.q_max_pa

        def on_ground(_t, x):
            return x[0]

        def structural_q(_t, x):
            return q_limit - self.dynamic_pressure_pa(x)

        for event, direction in ((at_final_energy, 1), (on_ground, -1), (structural_q, -1)):
            event.terminal, event.direction = True, direction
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
                events=(at_final_energy, on_ground, structural_q),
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
        stopped = {1: "hit the ground", 2: f"q above {STRUCTURAL_Q_FACTOR:g} q_max (structural)"}.get(
            which, ""
        )
        u = None
        if lagged:
            x, u = x[:4], x[4:]
            self.controls = u[:, -1].copy()
        return Arc(t_s=t, x_si=x, reached_final_energy=which == 0, stopped=stopped, u=u)

    def dynamic_pressure_pa(self, x_si):
        """Dynamic pressure (Pa) of the true vehicle at an SI state, the density shear included."""
        scale = self.dispersion[2] * shear_factor(x_si[0], self.density_shear_per_km)
        return 0.5 * scale * float(self._density(x_si[0])[0]) * x_si[1] ** 2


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
