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


def test_the_density_scale_height_is_the_isothermal_layers_closed_form():
    # Between 11 and 20 km the US 1976 atmosphere is isothermal at 216.65 K, so the density's
    # scale height in geopotential altitude is R T / g0 = 6341.6 m, and in geometric altitude
    # that times ((r0 + h) / r0)^2. Tolerance 1e-3: the 100 m finite difference's error.
    from ascentguide.guidance.estimation import scale_height_m

    r0, h = 6_356_766.0, 15_000.0  # the standard's Earth radius for geopotential altitude
    closed_form = 287.05287 * 216.65 / 9.80665 * ((r0 + h) / r0) ** 2
    assert abs(scale_height_m(h) / closed_form - 1) < 1e-3


def test_the_air_datas_standard_error_holds_the_navigated_altitudes():
    # error^2 = b / (2 - b) (sigma_q^2 + (sigma_white / H)^2) + (sigma_markov / H)^2 (the
    # estimator's docstring): with b = 0.3, 1 %, 10 m and 15 m at 20 km.
    from ascentguide.guidance.estimation import AirDataDensity, scale_height_m

    density = AirDataDensity(1.0, 0.01, altitude_white_std_m=10.0, altitude_markov_std_m=15.0)
    _, _, error = density.update(20_000.0, 1.0)
    H = scale_height_m(20_000.0)
    expected = np.sqrt(0.3 / 1.7 * (0.01**2 + (10 / H) ** 2) + (15 / H) ** 2)
    assert abs(error - expected) < 1e-12
    assert abs(AirDataDensity(1.0, 0.01).update(20_000.0, 1.0)[2] - 0.01 * np.sqrt(0.3 / 1.7)) < 1e-12


def test_the_correlated_error_is_the_report_less_its_white_noise():
    # What the vehicle's computer reads its command with (closedloop._Flying.energy_error): the
    # bias and the Gauss-Markov error as last drawn. The report less the truth and this error is
    # the white stream itself, draw for draw (the same seed without bias or drift), and its
    # variance the declared one (chi-square, 2000 reports, tail 1e-3 both ways).
    bias = np.array([100.0, 0.2, 0.0, 0.0])
    noise = (10.0, 0.1, 1e-4, 0.0)
    nav = Navigation(noise_std=noise, bias=bias, markov_std=(30.0, 0.3, 0.0, 0.0), seed=5)
    white = Navigation(noise_std=noise, seed=5)
    x = np.array([20_000.0, 1000.0, 0.0, 110_000.0])
    left = []
    for k in range(2000):
        report = nav.measure(x, k * DT)
        left.append(report - x - nav.correlated_error())
        assert np.allclose(left[-1], white.measure(x, k * DT) - x, atol=1e-9)
    first = np.array(left)[:, 0] / noise[0]
    n = len(first)
    assert stats.chi2.ppf(1e-3, n) < np.sum(first**2) < stats.chi2.isf(1e-3, n)
    assert np.array_equal(Navigation(bias=bias).correlated_error(), bias)  # no drift: the bias alone
