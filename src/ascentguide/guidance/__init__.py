"""Guidance laws: the paper's optimal trajectory correction."""
