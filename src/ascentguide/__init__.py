"""ascentguide: optimal ascent guidance for air-breathing launch vehicles.

Implements Optimal Ascent Guidance for Air-Breathing Launch Vehicle Based on
Optimal Trajectory Correction (the paper in ``shared/reference``) on the
winged-cone Generic Hypersonic Vehicle.
"""

from .problem import AscentProblem
from .scenario import load_scenario

__version__ = "0.1.0"
__all__ = ["AscentProblem", "load_scenario", "__version__"]
