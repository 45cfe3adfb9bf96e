"""Figures: the paper's Figures 4 to 8 and a trajectory's panels."""

from __future__ import annotations

from pathlib import Path

import numpy as np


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


FIGURES = (
    ("figure4_altitude.png", "altitude_m", "altitude (km)", 1e-3),
    ("figure5_velocity.png", "velocity_mps", "speed (m/s)", 1.0),
    ("figure6_flight_path.png", "flight_path_deg", "flight-path angle (deg)", 1.0),
    ("figure7_alpha.png", "alpha_deg", "angle of attack (deg)", 1.0),
    ("figure8_dynamic_pressure.png", "q_pa", "dynamic pressure (kPa)", 1e-3),
)
LAW_STYLES = ("-", "--", ":", "-.")


def plot_figures(out, records, rows, hindsight, q_max_pa, default_law):
    """Figures 4 to 8: one quantity against time; colour marks the case, line style the law.

    ``records`` maps ``(case, law)`` to a flight record; ``hindsight`` maps a
    case to its hindsight optimum's series (drawn wide and faint in the
    case's colour, the band a flight should hug), or None. A flight that
    failed its requirements ends in an x.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    cases = list(dict.fromkeys(case for case, _ in records))
    laws = list(dict.fromkeys(law for _, law in records))
    laws.sort(key=lambda law: law != default_law)  # the default law first, solid
    outcome = {(r["case"], r["guidance"]): r["outcome"] for r in rows}
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    style = {law: LAW_STYLES[i % len(LAW_STYLES)] for i, law in enumerate(laws)}
    for name, key, label, scale in FIGURES:
        fig, ax = plt.subplots(figsize=(9.5, 4.8))
        for i, case in enumerate(cases):
            colour = colours[i % len(colours)]
            series = (hindsight or {}).get(case)
            if series is not None:
                ax.plot(series["time_s"], np.asarray(series[key]) * scale, color=colour, lw=5, alpha=0.2)
            for law in laws:
                r = records[(case, law)]
                y = np.asarray(r[key]) * scale
                ax.plot(r["time_s"], y, style[law], color=colour, lw=1.3 if law == default_law else 0.9)
                if outcome.get((case, law), "pass") != "pass":
                    ax.plot(r["time_s"][-1], y[-1], "x", color=colour, ms=9, mew=2)
        if key == "q_pa":
            ax.axhline(q_max_pa * scale, color="k", lw=1, ls=(0, (5, 2, 1, 2)))
        ax.set_xlabel("time (s)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        handles = [
            Line2D([], [], color=colours[i % len(colours)], lw=2, label=c) for i, c in enumerate(cases)
        ]
        handles += [Line2D([], [], color="k", ls=style[law], label=law) for law in laws]
        handles.append(Line2D([], [], color="k", lw=5, alpha=0.2, label="hindsight optimum"))
        if any(v != "pass" for v in outcome.values()):
            handles.append(
                Line2D([], [], color="k", ls="", marker="x", mew=2, label="failed its requirements")
            )
        if key == "q_pa":
            handles.append(Line2D([], [], color="k", lw=1, ls=(0, (5, 2, 1, 2)), label="q limit"))
        ax.legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
        fig.tight_layout()
        fig.savefig(Path(out) / name, dpi=120)
        plt.close(fig)
