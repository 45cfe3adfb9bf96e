"""The campaign figures as a reader sees them: human axis labels with units, the requirement lines."""

import re

import numpy as np
import pandas as pd
import pytest
from matplotlib.figure import Figure

from ascentguide.reporting.figures import plot_campaign, plot_q_envelope
from ascentguide.scenario import load_scenario

#: a label that is a bare identifier (``dgamma_f_deg``, ``q_max_pa``) is a raw column name
RAW = re.compile(r"^[a-z0-9]+(_[a-z0-9]+)+$")
#: a unit in parentheses, or a count of flights
UNIT = re.compile(r"\([^)]+\)|flights")


@pytest.fixture
def saved(monkeypatch):
    """Each figure saved, by file name: its axes' (xlabel, ylabel) and its lines' constant values."""
    figures = {}

    def savefig(fig, path, *args, **kwargs):
        axes = [ax for ax in fig.axes if ax.axison and (ax.lines or ax.collections or ax.patches)]
        figures[str(path).rsplit("/", 1)[-1]] = [
            (ax.get_xlabel(), ax.get_ylabel(), [np.unique(line.get_ydata()) for line in ax.lines])
            + ([np.unique(line.get_xdata()) for line in ax.lines],)
            for ax in axes
        ]

    monkeypatch.setattr(Figure, "savefig", savefig)
    return figures


def campaign_table(n=40, seed=3):
    """A made-up campaign of two laws with every outcome a table can hold."""
    rng = np.random.default_rng(seed)
    outcomes = ["pass"] * (n - 4) + ["terminal_miss", "q_exceeded", "lost", "error"]
    rows = []
    for law in ("correction-adaptive", "tracking"):
        for run, outcome in enumerate(outcomes):
            rows.append(
                {
                    "run": run,
                    "law": law,
                    "outcome": outcome,
                    "dr_f_m": rng.normal(0, 30),
                    "dv_f_mps": rng.normal(0, 0.1),
                    "dgamma_f_deg": rng.normal(0, 0.05),
                    "q_max_pa": 139e3 + rng.normal(0, 300),
                    "fuel_kg": 5300 + rng.normal(0, 50),
                    "cl_bias": rng.uniform(-0.1, 0.1),
                    "d_altitude_m": rng.uniform(-1000, 1000),
                    "alpha_time_constant_s": rng.uniform(0.2, 0.5),
                }
            )
    return pd.DataFrame(rows)


def test_every_campaign_axis_is_labelled_for_a_person_with_its_unit(saved, tmp_path):
    scenario = load_scenario()
    table = campaign_table()
    laws = ("correction-adaptive", "tracking")
    parameters = ["cl_bias", "d_altitude_m", "alpha_time_constant_s"]
    plot_campaign(tmp_path, table, laws, scenario.requirements, parameters, laws[0])
    q = {law: np.full((5, 11), 130.0).tolist() for law in laws}
    plot_q_envelope(tmp_path, q, scenario.constraints.q_max_pa, scenario.requirements.q_max_pa)
    assert set(saved) == {
        "terminal_errors.png",
        "q_max.png",
        "fuel_ecdf.png",
        "failure_map.png",
        "q_envelope.png",
    }
    labels = [label for axes in saved.values() for ax in axes for label in ax[:2] if label]
    assert len(labels) >= 12
    for label in labels:
        assert not RAW.match(label) and label not in table.columns, label
    for name, axes in saved.items():
        if name == "failure_map.png":  # a bias is a fraction: its label names it, no unit
            continue
        for xlabel, ylabel, *_ in axes:
            assert UNIT.search(xlabel) and UNIT.search(ylabel), (name, xlabel, ylabel)


def test_the_q_figures_draw_the_requirement_as_well_as_the_limit(saved, tmp_path):
    scenario = load_scenario()
    requirement_kpa, limit_kpa = scenario.requirements.q_max_pa / 1e3, scenario.constraints.q_max_pa / 1e3
    assert requirement_kpa != limit_kpa  # 140.7 against 140 kPa in the paper's scenario
    laws = ("correction-adaptive",)
    plot_campaign(tmp_path, campaign_table(), laws, scenario.requirements, [], laws[0])
    plot_q_envelope(
        tmp_path, {laws[0]: np.full((3, 5), 130.0).tolist()}, limit_kpa * 1e3, requirement_kpa * 1e3
    )
    ((_, _, _, vertical),) = saved["q_max.png"]
    assert any(np.allclose(v, requirement_kpa) for v in vertical)
    ((_, _, horizontal, _),) = saved["q_envelope.png"]
    constant = [h[0] for h in horizontal if len(h) == 1]
    assert any(np.isclose(c, requirement_kpa) for c in constant) and any(
        np.isclose(c, limit_kpa) for c in constant
    )
