"""Reliability statistics as the field reports them: Clopper-Pearson bounds, order statistics, zero failures.

All from ``scipy.stats``; ``tests/test_statistics.py`` checks them against
direct computation and simulation.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats


def success_lower_bound(successes, trials, confidence=0.9):
    """The one-sided Clopper-Pearson lower bound on the success probability at ``confidence``.

    The exact binomial bound: the p below which seeing ``successes`` or more
    of ``trials`` has probability at most 1 - confidence.
    """
    if trials == 0:
        return 0.0
    if successes == 0:
        return 0.0
    return float(stats.beta.ppf(1 - confidence, successes, trials - successes + 1))


def zero_failure_runs(reliability, confidence=0.9):
    """Runs that, all passing, show ``reliability`` at ``confidence`` (the success-run theorem)."""
    return math.ceil(math.log(1 - confidence) / math.log(reliability))


def tolerance_order(n, coverage=0.99, confidence=0.9):
    """The order statistic (1-based, ascending) that bounds ``coverage`` of the population from above.

    The smallest k with P(X_(k) >= the coverage quantile) = P(Binomial(n, coverage) <= k - 1) >= confidence,
    or None when n is too small (n < zero_failure_runs(coverage, confidence)).
    """
    k = np.arange(1, n + 1)
    ok = stats.binom.cdf(k - 1, n, coverage) >= confidence
    return int(k[ok][0]) if ok.any() else None


def upper_tolerance_bound(values, coverage=0.99, confidence=0.9):
    """``(bound, k)``: the order statistic that covers ``coverage`` at ``confidence``, and its order."""
    values = np.sort(np.asarray(values, float))
    k = tolerance_order(len(values), coverage, confidence)
    return (float(values[k - 1]), k) if k is not None else (float("nan"), None)


def rank_correlations(parameters, indicator):
    """Spearman's rank correlation of each parameter with a 0/1 indicator (a failure class), and its p-value.

    ``parameters`` maps a name to its values; None where the indicator is
    constant (nothing to explain).
    """
    indicator = np.asarray(indicator, float)
    if indicator.min() == indicator.max():
        return None
    out = {}
    for name, values in parameters.items():
        result = stats.spearmanr(values, indicator)
        out[name] = {"rho": float(result.statistic), "p_value": float(result.pvalue)}
    return out
