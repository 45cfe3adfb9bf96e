"""Vertical Dryden turbulence against MIL-F-8785C: the intensity table and the correlation function."""

import numpy as np
import pytest

from ascentguide.assemble import turbulence
from ascentguide.model.turbulence import SCALE_LENGTH_M, SEVERITY, Turbulence, discretised, intensity_mps
from ascentguide.scenario import ScenarioError, default_scenario_text, load_scenario, parse_scenario


def test_intensities_are_the_standards_figure_held_above_it():
    # MIL-F-8785C figure 7 (as JSBSim and MATLAB tabulate it): severe (1e-5) is 5.1 ft/s at
    # 80 000 ft and 15.1 ft/s at 45 000 ft; moderate (1e-3) is 0 above 55 000 ft. Above the
    # figure's top the 80 000 ft value is held.
    ft = 0.3048
    assert intensity_mps(80_000 * ft, SEVERITY["severe"]) == pytest.approx(5.1 * ft, rel=1e-12)
    assert intensity_mps(45_000 * ft, SEVERITY["severe"]) == pytest.approx(15.1 * ft, rel=1e-12)
    assert intensity_mps(35_000.0, SEVERITY["severe"]) == pytest.approx(5.1 * ft, rel=1e-12)
    assert intensity_mps(20_000.0, SEVERITY["moderate"]) == 0.0
    assert SCALE_LENGTH_M == pytest.approx(533.4, abs=1e-9)  # 1750 ft
    with pytest.raises(ValueError, match="probability of exceedance"):
        intensity_mps(20_000.0, 0.5)


def test_the_gust_has_drydens_correlation_function():
    # MIL-F-8785C's Dryden vertical gust: R(tau) = sigma^2 (1 - tau / 2T) exp(-tau / T), T = L_w / V.
    # 200 000 samples T/10 apart (20 000 T): the sample autocorrelation's standard error is
    # about 0.008 sigma^2, so 0.04 sigma^2 is five of them. Seed 12345, not tuned.
    sigma, speed = 2.0, 2000.0
    T = SCALE_LENGTH_M / speed
    stream = Turbulence(sigma_w_mps=sigma).stream(12345)
    dt = T / 10
    w = np.concatenate([stream.samples(dt, 1000, 30_000.0, speed)[1:] for _ in range(200)])
    for lag in (0, 5, 10, 20, 30):
        tau = lag * dt
        measured = np.mean(w[: len(w) - lag] * w[lag:])
        dryden = sigma**2 * (1 - tau / (2 * T)) * np.exp(-tau / T)
        assert abs(measured - dryden) < 0.04 * sigma**2


def test_the_closed_form_discretisation_is_van_loans():
    # Independent result: Van Loan's matrix exponential of [[-A, B B'], [0, A']] h gives the exact
    # transition exp(A h) and the noise covariance over the step (C. F. Van Loan, 1978), here with
    # SciPy's expm, for T and h across four decades of h / T up to 1 (the plant's steps are T / 6
    # or less). To 1e-10 relative (measured: 1.3e-14 at most): the closed form's incomplete gamma
    # keeps short steps exact where 1 - e^(-b) (1 + b) would cancel. Longer steps are checked
    # against the stationary covariance instead: Van Loan's product of e^(A h) and e^(-A h) blocks
    # itself loses 1e-8 at h = 5 T.
    from scipy.linalg import expm, solve_continuous_lyapunov

    for T in (0.05, 0.27, 3.0):
        a = 1.0 / T
        A, B = np.array([[0.0, 1.0], [-(a**2), -2.0 * a]]), np.array([[0.0], [a**2]])
        for h in T * np.array([1e-4, 1e-2, 0.2, 1.0]):
            van_loan = expm(np.block([[-A, B @ B.T], [np.zeros((2, 2)), A.T]]) * h)
            Ad, Qd = discretised(T, h)
            np.testing.assert_allclose(Ad, van_loan[2:, 2:].T, rtol=1e-10, atol=1e-14)
            np.testing.assert_allclose(Qd, van_loan[2:, 2:].T @ van_loan[:2, 2:], rtol=1e-10, atol=0)
        stationary = solve_continuous_lyapunov(A, -B @ B.T)  # the long step's limit, diag(a/4, a^3/4)
        np.testing.assert_allclose(discretised(T, 60 * T)[1], stationary, rtol=1e-10, atol=1e-12 * a**3)
        C = np.array([1.0, np.sqrt(3.0) * T])
        assert C @ stationary @ C == pytest.approx(a, rel=1e-12)


def test_a_stream_is_continuous_across_calls_and_repeatable():
    # Each call starts at the last value the previous one gave; a seed gives the same gusts.
    a, b = Turbulence(sigma_w_mps=1.0).stream(7), Turbulence(sigma_w_mps=1.0).stream(7)
    first, second = a.samples(0.05, 20, 30_000.0, 2000.0), a.samples(0.05, 20, 30_000.0, 2000.0)
    assert second[0] == first[-1]
    assert np.array_equal(
        np.concatenate([first, second[1:]]),
        np.concatenate([b.samples(0.05, 20, 30_000.0, 2000.0), b.samples(0.05, 20, 30_000.0, 2000.0)[1:]]),
    )


def test_the_plant_table_names_the_turbulence():
    # [plant] turbulence: still air by default (the paper's), the standard's severity by name,
    # or a fixed sigma_w; an unknown name is one line naming the field.
    assert turbulence(load_scenario()) is None
    text = default_scenario_text()
    severe = turbulence(parse_scenario(text.replace('turbulence = "none"', 'turbulence = "severe"'), "x"))
    assert severe.probability == 1e-5 and severe.sigma_w_mps is None
    fixed = text.replace("# turbulence_sigma_mps = 1.5", "turbulence_sigma_mps = 1.5")
    assert turbulence(parse_scenario(fixed, "x")).sigma_mps(30_000.0) == 1.5
    with pytest.raises(ScenarioError, match="plant.turbulence: Input should be 'none', 'light'"):
        parse_scenario(text.replace('turbulence = "none"', 'turbulence = "stormy"'), "x")
