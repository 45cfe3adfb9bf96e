"""Equations of motion in three forms, from one symbolic definition.

The force model (atmosphere, aerodynamics, scramjet, gravity) is written once,
in :func:`forces`. The forms are derived from it:

* :func:`time_domain_rhs` - eq. (1), SI: ``[h m, v m/s, gamma rad, m kg]``;
* :func:`normalised_rhs` - eqs. (4) to (7), ``[R, V, gamma, mu]`` against tau;
* :func:`energy_rhs` - eqs. (8) and (9), the normalised state against E.

``mu = m / m_ref`` is the mass in units of the vehicle's initial mass, a
scaling the paper does not make (it keeps kg); it keeps every state O(1).

Dispersions are the symbolic parameter vector ``p`` (see
:data:`DISPERSION_NAMES`), so a dispersed vehicle is the same function called
with other numbers, never a rebuilt model.
"""

from __future__ import annotations

import functools
import threading
from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from ..native import compiler, external
from .atmosphere import atmosphere_function, density_kgpm3, speed_of_sound_mps
from .constants import EARTH_RADIUS_M, G0_MPS2, TIME_UNIT_S, VELOCITY_UNIT_MPS

#: Names of the entries of the dispersion vector ``p``; 1.0 each is nominal.
DISPERSION_NAMES = (
    "cl_scale",
    "cd_scale",
    "density_scale",
    "thrust_scale",
    "isp_scale",
    "density_shear_scale",
)
NOMINAL_DISPERSION = np.ones(len(DISPERSION_NAMES))
#: where a density shear leaves the density scale unchanged (m)
SHEAR_BASE_ALTITUDE_M = 20_000.0


def with_q_margin(p, factor):
    """``p`` with the dynamic pressure ``factor`` times higher and the same forces: the density
    scaled by ``factor``, lift, drag and thrust by its inverse.

    A margin on the q limit alone, as a plan that holds a q it cannot measure exactly needs
    (an air-data calibration, say). The forces are exactly unchanged for an engine whose
    thrust is linear in the density, as the scramjet's T = 0.5 phi Isp rho v g0 C_T is; for
    another engine, to first order in the margin times (d ln T / d ln rho - 1).
    """
    margined = np.array(p, float)
    margined[2] *= factor
    margined[[0, 1, 3]] /= factor
    return margined


def shear_factor(altitude_m, shear_scale):
    """The density scale's factor at ``altitude_m`` under ``p``'s ``density_shear_scale``:
    ``1 + (shear_scale - 1)`` per km above :data:`SHEAR_BASE_ALTITUDE_M` (1: no shear)."""
    return 1.0 + (shear_scale - 1.0) * (altitude_m - SHEAR_BASE_ALTITUDE_M) / 1000.0


@dataclass(frozen=True)
class Forces:
    """Everything the equations of motion need at one point, in SI."""

    thrust_n: object
    isp_s: object
    lift_n: object
    drag_n: object
    density_kgpm3: object
    dynamic_pressure_pa: object
    mach: object
    gravity_mps2: object


def _is_zero(value):
    """True for a plain number 0 (still air), so that the still-air expressions stay as they were."""
    return isinstance(value, (int, float)) and value == 0


def forces(vehicle, altitude_m, speed_mps, alpha_rad, throttle, p, gust_alpha_rad=0.0):
    """Forces on ``vehicle`` at a flight condition, with dispersion vector ``p``.

    ``gust_alpha_rad``: a vertical gust's change of the angle of attack the
    airframe and the inlet see, w / V (:mod:`.turbulence`); 0 in still air.
    """
    rho = p[2] * shear_factor(altitude_m, p[5]) * density_kgpm3(altitude_m)
    mach = speed_mps / speed_of_sound_mps(altitude_m)
    q = 0.5 * rho * speed_mps**2
    aero_alpha = alpha_rad if _is_zero(gust_alpha_rad) else alpha_rad + gust_alpha_rad
    cl, cd = vehicle.coefficients(mach, aero_alpha)
    thrust, isp = vehicle.thrust_isp(mach, aero_alpha, throttle, rho, speed_mps)
    radius_ratio = EARTH_RADIUS_M / (EARTH_RADIUS_M + altitude_m)
    return Forces(
        thrust_n=p[3] * thrust,
        isp_s=p[4] * isp,  # the fuel flow is T / (Isp g0): dispersed apart from the thrust
        lift_n=q * vehicle.reference_area_m2 * p[0] * cl,
        drag_n=q * vehicle.reference_area_m2 * p[1] * cd,
        density_kgpm3=rho,
        dynamic_pressure_pa=q,
        mach=mach,
        gravity_mps2=G0_MPS2 * radius_ratio**2,
    )


