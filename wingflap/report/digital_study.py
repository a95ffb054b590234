"""The digital-loop study: the grids, the eigenvalue boundaries over them, the
co-simulated boundaries at a subset, their agreement, and what a designer reads
from them (every number from the arguments).  V/V_F throughout; rates 1/s.

Grids (``Grids``): sample rates 50 Hz-1 kHz (log-spaced, with the co-simulated
rates), delays 0, 1, 2 samples, servo natural frequencies f_n (log-spaced, zeta
0.7) at two implementations (1 kHz without delay; 200 Hz with one sample).
Speeds 0.5-2.5 V_F (the comparison's range): a boundary "< 0.5" means unstable
at 0.5 V_F already, "> 2.5" stable over the whole range.

Agreement (linear laws: velocity feedback, LQR): every co-simulated run's verdict
(the sweep criterion: stable when sigma <= STABLE_RATE or decayed) is compared with
the rate of the same loop's eigenvalues (digital_linear.rate, the servo coupled
at the master step as the co-simulation does it): a stable run must have
rate <= STABLE_RATE + AGREE_TOL, an unstable one rate >= STABLE_RATE - AGREE_TOL.
A point agrees when all its runs pass and the eigenvalue speed where the rate is
STABLE_RATE lies within the co-simulated bracket [a, b] widened by b - a (the
bisection's resolution).  MBB and FLC are compared with their linearisation
(``nonlinear_vs_linear``) but not flagged: the two need not agree.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wingflap.physics import model

from . import digital_linear as DL
from . import digital_runs as R
from . import digital_thresholds as TH
from .linear import PLANT_ZETA_BETA
from .signals import STABLE_RATE

LO, HI = 0.5, 2.5
AGREE_TOL = 0.02              # 1/s: twice the estimator's error on a clean damped sine (0.01)
LINEAR_LAWS = ("velocity feedback", "LQR")
KEEP = 0.9                    # "keeps its margin": at least 90 % of the continuous law's
SERVO_LINES = ((1000.0, 0), (200.0, 1))
TABLE_RATES = (1000.0, 500.0, 200.0, 100.0, 50.0)


@dataclass(frozen=True)
class Grids:
    rates: tuple
    servos: tuple
    cosim_rates: tuple
    cosim_delays: tuple
    cosim_servos: tuple          # ((rate, delay, f_n), ...)
    speeds: tuple                # the co-simulation's ascending grid (V/V_F)
    bisections: int
    scan: int                    # eigenvalue scan points over LO..HI


def grids(quick: bool) -> Grids:
    if quick:
        return Grids((50.0, 100.0, 200.0, 500.0, 1000.0), (5.0, 10.0, 25.0, 50.0, 100.0), (100.0, 1000.0), (0, 1),
                     ((1000.0, 0, 25.0),), (0.5, 0.9, 1.0, 1.05, 1.2, 1.5, 2.0, 2.5), 3, 21)
    co = (50.0, 100.0, 200.0, 500.0, 1000.0)
    rates = tuple(sorted(set(round(float(f), 1) for f in np.geomspace(50, 1000, 13)) | set(co)))
    servos = tuple(sorted(set(round(float(f), 2) for f in np.geomspace(4, 200, 13)) | {10.0, 25.0, 50.0}))
    return Grids(rates, servos, co, (0, 1, 2),
                 tuple((f, d, s) for f, d in SERVO_LINES for s in (10.0, 25.0, 50.0)),
                 (0.5, 0.8, 0.9, 0.95, 1.0, 1.02, 1.05, 1.1, 1.2, 1.35, 1.5, 1.75, 2.0, 2.5), 6, 41)


def cosim_points(g: Grids) -> list:
    return ([R.Setup(f, d) for f in g.cosim_rates for d in g.cosim_delays]
            + [R.Setup(f, d, s) for f, d, s in g.cosim_servos])


def _b(law, V_F, setup: R.Setup, n, **kw) -> dict:
    return DL.boundary_info(law, V_F, setup.T, setup.delay, setup.servo, PLANT_ZETA_BETA, LO, HI, n, **kw)


def fastest_pole(law: DL.LinearLaw, V_F: float) -> float:
    """max |lambda| (rad/s) of the continuous closed loop A - B K at V_F (8 states)."""
    p = dict(model.parameters(zeta_beta=PLANT_ZETA_BETA), V=V_F)
    A, B = DL.aero(p)
    return float(np.max(np.abs(np.linalg.eigvals(A - B @ law.gain(p, V_F)[None, :DL.N_AERO]))))


def eigen(spec: dict, V_F: float, g: Grids) -> dict:
    """Eigenvalue boundaries of every law over the grids (module docstring)."""
    out = {}
    with DL.one_blas_thread():
        for name, law in spec.items():
            lin = law["linear"]
            d = {"continuous": DL.continuous_boundary(lin, V_F, PLANT_ZETA_BETA, LO, HI, g.scan),
                 "fastest_pole_rad_s": fastest_pole(lin, V_F),
                 "rates": {str(k): [dict(rate_hz=f, **_b(lin, V_F, R.Setup(f, k), g.scan)) for f in g.rates]
                           for k in (0, 1, 2)},
                 "servo": {}}
            for f, k in SERVO_LINES:
                key = f"{f:g} Hz, delay {k}"
                d["servo"][key] = {"none": _b(lin, V_F, R.Setup(f, k), g.scan)["V"],
                                   "by_f_n": [dict(f_n_hz=s, **_b(lin, V_F, R.Setup(f, k, s), g.scan))
                                              for s in g.servos]}
            pts = {}
            for s in cosim_points(g):
                e = {"rho_1": _b(lin, V_F, s, g.scan)["V"],
                     "at_criterion": _b(lin, V_F, s, g.scan, target=STABLE_RATE,
                                        coupled_at=R.MASTER_STEP if s.servo else None)["V"]}
                if s.servo is not None:
                    e["rho_1_coupled"] = _b(lin, V_F, s, g.scan, coupled_at=R.MASTER_STEP)["V"]
                pts[s.label()] = e
            d["points"] = pts
            d["thresholds"] = thresholds(lin, V_F, d, g)
            out[name] = d
        # the LQR designed once at V_F (the design-speed choice, argued with these)
        fixed = DL.LinearLaw("lqr", spec["LQR"]["linear"].values, 1.0)
        out["LQR designed once at V_F"] = {
            "continuous": DL.continuous_boundary(fixed, V_F, PLANT_ZETA_BETA, LO, HI, g.scan),
            "points": {s.label(): {"rho_1": _b(fixed, V_F, s, g.scan)["V"]}
                       for s in (R.Setup(f, k) for f in TABLE_RATES for k in (0, 1, 2))}}
    return out


def thresholds(lin, V_F: float, d: dict, g: Grids) -> dict:
    """The bisected rate and f_n thresholds of one law (digital_thresholds): per
    delay over 50 Hz-1 kHz, and per servo line over the servo grid's range."""
    quick = g.scan < 41
    return {"rates": {str(k): TH.rate_thresholds(lin, V_F, d["continuous"], k, KEEP, g.scan, quick, (LO, HI),
                                                 min(g.rates), max(g.rates)) for k in (0, 1, 2)},
            "servo": {key: TH.servo_thresholds(lin, V_F, f, k, d["servo"][key]["none"], KEEP, g.scan, quick, (LO, HI),
                                               min(g.servos), max(g.servos))
                      for key, (f, k) in zip(d["servo"], SERVO_LINES)}}


