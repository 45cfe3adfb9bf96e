"""Figures: the paper's Figures 4 to 8 and a trajectory's panels."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..scenario import REACHED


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


def plot_figures(out, records, rows, hindsight, q_max_pa, default_law, q_requirement_pa=None):
    """Figures 4 to 8: one quantity against time; colour marks the case, line style the law.

    ``records`` maps ``(case, law)`` to a flight record; ``hindsight`` maps a
    case to its hindsight optimum's series (drawn wide and faint in the
    case's colour, the band a flight should hug), or None. A flight that
    failed its requirements is marked x where it failed: at its peak q for a
    q exceedance, at its end otherwise. Figure 8 draws the q limit and,
    if given, the requirement a flight is judged by.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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
                failed = outcome.get((case, law), "pass")
                if failed != "pass":  # where it failed: its peak q, or its end (a miss, a loss)
                    k = int(np.nanargmax(r["q_pa"])) if failed == "q_exceeded" else len(y) - 1
                    ax.plot(r["time_s"][k], y[k], "x", color=colour, ms=9, mew=2)
        if key == "q_pa":
            ax.axhline(q_max_pa * scale, color="k", lw=1, ls=(0, (5, 2, 1, 2)))
            if q_requirement_pa is not None:
                ax.axhline(q_requirement_pa * scale, color="tab:red", lw=1, ls=":")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        any_failed = any(v != "pass" for v in outcome.values())
        handles = _figure_legend(cases, laws, colours, style, any_failed, key == "q_pa", q_requirement_pa)
        ax.legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
        fig.tight_layout()
        fig.savefig(Path(out) / name, dpi=120)
        plt.close(fig)


def _save(fig, ax, path, xlabel, ylabel):
    """Label, grid and legend one axis, and write the figure."""
    import matplotlib.pyplot as plt

    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _figure_legend(cases, laws, colours, style, failed, q_figure, q_requirement_pa):
    """A Figure 4-8 legend's handles: the cases' colours, the laws' styles, the hindsight band, the
    failure marker where a flight failed, and on the q figure its limit and requirement lines."""
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=colours[i % len(colours)], lw=2, label=c) for i, c in enumerate(cases)]
    handles += [Line2D([], [], color="k", ls=style[law], label=law) for law in laws]
    handles.append(Line2D([], [], color="k", lw=5, alpha=0.2, label="hindsight optimum"))
    if failed:
        handles.append(Line2D([], [], color="k", ls="", marker="x", mew=2, label="failed its requirements"))
    if q_figure:
        handles.append(Line2D([], [], color="k", lw=1, ls=(0, (5, 2, 1, 2)), label="q limit"))
        if q_requirement_pa is not None:
            handles.append(Line2D([], [], color="tab:red", lw=1, ls=":", label="q requirement"))
    return handles


#: axis labels of the campaign figures, by column
LABELS = {
    "dr_f_m": "altitude error at E_f (m)",
    "dv_f_mps": "speed error at E_f (m/s)",
    "dgamma_f_deg": "flight-path error at E_f (deg)",
}
#: the probability the dispersion ellipse of the terminal errors holds (a normal fit of the landed flights)
ELLIPSE_PROBABILITY = 0.99


def _ellipse(ax, x, y, colour):
    """The ``ELLIPSE_PROBABILITY`` ellipse of a normal fit to the points (x, y); nothing with < 3."""
    from matplotlib.patches import Ellipse
    from scipy import stats

    if len(x) < 3:
        return
    cov = np.cov(np.vstack([x, y]))
    values, vectors = np.linalg.eigh(cov)
    scale = np.sqrt(stats.chi2.ppf(ELLIPSE_PROBABILITY, 2) * np.maximum(values, 0.0))
    angle = np.degrees(np.arctan2(vectors[1, 1], vectors[0, 1]))
    ax.add_patch(
        Ellipse(
            (np.mean(x), np.mean(y)), 2 * scale[1], 2 * scale[0], angle=angle, fill=False, ec=colour, lw=1
        )
    )


OUTCOME_COLOURS = {
    "pass": "#2ca02c",
    "terminal_miss": "#ff7f0e",
    "q_exceeded": "#9467bd",
    "lost": "#d62728",
    "bad_command": "#000000",
    "error": "#7f7f7f",
}