def time_domain_rhs(vehicle, x_si, u, p, gust_mps=0.0):
    """Eq. (1): d/dt of ``[altitude m, speed m/s, flight-path rad, mass kg]``.

    ``gust_mps``: a vertical gust, seen as the angle-of-attack change w / V (see :func:`forces`).
    """
    h, v, gamma, m = x_si[0], x_si[1], x_si[2], x_si[3]
    alpha, phi = u[0], u[1]
    F = forces(vehicle, h, v, alpha, phi, p, 0.0 if _is_zero(gust_mps) else gust_mps / v)
    r = EARTH_RADIUS_M + h
    return ca.vertcat(
        v * ca.sin(gamma),
        (F.thrust_n * ca.cos(alpha) - F.drag_n) / m - F.gravity_mps2 * ca.sin(gamma),
        (
            (F.thrust_n * ca.sin(alpha) + F.lift_n) / m
            - F.gravity_mps2 * ca.cos(gamma)
            + v**2 / r * ca.cos(gamma)
        )
        / v,
        -F.thrust_n / (F.isp_s * G0_MPS2),
    )


def si_from_normalised(vehicle, x):
    """``[R, V, gamma, mu]`` to ``[h m, v m/s, gamma rad, m kg]``.

    Takes a CasADi vector, or a NumPy array with the four states along axis 0.
    """
    rows = (x[0] - 1.0) * EARTH_RADIUS_M, x[1] * VELOCITY_UNIT_MPS, x[2], x[3] * vehicle.initial_mass_kg
    return _stacked(x, rows)


def normalised_from_si(vehicle, x_si):
    """``[h m, v m/s, gamma rad, m kg]`` to ``[R, V, gamma, mu]`` (vector or array)."""
    rows = (
        1.0 + x_si[0] / EARTH_RADIUS_M,
        x_si[1] / VELOCITY_UNIT_MPS,
        x_si[2],
        x_si[3] / vehicle.initial_mass_kg,
    )
    return _stacked(x_si, rows)


def _stacked(like, rows):
    """``rows`` along axis 0, as ``like`` is: a NumPy array (of a vector, by ``np.array``: the same
    numbers as ``np.stack``, at a fifth of its cost), else a CasADi column."""
    if isinstance(like, np.ndarray):
        return np.array(rows) if like.ndim == 1 else np.stack(rows)
    return ca.vertcat(*rows)


def _si_rates_to_normalised(vehicle, rates_si):
    scale = ca.vertcat(1 / EARTH_RADIUS_M, 1 / VELOCITY_UNIT_MPS, 1.0, 1 / vehicle.initial_mass_kg)
    return TIME_UNIT_S * scale * rates_si


def normalised_accelerations(vehicle, x, u, p):
    """Eq. (5): ``(a_T, a_L)``, thrust-and-drag and lift accelerations in g0."""
    x_si = si_from_normalised(vehicle, x)
    F = forces(vehicle, x_si[0], x_si[1], u[0], u[1], p)
    weight = x_si[3] * G0_MPS2
    a_t = (F.thrust_n * ca.cos(u[0]) - F.drag_n) / weight
    a_l = (F.thrust_n * ca.sin(u[0]) + F.lift_n) / weight
    return a_t, a_l


def normalised_rhs(vehicle, x, u, p):
    """Eq. (7): d/dtau of ``[R, V, gamma, mu]``, by the chain rule from eq. (1)."""
    return _si_rates_to_normalised(vehicle, time_domain_rhs(vehicle, si_from_normalised(vehicle, x), u, p))


