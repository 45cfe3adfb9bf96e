"""Experiments built on the library: Table 2, hindsight optima, convergence, cost per cycle."""
