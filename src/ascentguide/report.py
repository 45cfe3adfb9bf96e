"""Writing results: atomic files, JSON and figures."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np


def write_atomic(path, text):
    """Write text to ``path`` so that readers see the old file or the new one, never half."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as handle:
            handle.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _plain(value):
    """Plain Python values for JSON; a non-finite number becomes null (JSON has no NaN)."""
    if isinstance(value, (float, np.floating)) and not np.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    return value


def write_json(path, data):
    """Write ``data`` as indented JSON, atomically."""
    write_atomic(path, json.dumps(_plain(data), indent=2) + "\n")


def plot_trajectory(path, series, q_max_pa):
    """Altitude, speed, flight-path angle, alpha, throttle and q against time.

    ``series`` maps a label to a dict with keys ``time_s``, ``altitude_m``,
    ``velocity_mps``, ``flight_path_deg``, ``alpha_deg``, ``throttle``, ``q_pa``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [
        ("altitude_m", "altitude (km)", 1e-3),
        ("velocity_mps", "speed (m/s)", 1.0),
        ("flight_path_deg", "flight-path angle (deg)", 1.0),
        ("alpha_deg", "alpha (deg)", 1.0),
        ("throttle", "throttle (-)", 1.0),
        ("q_pa", "dynamic pressure (kPa)", 1e-3),
    ]
    fig, axes = plt.subplots(2, 3, figsize=(13, 7), sharex=True)
    for ax, (key, label, scale) in zip(axes.flat, panels):
        for name, s in series.items():
            ax.plot(s["time_s"], np.asarray(s[key]) * scale, label=name)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        if key == "throttle":
            ax.set_ylim(-0.05, 1.05)
    axes.flat[-1].axhline(q_max_pa * 1e-3, color="k", ls="--", lw=1, label="q limit")
    axes.flat[-1].legend(fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
