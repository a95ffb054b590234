"""The map of a 2-parameter sweep (wingflap.results.plots.plot_map, wingflap.cosim.sweep_plots):
its axes in the unit the values were written in, a logarithmic axis for values spread
unevenly over a decade or more, cells centred on the values, the boundary's legend clear
of every label.  Oracles: closed forms (1 ms = 1e-3 s; geometric midpoints) and
matplotlib's own layout (the drawn extents of the legend and of the axis labels)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from wingflap.cosim import sweep_plots  # noqa: E402
from wingflap.results import plots  # noqa: E402

T_S_MS = [1, 2, 4, 5, 10, 20, 25]


def test_a_swept_axis_is_shown_in_the_unit_its_values_were_written_in():
    sc = SimpleNamespace(V_F=None, sweep=SimpleNamespace(points=[(f"{t} ms",) for t in T_S_MS]))
    values, text = sweep_plots._axis(sc, 0, "ctrl.step", "T_s", "s", {"T_s [s]": [t * 1e-3 for t in T_S_MS]})
    assert text == "T_s [ms]" and np.allclose(values, T_S_MS, rtol=1e-12)
    # values in two units, or plain numbers: SI, as the summary stores them
    mixed = SimpleNamespace(V_F=None, sweep=SimpleNamespace(points=[("1 ms",), ("0.02 s",)]))
    assert sweep_plots._axis(mixed, 0, "ctrl.step", "T_s", "s", {"T_s [s]": [1e-3, 0.02]})[1] == "T_s [s]"
    assert sweep_plots._written_unit([0.1, 0.2]) is None
    assert sweep_plots._written_unit(["1e-3 s", "2.5E-2 s"]) == "s"
    assert sweep_plots._written_unit(["10 ft", "100 ft"]) == "ft"


@pytest.mark.parametrize(
    "values, log",
    [
        (T_S_MS, True),  # uneven over 25x
        (np.linspace(10, 100, 10), False),  # even: a linear axis, even over a decade
        (np.geomspace(1, 100, 5), True),
        ([0.9, 1.0, 1.2], False),  # less than a decade
        ([-1.0, 1.0, 20.0], False),  # not all positive
    ],
)
def test_which_axes_are_logarithmic(values, log):
    assert plots._log_axis(values) is log


def test_cells_are_centred_on_the_values():
    # geometric midpoints on a log axis: sqrt(1 * 4) = 2, the end cells as wide as their neighbours
    assert np.allclose(plots._cell_edges(np.array([1.0, 4.0, 16.0]), log=True), [0.5, 2, 8, 32])
    assert np.allclose(plots._cell_edges(np.array([1.0, 2.0, 4.0]), log=False), [0.5, 1.5, 3, 5])


def test_the_map_is_log_in_T_s_ticked_at_its_values_and_its_legend_covers_no_label(tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    real_close = plt.close
    monkeypatch.setattr(plt, "close", lambda *a, **k: None)  # keep the figure to look at
    V = np.linspace(0.9, 1.2, 4)
    xs, ys = np.meshgrid(V, T_S_MS)
    zs = np.where(ys >= 10, 1.0, 0.05)  # unstable from 10 ms: a boundary to draw
    path = plots.plot_map(
        tmp_path / "m.png",
        [("", xs.ravel(), ys.ravel(), zs.ravel())],
        "V / V_F",
        "T_s [ms]",
        "tail ratio of alpha",
        0.999,
        "tail ratio of alpha = 0.999",
        title="t",
    )
    assert path.is_file() and path.stat().st_size > 0
    fig = plt.gcf()
    ax = fig.axes[0]
    assert ax.get_yscale() == "log" and ax.get_xscale() == "linear"
    assert list(ax.get_yticks()) == T_S_MS
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    legend = fig.legends[0].get_window_extent(r)
    assert [t.get_text() for t in fig.legends[0].get_texts()] == ["tail ratio of alpha = 0.999"]
    for label in (ax.xaxis.label, ax.yaxis.label, *ax.get_xticklabels()):
        assert not legend.overlaps(label.get_window_extent(r)), label.get_text()
    assert not legend.overlaps(ax.get_window_extent(r))
    real_close("all")
