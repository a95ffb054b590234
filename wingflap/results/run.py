"""Run results as data: the time histories of a run (named numpy arrays, a
pandas DataFrame when pandas is installed) and their metrics.

Files are written by :mod:`wingflap.results.files`, pictures by :mod:`wingflap.results.plots`.

Metrics (per recorded variable x, over the recorded samples t_0..t_N), SI:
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

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class RunResult:
    """One run: its time grid (s), recorded names and values (SI), metrics, files.

    ``result["plant.alpha"]`` is one time history; ``units`` the SI unit of
    each name; ``arrays()`` / ``to_dataframe()`` give all of them by name.
    """

    name: str
    label: str
    time: np.ndarray
    names: list
    data: np.ndarray            # (len(time), len(names))
    metrics: dict
    scenario: dict = field(default_factory=dict)
    files: dict = field(default_factory=dict)
    elapsed_s: float = 0.0
    units: dict = field(default_factory=dict)    # name -> SI unit (None: dimensionless)

    def __getitem__(self, name: str) -> np.ndarray:
        """The time history of one recorded variable ('plant.h'), or 'time'."""
        if name == "time":
            return self.time
        try:
            return self.data[:, self.names.index(name)]
        except ValueError:
            raise KeyError(f"{name!r} was not recorded; recorded: {', '.join(self.names)}") from None

    def arrays(self) -> dict:
        """{'time': t, 'plant.h': h, ...}: every time history as a named numpy array (SI)."""
        out = {"time": self.time}
        out.update({n: self.data[:, j] for j, n in enumerate(self.names)})
        return out

    def to_records(self) -> np.ndarray:
        """A numpy structured array with fields 'time', 'plant.h', ... (SI)."""
        rec = np.empty(len(self.time), dtype=[("time", float)] + [(n, float) for n in self.names])
        for n, v in self.arrays().items():
            rec[n] = v
        return rec

    def to_dataframe(self):
        """A pandas DataFrame indexed by time (s), one column per recorded name (SI;
        ``df.attrs['units']`` holds the units).  Needs pandas."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("RunResult.to_dataframe needs pandas (pip install pandas); "
                              "RunResult.arrays() gives the same data as numpy arrays") from None
        df = pd.DataFrame(self.data, index=pd.Index(self.time, name="time"), columns=list(self.names))
        df.attrs["units"] = dict(self.units)
        return df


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


# Files and plots moved to their own modules; these names stay importable from here.
from wingflap.results.files import atomic_path, read_csv, summary_row, write_csv, write_json, write_table, write_text
from wingflap.results.plots import plot_runs, plot_sweep  # noqa: E402,F401
