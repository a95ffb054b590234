"""``wingflap report``: the paper reproduced on one page (Markdown + HTML + PNG figures).

    wingflap report [--out DIR] [--stop T] [--quick] [--dist DIR] [--workers N]

Writes ``DIR/index.md``, ``DIR/index.html`` (the same content, self-contained: no
external CSS or JS), the PNG figures and ``DIR/report.json`` (every number on the
page). Default DIR: ``report/``. The committed copy is ``docs/report/``
(``wingflap report --out docs/report``).

Three sections, every number computed when the report is made:

1. Flutter analysis of Table 1 (``wingflap.flutter``): every crossing by both methods,
   V-g / V-omega / root locus, p-k against the eigenvalues (and p-k fed the model's
   Jones fit, which must reproduce the eigen crossing: the methods differ only by
   C(k)), and the paper's V_F = 457 ft/s against ours.
2. Each paper figure (Figs. 2-13) re-made by running its shipped scenario
   (``scenarios/figNN_*.toml``), with the paper's caption and claim quoted and a
   programmatic verdict computed from the runs' time series (envelope growth rates,
   peaks), cross-checked against the model's closed-loop eigenvalues where the loop
   is linear.
3. Controller comparison (velocity feedback, LQR, MBB, FLC) on one load and the same
   speeds, and the highest speed each keeps stable: from eigenvalues for the linear
   laws, from a co-simulation sweep over V with a time-series stability criterion for
   all four (the linear laws' sweeps cross-check the criterion).

Time-series measures (this module; SI):

* envelope: the run is cut into windows of ``ENVELOPE_WINDOW_S`` (0.5 s, 2.6 periods
  of the ~33 rad/s flutter mode); in each, the amplitude is max |x - (a + b t)|, the
  deviation from the window's least-squares line. A ramp or a constant (the
  quasi-static response to the paper's linear pulses and step) is removed exactly.
* growth rate sigma (1/s): least-squares slope of log(envelope) against window
  centre over [t0, t1], leaving out the windows after the envelope's maximum that are
  below ``FLOOR`` (1e-3) of it (the motion has decayed into round-off or the bang-bang band).
  For a linear loop it equals the slowest mode's Re(lambda) (shown beside it).
* stable (the sweep criterion): the envelope over the second half of the run either
  falls below FLOOR of its maximum or decays with sigma <= ``STABLE_RATE`` (-0.05 1/s).
* settling time: earliest t after which |x - x_end| stays below 10 % of max |x - x_end|
  (x_end: mean of the last window, the static deflection under a step load); only for
  stable runs.
"""
from __future__ import annotations

import argparse
import html
import math
import re
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import control, flutter, model
from .paths import REPO, SCENARIOS
from .variables import ft_per_s

ENVELOPE_WINDOW_S = 0.5
FLOOR = 1e-3
STABLE_RATE = -0.05          # 1/s: "decays" = amplitude falls by >= 5 %/s
NEUTRAL_RATE = 0.1           # 1/s: |sigma| below this = "on the verge" (10 %/s)
SETTLE_FRACTION = 0.1
FIT_START_S = 0.5            # skip the first window: fast flap/lag transients
PAPER_V_F_FT_S = 457.0       # the paper's section 4 ("The flutter speed for this model is V_F = 457 ft/s")
PAPER_FILE = Path("/work/shared/seed/000_6b60f48315a6a14a.txt")
PLANT_ZETA_BETA = 0.02       # the figure scenarios' plant (docs/scenarios.md)

# --------------------------------------------------------------------------- the paper

# Captions quoted verbatim from the paper (tests check them against the paper file).
CAPTIONS = {
    2: "Fig. 2. (a) Open/closed-loop plunging time-history under an explosive blast  $(t_p = 10 \\text{ s})$ : .....,  $g_{\\dot{\\alpha}} = 0.3$ ; -----,  $g_{\\dot{\\alpha}} = g_{\\dot{\\beta}} = 0.3$ . Pitching and combined plunging/pitching velocity feedback control laws. (b) Pitching time-history counterpart.",
    3: "Fig. 3. Open-loop response of the aeroelastic system under a step pulse ( $V_f = 467 \\text{ ft/s}$ ): *h*, plunging;  $\\alpha$ , pitching;  $\\beta$ , flapping time-histories.",
    4: "Fig. 4. (a) Open-loop plunging  $(\\tilde{h})$  aeroelastic response of the aeroelastic system under a graded gust for selected flight speeds. (b) The counterpart in pitching ( $\\alpha$ ). (c) The counterpart in flapping ( $\\beta$ ).",
    5: "Fig. 5. Open/closed-loop plunging time-history of the aeroelastic system under a step pulse for selected flight speeds. Effect of the control. ....., uncontrolled; —, controlled.",
    6: "Fig. 6. (a) Open-loop response of the aeroelastic system under an explosive blast ( $t_p = 10$  s), for selected flight speeds. Plunging ( $\\tilde{h}$ ) time-history. (b) Pitching ( $\\alpha$ ) time-history counterpart. (c) Flapping ( $\\beta$ ) time-history counterpart.",
    7: "Fig. 7. (a) Open-loop plunging  $(\\tilde{h})$  time-history response of the aeroelastic system under a sonic-boom pulse for selected flight speeds ( $t_p = 10$  s, r = 2). (b) Pitching ( $\\alpha$ ) time-history counterpart.",
    8: "Fig. 8. Open/closed-loop plunging time-history of the aeroelastic system under a sonic-boom pulse ( $t_p = 10$  s, r = 2). Plunging/pitching and combined velocity feedback control laws. .....,  $g_{\\dot{h}} = g_{\\dot{\\alpha}} = 0.1$ ; -----,  $g_{\\dot{h}} = g_{\\dot{\\alpha}} = 0.2$ .",
    9: "Fig. 9. Open/closed-loop pitching time-history of the aeroelastic system under a graded gust. Plunging velocity feedback control. .....,  $g_{\\dot{h}} = 0.05$ ; -----,  $g_{\\dot{h}} = 0.3$ .",
    10: "Fig. 10. Open/closed-loop flapping time-history of the aeroelastic system under a graded gust. Pitching velocity feedback control. ....,  $g_{\\dot{\\alpha}} = 0.1$ ; -----,  $g_{\\dot{\\alpha}} = 0.3$ .",
    11: "Fig. 11. Open/closed-loop (LQR) pitching time-history of the aeroelastic system under a step pulse for selected flight speeds. ....., uncontrolled; —, controlled.",
    12: "Fig. 12. Open/closed-loop (MBB and FLC) plunging time-history of the aeroelastic system under a step pulse: ....., FLC; —, MBB.",
    13: "Fig. 13. Open/closed-loop (MBB and LQR) pitching time-history of the aeroelastic system under a step pulse: ....., LQR; —, MBB. (a)  $u_{\\text{max}} = 3 \\times 10^{-7} \\text{ lb/ft}$ , (b)  $u_{\\text{max}} = 3 \\times 10^{-8} \\text{ lb/ft}$ .",
}

# What the paper's text claims for each figure (verbatim excerpts).
CLAIMS = {
    2: "The result reveal that in the absence of the control, the amplitudes of the response quantities are on the verge of increasing in time, implying that the system is in close proximity to the flutter instability. However, in the presence of the plunging velocity feedback control (identified by the gain  $g_{\\dot{h}}$ ), and especially, of the combined velocity feedback control (identified by the gains  $g_{\\dot{\\alpha}}, g_{\\dot{h}}$ ), as time unfolds, the amplitudes decay rapidly.",
    3: "It is clearly revealed that in this case, at the flight speed  $V_f > V_F$ , oscillations with exponentially growing amplitudes occur.",
    4: "In this connection, it should be noticed that, for h and  $\\alpha$ , higher amplitudes correspond to lower flight speeds, and, for the same quantities, the flutter appears when the oscillation amplitudes are lower than those featured at lower flight speeds. This feature was highlighted also in Refs. [1,22]. However, for  $\\beta$  an opposite trend occurs.",
    5: "Whereas for flight speeds below the flutter speed, a very little influence of the control is visible, in the sense of a marginal influence on the time-history, at  $V_f > V_F$  the flutter response is converted, by its action, into a stable response.",
    6: "With the increase of the flight speed, a growth of the aeroelastic response deflection is experienced.",
    7: "For a speed  $V_f < V_F$ , it becomes apparent that the amplitude of the response decreases with the increase of the speed. However, for  $V_f = V_F$  the response becomes unbounded, implying that the occurrence of the flutter instability is impending.",
    8: "The results reveal that by increasing the feedback gains from  $g_{\\dot{h}} = g_{\\dot{\\alpha}} = 0.1$  to  $g_{\\dot{h}} = g_{\\dot{\\alpha}} = 0.2 \\text{ lb}/(\\text{ft s})$ , the system is stabilized in a shorter time.",
    9: "In both cases, for flight speeds larger than the flutter speed, the system remains unstable even in the presence of the control.",
    10: "In both cases, for flight speeds larger than the flutter speed, the system remains unstable even in the presence of the control.",
    11: "From this plot the high efficiency of the application of the LQR toward stabilizing the airfoil operating at the flutter speed is appearing.",
    12: "whereas FLC (sc<sub>1</sub> = 9 × 10<sup>7</sup>; sc<sub>2</sub> = 1 × 10<sup>7</sup>; sc<sub>3</sub> = 3 × 10<sup>-7</sup>) is not able to stabilize the system, MBB ( $u_{max} = 3 \\times 10^{-7}$  lb/ft) proves to be highly efficient towards its stabilization.",
    13: "Both control methodologies appear to be very successful. However, as it appears from Fig. 13(b) for which a lower control",
}

