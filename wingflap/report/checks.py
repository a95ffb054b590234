"""The claims of the paper's figures as checks on measured runs.

Each ``check_figNN(runs, ctx)`` reads runs by name (``runs["open"]``: names given in
:mod:`wingflap.report.figures`, keyed there by exact case labels) and returns
``Check`` items: the claim as we read it, whether it holds, the numbers, and why
not (computed text only: every number in it comes from the runs or the model).

A check that rests on a growth rate the model's eigenvalues contradict
(``Run.flagged``) is not passed: its status becomes "unverified".
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from wingflap.physics import control, model
from . import linear
from .signals import NEUTRAL_RATE, STABLE_RATE

LABEL = {"plant.x[4]": "h/b", "plant.alpha": "alpha", "plant.beta": "beta", "plant.u": "u"}


@dataclass
class Check:
    statement: str
    holds: bool | None          # None: unverified (rests on a flagged growth rate)
    evidence: str
    why: str = ""
    rests_on: list = field(default_factory=list)    # [(run name, variable)] whose sigma it uses

    @property
    def status(self) -> str:
        return "unverified" if self.holds is None else ("holds" if self.holds else "fails")


def apply_rate_flags(checks: list, runs: dict) -> list:
    """A check resting on a flagged growth rate becomes unverified (with the reason)."""
    for c in checks:
        bad = [(n, v) for n, v in c.rests_on if n in runs and runs[n].flagged(v)]
        if bad and c.holds is not None:
            c.holds = None
            c.why = ("rests on growth rates that disagree with the model's eigenvalues: " +
                     ", ".join(f"{n} {LABEL.get(v, v)} measured {fmt(runs[n].rate_check[v]['measured'])} vs "
                               f"max Re lambda {fmt(runs[n].rate_check[v]['predicted'])} 1/s" for n, v in bad) +
                     (f". {c.why}" if c.why else ""))
    return checks


def verdict(checks: list) -> str:
    n = sum(c.holds is True for c in checks)
    u = sum(c.holds is None for c in checks)
    tail = f"; {u} unverified" if u else ""
    if n == len(checks):
        return "reproduced"
    if n == 0 and not u:
        return "not reproduced"
    return f"partly reproduced ({n} of {len(checks)} checks hold{tail})"


def fmt(x, f="+.3f"):
    return "n/a" if x is None else format(x, f)


def _s(run, var="plant.alpha"):
    return run.sigma.get(var)


def decays(sig):
    return sig is not None and sig <= STABLE_RATE


def grows(sig):
    return sig is not None and sig > -STABLE_RATE


def settled(run) -> bool:
    """Stabilised: the sweep criterion on alpha and beta (Run.stable)."""
    return bool(run.stable)


def _ev(run) -> str:
    """sigma of alpha and beta, the saturated share: the evidence of 'stabilises'."""
    s = run.saturation
    def one(var):
        x = _s(run, var)
        if x is None:
            return "decayed" if run.decayed.get(var) else "n/a"
        return fmt(x) + (" (decayed)" if run.decayed.get(var) else "")
    parts = [f"sigma alpha {one('plant.alpha')}"]
    if "plant.beta" in run.sigma:
        parts.append(f"beta {one('plant.beta')}")
    return ", ".join(parts) + " 1/s" + ("" if s is None else f", saturated {100 * s['fraction']:.0f} % of the run")


def _trend(runs: dict, var):
    rs = sorted(runs.values(), key=lambda r: r.V_over_V_F)
    return [r.V_over_V_F for r in rs], [r.peak[var] for r in rs]


def _monotone(y, sign) -> bool:
    return bool(np.all(np.diff(y) * sign > 0))


def _peaks(V, y, var, ctx, digits=".4g"):
    """Peaks at the speeds, in the variable's display unit (ctx["display"])."""
    f, unit = ctx.get("display", {}).get(var, (1.0, "SI"))
    return f"peak {LABEL[var]} ({unit}): " + ", ".join(f"{v:.4f} V_F: {f * p:{digits}}" for v, p in zip(V, y))


# ----------------------------------------------------------------- the figures

