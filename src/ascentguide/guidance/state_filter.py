"""A Kalman filter of the navigated altitude, speed and flight path on the model's predictions.

The guidance plans from the state it believes. Taken raw, a navigation
report's white noise goes straight into every plan, and near the end into
the end game's predicted miss: with the stress envelope's 50 m of altitude
noise the predicted miss of one flight moved by +-50 m from cycle to cycle.
The altitude, though, follows from the speed and flight path (dh/dt =
V sin gamma), which the model integrates exactly, so the noise of successive
reports can be averaged over the model's prediction of each from the last.

Each cycle the filter predicts its estimate one cycle on: the model's
one-cycle prediction from the navigation state (the one the closed loop
integrates anyway, for the estimator and the gate), plus the filter's offset
from that state carried linearly, ``Phi = I + A dt + (A dt)^2 / 2`` with
``A`` the Jacobian of eq. (1) in the state (CasADi's, of the one dynamics
model). Its process noise is the gate's model error, an acceleration over
the cycle (1/2 a dt^2, a dt, a dt / V); its measurement noise, the declared
white noise, or half the innovations' robust spread where the navigation is
noisier than declared. The Gauss-Markov error and the bias are not
filtered: they persist, and the estimate follows them as it follows the
reports. The mass is not filtered.

With perfect navigation (no white noise) the filter is the report itself,
bit for bit.
"""

from __future__ import annotations

import numpy as np

from ..model.dynamics import energy_of_si

#: the filtered states: altitude, speed, flight path
FILTERED = slice(0, 3)


def cycle_transition(a_dt):
    """``Phi = I + A dt + (A dt)^2 / 2``, the filtered states' transition over a cycle, from ``A dt``
    (``A`` the Jacobian of eq. (1) in them)."""
    return np.eye(3) + a_dt + 0.5 * a_dt @ a_dt


def acceleration_variance(acceleration_mps2, dt_s, speed_mps):
    """The variances in altitude, speed and flight path of an acceleration, white over a cycle:
    1/2 a dt^2, a dt and a dt / V."""
    a, dt, v = acceleration_mps2, dt_s, max(float(speed_mps), 1.0)
    return np.array([(0.5 * a * dt**2) ** 2, (a * dt) ** 2, (a * dt / v) ** 2])


class StateFilter:
    """The guidance's estimate of the state from the navigation reports and the model's predictions.

    Parameters
    ----------
    dynamics : Dynamics
        The guidance model's equations (:class:`~ascentguide.model.dynamics.Dynamics`).
    white_std : array_like
        The navigation's declared white noise, ``[m, m/s, rad, kg]``.
    acceleration_mps2 : float
        The acceleration the model may be wrong by over a cycle (the gate's).
    cycle_s : float
        The guidance cycle.
    """

    def __init__(self, dynamics, white_std, acceleration_mps2, cycle_s):
        self._jacobian = dynamics.state_jacobian_fast
        self.white_variance = np.asarray(white_std, float)[FILTERED] ** 2
        self.acceleration_mps2, self.dt = float(acceleration_mps2), float(cycle_s)
        #: False with perfect navigation: the estimate is then each report itself
        self.active = bool(self.white_variance.any())
        self.x = None  # the estimate (SI state), None before the first report
        self.cov = None  # its covariance over the filtered states
        self._linearised = None  # (the start, the command, the model, Phi) last linearised at

    def reset(self, nav, variance=None):
        """Start afresh from the report ``nav`` (its noise's variance by default)."""
        self.x = np.array(nav, float)
        self.cov = np.diag(self.white_variance if variance is None else variance)

    def predict(self, start, command, dispersion, predicted):
        """The estimate one cycle on: ``predicted`` (the model's state one cycle after ``start`` under
        ``command``) plus this estimate's offset from ``start``, carried linearly; with its
        covariance; None before the first report. The estimate is not changed."""
        if self.x is None:
            return None
        phi = self.transition(start, command, dispersion)
        x = np.array(predicted, float)
        x[FILTERED] = x[FILTERED] + phi @ (self.x[FILTERED] - np.asarray(start, float)[FILTERED])
        process = acceleration_variance(self.acceleration_mps2, self.dt, x[1])
        return x, phi @ self.cov @ phi.T + np.diag(process)

    def update(self, prior, nav, noise_variance=None):
        """Take the report ``nav`` against the ``prior`` (:meth:`predict`'s): the Kalman update; the
        estimate. ``noise_variance``: the report's, where larger than the declared one."""
        x_prior, cov_prior = prior
        r = self.white_variance if noise_variance is None else np.maximum(self.white_variance, noise_variance)
        gain = cov_prior @ np.linalg.inv(cov_prior + np.diag(r))
        x = np.array(nav, float)
        x[FILTERED] = x_prior[FILTERED] + gain @ (x[FILTERED] - x_prior[FILTERED])
        self.x, self.cov = x, (np.eye(3) - gain) @ cov_prior
        return self.x.copy()

    def coast(self, prior):
        """No report taken this cycle: the estimate is the prediction."""
        self.x, self.cov = np.array(prior[0], float), prior[1]
        return self.x.copy()

    def transition(self, start, command, dispersion):
        """``Phi`` over a cycle from ``start`` under ``command`` (read at its energy), kept for the
        same start, command and model (a cycle's latency prediction and the next cycle's prior)."""
        start = np.asarray(start, float)
        key = (start.tobytes(), np.asarray(dispersion, float).tobytes())
        last = self._linearised
        if last is not None and last[0] == key and last[1] is command:
            return last[2]
        u = np.asarray(command(energy_of_si(start[0], start[1])), float)
        a = self._jacobian(start, u, dispersion).reshape(4, 4, order="F")[FILTERED, FILTERED] * self.dt
        phi = cycle_transition(a)
        self._linearised = (key, command, phi)
        return phi