def agreement(spec: dict, V_F: float, points: list, found: list, eig: dict) -> list:
    """Per co-simulated point of a linear law: every run's verdict against the
    eigenvalue rate of its loop, and the speed check (module docstring)."""
    p0 = model.parameters(zeta_beta=PLANT_ZETA_BETA)
    out = []
    with DL.one_blas_thread():
        for (name, s), f in zip(points, found):
            if name not in LINEAR_LAWS:
                out.append(None)
                continue
            lin = spec[name]["linear"]
            bad, diffs = [], []
            for r in f["runs"]:
                p = dict(p0, V=r["V_over_V_F"] * V_F)
                e = DL.rate(p, lin.gain(p, V_F), s.T, s.delay, s.servo, R.MASTER_STEP if s.servo else None)
                r["eigen_rate"] = e
                ok = e <= STABLE_RATE + AGREE_TOL if r["stable"] else e >= STABLE_RATE - AGREE_TOL
                if not ok:
                    bad.append(r["V_over_V_F"])
                for sg in (r["sigma_alpha"], r["sigma_beta"]):
                    if sg is not None and abs(e - STABLE_RATE) < NEAR:
                        diffs.append(abs(sg - e))
            miss = speed_miss(eig[name]["points"][s.label()]["at_criterion"], f)
            out.append({"runs_agree": not bad, "disagreeing_speeds": bad, "speed_miss": miss,
                        "agrees": not bad and (miss is None or miss["within"]),
                        "max_sigma_minus_eigen_near_boundary": max(diffs) if diffs else None})
    return out


NEAR = 0.1                    # 1/s: "near the boundary" = eigenvalue rate within this of the criterion


