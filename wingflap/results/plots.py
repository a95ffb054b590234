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


def _pyplot():
    """matplotlib.pyplot on the Agg backend (files only, no display needed)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _figure(n_panels: int, width: float = 8.0):
    plt = _pyplot()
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


def _log_axis(values) -> bool:
    """A swept axis of positive values spanning a decade or more, not evenly spaced,
    is drawn logarithmic (sample periods 1, 2, 4, 5, 10, 20, 25 ms: on a linear axis
    the 1-5 ms rows are a sliver); evenly spaced values keep a linear axis."""
    import numpy as np
    u = np.unique(np.asarray(values, float))
    if u.size < 3 or not np.all(u > 0) or u[-1] < 10 * u[0]:
        return False
    step = np.diff(u)
    return not np.allclose(step, step[0], rtol=1e-6)


def _log_axis_ticked(ax, which: str, values) -> None:
    """ax's x or y axis logarithmic, ticked at the swept values themselves ("1, 2, 5,
    10, 20") where they are few, not at powers of ten."""
    from matplotlib.ticker import NullLocator, ScalarFormatter
    (ax.set_xscale if which == "x" else ax.set_yscale)("log")
    axis = ax.xaxis if which == "x" else ax.yaxis
    if len(values) <= 12:
        axis.set_ticks(values)
        axis.set_major_formatter(ScalarFormatter())
        axis.get_major_formatter().set_scientific(False)
        axis.set_minor_locator(NullLocator())


def _cell_edges(u, log: bool):
    """Edges of the cells centred on the sorted values u: midpoints between
    neighbours (geometric on a log axis), the end cells as wide as their neighbours."""
    import numpy as np
    w = np.log(u) if log else np.asarray(u, float)
    mid = (w[1:] + w[:-1]) / 2
    edges = np.concatenate([[2 * w[0] - mid[0]], mid, [2 * w[-1] - mid[-1]]])
    return np.exp(edges) if log else edges


def plot_map(path, panels: list, x_label: str, y_label: str, z_label: str, boundary: float | None = None,
             boundary_label: str = "", title: str = "") -> Path:
    """A metric over two swept parameters, one panel per case.

    panels: [(case, xs, ys, zs)] (arrays of equal length; a grid or scattered points:
    a regular grid is drawn as cells, scattered points triangulated); boundary: the
    level drawn as a black line (e.g. where a response stops decaying), named in a
    legend below the panels.  An axis whose values span a decade or more is logarithmic."""
    import numpy as np
    from matplotlib.lines import Line2D
    plt = _pyplot()
    n = max(1, len(panels))
    fig, axes = plt.subplots(1, n, figsize=(4.6 * n + 1.2, 4.0), squeeze=False, sharey=True)
    zs_all = np.concatenate([np.asarray(p[3], float) for p in panels]) if panels else np.array([0.0])
    finite = zs_all[np.isfinite(zs_all)]
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    all_x = np.concatenate([np.asarray(p[1], float) for p in panels]) if panels else np.array([])
    all_y = np.concatenate([np.asarray(p[2], float) for p in panels]) if panels else np.array([])
    log_x, log_y = _log_axis(all_x), _log_axis(all_y)
    image, drawn = None, False
    for ax, (case, xs, ys, zs) in zip(axes[0], panels):
        xs, ys, zs = (np.asarray(a, float) for a in (xs, ys, zs))
        ux, uy = np.unique(xs), np.unique(ys)
        grid = len(ux) * len(uy) == len(xs) and len(ux) > 1 and len(uy) > 1
        if log_x:
            _log_axis_ticked(ax, "x", ux)
        if log_y:
            _log_axis_ticked(ax, "y", uy)
        if grid:
            Z = np.full((len(uy), len(ux)), np.nan)
            Z[np.searchsorted(uy, ys), np.searchsorted(ux, xs)] = zs
            image = ax.pcolormesh(_cell_edges(ux, log_x), _cell_edges(uy, log_y), Z, shading="flat",
                                  vmin=vmin, vmax=vmax, cmap="viridis")
            if boundary is not None and np.nanmin(Z) < boundary < np.nanmax(Z):
                ax.contour(ux, uy, Z, levels=[boundary], colors="k", linewidths=1.5)
                drawn = True
        else:
            image = ax.tricontourf(xs, ys, zs, levels=20, vmin=vmin, vmax=vmax, cmap="viridis")
            ax.plot(xs, ys, "k.", ms=2)
            if boundary is not None and np.nanmin(zs) < boundary < np.nanmax(zs):
                ax.tricontour(xs, ys, zs, levels=[boundary], colors="k", linewidths=1.5)
                drawn = True
        ax.set_title(case or "", fontsize=9)
        ax.set_xlabel(x_label)
        ax.grid(True, alpha=0.2)
    axes[0, 0].set_ylabel(y_label)
    if image is not None:
        bar = fig.colorbar(image, ax=list(axes[0]), shrink=0.9)
        bar.set_label(z_label)
    if drawn and boundary_label:
        # below the x labels (the canvas grows to hold it): never over data or a label
        fig.legend(handles=[Line2D([], [], color="k", lw=1.5, label=boundary_label)], loc="upper left",
                   bbox_to_anchor=(axes[0, 0].get_position().x0, 0.0), fontsize=8, frameon=False)
    if title:
        fig.suptitle(title, fontsize=9)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return Path(path)


def plot_pairs(path, columns: dict, color: str, title: str = "") -> Path:
    """A pair plot: every two of ``columns`` ({axis label: values}) against each other,
    points coloured by ``color`` (one of the keys given as well: its label and values)."""
    import numpy as np
    names = [k for k in columns if k != color]
    n = len(names)
    plt = _pyplot()
    fig, axes = plt.subplots(n, n, figsize=(2.4 * n + 1.5, 2.4 * n), squeeze=False)
    c = np.asarray(columns[color], float)
    image = None
    for i, yi in enumerate(names):
        for j, xj in enumerate(names):
            ax = axes[i, j]
            if i == j:
                ax.hist(np.asarray(columns[xj], float), bins=20, color="0.6")
            else:
                image = ax.scatter(np.asarray(columns[xj], float), np.asarray(columns[yi], float),
                                   c=c, s=8, cmap="viridis")
            if i == n - 1:
                ax.set_xlabel(xj, fontsize=8)
            if j == 0:
                ax.set_ylabel(yi, fontsize=8)
            ax.tick_params(labelsize=7)
    if image is not None:
        fig.colorbar(image, ax=list(axes.ravel()), shrink=0.8).set_label(color)
    if title:
        fig.suptitle(title, fontsize=9)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100, bbox_inches="tight")
    plt.close(fig)
    return Path(path)