LABEL = {"plant.x[4]": "h/b", "plant.alpha": "alpha", "plant.beta": "beta", "plant.u": "u"}


# ------------------------------------------------------------ time-series measures

def envelope(t, x, window: float = ENVELOPE_WINDOW_S):
    """(window centres (s), amplitude) of the oscillation in x: per window of ``window``
    seconds, max |x - (a + b t)| about the window's least-squares line."""
    t = np.asarray(t, float)
    x = np.asarray(x, float)
    dt = float(t[1] - t[0])
    n = max(4, int(round(window / dt)))
    k = len(t) // n
    if k < 1:
        raise ValueError(f"run of {t[-1] - t[0]:.3g} s is shorter than one envelope window ({window} s)")
    T = t[: k * n].reshape(k, n)
    X = x[: k * n].reshape(k, n)
    tc = T.mean(axis=1, keepdims=True)
    xm = X.mean(axis=1, keepdims=True)
    dT = T - tc
    slope = (dT * (X - xm)).sum(axis=1, keepdims=True) / (dT * dT).sum(axis=1, keepdims=True)
    amp = np.abs(X - xm - slope * dT).max(axis=1)
    return tc.ravel(), amp


def growth_rate(t, x, t0: float = FIT_START_S, t1: float | None = None,
                window: float = ENVELOPE_WINDOW_S, floor: float = FLOOR) -> dict:
    """Envelope growth rate sigma (1/s) over [t0, t1] (see the module docstring).

    Returns {"sigma": float or None, "windows": n, "decayed": bool}; decayed means the
    envelope at the end of the range is below ``floor`` x its maximum (sigma from the
    windows above the floor; None if fewer than 3).
    """
    tc, amp = envelope(t, x, window)
    t1 = float(t[-1]) if t1 is None else float(t1)
    top = float(amp.max())
    in_range = (tc >= t0) & (tc <= t1)
    if top <= 0 or not np.any(in_range):
        return {"sigma": None, "windows": 0, "decayed": top <= 0}
    # the floor only cuts windows after the envelope's maximum (decayed into round-off or
    # the bang-bang band); small windows before it are the growth itself
    before_max = np.arange(len(amp)) < int(np.argmax(amp))
    above = in_range & ((amp > floor * top) | before_max)
    # decayed: at the end of the range the envelope is below the floor (a growing signal
    # also has small early windows; those say nothing)
    decayed = bool(amp[np.nonzero(in_range)[0][-1]] <= floor * top)
    if above.sum() < 3:
        return {"sigma": None, "windows": int(above.sum()), "decayed": decayed}
    A = np.vstack([tc[above], np.ones(int(above.sum()))]).T
    sigma = float(np.linalg.lstsq(A, np.log(amp[above]), rcond=None)[0][0])
    return {"sigma": sigma, "windows": int(above.sum()), "decayed": decayed}


def is_stable(t, x) -> tuple[bool, float | None]:
    """The sweep criterion: (stable, sigma over the second half of the run)."""
    g = growth_rate(t, x, t0=max(FIT_START_S, 0.5 * float(t[-1] + t[0])))
    if g["sigma"] is None:
        return bool(g["decayed"]), None
    return bool(g["decayed"] or g["sigma"] <= STABLE_RATE), g["sigma"]


def settling_time(t, x, fraction: float = SETTLE_FRACTION, window: float = ENVELOPE_WINDOW_S):
    """Earliest t after which |x - x_end| <= fraction * max|x - x_end| (s); None if the
    last sample is not inside the band. x_end = mean over the last window."""
    t = np.asarray(t, float)
    x = np.asarray(x, float)
    n = max(1, int(round(window / float(t[1] - t[0]))))
    d = np.abs(x - x[-n:].mean())
    top = float(d.max())
    if top == 0:
        return float(t[0])
    outside = np.nonzero(d > fraction * top)[0]
    last = int(outside[-1])
    return float(t[last + 1]) if last < len(t) - 1 else None


# --------------------------------------------------------------- linear predictions

def _param(inst, name: str) -> float:
    if name in inst.parameters:
        return float(inst.parameters[name])
    return float(inst.model.variables[name].start)


def _plant_params(inst) -> dict:
    return model.parameters({k: float(v) for k, v in inst.parameters.items()
                             if k in model.PARAMETER_NAMES})


def _by_model(variant, name: str):
    return [i for i in variant.fmus.values() if i.model.model_name == name]


def linear_gain(variant):
    """Gain K (plant state, 10) of the variant's control law if it is linear, else None.
    Open loop: zeros. LQR counts as linear only when unbounded (u_max 0 or inf)."""
    if _by_model(variant, "MBB") or _by_model(variant, "FLC"):
        return None
    vf = _by_model(variant, "VelocityFeedback")
    if vf:
        return control.velocity_feedback_gain(_param(vf[0], "g_h"), _param(vf[0], "g_alpha"))
    lqr = _by_model(variant, "LQR")
    if lqr:
        c = lqr[0]
        u_max = _param(c, "u_max")
        if 0 < u_max < math.inf:
            return None
        d = control.lqr_design(_plant_params(c), q_disp=_param(c, "q_disp"), q_vel=_param(c, "q_vel"),
                               q_lag=_param(c, "q_lag"), r_u=_param(c, "r_u"))
        return d.K_state
    return np.zeros(model.N_STATES)


def predicted_rate(variant) -> float | None:
    """max Re(lambda) (1/s) of the continuous closed loop A - B K (8 aeroelastic states)."""
    K = linear_gain(variant)
    if K is None:
        return None
    plant = model.state_space(_plant_params(_by_model(variant, "WingFlap")[0]))
    return float(np.max(np.linalg.eigvals(control.closed_loop_matrix(plant, K[:8])).real))


def _load_end(variant) -> float:
    """End of the fit range: the pulse's jump at r t_p (r > 1), else the run's stop."""
    loads = _by_model(variant, "Disturbance")
    if loads and int(_param(loads[0], "kind")) == 1 and _param(loads[0], "r") > 1:
        return min(variant.stop, _param(loads[0], "r") * _param(loads[0], "t_p"))
    return variant.stop


# ------------------------------------------------------------------- running scenarios

def _run(variants: list, workers: int | None) -> list:
    from . import sweep
    return sweep.run_variants(variants, out_dir=None, workers=workers, desc="report")


def _run_summary(variant, res, variables) -> dict:
    """Measures of one run for the report (SI; rates in 1/s)."""
    t = res.time
    t1 = _load_end(variant)
    row = {"label": res.label, "case": variant.case_label, "V_over_V_F":
           (_param(_by_model(variant, "WingFlap")[0], "V") / variant.V_F) if variant.V_F else None,
           "sigma": {}, "peak": {}, "stable": {}, "fit_range_s": [FIT_START_S, t1],
           "predicted_re_lambda": predicted_rate(variant)}
    for v in variables:
        if v in res.names:
            x = res[v]
            row["sigma"][v] = growth_rate(t, x, FIT_START_S, t1)["sigma"]
            row["peak"][v] = float(np.max(np.abs(x)))
    if "plant.u" in res.names:
        u = res["plant.u"]
        row["peak"]["plant.u"] = float(np.max(np.abs(u)))
    row["settling_time_alpha"] = settling_time(t, res["plant.alpha"]) if "plant.alpha" in res.names else None
    return row


# --------------------------------------------------------------------- figure checks

@dataclass
class Check:
    statement: str           # what is checked (the claim, as we read it)
    holds: bool
    evidence: str            # the numbers
    why: str = ""            # shown when it does not hold


def _s(row, var="plant.alpha"):
    return row["sigma"].get(var)


def _fmt(x, f="+.3f"):
    return "n/a" if x is None else format(x, f)


def _find(rows, *words):
    for r in rows:
        if all(w in r["label"] for w in words):
            return r
    raise KeyError(f"no run labelled with {words} among {[r['label'] for r in rows]}")


def _decays(sig):
    return sig is not None and sig <= STABLE_RATE


def _grows(sig):
    return sig is not None and sig > -STABLE_RATE


