"""The paper's optimal trajectory correction guidance, split by concern.

``options`` (what a law is made of), ``smoothing`` and ``smoothed`` (the
smoothed problem of Section 5), ``tpbvp`` (the linear TPBVP of eq. 21 as one
banded system, eq. 54), ``linesearch`` (the exact penalty and Armijo rule,
written once), ``anchor`` (the off-line optimum as an exact solution, beyond
the paper) and ``law`` (the cycle).
"""

from .law import STEP_INPUTS, CorrectionGuidance, StepStatus
from .options import PAPER, CorrectionOptions

__all__ = ["PAPER", "STEP_INPUTS", "CorrectionGuidance", "CorrectionOptions", "StepStatus"]
