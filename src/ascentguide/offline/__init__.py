"""The off-line fuel-optimal reference: direct collocation (Hermite-Simpson) and IPOPT."""

from .collocation import (
    DEFAULT_INTERVALS,
    WARM_START_OPTIONS,
    EnergyDomainNLP,
    OptimalSolution,
    ipopt_options,
    solve_energy_domain,
    solve_time_domain,
    time_domain_seed,
)

__all__ = [
    "DEFAULT_INTERVALS",
    "WARM_START_OPTIONS",
    "EnergyDomainNLP",
    "OptimalSolution",
    "ipopt_options",
    "solve_energy_domain",
    "solve_time_domain",
    "time_domain_seed",
]