def check_fig02(runs, ctx):
    o, pa, co = runs["open"], runs["pitch"], runs["combined"]
    so, spa, sco = _s(o), _s(pa), _s(co)
    out = [
        Check(f"the open loop is on the verge of flutter: |sigma| < {NEUTRAL_RATE} 1/s",
              so is not None and abs(so) < NEUTRAL_RATE, f"sigma alpha = {fmt(so)} 1/s",
              rests_on=[("open", "plant.alpha")]),
        Check("both controlled responses decay, faster than the open loop",
              decays(spa) and decays(sco) and spa < so and sco < so,
              f"sigma alpha: g_alpha = 6 {fmt(spa)}, combined {fmt(sco)}, open {fmt(so)} 1/s",
              rests_on=[("open", "plant.alpha"), ("pitch", "plant.alpha"), ("combined", "plant.alpha")]),
        Check("(text) the combined law decays faster than pitch-rate feedback alone",
              spa is not None and sco is not None and sco < spa, f"{fmt(sco)} < {fmt(spa)} 1/s",
              rests_on=[("pitch", "plant.alpha"), ("combined", "plant.alpha")]),
    ]
    # "pitch alone beats plunge alone" has no run in the figure: the model's eigenvalues
    p = model.parameters(zeta_beta=linear.PLANT_ZETA_BETA, V=ctx["V_F"] * o.V_over_V_F)
    re = {name: linear.closed_loop_rate(p, control.velocity_feedback_gain(*g))
          for name, g in (("plunge", (6.0, 0.0)), ("pitch", (0.0, 6.0)))}
    out.append(Check("(text) pitch-rate feedback alone beats plunge-rate feedback alone "
                     "(no run in the figure: the model's eigenvalues, gain 6, same speed)",
                     re["pitch"] < re["plunge"],
                     f"max Re lambda: pitch {re['pitch']:+.3f}, plunge {re['plunge']:+.3f} 1/s"))
    return out


def check_fig03(runs, ctx):
    r = runs["run"]
    vs = ("plant.x[4]", "plant.alpha", "plant.beta")
    return [Check("above V_F, oscillations grow exponentially in h, alpha and beta",
                  all(grows(_s(r, v)) for v in vs),
                  ", ".join(f"{LABEL[v]} {fmt(_s(r, v))}" for v in vs) +
                  f" 1/s (model: {fmt(r.predicted)} 1/s)", rests_on=[("run", v) for v in vs])]


def check_fig04(runs, ctx):
    lm = ctx["load_model"]
    out = []
    for var, sign, word in (("plant.x[4]", -1, "decreases"), ("plant.alpha", -1, "decreases"),
                            ("plant.beta", +1, "increases")):
        V, y = _trend(runs, var)
        ok = _monotone(y, sign)
        why = ""
        if not ok:
            why = (f"{lm['why']}" if lm.get("why") else "")
        out.append(Check(f"peak {LABEL[var]} {word} with V", ok, _peaks(V, y, var, ctx), why))
    return out


def check_fig05(runs, ctx):
    ul, cl, uh, ch = runs["uncontrolled low"], runs["LQR low"], runs["uncontrolled high"], runs["LQR high"]
    change = abs(cl.peak["plant.x[4]"] / ul.peak["plant.x[4]"] - 1)
    h = "plant.x[4]"
    f, unit = ctx.get("display", {}).get(h, (1.0, "1"))
    return [
        Check(f"below V_F ({ul.V_over_V_F:.2f} V_F) the control changes the plunge response marginally "
              "(our reading: peak h/b changes by less than 20 %)", change < 0.2,
              f"peak h/b ({unit}) {f * ul.peak[h]:.4g} -> {f * cl.peak[h]:.4g} ({100 * change:.1f} %)"),
        Check(f"above V_F ({uh.V_over_V_F:.4f} V_F) the flutter response becomes a stable one",
              grows(_s(uh, h)) and decays(_s(ch, h)),
              f"sigma h/b: uncontrolled {fmt(_s(uh, h))}, LQR {fmt(_s(ch, h))} 1/s",
              rests_on=[("uncontrolled high", h), ("LQR high", h)]),
    ]


def check_fig06(runs, ctx):
    lm = ctx["load_model"]
    out = []
    for var in ("plant.x[4]", "plant.alpha", "plant.beta"):
        V, y = _trend(runs, var)
        ok = _monotone(y, +1)
        out.append(Check(f"peak {LABEL[var]} grows with V", ok, _peaks(V, y, var, ctx),
                         "" if ok else lm.get("why", "")))
    return out


def check_fig07(runs, ctx):
    lm = ctx["load_model"]
    rs = sorted(runs.values(), key=lambda r: r.V_over_V_F)
    below = [r for r in rs if r.V_over_V_F < 0.999]
    at = rs[-1]
    out = []
    for var in ("plant.x[4]", "plant.alpha"):
        y = [r.peak[var] for r in below]
        ok = _monotone(y, -1)
        out.append(Check(f"below V_F the peak {LABEL[var]} decreases as V increases", ok,
                         _peaks([r.V_over_V_F for r in below], y, var, ctx), "" if ok else lm.get("why", "")))
    s = _s(at)
    name = next(n for n, r in runs.items() if r is at)
    out.append(Check("at V_F the response does not decay (our reading of 'becomes unbounded': a linear "
                     "section at exactly V_F is neutral, so it cannot grow)",
                     s is not None and s > STABLE_RATE,
                     f"sigma alpha at {at.V_over_V_F:.4f} V_F = {fmt(s)} 1/s (model {fmt(at.predicted)})",
                     rests_on=[(name, "plant.alpha")]))
    return out


