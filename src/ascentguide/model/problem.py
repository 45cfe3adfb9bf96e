"""The optimal-control problem of eq. (11), shared by the optimiser and guidance.

In the energy domain, with the normalised state ``x = [R, V, gamma, mu]``
and control ``u = [alpha rad, throttle]``:

    min  J = integral_{E0}^{Ef} g(x, u) dE,   g = -dmu/dE >= 0   (fuel)
    s.t. dx/dE = f(x, u; p),  x(E0) = x0,
         W(x(Ef)) = [R - R_f, gamma - gamma_f] = 0,
         C(x) = q / q_max - 1 <= 0,
         alpha_min <= alpha <= alpha_max,  throttle_min <= throttle <= throttle_max.

E_f is fixed by the target altitude and speed, so the terminal conditions
name altitude and flight-path angle only: at fixed E_f, R_f fixes V_f, and
asking for both would state one condition twice (a singular linear system).

The problem also owns the scaling that every solver uses: ``z = (x - x_offset)
/ x_scale`` and ``w = u / u_scale`` keep all unknowns O(1).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

import casadi as ca
import numpy as np

from .constants import EARTH_RADIUS_M
from .dynamics import (
    NOMINAL_DISPERSION,
    Dynamics,
    dynamic_pressure_pa,
    energy,
    energy_of_si,
    energy_rate,
    energy_rhs,
    state_from_si,
)
from .vehicle import ghv

# Scaling of the normalised state and control (see module docstring).
X_OFFSET = np.array([1.0, 0.0, 0.0, 0.0])
X_SCALE = np.array([10_000.0 / EARTH_RADIUS_M, 0.1, 0.05, 0.05])  # 10 km, 790 m/s, 2.9 deg, 5.5 t
U_SCALE = np.array([0.1, 1.0])  # 5.7 deg, full throttle
MIN_ENERGY_RATE = 1e-3  # dE/dtau floor for E to stay a valid independent variable
# Box on the normalised state that every solver iterate stays inside: it keeps
# IPOPT away from dE/dtau = 0, where the energy-domain equations are singular.
X_LOWER = np.array([1.0 + 2_000.0 / EARTH_RADIUS_M, 300.0 / 7904.4, np.radians(-30.0), 0.5])
X_UPPER = np.array([1.0 + 80_000.0 / EARTH_RADIUS_M, 4000.0 / 7904.4, np.radians(30.0), 1.0])


@dataclass
class AscentProblem:
    """The fuel-optimal ascent problem, eq. (11), in named SI quantities.

    Parameters
    ----------
    vehicle : PointMassVehicle
        Aerodynamics, engine, reference area and mass (the winged-cone GHV by default).
    initial_altitude_m, initial_velocity_mps, initial_flight_path_deg : float
        The state at E0 (Table 1: 20 km, 1000 m/s, 0 deg).
    initial_mass_kg : float or None
        Defaults to the vehicle's initial mass.
    target_altitude_m, target_velocity_mps, target_flight_path_deg : float
        The state at E_f (Table 1: 35 km, 2000 m/s, 0 deg). Altitude and speed
        fix E_f; altitude and flight-path angle are the conditions W.
    q_max_pa : float
        Dynamic-pressure limit (140 kPa).
    alpha_min_deg, alpha_max_deg, throttle_min, throttle_max : float
        Control bounds.
    dispersion : array_like
        Values of ``p`` (see :data:`ascentguide.dynamics.DISPERSION_NAMES`).
    vehicle_key : str or None
        A text that identifies the vehicle, for the caches of compiled functions (None: not cached).

    Examples
    --------
    >>> from ascentguide import AscentProblem
    >>> problem = AscentProblem(target_altitude_m=33_000.0, q_max_pa=120_000.0)
    >>> round(problem.q_max_pa)
    120000
    """

    vehicle: object = field(default_factory=ghv)
    initial_altitude_m: float = 20_000.0
    initial_velocity_mps: float = 1_000.0
    initial_flight_path_deg: float = 0.0
    initial_mass_kg: float | None = None
    target_altitude_m: float = 35_000.0
    target_velocity_mps: float = 2_000.0
    target_flight_path_deg: float = 0.0
    q_max_pa: float = 140_000.0
    alpha_min_deg: float = 0.0
    alpha_max_deg: float = 12.0
    throttle_min: float = 0.0
    throttle_max: float = 1.0
    dispersion: np.ndarray = field(default_factory=lambda: NOMINAL_DISPERSION.copy())
    #: a text that names the vehicle (its scenario table), or None: with it, :meth:`signature`
    vehicle_key: str | None = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        if self.initial_mass_kg is None:
            self.initial_mass_kg = self.vehicle.initial_mass_kg
        self.dispersion = np.asarray(self.dispersion, float)
        key = self.symbolic_key()
        if key is None or key not in _SYMBOLIC:
            self.dynamics = Dynamics(self.vehicle)
            self._build()
            if key is not None:
                _SYMBOLIC[key] = {name: getattr(self, name) for name in SYMBOLIC_PIECES}
        else:  # a problem of the same vehicle, limit and target: its functions are these
            self.__dict__.update(_SYMBOLIC[key])

    def symbolic_key(self):
        """What the symbolic functions depend on (not the initial state, nor ``p``); None without a key."""
        if self.vehicle_key is None:
            return None
        return (
            self.vehicle_key,
            float(self.q_max_pa),
            float(self.target_altitude_m),
            float(self.target_flight_path_deg),
        )

    def signature(self):
        """Everything that defines the problem but ``p``, as a hashable key; None without a vehicle key.

        Guidance built on the problem's symbolic functions, which take ``p`` as
        an input, can be shared by two problems of one signature.
        """
        if self.vehicle_key is None:
            return None
        names = [f.name for f in fields(self) if f.name not in ("vehicle", "dispersion", "vehicle_key")]
        return (self.vehicle_key, *(float(getattr(self, n)) for n in names))

    def starting_at(self, altitude_m, velocity_mps, flight_path_deg, mass_kg, dispersion):
        """This problem flown from another initial state with another ``p``: the problem a re-plan
        or a hindsight from mid-flight solves."""
        return replace(
            self,
            initial_altitude_m=float(altitude_m),
            initial_velocity_mps=float(velocity_mps),
            initial_flight_path_deg=float(flight_path_deg),
            initial_mass_kg=float(mass_kg),
            dispersion=np.array(dispersion, float),  # a copy: the caller's may change
        )

    # -- boundary values ---------------------------------------------------
    @property
    def x0(self):
        """Normalised initial state."""
        return state_from_si(
            self.vehicle,
            self.initial_altitude_m,
            self.initial_velocity_mps,
            self.initial_flight_path_deg,
            self.initial_mass_kg,
        )

    @property
    def e0(self):
        return float(energy(self.x0))

    @property
    def ef(self):
        return float(energy_of_si(self.target_altitude_m, self.target_velocity_mps))

    @property
    def target_radius(self):
        return 1.0 + self.target_altitude_m / EARTH_RADIUS_M

    @property
    def u_lower(self):
        return np.array([np.radians(self.alpha_min_deg), self.throttle_min])

    @property
    def u_upper(self):
        return np.array([np.radians(self.alpha_max_deg), self.throttle_max])

    @property
    def x_target(self):
        """Normalised target state, at the initial mass."""
        return state_from_si(
            self.vehicle,
            self.target_altitude_m,
            self.target_velocity_mps,
            self.target_flight_path_deg,
            self.initial_mass_kg,
        )

    def plainly_infeasible(self):
        """Why no trajectory can exist, for a reason that needs no solve; None if none is plain.

        Checked: both ends inside the state box every solver keeps to, both
        ends' dynamic pressure within q_max, and at each end an angle of attack
        at full throttle where energy still rises (thrust above drag).
        """
        ends = (("initial", self.x0), ("target", self.x_target))
        for name, x in ends:
            if np.any(x < X_LOWER) or np.any(x > X_UPPER):
                return (
                    f"the {name} state leaves the box of altitude 2 to 80 km, speed 300 to 4000 m/s "
                    "and flight path -30 to 30 deg where the model is used"
                )
        for name, x in ends:
            q = float(dynamic_pressure_pa(self.vehicle, x, self.dispersion))
            if q > self.q_max_pa:
                limit = self.q_max_pa / 1e3
                return f"the {name} state's dynamic pressure {q / 1e3:.1f} kPa is above q_max {limit:.1f} kPa"
        alphas = np.linspace(self.u_lower[0], self.u_upper[0], 25)
        for name, x in ends:
            rates = [float(self.energy_rate(x, [a, self.throttle_max], self.dispersion)) for a in alphas]
            if max(rates) <= MIN_ENERGY_RATE:
                return (
                    f"at the {name} state the engine's full-throttle thrust is below the drag at every alpha "
                    f"from {self.alpha_min_deg:g} to {self.alpha_max_deg:g} deg: energy cannot rise there"
                )
        return None

    # -- symbolic pieces ---------------------------------------------------
    def _build(self):
        """The problem's CasADi functions, :data:`SYMBOLIC_PIECES` (0.15 s, shared by problems of one key)."""
        v = self.vehicle
        x, u, p = ca.SX.sym("x", 4), ca.SX.sym("u", 2), ca.SX.sym("p", len(NOMINAL_DISPERSION))
        self.x_sym, self.u_sym, self.p_sym = x, u, p
        f = energy_rhs(v, x, u, p)
        args, names = [x, u, p], ["x", "u", "p"]
        #: dx/dE, eq. (9)
        self.f = ca.Function("f", args, [f], names, ["dxdE"])
        #: fuel integrand g = -dmu/dE
        self.g = ca.Function("g", args, [-f[3]], names, ["g"])
        q_max, radius, flight_path = ca.SX.sym("q_max_pa"), ca.SX.sym("R_f"), ca.SX.sym("gamma_f")
        #: C with the limit an input: what one NLP solved for many limits builds on
        self.c_of_limit = ca.Function(
            "c_of_limit",
            [x, p, q_max],
            [dynamic_pressure_pa(v, x, p) / q_max - 1.0],
            ["x", "p", "q_max_pa"],
            ["c"],
        )
        #: path constraint C = q/q_max - 1 and the energy-rate guard
        self.c = ca.Function("c", [x, p], [self.c_of_limit(x, p, self.q_max_pa)], ["x", "p"], ["c"])
        self.energy_rate = ca.Function("dEdtau", args, [energy_rate(v, x, u, p)], names, ["dEdtau"])
        #: W with the target an input (its normalised radius and flight path, rad)
        self.w_of_target = ca.Function(
            "W_of_target",
            [x, radius, flight_path],
            [ca.vertcat((x[0] - radius) / X_SCALE[0], (x[2] - flight_path) / X_SCALE[2])],
            ["x", "R_f", "gamma_f"],
            ["W"],
        )
        #: terminal conditions W, scaled to O(1) like the state
        self.w = ca.Function("W", [x], [self.w_of_target(x, *self.target_values)], ["x"], ["W"])

    @property
    def target_values(self):
        """``(R_f, gamma_f rad)``: the target's values in :attr:`w_of_target`."""
        return self.target_radius, float(np.radians(self.target_flight_path_deg))


#: the attributes :meth:`AscentProblem._build` makes, shared by the problems of one symbolic key
SYMBOLIC_PIECES = (
    "dynamics",
    "x_sym",
    "u_sym",
    "p_sym",
    "f",
    "g",
    "c_of_limit",
    "c",
    "energy_rate",
    "w_of_target",
    "w",
)
#: the symbolic pieces built in this process, by :meth:`AscentProblem.symbolic_key`
_SYMBOLIC = {}