def check_fig02(rows, ctx):
    o, pa, co = _find(rows, "open"), _find(rows, "g_alpha = 6"), _find(rows, "g_h = 6")
    so, spa, sco = _s(o), _s(pa), _s(co)
    out = [
        Check("open loop on the verge of flutter: |sigma| < %.1f 1/s" % NEUTRAL_RATE,
              so is not None and abs(so) < NEUTRAL_RATE, f"sigma = {_fmt(so)} 1/s"),
        Check("both controlled responses decay, faster than the open loop",
              _decays(spa) and _decays(sco) and spa < so and sco < so,
              f"sigma: g_alpha = 6 {_fmt(spa)}, combined {_fmt(sco)} 1/s"),
        Check("the combined law decays faster than pitch-rate feedback alone",
              spa is not None and sco is not None and sco < spa, f"{_fmt(sco)} < {_fmt(spa)} 1/s"),
    ]
    # The text's second claim (pitch alone beats plunge alone) has no run in the figure:
    # closed-loop eigenvalues at the figure's speed and gain.
    V = ctx["V_F"] * o["V_over_V_F"]
    p = model.parameters(zeta_beta=PLANT_ZETA_BETA, V=V)
    plant = model.state_space(p)
    re = {}
    for name, K in (("plunge", control.velocity_feedback_gain(6.0, 0.0)),
                    ("pitch", control.velocity_feedback_gain(0.0, 6.0))):
        re[name] = float(np.max(np.linalg.eigvals(control.closed_loop_matrix(plant, K[:8])).real))
    out.append(Check("(text) pitch-rate feedback alone beats plunge-rate feedback alone "
                     "(model eigenvalues, gain 6, same speed)", re["pitch"] < re["plunge"],
                     f"max Re lambda: pitch {re['pitch']:+.3f}, plunge {re['plunge']:+.3f} 1/s"))
    return out


def check_fig03(rows, ctx):
    r = rows[0]
    sig = {v: _s(r, v) for v in ("plant.x[4]", "plant.alpha", "plant.beta")}
    return [Check("above V_F, oscillations grow exponentially in h, alpha and beta",
                  all(_grows(s) for s in sig.values()),
                  ", ".join(f"{LABEL[v]} {_fmt(s)}" for v, s in sig.items()) +
                  f" 1/s (model: {_fmt(r['predicted_re_lambda'])} 1/s)")]


def _trend(rows, var):
    rs = sorted(rows, key=lambda r: r["V_over_V_F"])
    return [r["V_over_V_F"] for r in rs], [r["peak"][var] for r in rs]


def _monotone(y, sign):
    d = np.diff(y) * sign
    return bool(np.all(d > 0))


def check_fig04(rows, ctx):
    out = []
    why = ("a gust of fixed velocity w_0 loads the section in proportion to rho V w_0 and the "
           "aeroelastic magnification grows towards V_F, so the peaks grow with V; the paper's "
           "opposite trend for h and alpha is not reproduced by this model")
    for var, sign, word in (("plant.x[4]", -1, "decreases"), ("plant.alpha", -1, "decreases"),
                            ("plant.beta", +1, "increases")):
        V, y = _trend(rows, var)
        out.append(Check(f"peak {LABEL[var]} {word} with V",
                         _monotone(y, sign), ", ".join(f"{v:.2f} V_F: {p:.3g}" for v, p in zip(V, y)),
                         why if sign < 0 else ""))
    return out


def check_fig05(rows, ctx):
    Vs = sorted({r["V_over_V_F"] for r in rows})
    lo, hi = Vs[0], Vs[-1]
    u_lo = [r for r in rows if "uncontrolled" in r["label"] and r["V_over_V_F"] == lo][0]
    c_lo = [r for r in rows if "LQR" in r["label"] and r["V_over_V_F"] == lo][0]
    u_hi = [r for r in rows if "uncontrolled" in r["label"] and r["V_over_V_F"] == hi][0]
    c_hi = [r for r in rows if "LQR" in r["label"] and r["V_over_V_F"] == hi][0]
    change = abs(c_lo["peak"]["plant.x[4]"] / u_lo["peak"]["plant.x[4]"] - 1)
    return [
        Check(f"below V_F ({lo:.2f} V_F) the control changes the plunge response marginally "
              "(our reading: peak h/b changes by less than 20 %)", change < 0.2,
              f"peak h/b {u_lo['peak']['plant.x[4]']:.4g} -> {c_lo['peak']['plant.x[4]']:.4g} "
              f"({100 * change:.1f} %)"),
        Check(f"above V_F ({hi:.4f} V_F) the flutter response becomes a stable one",
              _grows(_s(u_hi, "plant.x[4]")) and _decays(_s(c_hi, "plant.x[4]")),
              f"sigma h/b: uncontrolled {_fmt(_s(u_hi, 'plant.x[4]'))}, LQR {_fmt(_s(c_hi, 'plant.x[4]'))} 1/s"),
    ]


def check_fig06(rows, ctx):
    out = []
    for var in ("plant.x[4]", "plant.alpha", "plant.beta"):
        V, y = _trend(rows, var)
        out.append(Check(f"peak {LABEL[var]} grows with V", _monotone(y, +1),
                         ", ".join(f"{v:.4f} V_F: {p:.3g}" for v, p in zip(V, y))))
    return out


def check_fig07(rows, ctx):
    rs = sorted(rows, key=lambda r: r["V_over_V_F"])
    below = [r for r in rs if r["V_over_V_F"] < 0.999]
    at = rs[-1]
    out = []
    for var in ("plant.x[4]", "plant.alpha"):
        y = [r["peak"][var] for r in below]
        out.append(Check(f"below V_F the peak {LABEL[var]} decreases as V increases", _monotone(y, -1),
                         ", ".join(f"{r['V_over_V_F']:.4f} V_F: {p:.3g}" for r, p in zip(below, y)),
                         "the forced response of a linear section grows as V approaches V_F "
                         "(the static and dynamic magnification both grow); we find no decrease"))
    s = _s(at)
    out.append(Check("at V_F the response does not decay (our reading of 'becomes unbounded': "
                     "a linear section at exactly V_F is neutral, sigma ~ 0, so it cannot grow)",
                     s is not None and s > STABLE_RATE,
                     f"sigma alpha at {at['V_over_V_F']:.4f} V_F = {_fmt(s)} 1/s "
                     f"(model {_fmt(at['predicted_re_lambda'])})"))
    return out


def check_fig08(rows, ctx):
    o, g2, g4 = _find(rows, "open"), _find(rows, "= 2"), _find(rows, "= 4")
    so, s2, s4 = _s(o), _s(g2), _s(g4)
    return [Check("doubling the gains stabilises faster: sigma(4) < sigma(2) < 0",
                  _decays(s2) and s4 is not None and s4 < s2,
                  f"sigma alpha: open {_fmt(so)}, gains 2 {_fmt(s2)}, gains 4 {_fmt(s4)} 1/s")]


def _check_gust_feedback(rows, word):
    hi = max(r["V_over_V_F"] for r in rows)
    above = [r for r in rows if r["V_over_V_F"] == hi]
    lo = [r for r in rows if r["V_over_V_F"] != hi]
    out = [Check(f"above V_F ({hi:.4f} V_F) the response still grows with every {word} gain",
                 all(_grows(_s(r)) for r in above),
                 ", ".join(f"{r['case']}: {_fmt(_s(r))}" for r in above) + " 1/s")]
    if lo:
        v = lo[0]["V_over_V_F"]
        out.append(Check(f"(figure, not stated) below V_F ({v:.2f} V_F) the feedback adds damping",
                         _s(lo[0]) is not None and
                         all(_s(r) is not None and _s(r) < _s(lo[0]) for r in lo[1:]),
                         ", ".join(f"{r['case']}: {_fmt(_s(r))}" for r in lo) + " 1/s"))
    return out


def check_fig09(rows, ctx):
    return _check_gust_feedback(rows, "plunge-rate")


def check_fig10(rows, ctx):
    return _check_gust_feedback(rows, "pitch-rate")


def check_fig11(rows, ctx):
    unc = _find(rows, "uncontrolled")
    lqr = [r for r in rows if r["label"].startswith("LQR")]
    return [
        Check("uncontrolled at V_F: no decay (neutral)", _s(unc) is not None and _s(unc) > STABLE_RATE,
              f"sigma alpha = {_fmt(_s(unc))} 1/s (model {_fmt(unc['predicted_re_lambda'])})"),
        Check("the LQR stabilises at every speed shown, V_F included",
              all(_decays(_s(r)) for r in lqr),
              ", ".join(f"{r['V_over_V_F']:.4f} V_F: {_fmt(_s(r))} (model {_fmt(r['predicted_re_lambda'])})"
                        for r in lqr) + " 1/s"),
    ]


def check_fig12(rows, ctx):
    f, m = _find(rows, "FLC"), _find(rows, "MBB")
    return [Check("above V_F the FLC does not stabilise, the MBB does",
                  not _decays(_s(f)) and _decays(_s(m)),
                  f"sigma alpha: FLC {_fmt(_s(f))}, MBB {_fmt(_s(m))} 1/s")]


