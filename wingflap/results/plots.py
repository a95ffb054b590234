"""The pictures of runs and sweeps (matplotlib, PNG written atomically).

Every axis names its quantity and unit (wingflap.units.display: the
scenario's [plot] units, else SI); legends sit outside the axes, right of the
panels, so they never cover data.
"""
from __future__ import annotations

from pathlib import Path

from wingflap import units as _units
from wingflap.results.files import atomic_path

_STYLES = ["-", "--", ":", "-."]


def _figure(n_panels: int, width: float = 8.0):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt, *plt.subplots(n_panels, 1, figsize=(width, 2.2 * n_panels + 0.9), sharex=True,
                              squeeze=False)


def _save(plt, fig, path, legend: bool, title: str) -> Path:
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        # "tight" grows the canvas to hold the legend placed right of the axes
        fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight" if legend else None)
    plt.close(fig)
    return Path(path)


def plot_runs(path, results: list, variables: list, units: dict | None = None,
              unit_of: dict | None = None, title: str = "", labels: dict | None = None) -> Path:
    """Time histories of ``variables`` (one panel each), every run overlaid.

    units: name -> unit to show it in; unit_of: name -> SI unit; labels: name -> axis text."""
    units, unit_of, labels = units or {}, unit_of or {}, labels or {}
    plt, fig, axes = _figure(max(1, len(variables)))
    for j, var in enumerate(variables):
        ax = axes[j, 0]
        factor, ulabel = _units.display(unit_of.get(var), units.get(var))
        for i, r in enumerate(results):
            if var in r.names:
                ax.plot(r.time, factor * r[var], _STYLES[i % 4] if len(results) <= 4 else "-",
                        lw=1.0, label=r.label or r.name)
        ax.set_ylabel(f"{labels.get(var, var)} [{ulabel}]")
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("t [s]")
    legend = len(results) > 1
    if legend:
        axes[0, 0].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    return _save(plt, fig, path, legend, title)


def plot_sweep(path, rows: list, x: str, columns: list, title: str = "", x_label: str | None = None,
               x_scale: float = 1.0, y_labels: dict | None = None) -> Path:
    """Metrics vs the swept parameter, one line per case.

    rows: summary rows (their keys hold the units); x: the row key of the swept
    value; columns: row keys to plot; y_labels: key -> axis text."""
    y_labels = y_labels or {}
    plt, fig, axes = _figure(len(columns), width=7.5)
    cases = list(dict.fromkeys(r.get("case", "") for r in rows))
    for j, col in enumerate(columns):
        ax = axes[j, 0]
        for case in cases:
            pts = sorted((r[x] * x_scale, r.get(col)) for r in rows
                         if r.get("case", "") == case and r.get(col) is not None)
            if pts:
                xs, ys = zip(*pts)
                ax.plot(xs, ys, "o-", ms=3, label=case or None)
        ax.set_ylabel(y_labels.get(col, col), fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel(x_label or x)
    legend = len(cases) > 1
    if legend:
        axes[0, 0].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    return _save(plt, fig, path, legend, title)
