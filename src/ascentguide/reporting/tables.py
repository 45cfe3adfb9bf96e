"""Table 2 as CSV and as the printed table."""

from __future__ import annotations

CSV_KEYS = (
    "case",
    "guidance",
    "outcome",
    "dr_f_m",
    "dv_f_mps",
    "dgamma_f_deg",
    "fuel_kg",
    "hindsight_fuel_kg",
    "gap_percent",
    "equal_terms_fuel_kg",
    "equal_terms_gap_percent",
    "q_max_pa",
    "alpha_min_deg",
    "alpha_max_deg",
    "final_time_s",
    "reached_final_energy",
    "cycles",
    "cycle_ms_median",
)


def table_csv(rows):
    """Table 2 as CSV text, one row per case and law."""
    lines = [",".join(CSV_KEYS)]
    for r in rows:
        lines.append(
            ",".join(str(r[k]) if isinstance(r[k], (str, bool)) else f"{r[k]:.6g}" for k in CSV_KEYS)
        )
    return "\n".join(lines) + "\n"


def format_table(result):
    """The printed Table 2: the paper's layout for the default law, then every law's row and outcome."""
    rows = {(r["case"], r["guidance"]): r for r in result["rows"]}
    laws = list(result["laws"])
    short = result.get("law_labels", {})  # each law's column label (``LawSpec.short``)
    default = result["default_law"]
    cases = list(result["hindsight"])
    w = max(8, 2 + max(len(c) for c in cases))
    head = f"{'case':<{w}}{'dr_f m':>9}{'dv_f m/s':>10}{'dgam_f deg':>11}"
    head += "".join(f"{'fuel ' + short.get(law, law):>12}" for law in laws)
    head += f"{'hindsight':>11}" + "".join(f"{'gap ' + short.get(law, law):>11}" for law in laws)
    head += f"{'q_max kPa':>11}"
    lines = [
        f"Table 2: terminal errors and q_max of the default law ({default}); fuel in kg, gaps in % "
        "against the hindsight optimum; * marks a flight that failed its requirements",
        head,
    ]
    for case in cases:
        c = rows[(case, default)]
        line = f"{case:<{w}}{c['dr_f_m']:9.2f}{c['dv_f_mps']:10.4f}{c['dgamma_f_deg']:11.4f}"
        for law in laws:
            r = rows[(case, law)]
            line += f"{r['fuel_kg']:11.2f}" + (" " if r["outcome"] == "pass" else "*")
        line += f"{result['hindsight'][case]['fuel_kg']:11.2f}"
        line += "".join(f"{rows[(case, law)]['gap_percent']:+11.3f}" for law in laws)
        line += f"{c['q_max_pa'] / 1e3:11.3f}"
        lines.append(line)
    lines += [
        "",
        "Every law at E = E_f (gap=: against the hindsight optimum on the flight's own terms,"
        " its landing as the target and its q_max as the limit):",
    ]
    lines.append(
        f"{'case':<{w}}{'guidance':<21}{'dr_f m':>9}{'dv_f m/s':>10}{'dgam_f deg':>11}{'fuel kg':>10}"
        f"{'gap %':>8}{'gap= %':>8}{'q_max kPa':>11}{'t_f s':>8}{'cycles':>7}{'ms/cycle':>9}  outcome"
    )
    for r in result["rows"]:
        flag = r["outcome"] if r["outcome"] == "pass" else f"FAIL {r['outcome']}: {r['outcome_reason']}"
        lines.append(
            f"{r['case']:<{w}}{r['guidance']:<21}{r['dr_f_m']:9.2f}{r['dv_f_mps']:10.4f}{r['dgamma_f_deg']:11.4f}"
            f"{r['fuel_kg']:10.2f}{r['gap_percent']:+8.3f}{r['equal_terms_gap_percent']:+8.3f}"
            f"{r['q_max_pa'] / 1e3:11.3f}{r['final_time_s']:8.2f}"
            f"{r['cycles']:7d}{r['cycle_ms_median']:9.2f}  {flag}"
        )
    margin_fuel = result.get("tracking_reference_fuel_kg")
    if margin_fuel is not None and margin_fuel != result["reference_fuel_kg"]:
        lines.append(
            f"The tracking law follows a reference with alpha's margin ([tracking] alpha_margin_deg): "
            f"{margin_fuel:.2f} kg nominal, against {result['reference_fuel_kg']:.2f} kg."
        )
    failed = [r for r in result["rows"] if r["outcome"] != "pass"]
    lines.append(
        f"{len(result['rows']) - len(failed)} of {len(result['rows'])} flights pass the requirements"
        + ("" if not failed else f"; {len(failed)} FAIL")
    )
    return "\n".join(lines)
