"""What Figs. 12 and 13's verdicts depend on: their setups varied, in code.

* Fig. 12, the FLC's inputs: which pairs of feedback signals can stabilise the
  section at the figure's speed at all (linear algebra, best gains), the fuzzy PD
  with the paper's ratio sc1/sc2 over its overall gain, and co-simulated variants of
  the figure's FLC (another ratio, plunge instead of pitch, the old rate inputs).
* Fig. 13, the bound: the lowest u_max at which each law still stabilises the
  figure's deviation (bisection on co-simulated runs).

Scenarios are the figure's shipped file changed as dictionaries
(``wingflap.cosim.scenario.from_dict``).
"""
from __future__ import annotations

import copy
import math

import numpy as np

from wingflap.physics import control, model
from wingflap.cosim import scenario as S
from ..paths import SCENARIOS
from . import linear, runs, signals

PAPER_RATIO = 9.0            # sc1/sc2 = 9e7/1e7 (1/s for a displacement and its rate)
RATE_PAIR = ("h_dot", "alpha_dot")


# ------------------------------------------------------------------ Fig. 12

def highest_speed_two_gains(p0: dict, V_F: float, names, lo=1.0, hi=1.0219, steps=10) -> float:
    """Highest V/V_F in [lo, hi] at which some gains on the two signals still
    stabilise (best_two_gain_rate < 0; bisection). hi if they stabilise there."""
    def ok(k):
        return linear.best_two_gain_rate(dict(p0, V=k * V_F), names)["rate"] < 0
    if ok(hi):
        return hi
    for _ in range(steps):
        m = 0.5 * (lo + hi)
        lo, hi = (m, hi) if ok(m) else (lo, m)
    return lo


def fig12_linear(V_F: float, k: float, quick: bool) -> dict:
    """Linear facts behind Fig. 12's FLC at V = k V_F (SI gains, rates 1/s)."""
    p0 = model.parameters(zeta_beta=linear.PLANT_ZETA_BETA)
    p = dict(p0, V=k * V_F)
    k0 = control.flc_slope()
    out = {"speed": k, "k0": k0, "pairs": {}}
    for names in (RATE_PAIR, ("alpha", "alpha_dot"), ("h", "h_dot")):
        out["pairs"][" + ".join(names)] = linear.best_two_gain_rate(p, names)
    out["rate_pair_highest_speed"] = highest_speed_two_gains(p0, V_F, RATE_PAIR, steps=5 if quick else 10)
    kd = np.logspace(-1, 3, 41 if quick else 161)
    pd = {}
    for y in ("alpha", "h"):
        both = np.concatenate([kd, -kd])
        r = linear.pd_rate_over_gain(p, y, PAPER_RATIO, both, omega=True)
        j = int(np.argmin([x[0] for x in r]))
        pd[y] = {"best_rate": r[j][0], "omega_rad_s": r[j][1], "best_kd": float(both[j]),
                 "stable_kd": int(sum(x[0] < 0 for x in r))}
    out["pd_paper_ratio"] = pd
    g = out["pairs"]["alpha + alpha_dot"]["gains"]
    out["pitch_best_ratio"] = g[0] / g[1]
    return out


def _flc_variant(d: dict, label: str, fmu: str, inputs, sc) -> dict:
    """Fig. 12's scenario with its FLC replaced (the MBB removed)."""
    d = copy.deepcopy(d)
    d["fmu"].pop("mbb")
    d["fmu"]["flc"] = {"fmu": fmu, "parameters": dict(zip(("sc1", "sc2", "sc3"), sc))}
    d["connection"] = [c for c in d["connection"] if not (c["from"].startswith("mbb.") or c["to"].startswith("mbb.")
                                                          or c["to"].startswith("flc."))]
    ports = ("y", "y_dot") if fmu == "FuzzyPD" else ("h_dot", "alpha_dot")
    d["connection"] += [{"from": f"plant.{a}", "to": f"flc.{b}"} for a, b in zip(inputs, ports)]
    d["case"] = [{"label": label}]
    return d


SC2_GRID = (0.3, 1.0, 3.0, 10.0, 30.0, 100.0, 300.0)     # s/rad: the overall gain of the fuzzy PD


