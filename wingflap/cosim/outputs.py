"""What a scenario's runs leave behind: the files of each run, the summary of
all of them, the figures, and the lines printed on the terminal.

Layout of a results folder (docs/scenarios.md): per run ``<stem>.csv`` (SI time
histories) and ``<stem>.json`` (the resolved run and its metrics, SI); for a
single run ``<stem>.png``; for several, ``summary.csv`` / ``summary.json``
(display units, named in every header), ``<name>.png`` (the variants overlaid)
and, for a sweep, ``<name>_sweep.png`` (metrics vs the swept parameter).
Written into a :class:`wingflap.results.files.ResultsFolder`.
"""
from __future__ import annotations

from pathlib import Path

from wingflap.results import plots as _plots
from wingflap.results import files as _files
from wingflap import units as _units
from wingflap.cosim.scenario import Scenario, split_name

METRIC_NAMES = {"peak": "peak |{}|", "rms": "rms {}", "tail_ratio": "tail ratio of {}"}


def units_of(sc: Scenario) -> dict:
    """SI unit of every recorded variable of a concrete scenario."""
    out = {}
    for q in sc.record:
        inst, var = split_name(q)
        if inst in sc.fmus:
            out[q] = sc.fmus[inst].model.variables[var].unit
    return out


def swept_unit(sc: Scenario):
    """SI unit of the swept parameter (None: dimensionless or no sweep)."""
    if sc.sweep is None:
        return None
    from wingflap.cosim.scenario import _targets
    inst, var = _targets(sc.file, "sweep.parameter", sc.fmus, sc.sweep.parameter)[0]
    return sc.fmus[inst].model.variables[var].unit


def run_stem(sc_or_label) -> str:
    """File stem of a run: its label made file-safe ('run' for an unlabeled run)."""
    label = sc_or_label if isinstance(sc_or_label, str) else sc_or_label.label
    safe = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in label).strip("_")
    while "__" in safe:
        safe = safe.replace("__", "_")
    return safe or "run"


def write_run(res, sc: Scenario, folder: Path, plot: bool = True, stem: str | None = None,
              final: Path | None = None) -> dict:
    """CSV + JSON (+ PNG) of one run into folder; {"csv": path, ...}.

    final: where the folder will be once complete (a ResultsFolder's target): the
    file names recorded in the results say that place."""
    folder = Path(folder)
    final = Path(final) if final is not None else folder
    if not res.units:
        res.units = units_of(sc)
    stem = stem or run_stem(res.label)
    files = {"csv": folder / f"{stem}.csv", "json": folder / f"{stem}.json"}
    _files.write_csv(files["csv"], res.time, res.names, res.data, res.units)
    if plot:
        files["png"] = folder / f"{stem}.png"
        _plots.plot_runs(files["png"], [res], sc.plot["variables"], sc.plot["units"], res.units,
                         title=f"{sc.title()} {res.label}".strip(), labels=sc.plot.get("labels"))
    res.files = {k: str(final / v.name) for k, v in files.items()}
    _files.write_json(files["json"], {
        "scenario": res.scenario, "units": {n: _units.unit_label(u) for n, u in res.units.items()},
        "metrics": res.metrics, "elapsed_s": res.elapsed_s, "files": res.files,
        "metric_definitions": "SI; see wingflap/results/run.py; control_energy = sum u_k^2 h_k "
                              "(u held over each step), rms over the run (trapezoidal)"})
    return files


def summary_rows(sc: Scenario, results: list) -> list:
    """One row per run in display units (the scenario's [plot] units, else SI)."""
    sweep = (sc.sweep.parameter, swept_unit(sc)) if sc.sweep is not None else None
    rows = []
    for r in results:
        if not r.units:
            r.units = units_of(sc)
        rows.append(_files.summary_row(r, sc.plot["variables"], sc.plot["units"], sweep))
    return rows


