"""Run results: time histories (CSV), summaries with metrics (JSON), plots (PNG).

Every file is written atomically: into a temporary file in the target folder,
then ``os.replace`` onto its name, so a failed or interrupted run never leaves
a partial file (an older complete file stays as it was).

Metrics (per recorded variable x, over the recorded samples t_0..t_N):
    peak        max |x|
    t_peak      first time of the peak (s)
    rms         sqrt( integral x^2 dt / (t_N - t_0) ), trapezoidal rule
    final       |x(t_N)|
    decay_time  the earliest time after which |x| stays below
                decay_fraction * peak until the end (s); None if |x(t_N)| is
                not below it ("did not decay": unstable, or a static offset
                from a step load)
    tail_ratio  max |x| over the last quarter of the run / peak: about 1 for a
                growing or undamped response, << 1 for a decaying one
Control (the variable named by [metrics] control, default the plant's u):
    peak_u          max |u|
    control_energy  integral u^2 dt = sum_k u_k^2 h_k, with u_k the value held
                    over step k (the plant input as recorded at t_{k+1});
                    unit (N.m/m)^2 s for a hinge moment
"""
from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class RunResult:
    """One run: its time grid (s), recorded names and values (SI), metrics, files."""

    name: str
    label: str
    time: np.ndarray
    names: list
    data: np.ndarray            # (len(time), len(names))
    metrics: dict
    scenario: dict = field(default_factory=dict)
    files: dict = field(default_factory=dict)
    elapsed_s: float = 0.0

    def __getitem__(self, name: str) -> np.ndarray:
        """The time history of one recorded variable ('plant.h')."""
        try:
            return self.data[:, self.names.index(name)]
        except ValueError:
            raise KeyError(f"{name!r} was not recorded; recorded: {', '.join(self.names)}") from None


# ------------------------------------------------------------- atomic files

@contextmanager
def atomic_path(path):
    """Yield a temporary path next to ``path``; on success move it onto ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def write_text(path, text: str) -> Path:
    with atomic_path(path) as tmp:
        Path(tmp).write_text(text)
    return Path(path)


def write_csv(path, time: np.ndarray, names: list, data: np.ndarray, fmt: str = "%.10g") -> Path:
    """Time first, then one column per name; header names quoted."""
    with atomic_path(path) as tmp:
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f, quoting=csv.QUOTE_ALL)
            w.writerow(["time"] + list(names))
            block = np.column_stack([time, data])
            np.savetxt(f, block, fmt=fmt, delimiter=",")
    return Path(path)


def read_csv(path):
    """(time, names, data) from write_csv's format."""
    with open(path, newline="") as f:
        header = next(csv.reader(f))
        block = np.loadtxt(f, delimiter=",", ndmin=2)
    return block[:, 0], header[1:], block[:, 1:]


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        x = float(x)
        return x if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, Path):
        return str(x)
    return x


def write_json(path, obj) -> Path:
    return write_text(path, json.dumps(_jsonable(obj), indent=2) + "\n")


def write_table(path, rows: list) -> Path:
    """Rows of dicts -> CSV (columns: union of keys, in first-seen order)."""
    cols = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, quoting=csv.QUOTE_NONNUMERIC)
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in cols})
    return write_text(path, buf.getvalue())


# ------------------------------------------------------------------ metrics

def signal_metrics(t: np.ndarray, x: np.ndarray, decay_fraction: float = 0.1) -> dict:
    """Peak, RMS, decay time etc. of one time history (see module docstring)."""
    a = np.abs(x)
    i = int(np.argmax(a))
    peak = float(a[i])
    T = float(t[-1] - t[0])
    rms = math.sqrt(float(np.trapezoid(x * x, t)) / T) if T > 0 else float(a[0])
    decay = None
    if peak > 0:
        above = np.nonzero(a >= decay_fraction * peak)[0]
        last = int(above[-1])
        if last < len(a) - 1:
            decay = float(t[last + 1])
    else:
        decay = float(t[0])
    q = np.searchsorted(t, t[-1] - 0.25 * T)
    tail = float(a[q:].max() / peak) if peak > 0 else 0.0
    return {"peak": peak, "t_peak": float(t[i]), "rms": rms, "final": float(a[-1]),
            "decay_time": decay, "tail_ratio": tail}


