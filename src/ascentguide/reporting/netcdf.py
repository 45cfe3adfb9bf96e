"""Flight histories as one self-describing NetCDF file (CF conventions)."""

from __future__ import annotations

import numpy as np

from ..guidance.base import CycleStatus
from ..scenario import OUTCOMES

#: name -> (units, long name) of the sampled histories
SERIES = {
    "altitude_m": ("m", "altitude"),
    "velocity_mps": ("m s-1", "speed"),
    "flight_path_deg": ("degree", "flight-path angle"),
    "mass_kg": ("kg", "vehicle mass"),
    "alpha_deg": ("degree", "commanded angle of attack"),
    "throttle": ("1", "commanded throttle"),
    "q_pa": ("Pa", "dynamic pressure"),
    "mach": ("1", "Mach number"),
    "energy": ("1", "normalised specific energy V^2/2 - 1/R (units g0 r0)"),
    "fuel_kg": ("kg", "fuel burnt"),
}
#: a per-cycle field's units, by the suffix of its name (UDUNITS); a field without one is dimensionless
UNIT_SUFFIXES = {
    "_ms": "ms",
    "_s": "s",
    "_m": "m",
    "_mps": "m s-1",
    "_deg": "degree",
    "_kg": "kg",
    "_pa": "Pa",
}


def units_of(name):
    """The units a field's name says (``cycle_altitude_error_m``: m), "1" if it names none."""
    return next((u for suffix, u in UNIT_SUFFIXES.items() if name.endswith(suffix)), "1")


FLAGS = {"accepted": "rejected accepted", "status_code": " ".join(CycleStatus)}


def _padded(values, n):
    out = np.full(n, np.nan)
    out[: len(values)] = values
    return out


def write_histories(path, records, rows, scenario_json, title="ascentguide closed-loop flights"):
    """Write every flight's histories to ``path``, dimensions ``case`` x ``law`` x ``sample`` (or ``cycle``).

    ``records`` maps ``(case, law)`` to a flight record, ``rows`` are the
    flights' table rows (for the per-flight outcome). Runs are NaN-padded
    after their end; ``time_s`` is an auxiliary coordinate.
    """
    import xarray as xr

    from .files import replace_atomic

    cases = list(dict.fromkeys(case for case, _ in records))
    laws = list(dict.fromkeys(law for _, law in records))
    n_samples = max(len(r["time_s"]) for r in records.values())
    cycle_keys = sorted({k for r in records.values() for k in r["cycles"]})
    n_cycles = max((len(v) for r in records.values() for v in r["cycles"].values()), default=0)

    def grid(get, n):
        out = np.full((len(cases), len(laws), n), np.nan)
        for (case, law), record in records.items():
            out[cases.index(case), laws.index(law)] = _padded(get(record), n)
        return out

    dims, cdims = ("case", "law", "sample"), ("case", "law", "cycle")
    data = {
        k: (dims, grid(lambda r, k=k: r[k], n_samples), {"units": u, "long_name": name})
        for k, (u, name) in SERIES.items()
    }
    for k in cycle_keys:
        values = grid(lambda r, k=k: r["cycles"].get(k, []), n_cycles)
        attrs = {"long_name": f"guidance status per cycle: {k}"}
        if k in FLAGS:
            values = np.where(np.isnan(values), -1, values).astype(np.int8)
            flags = np.arange(len(FLAGS[k].split()), dtype=np.int8)
            attrs.update(flag_values=flags, flag_meanings=FLAGS[k], _FillValue=np.int8(-1))
        else:
            attrs["units"] = units_of(k)
        data[f"cycle_{k}"] = (cdims, values, attrs)
    data["outcome"] = _outcomes(records, rows, cases, laws)
    time = grid(lambda r: r["time_s"], n_samples)
    ds = xr.Dataset(
        data,
        coords={
            "case": cases,
            "law": laws,
            "sample": ("sample", np.arange(n_samples), {"long_name": "integrator sample of the plant"}),
            "cycle": ("cycle", np.arange(n_cycles), {"long_name": "guidance cycle"}),
            "time_s": (dims, time, {"units": "s", "long_name": "time since the start of the flight"}),
        },
        attrs={
            "Conventions": "CF-1.8",
            "title": title,
            "source": "ascentguide",
            "scenario": scenario_json,
            "comment": "NaN after the end of each run",
        },
    )
    replace_atomic(path, lambda tmp: ds.to_netcdf(tmp, engine="scipy"))


def _outcomes(records, rows, cases, laws):
    """The ``outcome`` variable: each flight's outcome as an int8 CF flag (-1: not flown)."""
    code = np.full((len(cases), len(laws)), -1, np.int8)
    for r in rows:
        if (r["case"], r["guidance"]) in records:
            code[cases.index(r["case"]), laws.index(r["guidance"])] = OUTCOMES.index(r["outcome"])
    attrs = {
        "long_name": "the flight's outcome against the scenario's requirements",
        "flag_values": np.arange(len(OUTCOMES), dtype=np.int8),
        "flag_meanings": " ".join(OUTCOMES),
    }
    if (code < 0).any():  # a (case, law) not flown; without one the flags read back as int8
        attrs["_FillValue"] = np.int8(-1)
    return ("case", "law"), code, attrs