def speed_miss(Vc, f: dict):
    """The eigenvalue speed Vc (rate = STABLE_RATE) against a co-simulated bracket
    [a, b]: {"miss": distance outside (0 inside), "width": b - a, "within": miss <=
    width (the bisection's resolution)}; None where either is not a finite speed."""
    a, b = f["stable_up_to"], f["first_unstable"]
    if Vc is None or a is None or b is None or Vc <= LO:
        return None
    miss = a - Vc if Vc < a else (Vc - b if Vc > b else 0.0)
    return {"miss": miss, "width": b - a, "within": miss <= b - a}


def nonlinear_vs_linear(name: str, e: dict, cos: dict) -> dict:
    """A bounded law's co-simulated brackets against its linearisation's boundary
    (rho = 1) at the co-simulated points: counts and extreme differences (V/V_F)."""
    c = {"both_below_range": 0, "within": 0, "cosim_lower": [], "cosim_higher": [], "other": 0, "highest_cosim": None}
    for label, f in cos.items():
        V = e["points"][label]["rho_1"]
        a, b = f["stable_up_to"], f["first_unstable"]
        if a is not None and (c["highest_cosim"] is None or a > c["highest_cosim"]):
            c["highest_cosim"] = a
        if a is None and V is not None and V <= LO:
            c["both_below_range"] += 1
        elif a is not None and b is not None and (V is None or V > LO):
            Vy = _y(V)
            w = b - a
            if a - w <= Vy <= b + w:
                c["within"] += 1
            elif Vy > b:
                c["cosim_lower"].append(Vy - b)
                c["beyond_range"] = c.get("beyond_range", False) or V is None
            else:
                c["cosim_higher"].append(a - Vy)
        else:
            c["other"] += 1
    return c


# ------------------------------------------------------------------ reading

def fmt_b(V, digits=4) -> str:
    """A boundary as text: '< 0.5', '> 2.5' or the number."""
    if V is None:
        return f"> {HI:g}"
    if V <= LO:
        return f"< {LO:g}"
    return f"{V:.{digits}f}"


def fmt_cosim(f: dict, digits=4) -> str:
    a, b = f["stable_up_to"], f["first_unstable"]
    if a is None:
        return f"< {b:g}"
    if b is None:
        return f">= {a:g}"
    return f"{a:.{digits}f}-{b:.{digits}f}"


def _y(V):
    return HI if V is None else max(LO, V)


def _margin(V) -> float:
    """V - 1 with the range's ends for '> 2.5' / '< 0.5'."""
    return _y(V) - 1.0


def _samples(k) -> str:
    return f"{k} sample" + ("" if int(k) == 1 else "s")


def _by_value(pairs) -> str:
    """[(text, k)] -> 'A with 0 samples, B with 1 sample' or 'A with 0, 1 or 2 samples' if all A are equal."""
    texts = [t for t, _ in pairs]
    if len(set(texts)) == 1 and len(pairs) > 1:
        ks = [str(k) for _, k in pairs]
        return f"{texts[0]} with {', '.join(ks[:-1])} or {ks[-1]} samples of delay"
    return ", ".join(f"{t} with {_samples(k)} of delay" for t, k in pairs)


def _saturation(cos: dict, bound: float) -> str:
    """Whether the bound is what the co-simulated runs hit (runs' peak |u| / bound)."""
    every = [r["peak_u"] / bound for f in cos.values() for r in f["runs"]]
    last = [r["peak_u"] / bound for f in cos.values() for r in f["runs"]
            if f["stable_up_to"] is not None and f["first_unstable"] is not None
            and r["V_over_V_F"] == f["stable_up_to"]]
    if every and min(every) >= 1 - 1e-9:
        return "its command reaches its bound in every run"
    if last:
        return (f"in the last stable run of each point its command peaks at {min(last):.2f}-{max(last):.2f} of its "
                "bound, so what differs from its linearisation is the rule base's shape at this amplitude, "
                "not the bound")
    return f"its command peaks at {min(every):.2f}-{max(every):.2f} of its bound"


def _fn(iv: list, rng) -> str:
    """A set of servo f_n as words: 'with f_n from 47.5 Hz', 'at no f_n in 4-200 Hz'."""
    t = TH.fmt_set(iv, *rng, what="f_n")
    return t if t.startswith(("at no", "at every")) else "with f_n " + t


