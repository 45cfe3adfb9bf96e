"""Guidance laws: the correction guidance, tracking, NLP re-optimisation, estimation, generated C."""
