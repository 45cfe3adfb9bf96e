"""The flight cache of an experiment: keyed by the scenario, the laws and the code itself.

Each flight is written atomically the moment it ends, so an interrupted run
resumes where it stopped, and changed code never serves a stale flight.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from ..reporting.files import write_json
from ..version import __version__


def _source_hash():
    """A hash of the package's own source: a changed model or law invalidates cached flights."""
    digest = hashlib.sha256()
    for path in sorted(Path(__file__).parents[1].rglob("*.py")):
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def fingerprint(scenario, laws):
    """A key of everything a cached flight depends on: scenario, laws and the code itself."""
    text = json.dumps(
        {
            "scenario": scenario.model_dump(mode="json"),
            "laws": list(laws),
            "version": __version__,
            "source": _source_hash(),
        },
        sort_keys=True,
    )
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def save_run(path, row, record):
    """Write one flight's row and histories to ``path`` (compact JSON, atomically)."""
    data = {
        "row": row,
        "record": {k: v for k, v in record.items() if k != "cycles"},
        "cycles": record["cycles"],
    }
    write_json(path, data, indent=None)


def load_run(path):
    """The row and histories that :func:`save_run` wrote."""
    data = json.loads(Path(path).read_text())
    row = {k: float("nan") if v is None else v for k, v in data["row"].items()}  # null was NaN
    record = {k: np.asarray(v, float) for k, v in data["record"].items()}
    record["cycles"] = {k: np.asarray(v, float) for k, v in data["cycles"].items()}
    return row, record
