"""Tables on a full grid: read from long-format CSV, interpolated by cubic B-splines.

The interpolant is a CasADi function, so a table differentiates twice and
compiles to C like the closed-form fits. The aerodynamic table
(:class:`~ascentguide.model.vehicle.aero.TableAero`) and the engine's tables
(:meth:`~ascentguide.model.vehicle.propulsion.Scramjet.from_tables`) are read
alike.
"""

from __future__ import annotations

import csv
from pathlib import Path

import casadi as ca
import numpy as np

_COUNT = {2: "two", 3: "three", 4: "four", 5: "five"}
_LABEL = {"mach": "Mach", "alpha_deg": "alpha"}


def read_grid_csv(path, axes, values):
    """The grids and value arrays of a long-format CSV with the columns ``axes + values``.

    Returns ``(grids, arrays)``: one sorted grid per axis, and per value
    column an array of shape ``(len(grid_0), len(grid_1), ...)``. A file
    without the columns, with no rows, with a row that is not all numbers,
    with a value that is not finite, or that is not a full grid raises
    ValueError naming the file and the fault.
    """
    columns = (*axes, *values)
    with Path(path).open(newline="", encoding="utf-8") as handle:
        reader = csv.DictReader(handle)
        missing = [c for c in columns if c not in (reader.fieldnames or ())]
        if missing:
            raise ValueError(f"{path}: needs the columns {', '.join(columns)}; missing {', '.join(missing)}")
        try:
            rows = [tuple(float(r[c]) for c in columns) for r in reader]
        except (TypeError, ValueError):
            count = _COUNT.get(len(columns), str(len(columns)))
            raise ValueError(f"{path}: every row needs {count} numbers ({', '.join(columns)})") from None
    if not rows:
        raise ValueError(f"{path}: the table has no rows")
    data = np.array(rows)
    if not np.all(np.isfinite(data)):
        raise ValueError(f"{path}: the table holds a value that is not a finite number")
    grids = [np.unique(data[:, k]) for k in range(len(axes))]
    if len(data) != np.prod([g.size for g in grids]):
        raise ValueError(f"{path}: the table is not a full {' x '.join(_LABEL.get(a, a) for a in axes)} grid")
    index = tuple(np.searchsorted(g, data[:, k]) for k, g in enumerate(grids))
    arrays = []
    for k in range(len(values)):
        array = np.full([g.size for g in grids], np.nan)
        array[index] = data[:, len(axes) + k]
        arrays.append(array)
    return grids, arrays


def bspline(name, grids, values, labels):
    """A cubic B-spline interpolant of ``values`` on ``grids`` (each strictly increasing, >= 4 points)."""
    grids = [np.asarray(g, float) for g in grids]
    values = np.asarray(values, float)
    shape = tuple(g.size for g in grids)
    if values.shape != shape:
        raise ValueError(f"table values must have shape {shape}, got {values.shape}")
    for label, grid in zip(labels, grids):
        if grid.size < 4 or np.any(np.diff(grid) <= 0):
            raise ValueError(f"{label} grid must be strictly increasing with >= 4 points")
    # CasADi wants the values with the first grid dimension running fastest.
    return ca.interpolant(name, "bspline", grids, values.ravel(order="F"))
