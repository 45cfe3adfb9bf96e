"""The paper's scramjet model, eqs. (55) to (57)."""

from __future__ import annotations

import math

from ..constants import G0_MPS2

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
