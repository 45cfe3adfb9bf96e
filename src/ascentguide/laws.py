"""The guidance laws by name: each law's builder, and what the rest of the package needs to know of it.

A law of your own is one :func:`register_law` call (``docs/own_law.md``):
the scenario's ``[guidance] law``, ``reproduce --laws``, ``montecarlo
--laws`` and every study then know it by name.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from .guidance.correction.options import PAPER, CorrectionOptions

# The laws themselves (CasADi, SciPy) are imported by their builders, so that naming a law,
# or checking a name (``--laws``), loads nothing heavy.

DEFAULT_LAW = "correction-adaptive"


@dataclass(frozen=True)
class LawSpec:
    """A named guidance law: everything the rest of the package needs to know of it.

    Attributes
    ----------
    description : str
        One line, as ``reproduce`` and the docs print it.
    build : callable
        ``build(scenario, model, reference, navigation_std, **changes) -> (law, estimator or None)``.
    short : str
        Its column label in the printed Table 2.
    correction : dict or None
        For a correction law, the :class:`CorrectionOptions` it changes.
    estimator, end_game : bool
        Flies with the in-flight estimator; tries the end game's predictor-corrector.
    in_table2 : bool
        Flown by ``reproduce`` unless ``--laws`` says otherwise.
    tracks : bool
        Follows the tracking reference (``[tracking] alpha_margin_deg``) and is
        itself the safe law, so it hands over to no other.
    """

    description: str
    build: object
    short: str
    correction: dict | None = None
    estimator: bool = False
    end_game: bool = False
    in_table2: bool = False
    tracks: bool = False


def _correction_law(name):
    """The builder of the named correction law: the scenario's tuning and the law's own options."""

    def build(scenario, model, reference, navigation_std=None, **changes):
        from .guidance.correction import CorrectionGuidance
        from .guidance.estimation import AeroEstimator, EstimatorOptions

        law = CorrectionGuidance(model, reference, correction_options(scenario, name, **changes))
        if not LAWS[name].estimator:
            return law, None
        options = EstimatorOptions(state_acceleration_mps2=scenario.guidance.estimator_acceleration_mps2)
        return law, AeroEstimator(model, options, navigation_std=navigation_std)

    return build


def _tracking_law(scenario, model, reference, navigation_std=None):
    from .guidance.tracking import TrackingGuidance

    return TrackingGuidance(model, reference, tracking_options(scenario)), None


def _rti_law(scenario, model, reference, navigation_std=None):
    from .guidance.rti import RTIGuidance, RTIOptions

    return RTIGuidance(model, reference, RTIOptions(nodes=scenario.guidance.nodes)), None


def _nlp_law(scenario, model, reference, navigation_std=None):
    from .guidance.nlp import NLPGuidance

    return NLPGuidance(model, reference, scenario.guidance.nodes), None


#: The named laws; :func:`register_law` adds one. Each row is the whole difference between them.
LAWS = {}


def register_law(name, spec):
    """Add a guidance law by ``name``: the scenario, the CLI and every study see it.

    Register it before a scenario naming it is loaded. A campaign ships the spec to its Dask
    workers, so a law registered in a script flies there too (``examples/custom_law.py``).

    Parameters
    ----------
    name : str
        What ``[guidance] law``, ``--laws`` and the tables call it.
    spec : LawSpec
        Its builder and roles.

    Examples
    --------
    >>> import ascentguide as ag
    >>> ag.register_law("tracking-copy", ag.LawSpec("tracking again", ag.LAWS["tracking"].build, "trk2"))
    >>> "tracking-copy" in ag.LAWS
    True
    """
    LAWS[name] = spec


register_law(
    "paper",
    LawSpec(
        "the paper's correction guidance as published: its smoothing of every bound, exact Hessian, "
        "its own problem on N nodes",
        _correction_law("paper"),
        "paper",
        correction=PAPER,
        in_table2=True,
    ),
)
register_law(
    "correction",
    LawSpec(
        "the project's correction guidance on the nominal model: anchored on the off-line optimum, "
        "throttle active set, held bound curvature; the end game's predictor-corrector",
        _correction_law("correction"),
        "corr",
        correction={},
        end_game=True,
        in_table2=True,
    ),
)
register_law(
    "correction-adaptive",
    LawSpec(
        "the correction guidance with the in-flight estimate of the lift, drag and thrust scale "
        "factors, anchored until the estimate departs from the nominal model; the end game's "
        "predictor-corrector",
        _correction_law("correction-adaptive"),
        "adapt",
        correction={"release_anchor": True},
        estimator=True,
        end_game=True,
        in_table2=True,
    ),
)
register_law(
    "tracking",
    LawSpec(
        "energy-indexed LQR tracking of the off-line nominal optimum",
        _tracking_law,
        "track",
        in_table2=True,
        tracks=True,
    ),
)
register_law(
    "rti",
    LawSpec(
        "real-time-iteration NMPC: one SQP step a cycle (exact Hessian, HPIPM) on a multiple-shooting "
        "transcription of the same problem and N; the end game's predictor-corrector",
        _rti_law,
        "rti",
        end_game=True,
    ),
)
register_law(
    "nlp",
    LawSpec(
        "full re-optimisation every cycle: IPOPT on the same problem and N",
        _nlp_law,
        "nlp",
    ),
)
#: the laws ``reproduce`` flies by default
TABLE2_LAWS = tuple(name for name, spec in LAWS.items() if spec.in_table2)


def correction_options(scenario, law=DEFAULT_LAW, **changes):
    """The correction options of a named law with the scenario's tuning (``changes``: a study's own)."""
    spec = LAWS[law]
    if spec.correction is None:
        raise ValueError(f"{law!r} is not a correction law")
    g = scenario.guidance
    options = CorrectionOptions(
        nodes=g.nodes, sharpness=g.sharpness, throttle_sharpness=g.throttle_sharpness, backend=g.backend
    )
    return dataclasses.replace(options, **spec.correction, **changes)


def tracking_options(scenario):
    """The tracking law's LQR weights from the scenario's ``[tracking]``."""
    from .guidance.tracking import TrackingOptions

    t = scenario.tracking
    return TrackingOptions(
        state=t.state_weights, alpha=t.alpha_weight, terminal=t.terminal_weights, gain_hold_s=t.gain_hold_s
    )
