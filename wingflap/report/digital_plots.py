"""The digital-loop section's figures (matplotlib, wingflap.results.plots' conventions: units
on every axis, legends right of the panels, PNG written atomically).

One panel per law.  Lines: the eigenvalue boundary of the exact sampled-data
loop (for MBB and FLC: of their linearisation); markers with bars: the
co-simulated bracket [last stable, first unstable] (V/V_F).  A boundary below
the range ("unstable at 0.5 V_F") is drawn on the range's floor, one above it
("stable to 2.5 V_F") on its ceiling, both as dotted grey lines.
"""
from __future__ import annotations

import numpy as np

from wingflap.results.files import atomic_path
from .digital_study import HI, LO

_STYLES = {0: "-", 1: "--", 2: ":"}
_COLORS = {0: "C0", 1: "C1", 2: "C2"}


def _y(V):
    return HI if V is None else max(LO, V)


def _cosim(ax, x, f, color, marker="o", label=None):
    a, b = f["stable_up_to"], f["first_unstable"]
    if a is None:
        ax.plot([x], [LO], "v", color=color, ms=6, mfc="none", label=label)
    elif b is None:
        ax.plot([x], [HI], "^", color=color, ms=6, mfc="none", label=label)
    else:
        ax.errorbar([x], [0.5 * (a + b)], yerr=[[0.5 * (b - a)], [0.5 * (b - a)]], fmt=marker, color=color,
                    ms=5, mfc="none", capsize=3, label=label)


def _frame(ax, ys):
    finite = [y for y in ys if LO < y < HI]
    lo = min(ys + [1.0]) if ys else 1.0
    hi = max(ys + [1.0]) if ys else 1.0
    pad = max(0.002, 0.08 * (hi - lo))
    ax.set_ylim(lo - pad, hi + pad)
    for edge in (LO, HI):
        if lo - pad <= edge <= hi + pad:
            ax.axhline(edge, color="0.6", lw=0.8, ls=":")
    ax.axhline(1.0, color="0.3", lw=0.8, ls="-.")
    ax.grid(True, which="both", alpha=0.3)
    return finite


def _save(fig, path, handles, labels):
    fig.legend(handles, labels, fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 0.98), borderaxespad=0.0)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100, bbox_inches="tight")


def plot_rates(path, eig: dict, cos: dict, laws: list):
    """Boundary against the sample rate, one line per delay (eig[law]['rates'])
    and the co-simulated points cos[law] = [(Setup, bracket)] without servo."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.6), squeeze=False)
    for ax, law in zip(axes.ravel(), laws):
        e = eig[law]
        ys = []
        for k in (0, 1, 2):
            xs = e["rates"][str(k)]
            y = [_y(x["V"]) for x in xs]
            ys += y
            ax.plot([x["rate_hz"] for x in xs], y, _STYLES[k], color=_COLORS[k], lw=1.3,
                    label=f"eigenvalues, delay {k} samples")
        for s, f in cos.get(law, []):
            if s.servo_hz is None:
                _cosim(ax, s.rate_hz, f, _COLORS[s.delay], label=f"co-simulation, delay {s.delay} samples")
                ys += [_y(v) for v in (f["stable_up_to"], f["first_unstable"]) if v is not None]
        if e["continuous"] is not None and LO < e["continuous"] < HI:
            ax.axhline(e["continuous"], color="k", lw=0.8, ls="--", label="continuous law")
            ys.append(e["continuous"])
        _frame(ax, ys)
        _log_x(ax, (50, 100, 200, 500, 1000))
        ax.set_xlabel("controller sample rate f_s [Hz]")
        ax.set_ylabel("highest stable speed V/V_F [-]")
        ax.set_title(law + (" (lines: linearised; markers: from the step's deviation)" if law in ("MBB", "FLC")
                            else ""), fontsize=9)
    handles, labels = _unique(axes)
    _save(fig, path, handles, labels)
    plt.close(fig)


def plot_servo(path, eig: dict, cos: dict, laws: list):
    """Boundary against the servo's natural frequency f_n for each implementation of
    eig[law]['servo'] (its no-servo boundary as a horizontal line)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.6), squeeze=False)
    for ax, law in zip(axes.ravel(), laws):
        ys = []
        for j, (key, sv) in enumerate(eig[law]["servo"].items()):
            xs = sv["by_f_n"]
            y = [_y(x["V"]) for x in xs]
            ys += y + [_y(sv["none"])]
            ax.plot([x["f_n_hz"] for x in xs], y, _STYLES[j], color=_COLORS[j], lw=1.3, label=f"eigenvalues, {key}")
            ax.axhline(_y(sv["none"]), color=_COLORS[j], lw=0.8, ls=(0, (1, 3)), label=f"no servo, {key}")
            for s, f in cos.get(law, []):
                if s.servo_hz is not None and f"{s.rate_hz:g} Hz, delay {s.delay}" == key:
                    _cosim(ax, s.servo_hz, f, _COLORS[j], label=f"co-simulation, {key}")
                    ys += [_y(v) for v in (f["stable_up_to"], f["first_unstable"]) if v is not None]
        _frame(ax, ys)
        _log_x(ax, (5, 10, 20, 50, 100, 200))
        ax.set_xlabel("servo natural frequency f_n [Hz] (zeta 0.7)")
        ax.set_ylabel("highest stable speed V/V_F [-]")
        ax.set_title(law + (" (lines: linearised; markers: from the step's deviation)" if law in ("MBB", "FLC")
                            else ""), fontsize=9)
    handles, labels = _unique(axes)
    _save(fig, path, handles, labels)
    plt.close(fig)


def _log_x(ax, ticks):
    from matplotlib.ticker import FixedLocator, NullFormatter, ScalarFormatter
    ax.set_xscale("log")
    ax.xaxis.set_major_locator(FixedLocator(ticks))
    ax.xaxis.set_major_formatter(ScalarFormatter())
    ax.xaxis.set_minor_formatter(NullFormatter())


def _unique(axes):
    seen, hs, ls = set(), [], []
    for ax in np.ravel(axes):
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in seen:
                seen.add(lab)
                hs.append(h)
                ls.append(lab)
    return hs, ls