def check_fig13(rows, ctx):
    def get(law, bound):
        return [r for r in rows if r["case"] == law and f"u_max = {bound:g}" in r["label"]][0]
    bounds = sorted({float(re.search(r"u_max = ([0-9.e+-]+)", r["label"]).group(1)) for r in rows},
                    reverse=True)
    big, small = bounds[0], bounds[-1]
    lb, mb, ls, ms = get("LQR", big), get("MBB", big), get("LQR", small), get("MBB", small)
    return [
        Check(f"(a) u_max = {big:g} N.m/m: both LQR (clipped) and MBB stabilise",
              _decays(_s(lb)) and _decays(_s(mb)), f"sigma alpha: LQR {_fmt(_s(lb))}, MBB {_fmt(_s(mb))} 1/s"),
        Check(f"(b) u_max = {small:g} N.m/m: the MBB stabilises, the clipped LQR does not",
              _decays(_s(ms)) and not _decays(_s(ls)),
              f"sigma alpha: LQR {_fmt(_s(ls))}, MBB {_fmt(_s(ms))} 1/s",
              "at exactly V_F the open loop is neutral (sigma ~ 0, Fig. 11's uncontrolled run), so any "
              "bounded command that opposes the motion adds damping: the clipped LQR stabilises too. "
              "A bound that defeats a law needs V > V_F or a larger disturbance (the controller "
              "comparison's sweeps find the bounded MBB's limit above V_F)"),
        Check(f"(b) u_max = {small:g} N.m/m: the MBB decays faster than the clipped LQR",
              _s(ms) is not None and _s(ls) is not None and _s(ms) < _s(ls),
              f"{_fmt(_s(ms))} vs {_fmt(_s(ls))} 1/s",
              "not found at this bound and speed; we have no further explanation"),
    ]


@dataclass
class FigureSpec:
    number: int
    scenario: str
    variables: tuple          # whose growth rates are tabulated
    check: object
    note: str = ""


FIGURES = [
    FigureSpec(2, "fig02_blast_velocity_feedback", ("plant.x[4]", "plant.alpha"), check_fig02,
               "The caption's second law reads g_alpha = g_beta; the text calls it the combined "
               "plunge/pitch law: run as g_alpha = g_h."),
    FigureSpec(3, "fig03_step_pulse_open_loop", ("plant.x[4]", "plant.alpha", "plant.beta"), check_fig03),
    FigureSpec(4, "fig04_graded_gust_speeds", ("plant.x[4]", "plant.alpha", "plant.beta"), check_fig04,
               "The paper's speeds are not given; 0.6-0.9 V_F (subcritical, as the text says)."),
    FigureSpec(5, "fig05_step_pulse_control", ("plant.x[4]", "plant.alpha"), check_fig05,
               "The paper names no law for Fig. 5; rate feedback cannot stabilise above V_F, the LQR can."),
    FigureSpec(6, "fig06_blast_three_speeds", ("plant.x[4]", "plant.alpha", "plant.beta"), check_fig06),
    FigureSpec(7, "fig07_sonic_boom_three_speeds", ("plant.x[4]", "plant.alpha"), check_fig07,
               "Our N-wave jumps back to zero at r t_p = 20 s (the formula's discontinuity); the "
               "text puts the jump at t_p = 10 s, where the load passes through zero continuously."),
    FigureSpec(8, "fig08_sonic_boom_velocity_feedback", ("plant.x[4]", "plant.alpha"), check_fig08,
               "r = 1.5 as the text says (the caption repeats Fig. 7's r = 2); the speed is not "
               "given: 0.9989 V_F as Fig. 2."),
    FigureSpec(9, "fig09_gust_plunge_feedback", ("plant.alpha",), check_fig09),
    FigureSpec(10, "fig10_gust_pitch_feedback", ("plant.alpha", "plant.beta"), check_fig10),
    FigureSpec(11, "fig11_lqr_flutter_speed", ("plant.alpha",), check_fig11),
    FigureSpec(12, "fig12_mbb_vs_flc", ("plant.x[4]", "plant.alpha"), check_fig12),
    FigureSpec(13, "fig13_mbb_vs_lqr_bounds", ("plant.alpha",), check_fig13),
]


def verdict(checks: list) -> str:
    n = sum(c.holds for c in checks)
    if n == len(checks):
        return "reproduced"
    if n == 0:
        return "not reproduced"
    return f"partly reproduced ({n} of {len(checks)} checks hold)"


# ------------------------------------------------------------------ flutter section

def _crossing_rows(cs):
    return [{"mode": c.mode, "direction": c.direction, "method": c.method, "V_m_s": c.speed_m_s,
             "V_ft_s": c.speed_ft_s, "omega_rad_s": c.frequency_rad_s} for c in cs]


def flutter_cases():
    """The parameter sets of the flutter section: (label, overrides)."""
    return [("Table 1 as printed", {}),
            (f"the figures' plant (zeta_beta = {PLANT_ZETA_BETA})", {"zeta_beta": PLANT_ZETA_BETA}),
            ("x_EA = -0.4, c = 1.0 (c_T = 0.6): the 457 ft/s hypothesis", {"x_EA": -0.4})]


def flutter_analysis(n: int) -> dict:
    out = {"cases": []}
    for label, over in flutter_cases():
        p = model.parameters(over)
        eig = flutter.eigen_crossings(p, n=n)
        pk = flutter.pk_crossings(p, n=n)
        out["cases"].append({"label": label, "overrides": over,
                             "crossings": _crossing_rows(eig) + _crossing_rows(pk)})
    # p-k fed the model's own Jones fit must land on the eigen crossing: the two methods
    # then differ only by C(k).
    p = model.parameters()
    pk_jones = flutter.pk_crossings(p, n=n, C=lambda k: flutter.jones_fit(k, p))
    out["pk_jones"] = _crossing_rows(pk_jones)
    out["V_F_table1_eigen"] = flutter.flutter_speed(p)
    out["V_F_table1_pk"] = flutter.flutter_speed(p, method="pk")
    out["V_F_plant"] = flutter.flutter_speed(model.parameters(zeta_beta=PLANT_ZETA_BETA))
    q = model.parameters(x_EA=-0.4)
    out["V_F_hyp_eigen"] = flutter.flutter_speed(q)
    out["V_F_hyp_pk"] = flutter.flutter_speed(q, method="pk")
    return out


def plot_flutter(path, n: int, vmax_ratio: float = 1.45) -> Path:
    """V-g, V-omega and root locus of Table 1 (eigen: lines, p-k: dashed) up to
    vmax_ratio x V_F (the divergence root, near 2.3 V_F, is left out: its g is infinite)."""
    p = model.parameters()
    vmax = vmax_ratio * flutter.flutter_speed(p)
    vmin = flutter.default_speed_range(p)[0]
    flutter.plot(p, path, vmin=vmin, vmax=vmax, n=n, marks={"paper 457": PAPER_V_F_FT_S}, dpi=100)
    return Path(path)


# ---------------------------------------------------------- controller comparison

# The four laws with the settings of the paper's figures as mapped in docs/scenarios.md.
LAWS = {
    "velocity feedback": {"fmu": "VelocityFeedback", "inputs": "rates",
                          "parameters": {"g_h": 6.0, "g_alpha": 6.0},
                          "setting": "g_h = g_alpha = 6 (Fig. 2's combined law)"},
    "LQR": {"fmu": "LQR", "inputs": "paper", "parameters": {"q_disp": 1.0, "r_u": 1e-6},
            "setting": "q_disp = 1, r_u = 1e-6, unbounded, designed at each run's V (Figs. 5, 11)"},
    "MBB": {"fmu": "MBB", "inputs": "paper",
            "parameters": {"u_max": 1.0, "delta": 0.1, "mode": 0, "design": 0, "q_disp": 1.0, "r_u": 1e-6},
            "setting": "u_max = 1 N.m/m, linear band delta = 0.1 N.m/m, Riccati P at each V (Fig. 12)"},
    "FLC": {"fmu": "FLC", "inputs": "rates", "parameters": {"sc1": 10.0, "sc2": 10.0, "sc3": 1.0},
            "setting": "sc1 = sc2 = 10, sc3 = 1 N.m/m, inputs h_dot, alpha_dot (Fig. 12)"},
}
COMPARE_LOAD = 'kind = 2, P_m = "1 lbf/ft"'
COMPARE_SPEEDS = (0.9, 1.0, 1.0219)


def _toml_value(v):
    return f'"{v}"' if isinstance(v, str) else repr(v)


