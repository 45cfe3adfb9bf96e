"""Draws of a dispersion envelope that reproduce exactly: run k of seed S is the same flight anywhere.

``random``: run k draws from its own stream, ``SeedSequence(S, spawn_key=(k,))``,
so it does not depend on the number of runs, their order or the workers.
``sobol``: the scrambled Sobol sequence of seed S; run k is its k-th point,
whatever the number of runs. ``lhs``: a Latin hypercube of seed S over the
campaign's runs; run k depends on the number of runs (that is what a Latin
hypercube is). Every law flies the same draws (common random numbers).
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy import stats
from scipy.stats import qmc

SAMPLERS = ("random", "lhs", "sobol")


def unit_draws(runs, dims, seed, sampler="random"):
    """``(runs, dims)`` points in the unit cube."""
    if sampler == "random":
        return np.array(
            [
                np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(k,))).random(dims)
                for k in range(runs)
            ]
        )
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    if sampler == "lhs":
        return qmc.LatinHypercube(d=dims, rng=rng).random(runs)
    if sampler == "sobol":
        with warnings.catch_warnings():  # balance needs 2^m points; a prefix is still the sequence
            warnings.simplefilter("ignore", UserWarning)
            return qmc.Sobol(d=dims, scramble=True, rng=rng).random(runs)
    raise ValueError(f"sampler must be one of {', '.join(SAMPLERS)}, got {sampler!r}")


def quantile(distribution, u):
    """The values of a scenario :class:`~ascentguide.scenario.Distribution` at probabilities ``u``."""
    d = distribution
    if d.distribution == "uniform":
        return stats.uniform(loc=d.low, scale=d.high - d.low).ppf(u)
    if d.std == 0:
        return np.full_like(np.asarray(u, float), d.mean)
    return stats.truncnorm(-d.clip_sigma, d.clip_sigma, loc=d.mean, scale=d.std).ppf(u)


def draw(envelope, runs, seed, sampler="random"):
    """The campaign's draws: one ``{parameter: value}`` per run, for the envelope's dispersed parameters."""
    parameters = envelope.parameters()
    u = unit_draws(runs, max(1, len(parameters)), seed, sampler)
    columns = {name: quantile(d, u[:, j]) for j, (name, d) in enumerate(parameters.items())}
    return [{name: float(values[k]) for name, values in columns.items()} for k in range(runs)]


def navigation_seed(seed, run):
    """The seed of run ``run``'s navigation noise: its own stream, apart from the draws."""
    return int(np.random.SeedSequence(seed, spawn_key=(run, 1)).generate_state(1)[0])
