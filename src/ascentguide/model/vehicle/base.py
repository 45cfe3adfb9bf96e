"""The vehicle protocol: what the equations of motion need from a vehicle.

All methods take and return CasADi expressions (or floats), with the angle of
attack in radians and everything else in SI. A user's own vehicle needs only
these five members; see ``examples/custom_vehicle.py``.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable


@runtime_checkable
class Aerodynamics(Protocol):
    """Lift and drag coefficients of the basic vehicle."""

    def coefficients(self, mach, alpha_rad):
        """Return ``(CL, CD)`` at a Mach number and angle of attack (rad)."""


@runtime_checkable
class Propulsion(Protocol):
    """Thrust and specific impulse of the engine."""

    def thrust_isp(self, mach, alpha_rad, throttle, density_kgpm3, speed_mps):
        """Return ``(thrust N, specific impulse s)``."""


@runtime_checkable
class Vehicle(Protocol):
    """A point-mass launch vehicle in the longitudinal plane."""

    name: str
    reference_area_m2: float
    initial_mass_kg: float

    def coefficients(self, mach, alpha_rad):
        """Return ``(CL, CD)``."""

    def thrust_isp(self, mach, alpha_rad, throttle, density_kgpm3, speed_mps):
        """Return ``(thrust N, specific impulse s)``."""
