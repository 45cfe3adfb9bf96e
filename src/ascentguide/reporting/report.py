"""A campaign's report: one self-contained HTML page a person reads, the figures embedded."""

from __future__ import annotations

import base64
import html
from pathlib import Path

import numpy as np

from .figures import PARAMETER_LABELS
from .files import write_atomic

#: the campaign figures the page embeds, in order, with their captions
FIGURES = (
    ("terminal_errors.png", "Terminal errors at E_f; the box is the requirements, the ellipses each law's"),
    ("q_max.png", "Peak dynamic pressure of each flight, against the requirement"),
    ("q_envelope.png", "Dynamic pressure across the runs against the energy flown: median, 1 %-99 % band"),
    ("fuel_ecdf.png", "Fuel (or gap to the hindsight optimum) of the flights that reached E_f"),
    ("failure_map.png", "Where in the envelope the default law's flights failed"),
)
WORST = 5  # runs listed per law
STYLE = """body{font-family:system-ui,sans-serif;max-width:70em;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:.5em 0 1.5em}
th,td{border:1px solid #ccc;padding:.25em .6em;text-align:right}
th{background:#f3f3f3}td.text,th.text{text-align:left}code{font-size:90%}.fail{color:#b00}
img{max-width:100%;border:1px solid #ddd}figure{margin:1em 0}figcaption{color:#555}"""


def write_report(out_dir, summary, table, requirements, command="ascentguide montecarlo"):
    """Write ``DIR/report.html``: the summary per law, the requirements, the worst runs each with its
    ``replay`` command, the failure drivers, and the campaign's figures (embedded PNG).

    Parameters
    ----------
    out_dir : str or Path
        The campaign's directory (its figures are read from there).
    summary : dict
        :func:`ascentguide.experiments.campaign.summarise`'s.
    table : pandas.DataFrame
        The runs (``runs.parquet``).
    requirements : RequirementSpec
        What a flight must meet.
    command : str
        How the page writes a replay command.

    Returns
    -------
    Path
        The page written.
    """
    out = Path(out_dir)
    title = f"Campaign: {summary['runs']} runs of seed {summary['seed']} ({summary['sampler']})"
    parts = [
        f"<h1>{html.escape(title)}</h1>",
        "<h2>Summary per law</h2>",
        _summary_table(summary),
        "<p>P(pass): one-sided Clopper-Pearson lower bound at "
        f"{100 * summary['confidence']:.0f} % confidence; "
        f"bounds: the order statistic that covers {100 * summary['coverage']:.0f} % at that confidence "
        "(inf where a flight was lost). A run whose hindsight has no solution is excused.</p>",
        "<h2>Requirements</h2>",
        _table(
            "requirements",
            ["requirement", "limit"],
            [
                ["|altitude error| at E_f", f"{requirements.dr_f_m:g} m"],
                ["|speed error| at E_f", f"{requirements.dv_f_mps:g} m/s"],
                ["|flight-path error| at E_f", f"{requirements.dgamma_f_deg:g} deg"],
                ["peak dynamic pressure", f"{requirements.q_max_pa / 1e3:g} kPa"],
            ],
        ),
        "<h2>Worst runs</h2>",
        _worst_table(out, table, requirements, command),
        "<h2>Failure drivers</h2>",
        _drivers_table(summary),
        "<h2>Figures</h2>",
        *(_figure(out / name, caption) for name, caption in FIGURES if (out / name).exists()),
    ]
    page = (
        f'<!doctype html>\n<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>'
        f"<style>{STYLE}</style></head><body>\n" + "\n".join(parts) + "\n</body></html>\n"
    )
    path = out / "report.html"
    write_atomic(path, page)
    return path


def _table(name, header, rows):
    """An HTML table; the first column is text, the others figures."""
    head = "".join(
        f'<th class="{"text" if i == 0 else ""}">{html.escape(h)}</th>' for i, h in enumerate(header)
    )
    body = "".join(
        "<tr>"
        + "".join(f'<td class="{"text" if i == 0 else ""}">{c}</td>' for i, c in enumerate(row))
        + "</tr>"
        for row in rows
    )
    return f'<table id="{name}"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'