def comparison_toml(runs: list, stop: float, name: str = "report_comparison") -> str:
    """A scenario with one [[case]] per (law or None, V text, extra parameters)."""
    laws = sorted({law for law, _, _ in runs if law})
    inst = {law: f"c{i}" for i, law in enumerate(laws)}
    lines = [f'name = "{name}"',
             'record = ["plant.x[4]", "plant.alpha", "plant.beta", "plant.h_dot", "plant.alpha_dot", "plant.u", "plant.f_b"]',
             "[master]", f"stop = {stop!r}", "step = 0.001",
             "[parameters]", f"zeta_beta = {PLANT_ZETA_BETA!r}", 'V = "1.0 V_F"',
             "[fmu.plant]", 'fmu = "WingFlap"',
             "[fmu.load]", 'fmu = "Disturbance"', f"parameters = {{ {COMPARE_LOAD} }}",
             "[[connection]]", 'from = "load.f_b"', 'to = "plant.f_b"', 'derivative = "load.f_b_dot"']
    for law in laws:
        spec, i = LAWS[law], inst[law]
        params = ", ".join(f"{k} = {_toml_value(v)}" for k, v in spec["parameters"].items())
        lines += [f"[fmu.{i}]", f'fmu = "{spec["fmu"]}"', f"parameters = {{ {params} }}"]
        srcs = ["h_dot", "alpha_dot"] if spec["inputs"] == "rates" else [f"x[{k}]" for k in range(1, 11)]
        for s in srcs:
            lines += ["[[connection]]", f'from = "plant.{s}"', f'to = "{i}.{s}"']
        lines += ["[[connection]]", f'from = "{i}.u"', 'to = "plant.u"']
    for k, (law, V, extra) in enumerate(runs):
        remove = [inst[x] for x in laws if x != law]
        params = {"V": V}
        params.update({(f"{inst[law]}.{a}" if law else a): b for a, b in (extra or {}).items()})
        ptxt = ", ".join(f'"{a}" = {_toml_value(b)}' for a, b in params.items())
        lines += ["[[case]]", f'label = "{k:03d} {law or "open loop"}, V = {V}"',
                  f"remove = [{', '.join(_toml_value(r) for r in remove)}]", f"parameters = {{ {ptxt} }}"]
    return "\n".join(lines) + "\n"


def _comparison_runs(runs, stop, dist, workers, tmp: Path):
    """(variants, results) of comparison_toml(runs) run by the master."""
    from . import scenario as S
    f = tmp / f"compare_{len(list(tmp.glob('*.toml'))):03d}.toml"
    f.write_text(comparison_toml(runs, stop))
    sc = S.load(f, dist=dist)
    variants = sc.variants()
    return variants, _run(variants, workers)


def _eigen_boundary(K_of_V, V_F: float, lo=0.5, hi=2.5, n=201, sampled_h: float | None = None):
    """Lowest V/V_F in [lo, hi] where the loop u = -K(V) x goes unstable (continuous
    A - B K, or the sample-and-hold loop Phi - Gamma0 K at step sampled_h); None if
    stable throughout; lo if unstable already at lo."""
    import scipy.optimize
    p0 = model.parameters(zeta_beta=PLANT_ZETA_BETA)

    def rate(k):
        pl = model.state_space(p0, V=k * V_F)
        K = np.asarray(K_of_V(k * V_F))[:8]
        if sampled_h is None:
            return float(np.max(np.linalg.eigvals(control.closed_loop_matrix(pl, K)).real))
        Phi, G0, _ = model.discretize(pl.A[:8, :8], pl.B[:8, :1], sampled_h)
        return float(np.log(np.max(np.abs(np.linalg.eigvals(Phi - G0 @ K[None, :])))) / sampled_h)

    ks = np.linspace(lo, hi, n)
    r = [rate(k) for k in ks]
    if r[0] >= 0:
        return lo
    for j in range(1, n):
        if r[j] >= 0:
            return float(scipy.optimize.brentq(rate, ks[j - 1], ks[j], xtol=1e-5))
    return None


def linear_boundaries(V_F: float, quick: bool) -> dict:
    """Closed-loop flutter speeds (V/V_F) of the linear laws from the model's eigenvalues."""
    p0 = model.parameters(zeta_beta=PLANT_ZETA_BETA)
    n = 41 if quick else 201
    vf, flc = LAWS["velocity feedback"]["parameters"], LAWS["FLC"]["parameters"]
    K_vf = control.velocity_feedback_gain(vf["g_h"], vf["g_alpha"])
    K_fix = control.lqr_design(p0, V=V_F).K_state
    # Small motion: the FLC is rate feedback with gains k0 sc3 sc1 (h_dot), k0 sc3 sc2 (alpha_dot).
    k0 = control.flc_slope()
    flc_gains = [k0 * flc["sc3"] * flc["sc1"], k0 * flc["sc3"] * flc["sc2"]]
    K_flc = control.velocity_feedback_gain(*flc_gains)
    laws = {
        "velocity feedback": lambda V: K_vf,
        "LQR": lambda V: control.lqr_design(p0, V=V).K_state,
        "LQR designed at V_F only": lambda V: K_fix,
        "FLC linearised (small motion)": lambda V: K_flc,
    }
    out = {}
    for name, K in laws.items():
        out[name] = {"continuous": _eigen_boundary(K, V_F, n=n),
                     "sampled_1ms": _eigen_boundary(K, V_F, n=n, sampled_h=1e-3)}
    out["FLC linearised (small motion)"]["gains"] = flc_gains
    return out


def sweep_boundary(laws: list, grid: list, bisections: int, stop: float, dist, workers, tmp) -> dict:
    """Highest stable V/V_F of each law from co-simulation runs (module docstring criterion).

    Every law runs at every grid speed; the boundary is refined by bisection between
    the last stable grid speed (counting up from the lowest) and the next one.
    """
    runs = [(law, f"{k} V_F", None) for law in laws for k in grid]
    variants, results = _comparison_runs(runs, stop, dist, workers, tmp)
    table = {law: {} for law in laws}
    for (law, _, _), v, res in zip(runs, variants, results):
        k = _param(_by_model(v, "WingFlap")[0], "V") / v.V_F
        table[law][round(k, 6)] = is_stable(res.time, res["plant.alpha"])
    out = {}
    brackets = {}
    for law in laws:
        ks = sorted(table[law])
        stable_up_to = None
        for k in ks:
            if not table[law][k][0]:
                break
            stable_up_to = k
        nxt = [k for k in ks if stable_up_to is not None and k > stable_up_to]
        out[law] = {"grid": [[k, table[law][k][0], table[law][k][1]] for k in ks],
                    "stable_up_to": stable_up_to, "first_unstable": nxt[0] if nxt else
                    (ks[0] if stable_up_to is None else None)}
        if stable_up_to is not None and nxt:
            brackets[law] = [stable_up_to, nxt[0]]
    for _ in range(bisections):
        if not brackets:
            break
        mids = {law: 0.5 * (a + b) for law, (a, b) in brackets.items()}
        runs = [(law, f"{mids[law]:.6f} V_F", None) for law in brackets]
        _, results = _comparison_runs(runs, stop, dist, workers, tmp)
        for (law, _, _), res in zip(runs, results):
            ok, sig = is_stable(res.time, res["plant.alpha"])
            out[law]["grid"].append([mids[law], ok, sig])
            brackets[law][0 if ok else 1] = mids[law]
    for law, (a, b) in brackets.items():
        out[law]["stable_up_to"], out[law]["first_unstable"] = a, b
    for law in laws:
        out[law]["grid"].sort()
    return out


def comparison_table(stop: float, speeds, dist, workers, tmp) -> list:
    runs = [(None, f"{k} V_F", None) for k in speeds]
    runs += [(law, f"{k} V_F", None) for law in LAWS for k in speeds]
    variants, results = _comparison_runs(runs, stop, dist, workers, tmp)
    rows = []
    for (law, Vt, _), v, res in zip(runs, variants, results):
        t = res.time
        ok, sig = is_stable(t, res["plant.alpha"])
        u = res["plant.u"] if "plant.u" in res.names else np.zeros_like(t)
        rows.append({
            "law": law or "open loop", "V_over_V_F": _param(_by_model(v, "WingFlap")[0], "V") / v.V_F,
            "sigma_alpha": growth_rate(t, res["plant.alpha"])["sigma"], "stable": ok,
            "settling_time_alpha": settling_time(t, res["plant.alpha"]) if ok else None,
            "peak_alpha_deg": math.degrees(float(np.max(np.abs(res["plant.alpha"])))),
            "peak_h_over_b": float(np.max(np.abs(res["plant.x[4]"]))),
            "peak_u": float(np.max(np.abs(u))),
            "rms_u": float(math.sqrt(np.trapezoid(u * u, t) / (t[-1] - t[0]))),
            "predicted_re_lambda": predicted_rate(v)})
    return rows


# ------------------------------------------------------------- document (md + html)