def energy(x):
    """Eq. (8): normalised specific energy E = V^2/2 - 1/R."""
    return x[1] ** 2 / 2 - 1 / x[0]


def energy_rate(vehicle, x, u, p):
    """Eq. (9): dE/dtau = V a_T. Guidance in E is valid only while it is > 0."""
    a_t, _ = normalised_accelerations(vehicle, x, u, p)
    return x[1] * a_t


def energy_rhs(vehicle, x, u, p):
    """Eq. (9): d/dE of ``[R, V, gamma, mu]``."""
    return normalised_rhs(vehicle, x, u, p) / energy_rate(vehicle, x, u, p)


def dynamic_pressure_pa(vehicle, x, p):
    """Dynamic pressure (Pa) at a normalised state: the density of :func:`forces`, its shear included.

    The shear's factor multiplies last, so that without a shear (a factor of exactly 1) the value and
    its derivatives are the bits they were before the factor was added.
    """
    x_si = si_from_normalised(vehicle, x)
    return 0.5 * p[2] * density_kgpm3(x_si[0]) * x_si[1] ** 2 * shear_factor(x_si[0], p[5])


def state_from_si(vehicle, altitude_m, velocity_mps, flight_path_deg, mass_kg):
    """Normalised state as a NumPy array from named SI values."""
    return np.array(
        [
            1.0 + altitude_m / EARTH_RADIUS_M,
            velocity_mps / VELOCITY_UNIT_MPS,
            np.radians(flight_path_deg),
            mass_kg / vehicle.initial_mass_kg,
        ]
    )


def energy_of_si(altitude_m, velocity_mps):
    """Normalised energy of an altitude (m) and speed (m/s)."""
    return (velocity_mps / VELOCITY_UNIT_MPS) ** 2 / 2 - 1 / (1.0 + altitude_m / EARTH_RADIUS_M)


def rk4_step(f, x, h):
    """One classical Runge-Kutta step of ``dx/dt = f(x)``; numeric arrays or CasADi expressions alike."""
    k1 = f(x)
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


class FastCall:
    """A dense CasADi function called through a fixed buffer: about 1 us a call instead of 35.

    For the integrator's right-hand side, called tens of thousands of times
    per flight with small arrays, where converting arguments to and from
    CasADi's matrices costs 20 times the evaluation. Same virtual machine,
    so the results are bit-identical. Each thread gets its own buffer, so
    one object may serve threads that fly at the same time (Dask workers).
    """

    def __init__(self, function):
        self._function = function
        self._local = threading.local()

    def _buffers(self):
        f = self._function
        args = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        outs = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        buffer, evaluate = f.buffer()
        for i, a in enumerate(args):
            buffer.set_arg(i, memoryview(a))
        for i, r in enumerate(outs):
            buffer.set_res(i, memoryview(r))
        shapes = [f.size_out(i) for i in range(f.n_out())]
        self._local.state = (args, outs, buffer, evaluate, shapes)  # the buffer outlives its evaluator
        return self._local.state

    def __call__(self, *args):
        """The first output, as a new flat array."""
        state = getattr(self._local, "state", None) or self._buffers()
        for buffer, value in zip(state[0], args):
            buffer[:] = value
        state[3]()
        return state[1][0].copy()

    def outputs(self, *args):
        """Every output as a new array shaped as CasADi's; arguments of any shape (column-major)."""
        state = self._evaluate(args)
        return [r.reshape(shape, order="F").copy() for r, shape in zip(state[1], state[4])]

    def scalar(self, index, *args):
        """Output ``index``'s first entry, as a float: one figure without copying the others."""
        return float(self._evaluate(args)[1][index][0])

    def first(self, *args):
        """The first output alone, shaped as CasADi's: :meth:`outputs`' first (an integrator's
        states, without its empty outputs)."""
        state = self._evaluate(args)
        return state[1][0].reshape(state[4][0], order="F").copy()

    def _evaluate(self, args):
        state = getattr(self._local, "state", None) or self._buffers()
        for buffer, value in zip(state[0], args, strict=True):
            if buffer.size:  # an integrator's unused inputs are empty
                buffer[:] = value if np.ndim(value) < 2 else np.ravel(value, order="F")
        state[3]()
        if state[2].ret():
            raise RuntimeError(f"{self._function.name()} returned {state[2].ret()}")
        return state


