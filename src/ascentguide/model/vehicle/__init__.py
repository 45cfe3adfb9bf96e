"""Vehicle models: the protocol, aerodynamic fits and tables, the scramjet."""

from .aero import KeshmiriAero, TableAero, WangStengelAero
from .base import Aerodynamics, Propulsion, Vehicle
from .ghv import GHV_INITIAL_MASS_KG, GHV_REFERENCE_AREA_M2, PointMassVehicle, ghv
from .propulsion import PAPER_C_T_TERMS, PAPER_ISP_TERMS, PaperScramjet, Scramjet

__all__ = [
    "Aerodynamics",
    "Propulsion",
    "Vehicle",
    "KeshmiriAero",
    "WangStengelAero",
    "TableAero",
    "PaperScramjet",
    "Scramjet",
    "PAPER_C_T_TERMS",
    "PAPER_ISP_TERMS",
    "PointMassVehicle",
    "ghv",
    "GHV_INITIAL_MASS_KG",
    "GHV_REFERENCE_AREA_M2",
]
