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

from wingflap import units as _units
from wingflap.cosim import sweep_plots as _sweep_plots
from wingflap.cosim.scenario import Scenario, split_name, unit_of
from wingflap.results import files as _files
from wingflap.results import plots as _plots

METRIC_NAMES = _files.METRIC_NAMES
TERMINAL_RUNS = 12  # runs printed on the terminal; the rest are in the summary


def units_of(sc: Scenario) -> dict:
    """SI unit of every recorded variable of a concrete scenario."""
    out = {}
    for q in sc.record:
        inst, var = split_name(q)
        if inst in sc.fmus:
            out[q] = sc.fmus[inst].model.variables[var].unit
    return out


def swept_unit(sc: Scenario, name: str | None = None):
    """SI unit of a swept parameter (default the first; None: dimensionless or no sweep)."""
    if sc.sweep is None:
        return None
    return unit_of(sc.fmus, name or sc.sweep.parameter)


def swept(sc: Scenario) -> list:
    """[(name, label, SI unit)] of every swept parameter."""
    if sc.sweep is None:
        return []
    return [(n, lab, unit_of(sc.fmus, n)) for n, lab in zip(sc.sweep.names, sc.sweep.labels)]


def plot_label(sc: Scenario, q: str) -> str:
    """How the plots name a recorded variable: its [plot] label, else its name."""
    return sc.plot.get("labels", {}).get(q, q)


def run_stem(sc_or_label) -> str:
    """File stem of a run: its label made file-safe ('run' for an unlabeled run)."""
    label = sc_or_label if isinstance(sc_or_label, str) else sc_or_label.label
    safe = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in label).strip("_")
    while "__" in safe:
        safe = safe.replace("__", "_")
    return safe or "run"


def write_run(
    res, sc: Scenario, folder: Path, plot: bool = True, stem: str | None = None, final: Path | None = None
) -> dict:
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
        _plots.plot_runs(
            files["png"],
            [res],
            sc.plot["variables"],
            sc.plot["units"],
            res.units,
            title=f"{sc.title()} {res.label}".strip(),
            labels=sc.plot.get("labels"),
        )
    res.files = {k: str(final / v.name) for k, v in files.items()}
    _files.write_json(
        files["json"],
        {
            "scenario": res.scenario,
            "units": {n: _units.unit_label(u) for n, u in res.units.items()},
            "metrics": res.metrics,
            "elapsed_s": res.elapsed_s,
            "files": res.files,
            "metric_definitions": "SI; see wingflap/results/run.py; control_energy = sum u_k^2 h_k "
            "(u held over each step), rms over the run (trapezoidal)",
        },
    )
    return files


def summary_rows(sc: Scenario, results: list) -> list:
    """One row per run in display units (the scenario's [plot] units, else SI),
    units in the column names ('peak |h/b| [1]', 'V [m/s]')."""
    return [_files.headed(*store_row(sc, r, sc.plot["variables"])) for r in results]


def store_row(sc: Scenario, r, variables=None) -> tuple:
    """(row, meta) of one run for the summary (files.summary_row); variables: whose
    metrics (default every recorded one)."""
    if not r.units:
        r.units = units_of(sc)
    row, meta = _files.summary_row(r, variables, sc.plot["units"], swept(sc), sc.plot.get("labels"))
    if sc.sweep is not None and r.scenario.get("sweep", {}) and r.scenario["sweep"].get("text") is not None:
        row["sweep_text"] = r.scenario["sweep"]["text"]
    return row, meta


def write_summary(
    sc: Scenario, results: list, folder: Path, plot: bool = True, final: Path | None = None, rows: list | None = None
) -> dict:
    """summary.csv / summary.json, the overlay and the sweep figure of several runs
    (final: as for write_run; rows: summary_rows(sc, results) if the caller has them)."""
    folder = Path(folder)
    final = Path(final) if final is not None else folder
    rows = summary_rows(sc, results) if rows is None else rows
    files = {"runs": [r.files for r in results]}
    _files.write_table(folder / "summary.csv", rows)
    files["summary_csv"] = str(final / "summary.csv")
    files["summary_json"] = str(final / "summary.json")
    _files.write_json(
        folder / "summary.json",
        {
            "scenario": sc.name,
            "file": str(sc.file),
            "description": sc.description,
            "overrides": sc.overrides,
            "V_F_m_s": sc.V_F,
            "display_units": {
                q: _units.display(results[0].units.get(q), sc.plot["units"].get(q))[1] for q in sc.plot["variables"]
            },
            "rows": rows,
            "runs": [
                {
                    "label": r.label,
                    "scenario": r.scenario,
                    "metrics": r.metrics,
                    "files": r.files,
                    "elapsed_s": r.elapsed_s,
                }
                for r in results
            ],
        },
    )
    if plot:
        _plots.plot_runs(
            folder / f"{sc.name}.png",
            results,
            sc.plot["variables"],
            sc.plot["units"],
            results[0].units,
            title=sc.title(),
            labels=sc.plot.get("labels"),
        )
        files["png"] = str(final / f"{sc.name}.png")
    if plot and sc.sweep is not None and len(sc.sweep.points) > 1:
        columns = {k: [r.get(k) for r in rows] for r0 in rows[:1] for k in r0}
        files.update(sweep_figures(sc, columns, folder, final))
    return files


def sweep_figures(sc: Scenario, columns: dict, folder: Path, final: Path) -> dict:
    """The figures of a sweep from its summary columns ({'peak |h/b| [1]': [...], ...}):
    one parameter -> metrics vs it (<name>_sweep.png); two -> a map of the first plotted
    variable's tail ratio over both, per case, with the boundary tail ratio = 1 drawn
    (<name>_map.png); more -> a pair plot of the swept values coloured by it (<name>_pairs.png)."""
    return _sweep_plots.figures(sc, swept(sc), columns, Path(folder), Path(final))


def terminal_lines(sc: Scenario, results: list, total: int | None = None) -> list:
    """The lines `wingflap run` prints per run (at most TERMINAL_RUNS): peaks in display
    units, the unit written (none for a dimensionless value: 'peak |h/b| = 0.00248')."""
    lines = []
    labels = sc.plot.get("labels", {})

    def num(x, u):
        return f"{x:.4g}" if u in ("1", "") else f"{x:.4g} {u}"

    for r in results[:TERMINAL_RUNS]:
        if not r.units:
            r.units = units_of(sc)
        m = r.metrics["variables"]
        parts = [f"{r.label or 'run'}:"]
        for q in sc.plot["variables"][:3]:
            if q in m:
                f, u = _units.display(r.units.get(q), sc.plot["units"].get(q))
                parts.append(f"peak |{labels.get(q, q)}| = {num(f * m[q]['peak'], u)}")
        c = r.metrics.get("control")
        if c and c["variable"] not in sc.plot["variables"][:3]:
            f, u = _units.display(r.units.get(c["variable"]), sc.plot["units"].get(c["variable"]))
            parts.append(f"peak |u| = {num(f * c['peak_u'], u)}")
        lines.append("  " + "  ".join(parts))
    total = len(results) if total is None else total
    if total > len(lines):
        lines.append(f"  ... and {total - len(lines)} more runs (every run in the summary)")
    return lines
