"""The figures of a sweep, drawn from its summary columns (summary.csv's headers:
'V [m/s]', 'peak |h/b| [1]', ...), so a Parquet store and a folder of CSVs give
the same figures.

one swept parameter   <name>_sweep.png  peaks, tail ratio and peak |u| vs it, one line per case
two                   <name>_map.png    [plot] map (default: the tail ratio of the first plotted
                                        variable) over both, one panel per case, the boundary
                                        ([plot] boundary, default 0.999) drawn
three or more         <name>_pairs.png  every two swept values, points coloured by that metric
A speed swept relative to V_F is shown as V / V_F.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from wingflap import units as _units
from wingflap.cosim.designs import Sweep
from wingflap.results import files as _files
from wingflap.results import plots as _plots

TAIL_BOUNDARY = 0.999  # tail ratio at or above: the peak lies in the last quarter (not decaying)


def _shown(label: str, unit: str) -> str:
    """An axis text: the label and its unit in brackets; a dimensionless one shows none."""
    u = _units.unit_label(unit)
    return label if u in ("", "1") else f"{label} [{u}]"


_NUMBER_UNIT = re.compile(r"\s*[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?\s*(\S.*?)\s*")


def _written_unit(raws: list) -> str | None:
    """The unit every raw value of a swept parameter is written in ("1 ms", "20 ms": "ms"),
    None if they are not all written "<number> <same unit>"."""
    units = set()
    for r in raws:
        m = _NUMBER_UNIT.fullmatch(r) if isinstance(r, str) else None
        if m is None:
            return None
        units.add(m.group(1))
    return units.pop() if len(units) == 1 else None


def _axis(sc, k, name, label, unit, columns):
    """(values, axis text) of a swept parameter; V_F-relative values as V / V_F, values
    all written in one unit ("1 ms" ... "25 ms") shown in it, else SI."""
    xs = np.asarray(columns[f"{label} [{_units.unit_label(unit)}]"], float)
    sweep: Sweep = sc.sweep
    raws = [p[k] for p in sweep.points]
    if sc.V_F and all(isinstance(r, str) and "V_F" in r for r in raws):
        return xs / sc.V_F, f"{label} / V_F (V_F = {sc.V_F:.2f} m/s)"
    written = _written_unit(raws)
    if written is not None and unit:  # the scenario converted these values already: it converts
        factor, shown = _units.display(unit, written)
        return factor * xs, _shown(label, shown)
    return xs, _shown(label, unit)


def _map_column(sc, columns):
    """(header of the mapped metric, its boundary level or None)."""
    want = sc.plot.get("map")
    first = sc.plot["variables"][0]
    if want is None:
        want = _files.metric_column("tail_ratio", sc.plot.get("labels", {}).get(first, first))
    for h in columns:
        if _files.split_column(h)[0] == want or h == want:
            b = sc.plot.get("boundary")
            if b is None and want.startswith("tail ratio of "):
                b = TAIL_BOUNDARY
            return h, b
    raise KeyError(
        f"[plot] map = {want!r} is not a summary column; columns: "
        + ", ".join(_files.split_column(h)[0] for h in columns)
    )


def figures(sc, params: list, columns: dict, folder: Path, final: Path) -> dict:
    """Draw the figure of the sweep's parameter count (params: [(name, label, SI unit)]);
    {"sweep_png"|"map_png"|"pairs_png": path}."""
    cases = np.asarray(columns.get("case", [""] * len(next(iter(columns.values())))), dtype=object)
    if len(params) == 1:
        return {"sweep_png": str(final / _one(sc, params[0], columns, folder).name)}
    z_key, boundary = _map_column(sc, columns)
    z = np.asarray([np.nan if v is None or v == "" else float(v) for v in columns[z_key]])
    z_name, z_unit = _files.split_column(z_key)
    z_label = _shown(z_name, z_unit or "1")
    if len(params) == 2:
        (x, x_label), (y, y_label) = (_axis(sc, k, *p, columns) for k, p in enumerate(params))
        panels = [(c, x[cases == c], y[cases == c], z[cases == c]) for c in dict.fromkeys(cases)]
        path = folder / f"{sc.name}_map.png"
        _plots.plot_map(
            path,
            panels,
            x_label,
            y_label,
            z_label,
            boundary,
            f"{_files.split_column(z_key)[0]} = {boundary:g}" if boundary is not None else "",
            title=sc.title(),
        )
        return {"map_png": str(final / path.name)}
    cols = {}
    for k, p in enumerate(params):
        v, text = _axis(sc, k, *p, columns)
        cols[text] = v
    cols[z_label] = z
    path = folder / f"{sc.name}_pairs.png"
    _plots.plot_pairs(path, cols, z_label, title=sc.title())
    return {"pairs_png": str(final / path.name)}


def _one(sc, param, columns, folder: Path) -> Path:
    """Peaks (and the tail ratio, peak u) vs the swept parameter, axes in words and units."""
    x, x_label = _axis(sc, 0, *param, columns)
    x_key = f"{param[1]} [{_units.unit_label(param[2])}]"
    labels = sc.plot.get("labels", {})
    wanted = [_files.metric_column("peak", labels.get(q, q)) for q in sc.plot["variables"][:3]]
    first = sc.plot["variables"][0]
    wanted.append(_files.metric_column("tail_ratio", labels.get(first, first)))
    cols = [h for w in wanted for h in columns if _files.split_column(h)[0] == w]
    cols += [
        h for h in columns if h.startswith("peak |") and _files.split_column(h)[0] not in wanted and h not in cols
    ][:1]
    rows = [dict(zip(columns, vals)) for vals in zip(*columns.values())]
    scale = (x[0] / float(rows[0][x_key])) if rows and float(rows[0][x_key]) else 1.0
    path = folder / f"{sc.name}_sweep.png"
    return _plots.plot_sweep(
        path, rows, x_key, cols, title=sc.title(), x_label=x_label, x_scale=scale, y_labels={h: h for h in cols}
    )
