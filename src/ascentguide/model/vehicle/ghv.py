"""The winged-cone Generic Hypersonic Vehicle (NASA TM-102610)."""

from __future__ import annotations

from dataclasses import dataclass, field

from .aero import KeshmiriAero
from .propulsion import PaperScramjet

GHV_REFERENCE_AREA_M2 = 334.73  # m^2 (3603 ft^2)
GHV_INITIAL_MASS_KG = 110_000.0  # kg, the paper's full-scale weight


@dataclass
class PointMassVehicle:
    """A vehicle assembled from an aerodynamic and a propulsion model."""

    aerodynamics: object = field(default_factory=KeshmiriAero)
    propulsion: object = field(default_factory=PaperScramjet)
    reference_area_m2: float = GHV_REFERENCE_AREA_M2
    initial_mass_kg: float = GHV_INITIAL_MASS_KG
    name: str = "ghv"

    def coefficients(self, mach, alpha_rad):
        return self.aerodynamics.coefficients(mach, alpha_rad)

    def thrust_isp(self, mach, alpha_rad, throttle, density_kgpm3, speed_mps):
        return self.propulsion.thrust_isp(mach, alpha_rad, throttle, density_kgpm3, speed_mps)


def ghv(aerodynamics=None):
    """The GHV with the paper's scramjet; Keshmiri aerodynamics by default."""
    return PointMassVehicle(aerodynamics=aerodynamics or KeshmiriAero())
