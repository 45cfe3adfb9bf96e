"""Vertical turbulence for the truth plant: the Dryden model of MIL-F-8785C, one seeded stream per flight.

The vertical gust ``w`` (m/s) is white noise through the forming filter

    H_w(s) ~ (1 + sqrt(3) T s) / (1 + T s)^2,   T = L_w / V,

scaled to the stationary standard deviation ``sigma_w``. Its autocorrelation
is the Dryden one, R(tau) = sigma_w^2 (1 - tau / (2 T)) exp(-tau / T)
(MIL-F-8785C, 3.7.2.1); the tests check it. Above 2000 ft the scale length is
L_w = 1750 ft, and ``sigma_w`` is the high-altitude intensity for a
probability of exceedance (MIL-F-8785C, figure 7: light 1e-2, moderate 1e-3,
severe 1e-5). The figure ends at 80 000 ft; above, its 80 000 ft values are
held (an assumption: the standard has no data there).

The gust reaches the vehicle as a change of the aerodynamic angle of attack,
``w / V`` (the thrust stays on the body axis). At this vehicle's speeds a gust
of metres per second is a few hundredths of a degree.

The filter's two states are advanced exactly over each step, with ``T`` at the
step's speed, so the stream is the same for any step length in distribution:
its double pole gives the transition matrix and the discrete noise's
covariance in closed form (the latter through the regularised incomplete gamma
function, exact for short steps too; the tests check both against Van Loan's
matrix exponential).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import gammainc

FT = 0.3048  # m
#: MIL-F-8785C's high-altitude scale length of the vertical gust (Dryden, above 2000 ft)
SCALE_LENGTH_M = 1750.0 * FT
#: MIL-F-8785C figure 7: sigma_w (ft/s) against altitude (ft), one row per probability of exceedance
INTENSITY_ALTITUDES_FT = (500, 1750, 3750, 7500, 15000, 25000, 35000, 45000, 55000, 65000, 75000, 80000)
INTENSITY_FT_S = {
    2e-1: (3.2, 2.2, 1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    1e-1: (4.2, 3.6, 3.3, 1.6, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    1e-2: (6.6, 6.9, 7.4, 6.7, 4.6, 2.7, 0.4, 0.0, 0.0, 0.0, 0.0, 0.0),
    1e-3: (8.6, 9.6, 10.6, 10.1, 8.0, 6.6, 5.0, 4.2, 2.7, 0.0, 0.0, 0.0),
    1e-4: (11.8, 13.0, 16.0, 15.1, 11.6, 9.7, 8.1, 8.2, 7.9, 4.9, 3.2, 2.1),
    1e-5: (15.6, 17.6, 23.0, 23.6, 22.1, 20.0, 16.0, 15.1, 12.1, 7.9, 6.2, 5.1),
    1e-6: (18.7, 21.5, 28.4, 30.2, 30.7, 31.0, 25.2, 23.1, 17.5, 10.7, 8.4, 7.2),
}
#: the standard's names for three of the probabilities
SEVERITY = {"light": 1e-2, "moderate": 1e-3, "severe": 1e-5}


def intensity_mps(altitude_m, probability):
    """MIL-F-8785C's high-altitude ``sigma_w`` (m/s) at ``altitude_m`` for a probability of exceedance."""
    if probability not in INTENSITY_FT_S:
        raise ValueError(f"probability of exceedance: one of {sorted(INTENSITY_FT_S)}, not {probability}")
    altitude_ft = float(altitude_m) / FT
    return FT * float(np.interp(altitude_ft, INTENSITY_ALTITUDES_FT, INTENSITY_FT_S[probability]))