def check_fig08(runs, ctx):
    o, g2, g4 = runs["open"], runs["gains 2"], runs["gains 4"]
    so, s2, s4 = _s(o), _s(g2), _s(g4)
    return [Check("doubling the gains stabilises faster: sigma(4) < sigma(2) < 0",
                  decays(s2) and s4 is not None and s4 < s2,
                  f"sigma alpha: open {fmt(so)}, gains 2 {fmt(s2)}, gains 4 {fmt(s4)} 1/s",
                  rests_on=[(n, "plant.alpha") for n in ("gains 2", "gains 4")])]


def _check_gust_feedback(runs, word):
    hi = max(r.V_over_V_F for r in runs.values())
    above = {n: r for n, r in runs.items() if r.V_over_V_F == hi}
    below = {n: r for n, r in runs.items() if r.V_over_V_F != hi}
    out = [Check(f"above V_F ({hi:.4f} V_F) the response still grows with every {word} gain",
                 all(grows(_s(r)) for r in above.values()),
                 ", ".join(f"{n}: {fmt(_s(r))}" for n, r in above.items()) + " 1/s",
                 rests_on=[(n, "plant.alpha") for n in above])]
    if below:
        names = list(below)
        base = below[names[0]]
        v = base.V_over_V_F
        out.append(Check(f"(figure, not stated) below V_F ({v:.2f} V_F) the feedback adds damping",
                         _s(base) is not None and
                         all(_s(below[n]) is not None and _s(below[n]) < _s(base) for n in names[1:]),
                         ", ".join(f"{n}: {fmt(_s(r))}" for n, r in below.items()) + " 1/s",
                         rests_on=[(n, "plant.alpha") for n in names]))
    return out


def check_fig09(runs, ctx):
    return _check_gust_feedback(runs, "plunge-rate")


def check_fig10(runs, ctx):
    return _check_gust_feedback(runs, "pitch-rate")


def check_fig11(runs, ctx):
    unc = runs["uncontrolled"]
    lqr = {n: r for n, r in runs.items() if n != "uncontrolled"}
    return [
        Check("uncontrolled at V_F: no decay (neutral)", _s(unc) is not None and _s(unc) > STABLE_RATE,
              f"sigma alpha = {fmt(_s(unc))} 1/s (model {fmt(unc.predicted)})",
              rests_on=[("uncontrolled", "plant.alpha")]),
        Check("the LQR stabilises at every speed shown, V_F included",
              all(decays(_s(r)) for r in lqr.values()),
              ", ".join(f"{r.V_over_V_F:.4f} V_F: {fmt(_s(r))} (model {fmt(r.predicted)})"
                        for r in lqr.values()) + " 1/s",
              rests_on=[(n, "plant.alpha") for n in lqr]),
    ]


def check_fig12(runs, ctx):
    f, m = runs["FLC"], runs["MBB"]
    return [
        Check(f"above V_F ({f.V_over_V_F:.4f} V_F) the FLC does not stabilise the section",
              not settled(f), _ev(f)),
        Check("the MBB stabilises it", settled(m), _ev(m), rests_on=[("MBB", "plant.alpha")]),
    ]


def check_fig13(runs, ctx):
    la, ma, lb, mb = runs["LQR a"], runs["MBB a"], runs["LQR b"], runs["MBB b"]
    ba, bb = la.bound, lb.bound

    def ev(*rs):
        return "; ".join(f"{r.law}: {_ev(r)}" for r in rs)
    return [
        Check(f"(a) u_max = {ba:g} N.m/m: both the clipped LQR and the MBB stabilise",
              settled(la) and settled(ma), ev(la, ma), rests_on=[("LQR a", "plant.alpha"), ("MBB a", "plant.alpha")]),
        Check(f"(b) u_max = {bb:g} N.m/m: the clipped LQR does not stabilise", not settled(lb), ev(lb)),
        Check(f"(b) u_max = {bb:g} N.m/m: the MBB does (it is 'more efficient than the LQR')",
              settled(mb), ev(mb), ctx.get("why_b", ""), rests_on=[("MBB b", "plant.alpha")]),
    ]


def peak_scaled(run, factor: float):
    """A copy of a run with its peaks times ``factor`` (a linear loop's response to a
    load ``factor`` times as large: exact by superposition)."""
    import copy
    r = copy.copy(run)
    r.peak = {k: v * factor for k, v in run.peak.items()}
    return r


def gust_lift_ratio(V_over_V_F: list) -> float:
    """The factor by which a fixed-w_0 gust's lift (2 pi rho V b w_0) grows over the speeds."""
    return max(V_over_V_F) / min(V_over_V_F) if V_over_V_F else math.nan
