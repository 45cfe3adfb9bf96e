"""The paper's optimal trajectory correction guidance, split by concern.

``options`` (what a law is made of), ``smoothing`` and ``smoothed`` (the
smoothed problem of Section 5), ``tpbvp`` (the linear TPBVP of eq. 21 as one
banded system, eq. 54), ``linesearch`` (the exact penalty and Armijo rule,
written once), ``anchor`` (the off-line optimum as an exact solution, beyond
the paper) and ``law`` (the cycle).
"""

from importlib import import_module

from .options import PAPER, CorrectionOptions

__all__ = ["PAPER", "STEP_INPUTS", "CorrectionGuidance", "CorrectionOptions", "StepStatus"]
#: names of ``law`` (CasADi and the whole cycle), imported on first use: the options are light
_FROM_LAW = ("STEP_INPUTS", "CorrectionGuidance", "StepStatus")


def __getattr__(name):
    if name not in _FROM_LAW:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(".law", __name__), name)
    globals()[name] = value
    return value