def _number(value, digits):
    return "nan" if value is None or not np.isfinite(value) else f"{value:.{digits}f}"


def _summary_table(summary):
    header = ["law", "flown", "pass", "lost", "miss", "q >", "bad", "error", "excused", "P(pass) >="]
    header += ["99 % |dr| m", "99 % |dv| m/s", "99 % |dgamma| deg", "99 % q kPa"]
    rows = []
    for law, e in summary["laws"].items():
        o, b = e["outcomes"], e["tolerance_bounds"]
        counts = [
            e["flown"],
            o["pass"],
            o["lost"],
            o["terminal_miss"],
            o["q_exceeded"],
            o["bad_command"],
            o["error"],
        ]
        bounds = [
            b["dr_f_m"]["bound"],
            b["dv_f_mps"]["bound"],
            b["dgamma_f_deg"]["bound"],
            b["q_max_pa"]["bound"] / 1e3,
        ]
        rows.append(
            [
                f"<code>{html.escape(law)}</code>",
                *map(str, counts),
                str(e["excused"]),
                f"{e['success_lower_bound']:.4f}",
            ]
            + [_number(v, d) for v, d in zip(bounds, (1, 3, 3, 2))]
        )
    return _table("summary", header, rows)


def _worst_table(out, table, requirements, command):
    """Each law's worst runs by the largest of its errors over their requirements, failures first."""
    limits = {"dr_f_m": requirements.dr_f_m, "dv_f_mps": requirements.dv_f_mps}
    limits |= {"dgamma_f_deg": requirements.dgamma_f_deg}
    score = np.max([table[k].abs().fillna(np.inf) / v for k, v in limits.items()], axis=0)
    score = np.maximum(score, table["q_max_pa"].fillna(np.inf) / requirements.q_max_pa)
    ranked = table.assign(_score=score, _failed=table["outcome"] != "pass")
    rows = []
    for _, group in ranked.groupby("law", sort=False):
        for _, r in group.sort_values(["_failed", "_score"], ascending=False).head(WORST).iterrows():
            replay = f"{command} replay {out} {int(r['run'])} --law {r['law']}"
            outcome = html.escape(str(r["outcome"]))
            rows.append(
                [
                    f"<code>{html.escape(str(r['law']))}</code>",
                    str(int(r["run"])),
                    outcome if r["outcome"] == "pass" else f'<span class="fail">{outcome}</span>',
                    _number(r["dr_f_m"], 1),
                    _number(r["dv_f_mps"], 3),
                    _number(r["dgamma_f_deg"], 3),
                    _number(r["q_max_pa"] / 1e3, 2),
                    f"<code>{html.escape(replay)}</code>",
                ]
            )
    header = ["law", "run", "outcome", "dr m", "dv m/s", "dgamma deg", "q kPa", "replay"]
    return _table("worst", header, rows)


def _drivers_table(summary):
    """The Spearman rank correlation of each dispersed parameter with failing, per law, strongest first."""
    rows = []
    for law, e in summary["laws"].items():
        # None where it cannot be computed (every flight failed, or none)
        drivers = {k: d for k, d in ((e.get("drivers") or {}).get("any") or {}).items() if d}
        drivers = {k: d for k, d in drivers.items() if np.isfinite(d["rho"])}
        for name, d in sorted(drivers.items(), key=lambda kv: -abs(kv[1]["rho"]))[:5]:
            rows.append(
                [
                    f"<code>{html.escape(law)}</code>",
                    html.escape(PARAMETER_LABELS.get(name, name)),
                    f"{d['rho']:+.3f}",
                    f"{d['p_value']:.3g}",
                ]
            )
    if not rows:
        return "<p>No flight failed: nothing drives a failure.</p>"
    return _table("drivers", ["law", "parameter", "Spearman rho with failing", "p-value"], rows)


def _figure(path, caption):
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return (
        f'<figure><img alt="{html.escape(caption)}" src="data:image/png;base64,{data}">'
        f"<figcaption>{html.escape(caption)}</figcaption></figure>"
    )
