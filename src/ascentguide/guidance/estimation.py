"""On-line estimation of the lift, drag and thrust scale factors, beyond the paper.

The paper's guidance plans with the nominal model, so under an aerodynamic
bias every plan is wrong by the same amount, and the last seconds (flown
without updates, see :mod:`ascentguide.closedloop`) carry that error to the
target. This estimator learns the lift, drag and thrust scale factors
``p[0]``, ``p[1]``, ``p[3]`` from navigation alone: over each cycle it compares the measured change of
speed and flight-path angle with the guidance model's prediction from the
previous navigation state under the command that was flown, and runs a
Kalman update of ``p`` (constant parameters, linearised measurement). With
white navigation noise the comparison's error is the difference of two
reports' errors, correlated from one cycle to the next, so there the
altitude, speed and flight path are filtered with ``p`` in one Kalman filter
(``EstimatorOptions.state_acceleration_mps2``).

The sensitivity of the prediction to ``p`` is ``dt * df/dp`` at the start
of the cycle, from CasADi's Jacobian of the one dynamics model. Along the
path thrust and drag act alike; they separate only as the throttle and the
flight condition change, so the thrust's prior is narrower (its envelope is
+-5 %, the aerodynamics' +-12 %) and, while they do not separate, the
estimate is the split that makes the model's accelerations match. The
density is the air data's (:mod:`ascentguide.closedloop`). Each estimate is
kept within 0.5 to 1.5.

The thrust may change in flight (an engine losing thrust). Its factor is a
slow random walk, and a step test watches the innovations: when the sum of
the last ``fault_window`` of them is beyond its chi-square quantile (tail 1e-6),
the thrust factor's variance goes back to its prior, so the estimate follows
the step within a few cycles. A fast random walk would follow it too, but it
also lets the split between thrust and drag wander where the two act alike
(at full throttle), and a model that then jumps once the throttle moves can
stall the plan.

The sum, not each innovation: an innovation is the difference of two
navigation errors, so white navigation noise telescopes in the sum (its
variance stays twice the noise's) while a step's bias grows with the window.
Its variance is the navigation noise's, estimated in flight from the
differences of successive innovations, in which a bias cancels: a navigation that
turns noisier than the scenario says is not taken for a step (a test sized
on the scenario's noise fired on five times that noise at every cycle).
"""

from __future__ import annotations

import dataclasses
from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from .state_filter import acceleration_variance, cycle_transition

MEASURED = [1, 2]  # speed and flight-path angle
AERO = [0, 1]  # lift and drag scale factors
DENSITY = 2  # density scale factor: the air data's, not estimated here
THRUST = 3  # thrust scale factor
SHEAR = 5  # the density shear: estimated on request, without air data (``shear_prior_per_km``)