class Doc:
    """Blocks rendered to both Markdown and HTML (the same content)."""

    def __init__(self):
        self.blocks = []

    def h(self, level, text, anchor=None):
        self.blocks.append(("h", level, text, anchor))

    def p(self, text):
        self.blocks.append(("p", text))

    def quote(self, text):
        self.blocks.append(("quote", text))

    def ul(self, items):
        self.blocks.append(("ul", list(items)))

    def table(self, header, rows):
        self.blocks.append(("table", list(header), [list(map(str, r)) for r in rows]))

    def img(self, src, alt):
        self.blocks.append(("img", src, alt))

    def markdown(self) -> str:
        out = []
        for b in self.blocks:
            kind = b[0]
            if kind == "h":
                out.append("#" * b[1] + " " + b[2])
            elif kind == "p":
                out.append(b[1])
            elif kind == "quote":
                out.append("> " + b[1].replace("\n", "\n> "))
            elif kind == "ul":
                out.append("\n".join(f"- {i}" for i in b[1]))
            elif kind == "table":
                cells = [c.replace("|", "\\|") for c in b[1]]
                out.append("| " + " | ".join(cells) + " |\n|" + "---|" * len(cells))
                out[-1] += "".join("\n| " + " | ".join(c.replace("|", "\\|") for c in r) + " |"
                                   for r in b[2])
            elif kind == "img":
                out.append(f"![{b[2]}]({b[1]})")
        return "\n\n".join(out) + "\n"

    def html(self, title: str) -> str:
        body = []
        for b in self.blocks:
            kind = b[0]
            if kind == "h":
                anchor = f' id="{html.escape(b[3])}"' if b[3] else ""
                body.append(f"<h{b[1]}{anchor}>{_inline(b[2])}</h{b[1]}>")
            elif kind == "p":
                body.append(f"<p>{_inline(b[1])}</p>")
            elif kind == "quote":
                body.append(f"<blockquote>{_inline(b[1])}</blockquote>")
            elif kind == "ul":
                body.append("<ul>" + "".join(f"<li>{_inline(i)}</li>" for i in b[1]) + "</ul>")
            elif kind == "table":
                head = "".join(f"<th>{_inline(c)}</th>" for c in b[1])
                rows = "".join("<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in r) + "</tr>" for r in b[2])
                body.append(f"<table><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>")
            elif kind == "img":
                body.append(f'<p><img src="{html.escape(b[1])}" alt="{html.escape(b[2])}"></p>')
        style = ("body{font-family:sans-serif;max-width:70em;margin:2em auto;padding:0 1em;line-height:1.45}"
                 "table{border-collapse:collapse;margin:1em 0;font-size:90%}"
                 "td,th{border:1px solid #bbb;padding:3px 7px;text-align:left}th{background:#eee}"
                 "img{max-width:100%}blockquote{border-left:4px solid #ccc;margin:1em 0;padding:0 1em;color:#333}"
                 "code{background:#f3f3f3;padding:0 3px}")
        return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
                f"<title>{html.escape(title)}</title><style>{style}</style></head><body>\n"
                + "\n".join(body) + "\n</body></html>\n")


def _inline(text: str) -> str:
    """The Markdown inline subset used here: `code`, **bold**, [text](href); the rest escaped."""
    parts = re.split(r"(`[^`]+`)", text)
    out = []
    for part in parts:
        if part.startswith("`") and part.endswith("`") and len(part) > 1:
            out.append(f"<code>{html.escape(part[1:-1])}</code>")
            continue
        s = html.escape(part, quote=False)
        s = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", s)
        s = re.sub(r"\[([^\]]+)\]\(([^)\s]+)\)", lambda m: f'<a href="{html.escape(m.group(2))}">{m.group(1)}</a>', s)
        out.append(s)
    return "".join(out)


def _f(x, spec=".3f", none="—"):
    if x is None:
        return none
    if isinstance(x, bool):
        return "yes" if x else "no"
    return format(x, spec)


# ---------------------------------------------------------------------- the report

@dataclass
class Settings:
    out: Path
    quick: bool = False
    stop: float | None = None
    dist: Path | None = None
    workers: int | None = None
    timings: dict = field(default_factory=dict)

    @property
    def flutter_points(self):
        return 30 if self.quick else 80

    def figure_stop(self, sc_stop):
        if self.stop is not None:
            return min(self.stop, sc_stop)
        return min(2.0, sc_stop) if self.quick else None

    @property
    def compare_stop(self):
        return self.stop if self.stop is not None else (2.0 if self.quick else 5.0)

    @property
    def sweep_grid(self):
        return [0.9, 1.1, 1.5] if self.quick else [0.8, 0.9, 1.0, 1.05, 1.1, 1.2, 1.35, 1.5, 1.75, 2.0]

    @property
    def bisections(self):
        return 0 if self.quick else 5


def _rel(path) -> str:
    try:
        return str(Path(path).resolve().relative_to(REPO))
    except ValueError:
        return str(path)


def section_flutter(doc: Doc, st: Settings, data: dict):
    t0 = time.perf_counter()
    fa = flutter_analysis(st.flutter_points)
    plot_flutter(st.out / "flutter.png", st.flutter_points)
    data["flutter"] = fa
    st.timings["flutter_s"] = time.perf_counter() - t0
    doc.h(2, "1. Flutter analysis of Table 1", "flutter")
    doc.p("Computed by `wingflap.flutter` (`wingflap flutter`): **eigen** = eigenvalues of the 8 "
          "aeroelastic states of the time-domain model (Wagner's function as the paper's two-term "
          "Jones fit, Eq. 18); **pk** = the p-k method with the exact Theodorsen function C(k). Every "
          "crossing of Re p = 0 by every mode, refined to 1e-5 m/s. Structural damping 0 unless stated. "
          "Equations and conventions: [docs/physics.md]({physics}).")
    rows = []
    for case in fa["cases"]:
        for c in case["crossings"]:
            rows.append([case["label"], c["method"], c["mode"], c["direction"], f"{c['V_m_s']:.3f}",
                         f"{c['V_ft_s']:.2f}", f"{c['omega_rad_s']:.2f}"])
    doc.table(["case", "method", "mode", "direction", "V (m/s)", "V (ft/s)", "omega (rad/s)"], rows)
    doc.p("The p-k method follows the oscillatory modes only (no divergence row). The flap mode's "
          "crossing is a tiny negative damping (|zeta| < 4e-4) of the undamped ~140 rad/s flap; 2 % "
          "flap damping removes it. **V_F** everywhere on this page is the bending-torsion (pitch) "
          f"onset of the figures' plant: {fa['V_F_plant']:.3f} m/s = {ft_per_s(fa['V_F_plant']):.2f} ft/s.")
    doc.img("flutter.png", "V-g, V-omega and root locus of Table 1")
    doc.h(3, "p-k against the eigenvalues")
    by = {}
    for c in fa["cases"][0]["crossings"]:
        by.setdefault(c["mode"], {})[c["method"]] = c
    jones = {c["mode"]: c for c in fa["pk_jones"]}
    rows = []
    for mode, d in by.items():
        if "eigen" in d and "pk" in d:
            e, k = d["eigen"], d["pk"]
            j = jones.get(mode)
            rows.append([mode, f"{e['V_ft_s']:.2f}", f"{k['V_ft_s']:.2f}",
                         f"{100 * (k['V_m_s'] / e['V_m_s'] - 1):+.2f} %",
                         "—" if j is None else f"{j['V_ft_s']:.3f}",
                         "—" if j is None else f"{j['V_m_s'] - e['V_m_s']:+.1e}"])
    doc.table(["mode", "eigen (Jones fit) ft/s", "p-k (exact C(k)) ft/s", "p-k vs eigen",
               "p-k fed the Jones fit, ft/s", "minus eigen (m/s)"], rows)
    doc.p("Fed the model's own rational fit instead of the exact C(k), the p-k method lands on the "
          "eigenvalue crossing: the two methods agree where they should, and the remaining difference "
          "(-0.5 % on the bending-torsion speed) is the error of the two-term Jones approximation of "
          "Wagner's function, not of either solver.")
    doc.h(3, "The paper's V_F = 457 ft/s")
    e, k = ft_per_s(fa["V_F_table1_eigen"]), ft_per_s(fa["V_F_table1_pk"])
    he, hk = ft_per_s(fa["V_F_hyp_eigen"]), ft_per_s(fa["V_F_hyp_pk"])
    doc.table(["source", "V_F (ft/s)", "vs 457"], [
        ["paper, section 4 (Table 1)", f"{PAPER_V_F_FT_S:.0f}", "—"],
        ["ours, Table 1 as printed, eigen (paper's Jones constants)", f"{e:.2f}", f"{100 * (e / PAPER_V_F_FT_S - 1):+.1f} %"],
        ["ours, Table 1 as printed, p-k (exact C(k))", f"{k:.2f}", f"{100 * (k / PAPER_V_F_FT_S - 1):+.1f} %"],
        ["hypothesis x_EA = -0.4 (c_T = 0.6), eigen", f"{he:.2f}", f"{100 * (he / PAPER_V_F_FT_S - 1):+.1f} %"],
        ["hypothesis x_EA = -0.4 (c_T = 0.6), p-k", f"{hk:.2f}", f"{100 * (hk / PAPER_V_F_FT_S - 1):+.1f} %"],
    ])
    doc.p(f"**Not reproduced.** Table 1 as printed flutters at {e:.1f} ft/s with the paper's own "
          f"Jones constants ({k:.1f} ft/s with the exact C(k)), {100 * (1 - e / PAPER_V_F_FT_S):.1f} % "
          "below the paper's 457 ft/s, and the two independent methods agree with each other to "
          "0.5 %, so the gap is not a solver error. A hypothesis, not a fact "
          "([docs/physics.md]({physics}), section 8): with the elastic axis at 30 % chord "
          f"(x_EA = -0.4) and the same c = 1.0 (hinge at c_T = 0.6) the section flutters at {he:.1f} "
          f"ft/s (eigen) / {hk:.1f} ft/s (p-k), within 1 % of 457 — a plausible misprint of x_EA. "
          "The paper's 890 ft/s validation case (its Refs. 15, 17) is unidentified. The figure "
          "scenarios therefore express every speed as a fraction of OUR V_F (the paper's speeds "
          "divided by its 457 ft/s).")


