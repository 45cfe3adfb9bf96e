"""The campaign statistics against scipy.stats computed another way, and against simulation."""

import numpy as np
import pytest
from scipy import stats

from ascentguide.reporting.statistics import (
    rank_correlations,
    success_lower_bound,
    tolerance_order,
    upper_tolerance_bound,
    zero_failure_runs,
)


@pytest.mark.parametrize("successes, trials", [(230, 230), (228, 230), (14, 40), (1, 10)])
def test_clopper_pearson_lower_bound_is_the_exact_binomial_bound(successes, trials):
    # At the bound, seeing `successes` or more has probability exactly 1 - confidence
    # (binom.sf), to 1e-9: the definition of the one-sided Clopper-Pearson bound.
    p = success_lower_bound(successes, trials, 0.9)
    assert stats.binom.sf(successes - 1, trials, p) == pytest.approx(0.1, abs=1e-9)


def test_clopper_pearson_agrees_with_scipy_binomtest():
    # scipy's own exact interval (one-sided, 'greater'): the same number to 1e-12.
    ci = stats.binomtest(228, 230, alternative="greater").proportion_ci(confidence_level=0.9, method="exact")
    assert success_lower_bound(228, 230, 0.9) == pytest.approx(ci.low, abs=1e-12)
    # 230 of 230 at 90 %: 0.1 ** (1 / 230) = 0.990039, the zero-failure rule's 99 %
    assert success_lower_bound(230, 230, 0.9) == pytest.approx(0.1 ** (1 / 230), rel=1e-12)
    assert success_lower_bound(0, 5) == 0.0


def test_zero_failure_runs_are_230_and_2302():
    assert zero_failure_runs(0.99, 0.9) == 230
    assert zero_failure_runs(0.999, 0.9) == 2302
    # and they are the smallest: one fewer run all passing gives less than 99 %
    assert success_lower_bound(229, 229, 0.9) < 0.99 <= success_lower_bound(230, 230, 0.9)


def test_the_tolerance_order_statistic():
    # With 230 runs the largest value bounds 99 % at 90 % (1 - 0.99^230 = 0.9009); with 229 none does.
    assert tolerance_order(230) == 230
    assert tolerance_order(229) is None
    # With 1000 runs: the smallest k with binom.cdf(k - 1, 1000, 0.99) >= 0.9
    k = tolerance_order(1000)
    assert stats.binom.cdf(k - 1, 1000, 0.99) >= 0.9 > stats.binom.cdf(k - 2, 1000, 0.99)


def test_the_tolerance_bound_covers_as_claimed_by_simulation():
    # 4000 samples of 1000 exponentials: the bound from k = tolerance_order(1000) exceeds the
    # true 99 % quantile (ln 100) in at least 90 % of them, minus 3 binomial standard errors.
    rng = np.random.default_rng(20261215)
    truth = np.log(100.0)
    hits = [upper_tolerance_bound(rng.exponential(size=1000))[0] >= truth for _ in range(4000)]
    rate = np.mean(hits)
    assert rate >= 0.9 - 3 * np.sqrt(0.09 / 4000)


def test_rank_correlations_find_the_driver():
    rng = np.random.default_rng(3)
    cl = rng.uniform(-0.12, 0.12, 400)
    noise = rng.uniform(-1, 1, 400)
    failed = (cl < -0.08).astype(float)  # failures only with much less lift
    out = rank_correlations({"cl_bias": cl, "noise": noise}, failed)
    assert out["cl_bias"]["rho"] < -0.5 and out["cl_bias"]["p_value"] < 1e-10
    assert abs(out["noise"]["rho"]) < 0.15
    assert rank_correlations({"cl_bias": cl}, np.zeros(400)) is None