def fig12_variants(lin: dict, dist, stop, quick: bool) -> list:
    """[(group, label, (sc1, sc2, sc3), concrete scenario)] of the FLC variants: the
    fuzzy PD on pitch with the paper's ratio and with the best two-gain ratio, each
    over a grid of overall gains sc2; plunge h/b with the paper's ratio; the FLC
    model on rates (module docstring)."""
    path = SCENARIOS / "fig12_mbb_vs_flc.toml"
    d = runs.scenario_dict("fig12_mbb_vs_flc")
    sc3 = float(d["fmu"]["flc"]["parameters"]["sc3"])
    k0 = lin["k0"]
    b = model.parameters()["b"]
    best = lin["pitch_best_ratio"]
    pitch_kd = lin["pairs"]["alpha + alpha_dot"]["gains"][1]
    grid = SC2_GRID[::2] if quick else SC2_GRID
    specs = []
    for group, ratio, extra in ((f"pitch, sc1/sc2 = {PAPER_RATIO:g} 1/s (the paper's ratio)", PAPER_RATIO, ()),
                                (f"pitch, sc1/sc2 = {best:.0f} 1/s (the best two-gain ratio)", best,
                                 (pitch_kd / (k0 * sc3),))):
        for sc2 in sorted(set(grid) | set(extra)):
            specs.append((group, f"sc2 = {sc2:.4g} s/rad", "FuzzyPD", ("alpha", "alpha_dot"), (ratio * sc2, sc2, sc3)))
    hkd = lin["pd_paper_ratio"]["h"]["best_kd"] * b           # per (h_dot/b) in 1/s
    specs.append((f"plunge h/b, sc1/sc2 = {PAPER_RATIO:g} 1/s", "its least unstable PD gain", "FuzzyPD",
                  ("x[4]", "x[1]"), (PAPER_RATIO * hkd / (k0 * sc3), hkd / (k0 * sc3), sc3)))
    specs.append(("rates h_dot, alpha_dot (the FLC model)", "sc1 = sc2 = 10", "FLC", RATE_PAIR, (10.0, 10.0, sc3)))
    out = []
    for group, label, fmu, inputs, sc in specs:
        dd = _flc_variant(d, f"{group}, {label}", fmu, inputs, sc)
        out.append((group, label, sc, S.from_dict(dd, file=path, dist=dist, stop=stop).variants()[0]))
    return out


# ------------------------------------------------------------------ Fig. 13

def _bounded(d: dict, law: str, u_max: float, dist, stop):
    d = copy.deepcopy(d)
    if law == "LQR":
        d["case"] = [{"label": f"LQR, u_max = {u_max:.6g}", "remove": ["mbb"], "parameters": {"lqr.u_max": u_max}}]
    else:
        d["case"] = [{"label": f"MBB, u_max = {u_max:.6g}", "remove": ["lqr"],
                      "parameters": {"mbb.u_max": u_max, "mbb.delta": u_max / 10}}]
    return S.from_dict(d, file=SCENARIOS / "fig13_mbb_vs_lqr_bounds.toml", dist=dist, stop=stop).variants()[0]


def _stable(r) -> bool:
    return signals.is_stable_all(r.time, [r["plant.alpha"], r["plant.beta"]])


def fig13_thresholds(dist, stop, workers, bisections: int, lo=0.1, hi=1.0) -> dict:
    """The lowest u_max (N.m/m) in [lo, hi] at which each law stabilises Fig. 13's
    deviation (the sweep criterion on alpha and beta), as a bracket [unstable, stable]."""
    d = runs.scenario_dict("fig13_mbb_vs_lqr_bounds")
    laws = ("LQR", "MBB")
    br = {law: [lo, hi] for law in laws}
    ends = runs.run_all([_bounded(d, law, u, dist, stop) for law in laws for u in (lo, hi)], workers)
    for j, law in enumerate(laws):
        s_lo, s_hi = _stable(ends[2 * j]), _stable(ends[2 * j + 1])
        if s_lo or not s_hi:
            br[law] = [math.nan, math.nan] if not s_hi else [lo, lo]
    live = [law for law in laws if not math.isnan(br[law][0]) and br[law][0] != br[law][1]]
    for _ in range(bisections):
        if not live:
            break
        mids = {law: math.sqrt(br[law][0] * br[law][1]) for law in live}
        res = runs.run_all([_bounded(d, law, mids[law], dist, stop) for law in live], workers)
        for law, r in zip(live, res):
            br[law][1 if _stable(r) else 0] = mids[law]
    return {law: {"unstable_at": br[law][0], "stable_at": br[law][1]} for law in laws}