@dataclass
class EstimatorOptions:
    """Prior and noise of the aerodynamic-scale estimator.

    Attributes
    ----------
    prior_std : float
        Standard deviation of the prior on each scale factor (fraction).
    floor_std : tuple
        Measurement-noise floor of the per-cycle (speed m/s, flight path rad)
        residual: the prediction's own error. Navigation noise adds to it.
    thrust_prior_std : float
        Standard deviation of the prior on the thrust scale factor (0: not estimated).
    thrust_drift_std : float
        Random-walk standard deviation of the thrust scale factor per cycle: the
        process noise that lets the estimate follow a thrust that drifts in
        flight. The aerodynamic factors are constants.
    fault_window : int
        Cycles of innovations summed by the thrust-step test; beyond its
        chi-square quantile the thrust factor's variance returns to its prior
        (a thrust step, a failing engine; 0: never).
    fault_probability : float
        The test's false-alarm probability per cycle under white navigation
        noise of known variance (the quantile's tail).
    noise_memory : float
        Weight of the newest cycle in the running mean of the squared
        differences of successive innovations, the in-flight estimate of the
        navigation noise (a memory of about 1 / noise_memory cycles).
    shear_prior_per_km : float
        Standard deviation of the prior on the density shear (``p``'s ``density_shear_scale`` less
        1, a fraction per km); 0, the default, does not estimate it. For flights without air data
        (with it, the air data's fit sets the shear every cycle). Flown alone it takes a step in
        the navigated altitude for a shear, since the lift and drag factors have settled by then
        and the shear's variance has not (+50 m at 30 s: +17 %/km within 5 s), so the closed loop
        flies such an estimator only where its innovations are the likelier
        (``FlightOptions.shear_prior_per_km``; ``benchmarks/shear_estimation.py``,
        ``docs/robustness.md``).
    departure_probability : float
        The false-alarm probability of the test that the estimate has left
        its prior mean (chi-square of the departure under the posterior
        covariance). Until it fires the guidance plans with the prior model
        (:attr:`AeroEstimator.departed`).
    model_blend : float
        Fraction of the gap between the guidance model and the estimate
        closed per cycle. The estimate settles within a cycle or two; a
        model that jumps by 10 % leaves the reference far from optimal for
        the one correction step a cycle makes (``docs/closed_loop.md``).
    state_acceleration_mps2 : float
        With white navigation noise, the factors are estimated jointly with the altitude, speed
        and flight path (:meth:`AeroEstimator.update`); this is that filter's process noise, the
        acceleration the model misses a cycle (white; gusts, a lag the model has wrong). At 0.5
        m/s^2 the filter errs on the side of trusting its model less: on the default envelope its
        speed and flight path's normalised innovations average 1.49 against chi-square's 2 (0.2:
        2.59, over-confident; ``benchmarks/estimator_consistency.py``, ``docs/guidance.md``). 0
        takes each one-cycle innovation alone, as with perfect navigation.
    """

    prior_std: float = 0.2
    floor_std: tuple = (1e-4, 1e-7)
    model_blend: float = 0.3
    thrust_prior_std: float = 0.1
    thrust_drift_std: float = 0.001
    fault_window: int = 20
    fault_probability: float = 1e-6
    noise_memory: float = 0.05
    departure_probability: float = 1e-6
    shear_prior_per_km: float = 0.0
    state_acceleration_mps2: float = 0.5


