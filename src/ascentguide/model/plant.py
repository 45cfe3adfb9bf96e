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

from .dynamics import energy_of_si, si_from_normalised

RTOL = 1e-10  # relative tolerance of the plant integrator
ATOL = np.array([1e-6, 1e-8, 1e-11, 1e-6])  # m, m/s, rad, kg


@dataclass
class Arc:
    """One integrated arc of the plant."""

    t_s: np.ndarray
    x_si: np.ndarray  # shape (4, n): altitude m, speed m/s, flight-path rad, mass kg
    reached_final_energy: bool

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
    """

    def __init__(self, problem, dispersion=None, rtol=RTOL, atol=ATOL):
        self.problem = problem
        self.dispersion = np.asarray(problem.dispersion if dispersion is None else dispersion, float)
        self.rtol, self.atol = rtol, atol
        self._rhs = problem.dynamics.time_si_fast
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

        def f(_t, x):
            u = command(self.energy(x))
            return rhs(x, u, p)

        def at_final_energy(_t, x):
            return self.energy(x) - self.final_energy

        at_final_energy.terminal = True
        at_final_energy.direction = 1
        sol = solve_ivp(
            f,
            (t0_s, t0_s + duration_s),
            np.asarray(x_si, float),
            method="DOP853",
            rtol=self.rtol,
            atol=self.atol,
            events=at_final_energy,
        )
        if sol.status == -1:
            raise RuntimeError(f"plant integration failed: {sol.message}")
        reached = sol.status == 1
        t, x = sol.t, sol.y
        if reached:  # replace the last step by the located event
            t = np.append(t[:-1], sol.t_events[0][0])
            x = np.column_stack([x[:, :-1], sol.y_events[0][0]])
        return Arc(t_s=t, x_si=x, reached_final_energy=reached)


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