def control_metrics(t: np.ndarray, u: np.ndarray) -> dict:
    """Peak |u| and integral u^2 dt with u_k = u[k+1] held over (t_k, t_k+1]."""
    h = np.diff(t)
    return {"peak_u": float(np.max(np.abs(u))),
            "control_energy": float(np.sum(u[1:] ** 2 * h))}


def run_metrics(t, names, data, control: str | None = None, decay_fraction: float = 0.1) -> dict:
    out = {"decay_fraction": decay_fraction, "variables": {}}
    for j, n in enumerate(names):
        out["variables"][n] = signal_metrics(t, data[:, j], decay_fraction)
    if control is not None and control in names:
        out["control"] = dict(control_metrics(t, data[:, names.index(control)]), variable=control)
    return out


def summary_row(result: RunResult, variables: list | None = None) -> dict:
    """One flat row of the sweep table: label, sweep value, main metrics."""
    s = result.scenario
    row = {"label": result.label, "case": s.get("case", "")}
    sw = s.get("sweep") or {}
    if sw:
        row[sw.get("parameter") or "sweep"] = sw.get("value")
        if sw.get("text"):
            row["sweep_text"] = sw.get("text")
    if s.get("V_F_m_s"):
        row["V_F_m_s"] = s["V_F_m_s"]
    for n in variables or result.names:
        m = result.metrics["variables"].get(n)
        if m:
            for k in ("peak", "rms", "decay_time", "tail_ratio"):
                row[f"{n}:{k}"] = m[k]
    c = result.metrics.get("control")
    if c:
        row["peak_u"] = c["peak_u"]
        row["control_energy"] = c["control_energy"]
    return row


# -------------------------------------------------------------------- plots

def _display(name: str, units: dict, si_unit: str | None):
    """(factor, label unit) to show ``name`` in its plot unit."""
    from . import units as U

    target = units.get(name)
    if not target:
        return 1.0, si_unit or "-"
    f = U.UREG.Quantity(1.0, U.pint_unit(si_unit)).to(U.UREG.Unit(target)).magnitude
    return float(f), target


def plot_runs(path, results: list, variables: list, units: dict | None = None,
              unit_of: dict | None = None, title: str = "", labels: dict | None = None) -> Path:
    """Time histories of ``variables`` (one panel each), every run overlaid."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    units, unit_of, labels = units or {}, unit_of or {}, labels or {}
    n = max(1, len(variables))
    fig, axes = plt.subplots(n, 1, figsize=(8, 2.2 * n + 0.8), sharex=True, squeeze=False)
    styles = ["-", "--", ":", "-."]
    for j, var in enumerate(variables):
        ax = axes[j, 0]
        factor, ulabel = _display(var, units, unit_of.get(var))
        for i, r in enumerate(results):
            if var in r.names:
                ax.plot(r.time, factor * r[var], styles[i % 4] if len(results) <= 4 else "-",
                        lw=1.0, label=r.label or r.name)
        ax.set_ylabel(f"{labels.get(var, var)} [{ulabel}]")
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("t [s]")
    if len(results) > 1:
        axes[0, 0].legend(fontsize=7, loc="best")
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return Path(path)


def plot_sweep(path, rows: list, parameter: str, columns: list, title: str = "",
               x_label: str | None = None, x_scale: float = 1.0) -> Path:
    """Metrics vs the swept parameter, one line per case."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(columns), 1, figsize=(7, 2.2 * len(columns) + 0.8),
                             sharex=True, squeeze=False)
    cases = list(dict.fromkeys(r.get("case", "") for r in rows))
    for j, col in enumerate(columns):
        ax = axes[j, 0]
        for case in cases:
            pts = sorted((r[parameter] * x_scale, r.get(col)) for r in rows
                         if r.get("case", "") == case and r.get(col) is not None)
            if pts:
                x, y = zip(*pts)
                ax.plot(x, y, "o-", ms=3, label=case or None)
        ax.set_ylabel(col, fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel(x_label or parameter)
    if len(cases) > 1:
        axes[0, 0].legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return Path(path)