class AeroEstimator:
    """Kalman estimate of the lift and drag scale factors.

    Parameters
    ----------
    problem : AscentProblem
        The guidance model; its dispersion is the prior mean.
    options : EstimatorOptions, optional
    navigation_std : array_like, optional
        White-noise standard deviation of the navigation states (SI).
    """

    def __init__(self, problem, options=None, navigation_std=None):
        self.problem = problem
        self.options = options or EstimatorOptions()
        self.p = np.asarray(problem.dispersion, float).copy()
        o = self.options
        priors = {**dict.fromkeys(AERO, o.prior_std), THRUST: o.thrust_prior_std, SHEAR: o.shear_prior_per_km}
        self.estimated = [*AERO, *(k for k in (THRUST, SHEAR) if priors[k] > 0)]
        self.cov = np.diag([priors[k] ** 2 for k in self.estimated])
        #: the thrust factor's row in the covariance, None where it is not estimated
        self._thrust = self.estimated.index(THRUST) if THRUST in self.estimated else None
        nav = np.zeros(4) if navigation_std is None else np.asarray(navigation_std, float)
        self.navigation_std = nav
        self._innovation = None  # the last update's (residual, inverse of its covariance)
        floor = np.asarray(self.options.floor_std, float)
        self.noise = np.diag(floor**2 + 2 * nav[MEASURED] ** 2)
        #: the last ``fault_window`` innovations, and the running mean of the squared differences
        #: of successive ones: 6 sigma^2 for white navigation noise sigma, from the scenario's
        self.innovations = deque(maxlen=max(self.options.fault_window, 2))
        self.differences = 3.0 * np.diag(self.noise)
        self._step_limit = chi2.isf(self.options.fault_probability, len(MEASURED))
        self._departure_limit = chi2.isf(self.options.departure_probability, len(self.estimated))
        #: True once the estimate has left the prior mean beyond its uncertainty (it stays True)
        self.departed = False
        self._sensitivity = problem.dynamics.sensitivity_fast
        #: the joint filter's (last report, state estimate, covariance of [state, factors]), None
        #: before its first update and after a cycle without one; None always where it is off
        self._joint = None
        self._filters_states = o.state_acceleration_mps2 > 0 and bool(nav[MEASURED].any())
        if self._filters_states:
            self._state_jacobian = problem.dynamics.state_jacobian_fast
            #: the reports' white noise variance (altitude, speed, flight path), above the floor
            self._white = np.maximum(nav[:3], [1e-3, *floor]) ** 2

    def update(self, x_before, x_after, dt_s, u, predicted, density_std=0.0):
        """One cycle's update; returns the new dispersion vector.

        ``u`` is the (alpha rad, throttle) flown at ``x_before``, where the sensitivity to ``p`` is
        taken; ``predicted`` is the model's state after ``dt_s`` from ``x_before`` under the command
        flown, with the current estimate. ``density_std`` is the relative standard error of the
        density that prediction used (the air data's estimate): its error moves the prediction as
        measurement noise does, and is not a lift, drag or thrust bias (a consider parameter).
        """
        sensitivity = self._sensitivity.first(x_before, u, self.p)
        if self._filters_states:
            return self._joint_update(x_before, x_after, dt_s, u, predicted, sensitivity, density_std)
        jac = dt_s * sensitivity[np.ix_(MEASURED, self.estimated)]
        residual = (np.asarray(x_after) - np.asarray(predicted))[MEASURED]
        density = dt_s * sensitivity[MEASURED, DENSITY] * self.p[DENSITY] * density_std
        considered = np.outer(density, density)  # the density's error in this cycle's prediction
        t = self._thrust
        if t is not None:  # the thrust may drift: a random walk between cycles
            self.cov[t, t] += self.options.thrust_drift_std**2
        gain, step, s_inv = self._kalman(jac, residual, considered)
        self._innovation = residual, s_inv
        if not (np.all(np.isfinite(step)) and np.all(np.isfinite(gain))):
            return self.p.copy()  # a non-finite update is dropped: the estimate stays as it was
        if t is not None and self.options.fault_window and self.thrust_step(residual, considered):
            self.cov[t, :] = self.cov[:, t] = 0.0  # a step in the thrust: relearn it
            self.cov[t, t] = self.options.thrust_prior_std**2
            gain, step, _ = self._kalman(jac, residual, considered)
        self.p[self.estimated] += step
        self.cov = (np.eye(len(self.estimated)) - gain @ jac) @ self.cov
        return self._settled()

    def _settled(self):
        """The estimate kept within 0.5 to 1.5 (beyond 50 % is not a bias), the departure test on
        it; the new dispersion vector."""
        self.p[self.estimated] = np.clip(self.p[self.estimated], 0.5, 1.5)
        if not self.departed:
            d = (self.p - self.problem.dispersion)[self.estimated]
            self.departed = bool(d @ np.linalg.solve(self.cov, d) > self._departure_limit)
        return self.p.copy()

    def _joint_update(self, x_before, x_after, dt_s, u, predicted, sensitivity, density_std):
        """:meth:`update` with white navigation noise: a Kalman filter of the altitude, speed and
        flight path and the factors together, the reports its measurements.

        Each one-cycle innovation is the difference of two reports' errors, so successive ones are
        correlated, and taken alone a constant force error's information grows as the cycles' count
        (the step test's sum shows it grows as its square). Filtered with the states it is
        collected. The prediction is the model's from the last report (``predicted``) and the
        estimate's offset from that report carried by ``Phi = I + A dt + (A dt)^2 / 2`` (``A`` the
        Jacobian of eq. (1) in the state); the factors move it by ``dt df/dp`` (speed and flight
        path; the altitude by its integral, to second order). Process noise: the acceleration
        ``state_acceleration_mps2`` a cycle, the air data's density error, the thrust's random walk.
        """
        x_before, x_after, predicted = (np.asarray(x, float) for x in (x_before, x_after, predicted))
        n, t, dt = len(self.estimated), self._thrust, float(dt_s)
        raw = (x_after - predicted)[MEASURED]
        density = dt * sensitivity[:3, DENSITY] * self.p[DENSITY] * density_std
        considered = np.outer(density[1:], density[1:])
        if self._joint is None or not np.array_equal(self._joint[0], x_before):
            cov = np.zeros((3 + n, 3 + n))  # a start from the report: its noise, the factors' covariance
            cov[:3, :3], cov[3:, 3:] = np.diag(self._white), self.cov
            self._joint = x_before, x_before[:3].copy(), cov
        _, estimate, cov = self._joint
        if t is not None and self.options.fault_window and self.thrust_step(raw, considered):
            cov[3 + t, :] = cov[:, 3 + t] = 0.0  # a step in the thrust: relearn it
            cov[3 + t, 3 + t] = self.options.thrust_prior_std**2
        a = self._state_jacobian(x_before, u, self.p).reshape(4, 4, order="F")[:3, :3]
        transition = np.eye(3 + n)
        transition[:3, :3] = cycle_transition(a * dt)
        transition[:3, 3:] = dt * sensitivity[:3][:, self.estimated]
        transition[0, 3:] += 0.5 * dt * a[0, 1:3] @ transition[1:3, 3:]
        noise = np.zeros((3 + n, 3 + n))
        acceleration = acceleration_variance(self.options.state_acceleration_mps2, dt, x_before[1])
        noise[:3, :3] = np.diag(acceleration) + np.outer(density, density)
        if t is not None:  # the thrust may drift: a random walk between cycles
            noise[3 + t, 3 + t] = self.options.thrust_drift_std**2
        prior = transition @ cov @ transition.T + noise
        ahead = predicted[:3] + transition[:3, :3] @ (estimate - x_before[:3])
        innovation = x_after[:3] - ahead
        s = prior[:3, :3] + np.diag(self._white)
        gain = prior[:, :3] @ np.linalg.inv(s)
        step = gain @ innovation
        self._innovation = innovation[MEASURED], np.linalg.inv(s[1:, 1:])
        if not (np.all(np.isfinite(step)) and np.all(np.isfinite(gain))):
            self._joint = None  # a non-finite update is dropped: the estimate stays as it was
            return self.p.copy()
        cov = prior - gain @ prior[:3, :]
        cov = 0.5 * (cov + cov.T)
        self.p[self.estimated] += step[3:]
        self.cov = cov[3:, 3:].copy()
        self._joint = x_after, ahead + step[:3], cov
        return self._settled()

    def thrust_step(self, residual, considered=None):
        """Feed one innovation (speed, flight path) to the step test; True when it fires.

        It fires when the last ``fault_window`` innovations sum beyond their
        quantile, and then starts a new window. ``considered``: the covariance of this cycle's
        prediction error from an uncertain input (the density); such errors do not telescope,
        so the sum's variance grows by the window's count of them.
        """
        o, recent = self.options, self.innovations
        recent.append(residual)
        if len(recent) >= 2:  # an innovation is n_k - n_(k-1): their difference has 6 sigma^2
            d = recent[-1] - recent[-2]
            self.differences += o.noise_memory * (d**2 - self.differences)
        if len(recent) < o.fault_window:
            return False
        # the sum telescopes to two navigation errors, 2 sigma^2; never below the scenario's
        variance = np.maximum(np.diag(self.noise), self.differences / 3.0)
        if considered is not None:
            variance = variance + o.fault_window * np.diag(considered)
        if float(np.sum(np.sum(recent, axis=0) ** 2 / variance)) <= self._step_limit:
            return False
        recent.clear()  # the next test waits for a window of innovations after the reset
        return True

    @property
    def normalised_innovation(self):
        """The last update's innovation squared in its covariance S, r' S^-1 r: chi-square with 2
        degrees of freedom where the model is right (0 before the first update)."""
        if self._innovation is None:
            return 0.0
        residual, s_inv = self._innovation
        return float(residual @ s_inv @ residual)

    @property
    def log_likelihood(self):
        """The last update's innovation's Gaussian log-likelihood under its covariance (0 before
        the first update): what weighs one estimator against another (:mod:`ascentguide.closedloop`)."""
        if self._innovation is None:
            return 0.0
        s_inv = self._innovation[1]
        return -0.5 * (
            self.normalised_innovation - np.linalg.slogdet(s_inv)[1] + len(s_inv) * np.log(2 * np.pi)
        )

    def twin(self, **options):
        """A new estimator of the same model and navigation, with these options changed."""
        return AeroEstimator(self.problem, dataclasses.replace(self.options, **options), self.navigation_std)

    def _kalman(self, jac, residual, considered=0.0):
        """The Kalman gain, step and inverse innovation covariance under the current covariance,
        ``considered`` added to the noise."""
        s_inv = np.linalg.inv(jac @ self.cov @ jac.T + self.noise + considered)
        gain = self.cov @ jac.T @ s_inv
        return gain, gain @ residual, s_inv