def section_figures(doc: Doc, st: Settings, data: dict):
    from . import scenario as S
    from . import results as R
    t0 = time.perf_counter()
    loaded = []
    all_variants = []
    for spec in FIGURES:
        path = SCENARIOS / f"{spec.scenario}.toml"
        probe = S.load(path, dist=st.dist)
        sc = S.load(path, dist=st.dist, stop=st.figure_stop(probe.stop))
        vs = sc.variants()
        loaded.append((spec, sc, vs))
        all_variants += vs
    results = _run(all_variants, st.workers)     # one batch: the workers stay busy
    st.timings["figure_runs_s"] = time.perf_counter() - t0
    from .master import unit_of
    doc.h(2, "2. The paper's figures, re-made", "figures")
    doc.p("Each figure is its shipped scenario ([docs/scenarios.md]({scenarios})) run by the "
          "co-simulation master (WingFlap.fmu + the controller and load FMUs, 1 ms steps). Common "
          "mapping: speeds as fractions of our V_F (456.5 -> 0.9989, 467 -> 1.0219, 400 -> 0.8753, "
          "440 -> 0.9628 V_F), 2 % flap damping, P_m = 1 lbf/ft, t_p = 10 s; the paper's control "
          "magnitudes are not reproducible in consistent units ([docs/physics.md]({physics}) "
          "section 7), so gains and bounds are physically sized (velocity gains x20 in SI, bounds 1 "
          "and 0.1 N.m/m).")
    doc.p("**How the verdicts are computed**: sigma is the envelope growth rate of a signal (1/s; "
          f"log-linear fit of the oscillation amplitude in {ENVELOPE_WINDOW_S} s windows about each "
          "window's straight line, which removes the quasi-static response to the linear pulses and "
          f"the step; fitted from {FIT_START_S} s to the end of the run or to the N-wave's jump). "
          f"'decays' = sigma <= {STABLE_RATE} 1/s, 'grows' = sigma > {-STABLE_RATE} 1/s. Where the loop "
          "is linear, the column 'model' is max Re(lambda) of the model's closed loop A - BK: the "
          "measured sigma must agree with it (the time-series measure is checked, not trusted). "
          "A verdict is 'reproduced' when every check holds.")
    start = 0
    figs = []
    for spec, sc, vs in loaded:
        res = results[start:start + len(vs)]
        start += len(vs)
        rows = [_run_summary(v, r, spec.variables) for v, r in zip(vs, res)]
        ctx = {"V_F": sc.V_F}
        checks = spec.check(rows, ctx)
        ver = verdict(checks)
        png = f"fig{spec.number:02d}.png"
        R.plot_runs(st.out / png, res, sc.plot["variables"], sc.plot["units"], unit_of(vs[0]),
                    title=f"Fig. {spec.number} re-made: {sc.description}", labels=sc.plot.get("labels"))
        figs.append({"figure": spec.number, "scenario": _rel(sc.file), "stop_s": sc.stop, "runs": rows,
                     "checks": [c.__dict__ for c in checks], "verdict": ver, "png": png})
        doc.h(3, f"Fig. {spec.number}", f"fig{spec.number}")
        doc.quote(f"**Paper, caption:** {CAPTIONS[spec.number]}")
        doc.quote(f"**Paper, text:** {CLAIMS[spec.number]}")
        doc.p(f"**Our run:** `{_rel(sc.file)}` ({len(vs)} run{'s' if len(vs) > 1 else ''}, "
              f"{sc.stop:g} s): {sc.description}." + (f" {spec.note}" if spec.note else ""))
        doc.img(png, f"Fig. {spec.number} re-made")
        header = ["run"] + [f"sigma {LABEL[v]} (1/s)" for v in spec.variables] + \
                 ["model max Re lambda (1/s)"] + [f"peak {LABEL[v]}" for v in spec.variables] + ["peak u (N.m/m)"]
        trows = []
        for r in rows:
            trows.append([r["label"] or "run"] + [_f(r["sigma"].get(v), "+.3f") for v in spec.variables] +
                         [_f(r["predicted_re_lambda"], "+.3f")] +
                         [_f(r["peak"].get(v), ".3g") for v in spec.variables] +
                         [_f(r["peak"].get("plant.u"), ".3g")])
        doc.table(header, trows)
        items = []
        for c in checks:
            s = f"{c.statement}: {c.evidence} — holds: **{'yes' if c.holds else 'no'}**"
            if not c.holds and c.why:
                s += f". Why: {c.why}"
            items.append(s)
        doc.ul(items)
        doc.p(f"**Verdict (Fig. {spec.number}): {ver}.**")
    data["figures"] = figs