def write_summary(sc: Scenario, results: list, folder: Path, plot: bool = True,
                  final: Path | None = None, rows: list | None = None) -> dict:
    """summary.csv / summary.json, the overlay and the sweep figure of several runs
    (final: as for write_run; rows: summary_rows(sc, results) if the caller has them)."""
    folder = Path(folder)
    final = Path(final) if final is not None else folder
    rows = summary_rows(sc, results) if rows is None else rows
    files = {"runs": [r.files for r in results]}
    _files.write_table(folder / "summary.csv", rows)
    files["summary_csv"] = str(final / "summary.csv")
    files["summary_json"] = str(final / "summary.json")
    _files.write_json(folder / "summary.json", {
        "scenario": sc.name, "file": str(sc.file), "description": sc.description,
        "overrides": sc.overrides, "V_F_m_s": sc.V_F,
        "display_units": {q: _units.display(results[0].units.get(q), sc.plot["units"].get(q))[1]
                          for q in sc.plot["variables"]},
        "rows": rows,
        "runs": [{"label": r.label, "scenario": r.scenario, "metrics": r.metrics,
                  "files": r.files, "elapsed_s": r.elapsed_s} for r in results]})
    if plot:
        _plots.plot_runs(folder / f"{sc.name}.png", results, sc.plot["variables"], sc.plot["units"],
                         results[0].units, title=sc.title(), labels=sc.plot.get("labels"))
        files["png"] = str(final / f"{sc.name}.png")
    if plot and sc.sweep is not None and len(sc.sweep.values) > 1:
        _sweep_figure(sc, results, rows, folder / f"{sc.name}_sweep.png")
        files["sweep_png"] = str(final / f"{sc.name}_sweep.png")
    return files


def _sweep_figure(sc: Scenario, results: list, rows: list, path: Path) -> Path:
    """Peaks (and the tail ratio, peak u) vs the swept parameter, axes in words and units."""
    param, unit = sc.sweep.parameter, swept_unit(sc)
    x_key = _files.column(param, unit)
    scale, x_label = 1.0, f"{param} [{_units.unit_label(unit)}]"
    if sc.V_F and all(isinstance(v, str) and "V_F" in v for v in sc.sweep.values):
        scale = 1.0 / sc.V_F
        x_label = f"{param} / V_F [1] (V_F = {sc.V_F:.2f} m/s)"
    labels = sc.plot.get("labels", {})
    cols, y_labels = [], {}
    for q in sc.plot["variables"][:3]:
        _, u = _units.display(results[0].units.get(q), sc.plot["units"].get(q))
        key = f"{q}:peak [{u}]"
        cols.append(key)
        y_labels[key] = f"peak |{labels.get(q, q)}| [{u}]"
    first = sc.plot["variables"][0]
    key = f"{first}:tail_ratio [1]"
    cols.append(key)
    y_labels[key] = f"tail ratio of {labels.get(first, first)} [1]"
    peak_u = [k for k in rows[0] if k.startswith("peak_u [")] if rows else []
    if peak_u:
        cols.append(peak_u[0])
        y_labels[peak_u[0]] = "peak |u| " + peak_u[0][len("peak_u "):]
    return _plots.plot_sweep(path, rows, x_key, cols, title=sc.title(), x_label=x_label,
                             x_scale=scale, y_labels=y_labels)


def terminal_lines(sc: Scenario, results: list) -> list:
    """The lines `wingflap run` prints per run: peaks in display units, units written."""
    lines = []
    labels = sc.plot.get("labels", {})
    for r in results:
        if not r.units:
            r.units = units_of(sc)
        m = r.metrics["variables"]
        parts = [f"{r.label or 'run'}:"]
        for q in sc.plot["variables"][:3]:
            if q in m:
                f, u = _units.display(r.units.get(q), sc.plot["units"].get(q))
                parts.append(f"peak |{labels.get(q, q)}| = {f * m[q]['peak']:.4g} {u}")
        c = r.metrics.get("control")
        if c and c["variable"] not in sc.plot["variables"][:3]:
            f, u = _units.display(r.units.get(c["variable"]), sc.plot["units"].get(c["variable"]))
            parts.append(f"peak |u| = {f * c['peak_u']:.4g} {u}")
        lines.append("  " + "  ".join(parts))
    return lines