class AirDataDensity:
    """The density scale and its change with altitude, from a flush air-data system's q.

    Each cycle the measured q over the standard atmosphere's at the navigated state is one
    reading of the density factor ``a + b (h - 20 km) / 1 km``: ``a`` the density scale at 20 km,
    ``b`` its change per km (``p``'s ``density_scale = a`` and ``density_shear_scale = 1 + b / a``).
    A weighted least-squares fit (an information filter): the readings fade with a memory of
    ``memory_cycles``, the prior (``a`` the model's, ``b`` 0 within ``shear_prior_per_km``) does
    not, so ``b`` stays near 0 until the climb has spread the readings in altitude. The fit is
    slow, for the shear; the scale here follows the readings fast: the fit's value here times
    the fading mean (``level_blend`` a cycle) of the readings over it, so that a step in the
    apparent density (a navigated altitude's bias) moves the q the plan holds within a few cycles.

    Parameters
    ----------
    prior_scale : float
        The model's density scale before any reading.
    noise_std : float
        The air data's relative noise (1 sigma).
    memory_cycles : float
        The readings' fading memory.
    scale_prior_std, shear_prior_per_km : float
        The prior's standard deviations of ``a`` and ``b``.
    level_blend : float
        The fraction of the readings' departure from the fit the scale here takes a cycle.
    altitude_white_std_m, altitude_markov_std_m : float
        The navigated altitude's declared white and Gauss-Markov errors: a reading compares the
        measured q with the standard atmosphere's at the navigated altitude, so an altitude error
        dh is a density error dh / H (H the density's scale height there). The fast mean averages
        the white part; the Gauss-Markov part, correlated over minutes, it does not. Both are in
        the standard error :meth:`update` returns.
    """

    def __init__(
        self,
        prior_scale,
        noise_std,
        memory_cycles=60.0,
        scale_prior_std=0.1,
        shear_prior_per_km=0.02,
        level_blend=0.3,
        altitude_white_std_m=0.0,
        altitude_markov_std_m=0.0,
    ):
        from ..model.dynamics import SHEAR_BASE_ALTITUDE_M

        self._base_m = SHEAR_BASE_ALTITUDE_M
        self._prior_information = np.diag([1 / scale_prior_std**2, 1 / shear_prior_per_km**2])
        self._prior = np.array([float(prior_scale), 0.0])
        self._information, self._weighted = np.zeros((2, 2)), np.zeros(2)
        self._fade = float(np.exp(-1.0 / memory_cycles))
        self._noise = max(float(noise_std), 1e-6)
        self._blend, self._level = float(level_blend), 1.0
        self._altitude_std = (float(altitude_white_std_m), float(altitude_markov_std_m))

    def update(self, altitude_m, ratio):
        """Take one reading ``ratio`` (measured q over the standard atmosphere's) at ``altitude_m``.

        Returns ``(density_scale, density_shear_scale, relative standard error here)``.
        """
        h = np.array([1.0, (float(altitude_m) - self._base_m) / 1000.0])
        weight = 1.0 / (self._noise * ratio) ** 2
        self._information = self._fade * self._information + weight * np.outer(h, h)
        self._weighted = self._fade * self._weighted + weight * h * ratio
        information = self._information + self._prior_information
        covariance = np.linalg.inv(information)
        a, b = covariance @ (self._weighted + self._prior_information @ self._prior)
        here = float(h @ np.array([a, b]))
        self._level += self._blend * (ratio / here - self._level)
        white, markov = np.asarray(self._altitude_std) / scale_height_m(altitude_m)
        averaged = self._blend / (2 - self._blend)  # the fast mean's variance over a reading's
        error = np.sqrt(averaged * (self._noise**2 + white**2) + markov**2)
        return float(a * self._level), 1.0 + float(b / a), float(error)


def scale_height_m(altitude_m, step_m=100.0):
    """The standard atmosphere's density scale height -rho / (d rho / dh) at ``altitude_m`` (m).

    Evaluated every air-data cycle: by the atmosphere's CasADi function as generated C (the
    same bits as :func:`~ascentguide.model.atmosphere.density_kgpm3`, which on a float takes 0.4 ms).
    """
    from ..model.dynamics import atmosphere_fast

    h, rho = float(altitude_m), atmosphere_fast()
    return step_m / np.log(float(rho(h)[0]) / float(rho(h + step_m)[0]))