def reading(name: str, e: dict, cos: dict, law: dict, realistic_hz: float) -> str:
    """The designer's sentence for one law: only what its numbers show.  Rate and
    f_n thresholds are the bisected ones (e["thresholds"]), the boundaries' span
    the grid's.

    e: its eigen() entry; cos: {setup label: co-simulated bracket dict}; law: its
    digital_runs.laws() entry."""
    bounded = law["bounded"]
    cont = e["continuous"]
    ref = _margin(cont)
    rates = e["rates"]
    th = e["thresholds"]
    parts = []
    what = "stable to the range's end, 2.5 V_F" if cont is None else f"boundary {fmt_b(cont)} V_F"
    lin = "eigenvalues of its small-motion linearisation throughout; " if bounded else ""
    if ref > 0:
        need = []
        for k in sorted(th["rates"]):
            t = th["rates"][k]
            need.append((TH.fmt_set(t["keeps"], *t["range_hz"]), k))
        parts.append(f"it keeps at least {100 * KEEP:.0f} % of the continuous law's margin above V_F ({lin}{what}; "
                     f"fastest closed-loop pole at V_F |lambda| = {e['fastest_pole_rad_s']:.0f} rad/s, "
                     f"{e['fastest_pole_rad_s'] / (2 * math.pi):.1f} Hz) " + _by_value(need))
    else:
        parts.append(f"the continuous law's boundary is {fmt_b(cont)} V_F ({lin.rstrip('; ') or 'eigenvalues'}): "
                     "no margin above V_F")
    dead = [(TH.fmt_set(t["dead"], *t["range_hz"])
             + (" (stable at 0.5 V_F in between)" if len(t["dead"]) > 1 else ""), k)
            for k, t in sorted(th["rates"].items()) if t["dead"]]
    if dead:
        parts.append("it is unstable already at 0.5 V_F, below the open loop's flutter speed, "
                     + _by_value(dead))
    allb = [(x["V"], x["rate_hz"], k) for k in sorted(rates) for x in rates[k]]
    lo_b = min(allb, key=lambda t: _y(t[0]))
    hi_b = max(allb, key=lambda t: _y(t[0]))
    if LO < _y(lo_b[0]) and _y(hi_b[0]) < HI:
        span = (f"over the {len(rates['0'])} grid rates 50 Hz-1 kHz and 0-2 samples its boundary lies between "
                f"{fmt_b(lo_b[0])} V_F ({lo_b[1]:g} Hz, {_samples(lo_b[2])}) and {fmt_b(hi_b[0])} V_F "
                f"({hi_b[1]:g} Hz, {_samples(hi_b[2])})")
        if cont is not None and lo_b[0] >= cont:
            span += ", never below the continuous law's"
        parts.append(span)
    key, sv = next(iter(e["servo"].items()))
    st = th["servo"][key]
    base = _margin(sv["none"])
    if base > 0:
        txt = (f"at {key} a servo (zeta {R.SERVO_ZETA:g}) keeps {100 * KEEP:.0f} % of the margin without one "
               f"({fmt_b(sv['none'])} V_F) " + _fn(st["keeps"], st["range_hz"]))
        if st["dead"]:
            txt += "; it is unstable already at 0.5 V_F " + _fn(st["dead"], st["range_hz"])
        parts.append(txt)
    real = [f"{fmt_b(x['V'])} V_F at {k}" for k, s in e["servo"].items() for x in s["by_f_n"]
            if x["f_n_hz"] == realistic_hz]
    if real:
        parts.append(f"with the realistic {realistic_hz:g} Hz servo (actuator.REALISTIC) its boundary is "
                     + " and ".join(real))
    if bounded and cos:
        c = nonlinear_vs_linear(name, e, cos)
        n = len(cos)
        t = (f"co-simulated from the step's deviation at {n} points: " +
             ", ".join(x for x in (
                 f"both unstable at 0.5 V_F at {c['both_below_range']}" if c["both_below_range"] else "",
                 "the co-simulation finds the small-motion boundary (within the bisection's resolution) at "
                 f"{c['within']}"
                 if c["within"] else "",
                 f"it is lower at {len(c['cosim_lower'])} (by up to {max(c['cosim_lower']):.3g} V_F"
                 + (", more where the small-motion loop is stable beyond 2.5 V_F)" if c.get("beyond_range") else ")")
                 if c["cosim_lower"] else "",
                 f"higher at {len(c['cosim_higher'])} (by up to {max(c['cosim_higher']):.3g} V_F)"
                 if c["cosim_higher"] else "") if x))
        if c["highest_cosim"] is not None:
            t += f"; the highest co-simulated stable speed is {c['highest_cosim']:.4f} V_F"
        parts.append(t + "; " + _saturation(cos, law["bound"]))
    lead = ""
    if ref > 0 and all(t["keeps"] and len(t["keeps"]) == 1 and t["keeps"][0][0] <= t["range_hz"][0]
                       and t["keeps"][0][1] >= t["range_hz"][1] for t in th["rates"].values()):
        lead = "sampling and delay cost it less than 10 % of its margin anywhere on the grid: "
    elif dead:
        lead = "it needs a fast digital loop: "
    text = lead + "; ".join(parts) + "."
    return text[:1].upper() + text[1:]