#: the C compiler's flags for the small functions a flight calls every cycle: the same bits as
#: CasADi's virtual machine (no contraction), built in a second or so
FAST_CFLAGS = ("-O1", "-ffp-contract=off")


def compiled_call(function):
    """``function`` through a :class:`FastCall`, as generated C where a C compiler is found.

    For the functions a flight evaluates every cycle in CasADi's virtual machine (the atmosphere,
    the Jacobians of eq. 1, its outputs): the same operations in the same order, so the same
    bits, at a fraction of the cost; the virtual machine itself without a compiler.
    """
    return FastCall(external(function, flags=FAST_CFLAGS) if compiler() else function)


@functools.cache
def atmosphere_fast():
    """The standard atmosphere ``h -> (rho, a)`` (:data:`.atmosphere.atmosphere_function`),
    :func:`compiled_call`-ed once a process."""
    return compiled_call(atmosphere_function)


class Dynamics:
    """Compiled numeric functions of one vehicle's equations of motion.

    Attributes are CasADi functions of ``(x, u, p)``: ``time_si`` (eq. 1),
    ``normalised`` (eq. 7), ``energy`` (eq. 9) and ``outputs`` (q Pa, Mach,
    dE/dtau, thrust N, L/D).
    """

    def __init__(self, vehicle):
        self.vehicle = vehicle
        x, u, p = ca.SX.sym("x", 4), ca.SX.sym("u", 2), ca.SX.sym("p", len(DISPERSION_NAMES))
        self.x, self.u, self.p = x, u, p
        args, names = [x, u, p], ["x", "u", "p"]
        self.time_si = ca.Function("time_si", args, [time_domain_rhs(vehicle, x, u, p)], names, ["xdot"])
        self.normalised = ca.Function("normalised", args, [normalised_rhs(vehicle, x, u, p)], names, ["xdot"])
        self.energy = ca.Function("energy_rhs", args, [energy_rhs(vehicle, x, u, p)], names, ["dxdE"])
        x_si = si_from_normalised(vehicle, x)
        F = forces(vehicle, x_si[0], x_si[1], u[0], u[1], p)
        self.outputs = ca.Function(
            "outputs",
            args,
            [F.dynamic_pressure_pa, F.mach, energy_rate(vehicle, x, u, p), F.thrust_n, F.lift_n / F.drag_n],
            names,
            ["q_pa", "mach", "dEdtau", "thrust_n", "lift_over_drag"],
        )

    @cached_property
    def time_si_gust(self):
        """``time_si`` with a vertical gust (m/s) as a fourth input: the truth plant's in turbulence."""
        w = ca.SX.sym("w")
        rhs = time_domain_rhs(self.vehicle, self.x, self.u, self.p, w)
        return ca.Function("time_si_gust", [self.x, self.u, self.p, w], [rhs], ["x", "u", "p", "w"], ["xdot"])

    @cached_property
    def time_si_fast(self):
        """``time_si`` through a :class:`FastCall` buffer, for integrators (one per object)."""
        return FastCall(self.time_si)

    @cached_property
    def sensitivity_fast(self):
        """d(eq. 1)/dp at ``(x, u, p)`` (SI state), through a :class:`FastCall` buffer: the estimator's."""
        jacobian = ca.densify(ca.jacobian(self.time_si(self.x, self.u, self.p), self.p))
        return compiled_call(ca.Function("dfdp", [self.x, self.u, self.p], [jacobian]))

    @cached_property
    def state_jacobian_fast(self):
        """d(eq. 1)/dx at ``(x, u, p)`` (SI state), through a :class:`FastCall` buffer: the state filter's."""
        jacobian = ca.densify(ca.jacobian(self.time_si(self.x, self.u, self.p), self.x))
        return compiled_call(ca.Function("dfdx", [self.x, self.u, self.p], [jacobian]))

    @cached_property
    def outputs_fast(self):
        """``outputs`` through a :class:`FastCall` buffer (``.outputs(x, u, p)`` for all five)."""
        return compiled_call(self.outputs)
