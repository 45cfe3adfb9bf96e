"""The paper's scramjet model, eqs. (55) to (57), and scramjets of the same form with other fits or tables."""

from __future__ import annotations

import math

import casadi as ca

from ..constants import G0_MPS2
from .tables import bspline, read_grid_csv

_DEG = 180.0 / math.pi


class PaperScramjet:
    """T = 0.5 phi Isp rho v g0 C_T, with C_T(alpha, M) and Isp(phi, M).

    The angle of attack enters C_T in degrees, as in the paper. The mass flow
    is T / (Isp g0): the paper's eq. (1) drops g0, but its Isp is in seconds.
    """

    name = "paper-scramjet"

    def thrust_isp(self, mach, alpha_rad, throttle, density_kgpm3, speed_mps):
        alpha_deg = alpha_rad * _DEG
        c_t = -0.0012 * mach * alpha_deg**2 + 0.008 * alpha_deg + 1.4 - 0.1 * mach
        isp_s = -81.0 * mach**2 + 1004.0 * mach - 52.0 + 100.0 * throttle
        thrust_n = 0.5 * throttle * isp_s * density_kgpm3 * speed_mps * G0_MPS2 * c_t
        return thrust_n, isp_s


#: The paper's thrust coefficient, eq. (56): (coefficient, power of Mach, power of alpha in degrees).
PAPER_C_T_TERMS = ((1.4, 0, 0), (-0.1, 1, 0), (0.008, 0, 1), (-0.0012, 1, 2))
#: The paper's specific impulse, eq. (57), s: (coefficient, power of Mach, power of the throttle).
PAPER_ISP_TERMS = ((-52.0, 0, 0), (1004.0, 1, 0), (-81.0, 2, 0), (100.0, 0, 1))


class Polynomial:
    """``f(x, y) = sum c x^i y^j`` over the terms ``(c, i, j)``: a fit written as data."""

    def __init__(self, terms):
        self.terms = tuple((float(c), int(i), int(j)) for c, i, j in terms)

    def __call__(self, x, y):
        total = 0.0
        for c, i, j in self.terms:
            total = total + c * x**i * y**j
        return total


class Scramjet:
    """An engine of the paper's form, T = 0.5 phi Isp rho v g0 C_T, with C_T and Isp of one's own.

    Parameters
    ----------
    thrust_coefficient : callable
        ``(mach, alpha_deg) -> C_T``.
    specific_impulse : callable
        ``(mach, throttle) -> Isp`` in seconds.
    name : str

    The mass flow is T / (Isp g0), as for :class:`PaperScramjet`. With the
    paper's fits (:meth:`from_fits` of :data:`PAPER_C_T_TERMS` and
    :data:`PAPER_ISP_TERMS`) it equals :class:`PaperScramjet` to rounding.
    """

    def __init__(self, thrust_coefficient, specific_impulse, name="scramjet"):
        self.thrust_coefficient, self.specific_impulse, self.name = thrust_coefficient, specific_impulse, name

    @classmethod
    def from_fits(cls, c_t_terms, isp_terms):
        """Polynomial fits: terms ``(c, power of Mach, power of alpha deg)`` and ``(c s, Mach, throttle)``."""
        return cls(Polynomial(c_t_terms), Polynomial(isp_terms), name="scramjet-fits")

    @classmethod
    def from_tables(cls, c_t_csv, isp_csv):
        """Tables from CSV: ``mach, alpha_deg, c_t`` and ``mach, throttle, isp_s``, full grids (B-splines)."""
        (mach, alpha), (c_t,) = read_grid_csv(c_t_csv, ("mach", "alpha_deg"), ("c_t",))
        (mach_isp, throttle), (isp,) = read_grid_csv(isp_csv, ("mach", "throttle"), ("isp_s",))
        c_t_f = bspline("c_t", (mach, alpha), c_t, ("mach", "alpha_deg"))
        isp_f = bspline("isp", (mach_isp, throttle), isp, ("mach", "throttle"))

        def thrust_coefficient(m, a):
            return c_t_f(ca.vertcat(m, a))

        def specific_impulse(m, phi):
            return isp_f(ca.vertcat(m, phi))

        return cls(thrust_coefficient, specific_impulse, name="scramjet-tables")

    def thrust_isp(self, mach, alpha_rad, throttle, density_kgpm3, speed_mps):
        c_t = self.thrust_coefficient(mach, alpha_rad * _DEG)
        isp_s = self.specific_impulse(mach, throttle)
        return 0.5 * throttle * isp_s * density_kgpm3 * speed_mps * G0_MPS2 * c_t, isp_s
