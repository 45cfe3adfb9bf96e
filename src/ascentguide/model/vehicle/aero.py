"""Aerodynamic models: closed-form fits and user tables.

Caveats (``docs/vehicle.md``): the Keshmiri fit is published for Mach 4 to 24
and alpha 0 to 12 deg; the flight starts near Mach 3.4, so the first seconds
are an extrapolation. The fit is not valid at negative alpha (CD < 0 below
about -1.5 deg for M >= 6).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import casadi as ca
import numpy as np

from .tables import bspline, read_grid_csv

_DEG = 180.0 / math.pi

# Keshmiri, Colgren & Mirmirani (AIAA GNC 2005), hypersonic fit, alpha in degrees.
# Terms: 1, M, a, aM, M^2, a^2, (aM)^2, M^3, a^3, M^4, a^4, M^5, a^5
_KESHMIRI_CL = (
    -8.19e-2,
    4.70e-2,
    1.86e-2,
    -4.73e-4,
    -9.19e-3,
    -1.52e-4,
    5.99e-7,
    7.74e-4,
    4.08e-6,
    -2.93e-5,
    -3.91e-7,
    4.12e-7,
    1.30e-8,
)
_KESHMIRI_CD = (
    8.717e-2,
    -3.307e-2,
    3.179e-3,
    -1.250e-4,
    5.036e-3,
    -1.100e-3,
    1.405e-7,
    -3.658e-4,
    3.175e-4,
    1.274e-5,
    -2.985e-5,
    -1.705e-7,
    9.766e-7,
)


def _keshmiri_terms(mach, a):
    am = a * mach
    return (1.0, mach, a, am, mach**2, a**2, am**2, mach**3, a**3, mach**4, a**4, mach**5, a**5)


class KeshmiriAero:
    """The Keshmiri 2005 hypersonic fit of the winged-cone GHV (the default)."""

    name = "keshmiri2005"

    def coefficients(self, mach, alpha_rad):
        terms = _keshmiri_terms(mach, alpha_rad * _DEG)
        cl = sum(c * t for c, t in zip(_KESHMIRI_CL, terms))
        cd = sum(c * t for c, t in zip(_KESHMIRI_CD, terms))
        return cl, cd


class WangStengelAero:
    """Wang & Stengel (2000) closed form, fitted near Mach 15 (alpha in rad)."""

    name = "wang-stengel2000"

    def coefficients(self, mach, alpha_rad):
        cl = alpha_rad * (0.493 + 1.91 / mach)
        cd = 0.0082 * (171 * alpha_rad**2 + 1.15 * alpha_rad + 1) * (0.0012 * mach**2 - 0.054 * mach + 1)
        return cl, cd


class TableAero:
    """Aerodynamics from a Mach x alpha table, interpolated by cubic B-splines.

    The interpolant is a CasADi function, so it differentiates twice and
    compiles to C like the closed-form fits.

    Parameters
    ----------
    mach : array_like, shape (n_mach,)
        Strictly increasing Mach grid.
    alpha_deg : array_like, shape (n_alpha,)
        Strictly increasing angle-of-attack grid, degrees.
    cl, cd : array_like, shape (n_mach, n_alpha)
        Coefficients on the grid.
    """

    name = "table"

    def __init__(self, mach, alpha_deg, cl, cd):
        self.mach = np.asarray(mach, float)
        self.alpha_deg = np.asarray(alpha_deg, float)
        grid, labels = [self.mach, self.alpha_deg], ("mach", "alpha_deg")
        self._cl = bspline("cl", grid, cl, labels)
        self._cd = bspline("cd", grid, cd, labels)

    @classmethod
    def from_csv(cls, path):
        """Read a long-format CSV with columns ``mach, alpha_deg, cl, cd``; ValueError names what is wrong."""
        (mach, alpha), (cl, cd) = read_grid_csv(path, ("mach", "alpha_deg"), ("cl", "cd"))
        return cls(mach, alpha, cl, cd)

    @classmethod
    def sample(cls, aero, mach, alpha_deg):
        """Tabulate another aerodynamic model on a grid."""
        m, a = np.meshgrid(np.asarray(mach, float), np.asarray(alpha_deg, float), indexing="ij")
        cl, cd = aero.coefficients(m, np.radians(a))
        return cls(mach, alpha_deg, np.asarray(cl), np.asarray(cd))

    def to_csv(self, path):
        """Write the table in the format :meth:`from_csv` reads."""
        cl, cd = self._grid_values()
        with Path(path).open("w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(["mach", "alpha_deg", "cl", "cd"])
            for i, m in enumerate(self.mach):
                for j, a in enumerate(self.alpha_deg):
                    writer.writerow([repr(float(v)) for v in (m, a, cl[i, j], cd[i, j])])

    def _grid_values(self):
        m, a = np.meshgrid(self.mach, self.alpha_deg, indexing="ij")
        pts = np.vstack([m.ravel(), a.ravel()])
        return (np.asarray(self._cl(pts)).reshape(m.shape), np.asarray(self._cd(pts)).reshape(m.shape))

    def coefficients(self, mach, alpha_rad):
        point = ca.vertcat(mach, alpha_rad * _DEG)
        return self._cl(point), self._cd(point)