def plot_campaign(out, table, laws, requirements, parameters, default_law):
    """A campaign's figures in ``out``: terminal errors against the tolerance box, q_max, fuel, failure map.

    ``table`` is the campaign's DataFrame (one row per run and law).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    landed = table[table["outcome"].isin(REACHED)]
    _plot_terminal_errors(plt, out, table, landed, laws, requirements, colours)
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    values = [landed[landed["law"] == law]["q_max_pa"] / 1e3 for law in laws]
    ax.hist(values, bins=30, label=list(laws), color=colours[: len(laws)], alpha=0.8)
    ax.axvline(requirements.q_max_pa / 1e3, color="k", lw=1, ls="--", label="requirement")
    _save(fig, ax, out / "q_max.png", "largest dynamic pressure (kPa)", "flights")
    key, label = ("gap", "gap to the hindsight optimum (%)") if "gap" in table else ("fuel_kg", "fuel (kg)")
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    for i, law in enumerate(laws):
        v = np.sort(landed[landed["law"] == law][key].to_numpy(float))
        ax.step(
            v,
            np.arange(1, len(v) + 1) / max(1, len(v)),
            where="post",
            color=colours[i % len(colours)],
            label=law,
        )
    _save(fig, ax, out / "fuel_ecdf.png", label, "fraction of the flights that reached E_f")
    if len(parameters) >= 2:
        _plot_failure_map(plt, out, table[table["law"] == default_law], parameters, default_law)


#: axis labels of the dispersed parameters, by name (the failure map's)
PARAMETER_LABELS = {
    "cl_bias": "CL bias",
    "cd_bias": "CD bias",
    "density_bias": "density bias",
    "thrust_bias": "thrust bias",
    "isp_bias": "Isp bias",
    "density_shear_per_km": "density shear (1/km)",
    "d_altitude_m": "initial altitude error (m)",
    "d_velocity_mps": "initial speed error (m/s)",
    "d_flight_path_deg": "initial flight path error (deg)",
    "d_mass_kg": "initial mass error (kg)",
    "alpha_time_constant_s": "alpha lag (s)",
    "alpha_rate_limit_deg_s": "alpha rate limit (deg/s)",
    "throttle_time_constant_s": "throttle lag (s)",
}


def plot_q_envelope(out, histories, q_max_pa, q_requirement_pa):
    """``q_envelope.png``: each law's q across its runs against the energy flown, the median and the
    1 %-99 % band, with the q limit and the requirement.

    ``histories`` maps a law to its runs' q (kPa) at the energy fractions of
    :data:`ascentguide.experiments.campaign.Q_HISTORY_FRACTIONS` (None past a flight's end).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    for i, (law, runs) in enumerate(histories.items()):
        if not runs:
            continue
        q = np.array(runs, dtype=float)
        x = 100 * np.linspace(0.0, 1.0, q.shape[1])
        low, median, high = np.nanpercentile(q, [1, 50, 99], axis=0)
        colour = colours[i % len(colours)]
        ax.fill_between(x, low, high, color=colour, alpha=0.25, lw=0, label=f"{law}: 1 %-99 %")
        ax.plot(x, median, color=colour, lw=1.5, label=f"{law}: median ({len(q)} runs)")
    ax.axhline(q_max_pa / 1e3, color="k", lw=1, ls=(0, (5, 2, 1, 2)), label="q limit")
    ax.axhline(q_requirement_pa / 1e3, color="tab:red", lw=1, ls=":", label="q requirement")
    _save(fig, ax, Path(out) / "q_envelope.png", "energy flown (% of each run's span to E_f)", "q (kPa)")


def _plot_terminal_errors(plt, out, table, landed, laws, requirements, colours):
    """``terminal_errors.png``: altitude against flight-path and speed errors, the requirements' box
    and each law's dispersion ellipse."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for ax, (x, y, box) in zip(
        axes,
        (
            ("dr_f_m", "dgamma_f_deg", (requirements.dr_f_m, requirements.dgamma_f_deg)),
            ("dr_f_m", "dv_f_mps", (requirements.dr_f_m, requirements.dv_f_mps)),
        ),
    ):
        for i, law in enumerate(laws):
            mine = landed[landed["law"] == law]
            ax.plot(mine[x], mine[y], "o", ms=3, alpha=0.6, color=colours[i % len(colours)], label=law)
            _ellipse(ax, mine[x].to_numpy(float), mine[y].to_numpy(float), colours[i % len(colours)])
        ax.add_patch(plt.Rectangle((-box[0], -box[1]), 2 * box[0], 2 * box[1], fill=False, ec="k", lw=1))
        ax.set_xlabel(LABELS[x])
        ax.set_ylabel(LABELS[y])
        ax.grid(alpha=0.3)
    lost = {law: int((table[table["law"] == law]["outcome"] == "lost").sum()) for law in laws}
    axes[0].set_title(
        f"terminal errors at E_f; box: the requirements; ellipses: {100 * ELLIPSE_PROBABILITY:.0f} % "
        "of a normal fit",
        fontsize=9,
    )
    axes[1].set_title(
        "lost flights (not shown): " + ", ".join(f"{k} {v}" for k, v in lost.items()), fontsize=9
    )
    axes[1].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    fig.savefig(out / "terminal_errors.png", dpi=120)
    plt.close(fig)


def _plot_failure_map(plt, out, mine, parameters, default_law):
    """``failure_map.png``: each pair of dispersed parameters, the default law's outcome per run."""
    n = len(parameters)
    fig, axes = plt.subplots(n - 1, n - 1, figsize=(2.1 * (n - 1), 2.1 * (n - 1)), squeeze=False)
    for i in range(1, n):
        for j in range(n - 1):
            ax = axes[i - 1, j]
            if j >= i:
                ax.axis("off")
                continue
            for outcome, colour in OUTCOME_COLOURS.items():
                pick = mine[mine["outcome"] == outcome]
                size = 4 if outcome == "pass" else 12
                ax.scatter(pick[parameters[j]], pick[parameters[i]], s=size, color=colour, label=outcome)
            if j == 0:
                ax.set_ylabel(PARAMETER_LABELS.get(parameters[i], parameters[i]), fontsize=7)
            if i == n - 1:
                ax.set_xlabel(PARAMETER_LABELS.get(parameters[j], parameters[j]), fontsize=7)
            ax.tick_params(labelsize=6)
    handles, labels = axes[n - 2, 0].get_legend_handles_labels()
    axes[0, n - 2].legend(handles, labels, fontsize=7, loc="upper right", title=f"{default_law}: outcome")
    fig.tight_layout()
    fig.savefig(out / "failure_map.png", dpi=110)
    plt.close(fig)