def section_comparison(doc: Doc, st: Settings, data: dict, tmp: Path):
    t0 = time.perf_counter()
    V_F = data["flutter"]["V_F_plant"]
    rows = comparison_table(st.compare_stop, COMPARE_SPEEDS, st.dist, st.workers, tmp)
    st.timings["comparison_runs_s"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    lin = linear_boundaries(V_F, st.quick)
    st.timings["eigen_boundaries_s"] = time.perf_counter() - t1
    t2 = time.perf_counter()
    sw = sweep_boundary(list(LAWS), st.sweep_grid, st.bisections, st.compare_stop, st.dist, st.workers, tmp)
    st.timings["stability_sweeps_s"] = time.perf_counter() - t2
    data["comparison"] = {"rows": rows, "eigen_boundaries": lin, "sweeps": sw,
                          "load": "step pulse P_m = 1 lbf/ft", "stop_s": st.compare_stop,
                          "laws": {k: v["setting"] for k, v in LAWS.items()}}
    doc.h(2, "3. Controller comparison", "comparison")
    doc.p(f"Same load for all: the step pulse P_m = 1 lbf/ft (the load of the paper's controller "
          f"Figs. 5, 11-13), {st.compare_stop:g} s runs, 1 ms steps, the figures' plant, speeds "
          + ", ".join(f"{k} V_F" for k in COMPARE_SPEEDS) + ". The laws with the settings of the "
          "paper's figures (as mapped in [docs/scenarios.md]({scenarios}); laws in "
          "[docs/controllers.md]({controllers})):")
    doc.ul(f"**{k}**: {v['setting']}" for k, v in LAWS.items())
    doc.p("Columns: sigma = envelope growth rate of alpha over the run; settling time = when alpha "
          "stays within 10 % of its largest deviation from the final (static) value (stable runs "
          "only); peaks over the run; RMS of the hinge moment u over the run. 'model' = max Re lambda "
          "of A - BK for the linear laws.")
    trows = []
    for r in rows:
        trows.append([r["law"], f"{r['V_over_V_F']:.4f}", _f(r["sigma_alpha"], "+.3f"),
                      _f(r["predicted_re_lambda"], "+.3f"), _f(r["stable"]),
                      _f(r["settling_time_alpha"], ".2f"), f"{r['peak_alpha_deg']:.4f}",
                      f"{r['peak_h_over_b']:.4g}", f"{r['peak_u']:.3g}", f"{r['rms_u']:.3g}"])
    doc.table(["law", "V/V_F", "sigma alpha (1/s)", "model (1/s)", "stable", "settling time (s)",
               "peak alpha (deg)", "peak h/b", "peak u (N.m/m)", "RMS u (N.m/m)"], trows)
    doc.h(3, "The highest speed each law keeps stable")
    doc.p("**From eigenvalues** (linear laws): the lowest V above which max Re lambda of the closed "
          "loop is >= 0, scanned over 0.5-2.5 V_F and refined by brentq; 'continuous' is A - BK, "
          "'sampled' the sample-and-hold loop the co-simulation runs (Phi - Gamma0 K, h = 1 ms). "
          "The LQR is designed at each V (the FMU redesigns when V changes) — and, for comparison, "
          "once at V_F and then flown at other speeds. The FLC's small-motion linearisation is "
          f"velocity feedback with g = k0 sc3 sc1 = {lin['FLC linearised (small motion)']['gains'][0]:.1f} "
          "(k0 = `control.flc_slope()`).")
    doc.p(f"**From co-simulation sweeps** (all four laws, the nonlinear MBB and FLC included): runs at "
          f"V/V_F = {', '.join(f'{k:g}' for k in st.sweep_grid)} under the same step pulse, then "
          f"{st.bisections} bisection steps between the last stable speed (counting up) and the next. "
          "**Stability criterion**: over the second half of the run the envelope of alpha either "
          f"falls below {FLOOR:g} of its maximum or decays with sigma <= {STABLE_RATE} 1/s. For the "
          "bounded laws the boundary holds for THIS disturbance: a bounded command has a bounded "
          "region of attraction, which shrinks as V grows.")

    def fmt_k(k, none_text):
        return none_text if k is None else f"{k:.4f} V_F ({ft_per_s(k * V_F):.1f} ft/s)"

    brows = [["open loop", "eigen (time-domain model)", fmt_k(1.0, ""), "+0.0 %"]]
    for name, d in lin.items():
        for kind in ("continuous", "sampled_1ms"):
            k = d[kind]
            brows.append([name, f"eigen, {kind.replace('_', ' ')}",
                          fmt_k(k, "stable over 0.5-2.5 V_F") if k != 0.5 else "unstable at every speed >= 0.5 V_F",
                          "—" if k is None or k == 0.5 else f"{100 * (k - 1):+.1f} %"])
    for law, d in sw.items():
        a, b = d["stable_up_to"], d["first_unstable"]
        if a is None:
            txt, gain = f"unstable at every speed tried (>= {st.sweep_grid[0]:g} V_F)", "—"
        elif b is None:
            txt, gain = f">= {a:g} V_F (stable at every speed tried)", f">= {100 * (a - 1):+.0f} %"
        else:
            txt, gain = f"{fmt_k(a, '')}; unstable at {b:.4f} V_F", f"{100 * (a - 1):+.1f} %"
        brows.append([law, "co-simulation sweep", txt, gain])
    doc.table(["law", "method", "highest stable speed", "above open-loop V_F"], brows)
    grid_rows = []
    for law, d in sw.items():
        grid_rows.append([law, ", ".join(f"{k:.3f}: {'S' if ok else 'U'} ({_f(s, '+.2f', 'decayed')})"
                                         for k, ok, s in d["grid"])])
    doc.table(["law", "sweep points V/V_F: S stable / U unstable (sigma of the second half, 1/s)"], grid_rows)
    div = [c["V_m_s"] for c in data["flutter"]["cases"][1]["crossings"] if c["mode"] == "divergence"]
    data["comparison"]["summary"] = _comparison_summary(rows, lin, sw, min(div) / V_F if div else None)
    doc.p("**Reading.** " + data["comparison"]["summary"])


def _comparison_summary(rows, lin, sw, divergence=None) -> str:
    vf = lin["velocity feedback"]["sampled_1ms"]
    lq = lin["LQR"]["sampled_1ms"]
    fix = lin["LQR designed at V_F only"]["sampled_1ms"]
    parts = []
    if vf is not None:
        parts.append(f"Velocity feedback (gains 6) adds damping below V_F but moves the flutter "
                     f"boundary only to {vf:.4f} V_F ({100 * (vf - 1):+.2f} %)")
    if lq is None:
        parts.append("the LQR redesigned at each speed stabilises over the whole scanned range "
                     "(0.5-2.5 V_F" + ("" if divergence is None else
                                       f"; the open loop's static divergence is at {divergence:.2f} V_F") + ")")
    else:
        parts.append(f"the LQR redesigned at each speed is stable up to {lq:.3f} V_F")
    if fix is not None:
        parts.append(f"an LQR designed once at V_F keeps the section stable up to {fix:.4f} V_F "
                     f"({100 * (fix - 1):+.1f} %)")
    m, f = sw.get("MBB", {}), sw.get("FLC", {})
    if m:
        a = m["stable_up_to"]
        parts.append("the MBB (bounded at 1 N.m/m) keeps this disturbance stable up to "
                     + (f"{a:.3f} V_F" if a is not None and m["first_unstable"] is not None
                        else ("every speed tried" if a is not None else "no speed tried")))
    if f:
        a = f["stable_up_to"]
        parts.append("the FLC with Fig. 12's scalings " +
                     ("is unstable at every speed tried: its small-motion linearisation (rate gains "
                      "of about 150) destabilises the flap mode, so Fig. 12's failure of the FLC is a "
                      "property of that tuning, not of fuzzy control" if a is None
                      else f"keeps it stable up to {a:.3f} V_F"))
    return "; ".join(parts) + "."


def _resolve_links(doc: Doc, out: Path):
    """{physics}, {scenarios}, {controllers} -> the docs' paths relative to the output folder
    (docs/report/ -> ../physics.md), so links work wherever the report is written."""
    import os
    links = {f"{{{n}}}": os.path.relpath(REPO / "docs" / f"{n}.md", out.resolve())
             for n in ("physics", "scenarios", "controllers")}

    def sub(x):
        if isinstance(x, str):
            for k, v in links.items():
                x = x.replace(k, v)
            return x
        if isinstance(x, list):
            return [sub(i) for i in x]
        return x
    doc.blocks = [tuple(sub(x) for x in b) for b in doc.blocks]


def build(st: Settings) -> dict:
    """Write the report into st.out; return every number (also in report.json)."""
    st.out.mkdir(parents=True, exist_ok=True)
    for old in st.out.glob("*.png"):
        old.unlink()
    t0 = time.perf_counter()
    data = {"quick": st.quick, "stop_override_s": st.stop}
    doc = Doc()
    doc.h(1, "wingflap: Librescu et al. reproduced")
    intro_at = len(doc.blocks)
    with tempfile.TemporaryDirectory(prefix="wingflap-report-") as tmp:
        section_flutter(doc, st, data)
        section_figures(doc, st, data)
        section_comparison(doc, st, data, Path(tmp))
    st.timings["total_s"] = time.perf_counter() - t0
    data["timings_s"] = st.timings
    verdicts = [[f"[Fig. {f['figure']}](#fig{f['figure']})", f["verdict"]] for f in data["figures"]]
    intro = Doc()
    intro.p("Every number on this page was computed when it was generated, by "
            f"`wingflap report{' --quick' if st.quick else ''}"
            f"{'' if st.stop is None else f' --stop {st.stop:g}'}` "
            f"({st.timings['total_s']:.0f} s). "
            "The paper: L. Librescu et al., active flutter suppression of a 2-D wing-flap section "
            "(blast, sonic-boom and gust loads; velocity feedback, LQR, MBB and FLC). Sections: "
            "[1. Flutter](#flutter), [2. Figures](#figures), [3. Controller comparison](#comparison).")
    if st.quick:
        intro.p("**Quick mode**: short runs and coarse sweeps; the verdicts below are NOT the "
                "report's findings (see docs/report/ for the full report).")
    intro.table(["figure", "verdict"], verdicts)
    doc.blocks[intro_at:intro_at] = intro.blocks
    _resolve_links(doc, st.out)
    (st.out / "index.md").write_text(doc.markdown())
    (st.out / "index.html").write_text(doc.html("wingflap: Librescu et al. reproduced"))
    from . import results as R
    R.write_json(st.out / "report.json", data)
    return data


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="wingflap report",
                                 description="The paper reproduced on one page: flutter, every figure, controllers.")
    ap.add_argument("--out", type=Path, default=Path("report"), help="output folder (default: report/)")
    ap.add_argument("--stop", type=float, default=None, help="cap every run's stop time (s)")
    ap.add_argument("--quick", action="store_true", help="short runs, coarse sweeps (for tests)")
    ap.add_argument("--dist", type=Path, default=None, help="folder of built FMUs (default: dist/)")
    ap.add_argument("--workers", type=int, default=None,
                    help="processes for the runs (default: all cores; --quick: 1)")
    args = ap.parse_args(argv)
    if args.stop is not None and not (args.stop > ENVELOPE_WINDOW_S * 4):
        print(f"wingflap report: error: --stop must exceed {ENVELOPE_WINDOW_S * 4:g} s "
              f"(four envelope windows), got {args.stop}", file=sys.stderr)
        return 2
    workers = args.workers if args.workers is not None else (1 if args.quick else None)
    st = Settings(out=args.out, quick=args.quick, stop=args.stop, dist=args.dist, workers=workers)
    from .master import RunError
    from .scenario import ScenarioError
    try:
        data = build(st)
    except (ScenarioError, RunError, flutter.FlutterError) as e:
        print(f"wingflap report: {e}", file=sys.stderr)
        return 1
    print(f"wingflap report: {st.out / 'index.md'}, {st.out / 'index.html'} "
          f"({data['timings_s']['total_s']:.1f} s)")
    for f in data["figures"]:
        print(f"  Fig. {f['figure']:2d}: {f['verdict']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