@dataclass(frozen=True)
class Turbulence:
    """Vertical Dryden turbulence: its intensity and scale length.

    Attributes
    ----------
    probability : float
        The probability of exceedance whose intensity is flown (MIL-F-8785C figure 7,
        by altitude); ignored when ``sigma_w_mps`` is given.
    sigma_w_mps : float or None
        A fixed intensity at every altitude instead.
    scale_length_m : float
        L_w; MIL-F-8785C's 1750 ft by default.
    """

    probability: float = SEVERITY["moderate"]
    sigma_w_mps: float | None = None
    scale_length_m: float = SCALE_LENGTH_M

    def sigma_mps(self, altitude_m):
        """The intensity flown at ``altitude_m``."""
        if self.sigma_w_mps is not None:
            return float(self.sigma_w_mps)
        return intensity_mps(altitude_m, self.probability)

    def stream(self, seed):
        """A flight's gusts: a :class:`GustStream` of its own random stream."""
        return GustStream(self, np.random.default_rng(seed))


def discretised(time_constant_s, dt_s):
    """``(Ad, Qd)``: the filter's states (unit white noise in) advanced exactly over ``dt_s``.

    The filter x' = A x + B n, A = [[0, 1], [-a^2, -2a]], B = [0, a^2], a = 1 / T, has a double
    pole at -a: exp(A h) = e^(-a h) [[1 + a h, h], [-a^2 h, 1 - a h]], and the noise's covariance
    over the step is a^4 times the integrals I_k = int_0^h s^k e^(-2 a s) ds of its entries,
    I_k = k! P(k + 1, 2 a h) / (2 a)^(k + 1) (P the regularised lower incomplete gamma function).
    The output is C x, C = [1, sqrt(3) T], with stationary variance C P C' = a.
    """
    a, h = 1.0 / time_constant_s, float(dt_s)
    decay = np.exp(-a * h)
    Ad = decay * np.array([[1.0 + a * h, h], [-(a**2) * h, 1.0 - a * h]])
    i0, i1, i2 = (
        gammainc([1.0, 2.0, 3.0], 2.0 * a * h) * np.array([1.0, 1.0, 2.0]) / (2.0 * a) ** np.arange(1, 4)
    )
    q12 = i1 - a * i2
    Qd = a**4 * np.array([[i2, q12], [q12, i0 - 2.0 * a * i1 + a**2 * i2]])
    return Ad, Qd


def _cholesky(m):
    """The lower Cholesky factor of a 2 x 2 positive-definite matrix."""
    l11 = np.sqrt(m[0, 0])
    l21 = m[1, 0] / l11
    return np.array([[l11, 0.0], [l21, np.sqrt(max(m[1, 1] - l21**2, 0.0))]])


class GustStream:
    """The vertical gust of one flight, sampled forward in time; the filter's state carries over."""

    def __init__(self, turbulence, rng):
        self.turbulence, self.rng = turbulence, rng
        self._state = None  # the filter's states (unit white noise in; the gain is applied to its output)

    def samples(self, dt_s, count, altitude_m, speed_mps):
        """The gust (m/s) at ``count`` + 1 instants ``dt_s`` apart, the first the last one given before.

        ``altitude_m`` and ``speed_mps`` set the intensity and T = L_w / V for these steps.
        """
        T = self.turbulence.scale_length_m / max(float(speed_mps), 1.0)
        a = 1.0 / T
        gain = self.turbulence.sigma_mps(altitude_m) / np.sqrt(a)  # C P C' = a
        if self._state is None:  # start stationary: P = diag(a / 4, a^3 / 4)
            self._state = np.sqrt([a / 4, a**3 / 4]) * self.rng.standard_normal(2)
        Ad, Qd = discretised(T, dt_s)
        L = _cholesky(Qd)
        c = np.array([1.0, np.sqrt(3.0) * T])
        noise = self.rng.standard_normal((count, 2)) @ L.T  # the same draws as one pair a step
        states = np.empty((count + 1, 2))
        x = states[0] = self._state
        for k in range(count):
            x = states[k + 1] = Ad @ x + noise[k]
        self._state = x
        return gain * (c[0] * states[:, 0] + c[1] * states[:, 1])  # c @ x of each: the same numbers
