"""Navigation errors as an aided INS makes them: bias, white noise and a first-order Gauss-Markov error.

Sources: the exact discretisation of the Gauss-Markov process (Maybeck,
Stochastic Models, Estimation and Control, vol. 1, sec. 4.9): over a step dt
the error decays by a = exp(-dt/T) and gains an independent N(0, sigma^2
(1 - a^2)) part, from a stationary N(0, sigma^2) start. Tested by its
innovations (iid standard normal, scipy.stats.kstest) and its lag-one
autocorrelation (a, within four standard errors sqrt((1 - a^2) / n)).
"""

import numpy as np
from scipy import stats

from ascentguide.closedloop import Navigation

DT, T, SIGMA, N = 0.3, 3.0, 2.0, 20_000


def _drifts(nav):
    x = np.zeros(4)
    return np.array([nav.measure(x, k * DT) for k in range(N)])


def test_the_markov_error_is_the_first_order_process_it_is_declared_to_be():
    nav = Navigation(markov_std=(SIGMA, 0.0, 0.0, 0.0), markov_time_s=(T, 1.0, 1.0, 1.0), seed=7)
    b = _drifts(nav)[:, 0]
    a = np.exp(-DT / T)
    innovations = (b[1:] - a * b[:-1]) / (SIGMA * np.sqrt(1 - a**2))
    assert stats.kstest(innovations, "norm").pvalue > 1e-3
    assert stats.kstest(b[:1] / SIGMA, "norm").pvalue > 1e-3  # a stationary start (one sample: loose)
    lag1 = np.corrcoef(b[1:], b[:-1])[0, 1]
    assert abs(lag1 - a) < 4 * np.sqrt((1 - a**2) / N)
    # the stationary variance, over effectively n (1 - a) / (1 + a) independent samples
    effective = N * (1 - a) / (1 + a)
    assert abs(b.var() / SIGMA**2 - 1) < 4 * np.sqrt(2 / effective)


def test_the_white_noise_is_the_same_with_or_without_the_markov_error():
    white = Navigation(noise_std=(10.0, 0.1, 1e-4, 0.0), seed=3)
    both = Navigation(noise_std=(10.0, 0.1, 1e-4, 0.0), markov_std=(30.0, 0.3, 0.0, 0.0), seed=3)
    x = np.array([20_000.0, 1000.0, 0.0, 110_000.0])
    w = np.array([white.measure(x, k * DT) for k in range(200)])
    m = np.array([both.measure(x, k * DT) for k in range(200)])
    drift = m - w
    assert np.all(drift[:, 2:] == 0.0) and np.all(drift[:, :2] != 0.0)
    # what is left after the drift is the white stream itself, draw for draw
    again = Navigation(markov_std=(30.0, 0.3, 0.0, 0.0), seed=3)
    assert np.allclose(drift, np.array([again.measure(np.zeros(4), k * DT) for k in range(200)]), atol=1e-9)


def test_the_air_data_bias_scales_the_measured_q():
    nav = Navigation(air_data_q_bias=0.02, seed=1)
    assert nav.air_data and nav.measure_q(100_000.0) == 102_000.0
    assert not Navigation().air_data
