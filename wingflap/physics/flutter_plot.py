"""The flutter analysis as a picture: V-g, V-omega and root locus, every crossing marked.

Eigen (time-domain model, Jones' fit) solid, p-k (exact C(k)) dashed, one colour per
mode; speeds in ft/s with m/s on the top axis, Im p in rad/s. The numbers come from
:mod:`wingflap.physics.flutter`; this module only draws them.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from wingflap.declarations import ft_per_s, us_units
from wingflap.physics.flutter import _checked, _upper, crossings, eigen_sweep, pk_sweep
from wingflap.results.files import atomic_path


def plot(
    params: Mapping | None = None,
    path="flutter.png",
    methods=("eigen", "pk"),
    vmin=None,
    vmax=None,
    n: int = 80,
    marks: Mapping | None = None,
    dpi: int = 120,
) -> str:
    """Write a V-g, V-omega and root-locus figure (PNG) and return its path.

    Eigen solid, p-k dashed, one colour per mode; ``marks`` {label: speed in ft/s}
    draws vertical reference lines (e.g. the paper's claimed V_F).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = _checked(params)
    fig, (ax_g, ax_w, ax_rl) = plt.subplots(1, 3, figsize=(15, 4.8))
    styles = {"eigen": "-", "pk": "--"}
    colours = {"plunge": "C0", "pitch": "C1", "flap": "C2"}
    for method in methods:
        sw = eigen_sweep(p, vmin, vmax, n) if method == "eigen" else pk_sweep(p, vmin, vmax, n)
        Vft = ft_per_s(sw.speeds)
        for i in _upper(sw.roots[0], sw.labels):
            r = sw.roots[:, i]
            if sw.labels[i].startswith("lag"):
                continue
            # g = Re/Im is the damping of an oscillation only: near-real roots
            # (divergence, p-k roots collapsing to k -> 0) have none to plot.
            with np.errstate(divide="ignore", invalid="ignore"):
                g = r.real / np.abs(r.imag)
            g[(np.abs(r.imag) < 0.5) | (np.abs(g) > 2)] = np.nan
            kw = dict(
                ls=styles[method],
                lw=1.2,
                color=colours.get(sw.labels[i].split("-")[0]),
                label=f"{sw.labels[i]} ({method})",
            )
            ax_g.plot(Vft, g, **kw)
            ax_w.plot(Vft, np.abs(r.imag), **kw)
            ax_rl.plot(r.real, r.imag, **kw)
    # every crossing of Re p = 0: a numbered marker where it happens, listed beside the plots
    listed = []
    for method in methods:
        for c in crossings(p, method, vmin, vmax):
            listed.append(c)
            k, colour = len(listed), colours.get(c.mode.split("-")[0], "k")
            marker = "o" if method == "eigen" else "s"
            for ax, y in ((ax_g, 0.0), (ax_w, c.frequency_rad_s)):
                ax.plot([c.speed_ft_s], [y], marker, ms=5, mfc="none", color=colour)
                ax.annotate(
                    str(k),
                    (c.speed_ft_s, y),
                    xytext=(2, 3 + 7 * (method == "pk")),
                    textcoords="offset points",
                    fontsize=7,
                    color=colour,
                )
    for label, v_ft_s in (marks or {}).items():
        for ax in (ax_g, ax_w):
            ax.axvline(v_ft_s, color="grey", ls=":", lw=1)
        ax_g.text(v_ft_s, ax_g.get_ylim()[0], f" {label}", fontsize=7, color="grey")
    ax_g.axhline(0, color="k", lw=0.5)
    ax_g.set(xlabel="V [ft/s]", ylabel="g = Re p / |Im p| [1]", title="V-g (crossings marked)")
    ax_w.set(xlabel="V [ft/s]", ylabel="frequency |Im p| [rad/s]", title="V-omega")
    ft = us_units()["ft"]
    for ax in (ax_g, ax_w):  # the same speeds in SI on top
        top = ax.secondary_xaxis("top", functions=(lambda v: v * ft, lambda v: v / ft))
        top.set_xlabel("V [m/s]", fontsize=8)
    ax_rl.axvline(0, color="k", lw=0.5)
    ax_rl.set(xlabel="Re p [1/s]", ylabel="Im p [rad/s]", title="root locus (V increasing)")
    for ax in (ax_g, ax_w, ax_rl):
        ax.grid(True, alpha=0.3)
    handles, labels_ = ax_g.get_legend_handles_labels()
    fig.tight_layout()
    fig.legend(handles, labels_, fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 0.95))
    table = (
        "\n".join(
            f"{k}  {c.mode} {c.direction} ({c.method}): {c.speed_ft_s:.1f} ft/s = "
            f"{c.speed_m_s:.2f} m/s, {c.frequency_rad_s:.1f} rad/s"
            for k, c in enumerate(listed, 1)
        )
        or "no crossing in the speed range"
    )
    fig.text(1.0, 0.45, "crossings of Re p = 0 (o eigen, [] p-k):\n" + table, fontsize=7, va="top", family="monospace")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png", bbox_inches="tight")
    plt.close(fig)
    return str(path)
