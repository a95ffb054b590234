"""Per-figure additions to the figures section: the texts that explain a load
model's result (from the model's static response and eigenvalues), Fig. 12's and
Fig. 13's studies as tables, and what each verdict rests on. Every number in a
text comes from the arguments."""
from __future__ import annotations

import math

from wingflap.physics import model
from wingflap import units as U
from . import doc, linear, studies
from .checks import fmt
from .linear import PLANT_ZETA_BETA


def static_text(speeds, distribution: int, P_m: float) -> tuple:
    """(why-text, data) of the static response to a constant pulse load P_m (N/m)
    at the speeds (V/V_F), and the slowest mode's rate there."""
    from wingflap.physics import flutter
    p0 = model.parameters(zeta_beta=PLANT_ZETA_BETA, f_b_distribution=distribution)
    V_F = flutter.flutter_speed(p0)
    st = [linear.static_response(dict(p0, V=k * V_F), P_m) for k in speeds]
    rates = [linear.closed_loop_rate(dict(p0, V=k * V_F), [0.0] * model.N_STATES) for k in speeds]
    data = {"speeds": list(speeds), "static": st, "max_re_lambda": rates}
    hb = ", ".join(f"{s['h_over_b']:.4g}" for s in st)
    al = ", ".join(f"{s['alpha'] * 180 / math.pi:.3g}" for s in st)
    rl = ", ".join(f"{r:+.3f}" for r in rates)
    if distribution == 0:
        text = (f"the static response to P_m is h/b = {st[0]['h_over_b']:.4g} at every speed with alpha = beta = 0 "
                f"(P_m/K_h: -A^-1 B f_b gives h/b = {hb}); the peaks differ only by the dynamic overshoot, "
                f"which grows as the slowest mode's damping falls (max Re lambda {rl} 1/s)")
    else:
        text = (f"the static response to P_m changes with speed: h/b = {hb}, alpha = {al} deg "
                f"(-A^-1 B f_b at the speeds shown; max Re lambda {rl} 1/s)")
    return text, data


def load_model_context(spec, lm, runs_of: dict) -> dict:
    """ctx["load_model"] for a figure's checks: label and the why-text."""
    ks = sorted(r.V_over_V_F for r in runs_of.values())
    out = {"key": lm.key, "label": lm.label, "why": ""}
    if spec.number in (6, 7):
        P_m = U.to_si("1 lbf/ft", "N/m")
        out["why"], out["static"] = static_text(ks, 1 if lm.key == "uniform" else 0, P_m)
    elif spec.number == 4 and lm.key == "fixed w_0":
        out["why"] = (f"the gust's lift 2 pi rho V b w_0 grows in proportion to V (x{max(ks) / min(ks):.2f} "
                      f"from {min(ks):g} to {max(ks):g} V_F) on top of the aeroelastic response")
    return out


# ------------------------------------------------------------------ Fig. 12

def _sig(m, var) -> str:
    x = m.sigma.get(var)
    if x is None:
        return "decayed" if m.decayed.get(var) else "n/a"
    return fmt(x) + (" (decayed)" if m.decayed.get(var) else "")


def fig12_blocks(lin: dict, variants: list, measured: list) -> tuple:
    """(blocks, rests-on text) of Fig. 12's study."""
    pairs, pd, k = lin["pairs"], lin["pd_paper_ratio"], lin["speed"]
    rows = [[name, f"{r['rate']:+.3f}", f"{r['omega_rad_s']:.1f}", ", ".join(f"{g:.4g}" for g in r["gains"]),
             "yes" if r["rate"] < 0 else "no"] for name, r in pairs.items()]
    for y, r in pd.items():
        rows.append([f"PD on {y}: kd ({studies.PAPER_RATIO:g} {y} + {y}_dot), the paper's ratio",
                     f"{r['best_rate']:+.3f}", f"{r['omega_rad_s']:.1f}", f"kd = {r['best_kd']:.4g}",
                     "yes" if r["best_rate"] < 0 else "no"])
    t1 = doc.table(["feedback signals", "best max Re lambda (1/s)", "its mode (rad/s)", "at gains (SI)",
                    "stabilises"], rows,
                   f"Table 12a. What two linear feedback gains can do at {k:.4f} V_F (the model's eigenvalues; the "
                   "best over gains of either sign on a log grid 1e-2..1e4, refined by Nelder-Mead; the mode is "
                   "|Im| of the rightmost eigenvalue: ~33 rad/s flutter, ~140 rad/s flap). The fuzzy law is not "
                   "this PD law (its rule base adds a same-sign term): Table 12b runs it.")
    rows2 = []
    for (group, label, sc, _), m in zip(variants, measured):
        sat = m.saturation
        rows2.append([group, label, f"{sc[0]:.4g}, {sc[1]:.4g}, {sc[2]:.4g}", _sig(m, "plant.alpha"), _sig(m, "plant.beta"),
                      "—" if sat is None else f"{100 * sat['fraction']:.0f} %", "yes" if m.stable else "no"])
    t2 = doc.table(["the FLC's inputs", "gain", "sc1, sc2, sc3", "sigma alpha (1/s)", "sigma beta (1/s)",
                    "saturated", "stable"], rows2,
                   "Table 12b. The figure's FLC run with other inputs and gains (co-simulated: same deviation, "
                   "speed and bound; stable = the sweep criterion on alpha and beta).")
    by = {}
    for (group, label, _, _), m in zip(variants, measured):
        by.setdefault(group, []).append((label, m.stable))
    groups = list(by)
    paper_g, best_g = groups[0], groups[1]
    ok_best = [lab for lab, st in by[best_g] if st]
    rate = pairs[" + ".join(studies.RATE_PAIR)]
    texts = [doc.p(
        f"**The FLC's inputs.** With rates only (h_dot, alpha_dot, the FLC model) no linear gains "
        f"stabilise the section at {k:.4f} V_F (best max Re lambda {rate['rate']:+.3f} 1/s) and none found "
        f"stabilise above {lin['rate_pair_highest_speed']:.4f} V_F: an FLC on rates fails there whatever its "
        "rule base, and Fig. 12 would test nothing but its inputs. A displacement and its rate can stabilise "
        f"(pitch {pairs['alpha + alpha_dot']['rate']:+.3f}, plunge {pairs['h + h_dot']['rate']:+.3f} 1/s at "
        f"the best gains). With the paper's ratio sc1/sc2 = {studies.PAPER_RATIO:g} 1/s the fuzzy PD on pitch "
        f"stabilises at {sum(st for _, st in by[paper_g])} of the {len(by[paper_g])} gains tried; with the best "
        f"two-gain ratio ({lin['pitch_best_ratio']:.0f} 1/s) at {len(ok_best)} of its {len(by[best_g])}" +
        (f" ({', '.join(ok_best)})" if ok_best else "") + ". The verdict rests on the ratio.")]
    rests = (f"the FLC's ratio sc1/sc2 = {studies.PAPER_RATIO:g} 1/s (none of {len(by[paper_g])} gains stabilises; "
             f"at {lin['pitch_best_ratio']:.0f} 1/s {len(ok_best)} of {len(by[best_g])} do) and on its inputs "
             "(rates alone cannot stabilise above "
             f"{lin['rate_pair_highest_speed']:.4f} V_F)")
    return [t1, t2] + texts, rests


# ------------------------------------------------------------------ Fig. 13

def fig13_blocks(th: dict, bound_b: float, bisections: int) -> tuple:
    """(blocks, why-text for check (b), rests-on text) of Fig. 13's threshold study."""
    rows = [[law, f"{d['unstable_at']:.4g}", f"{d['stable_at']:.4g}"] for law, d in th.items()]
    t = doc.table(["law", "unstable at u_max (N.m/m)", "stable at u_max (N.m/m)"], rows,
                  f"Table 13a. The lowest bound that stabilises the figure's deviation: bisection ({bisections} "
                  "steps, geometric) between 0.1 and 1 N.m/m on co-simulated runs, the sweep criterion on alpha and beta.")
    lq, mb = th["LQR"], th["MBB"]
    why = ""
    if all(not math.isnan(d["stable_at"]) for d in th.values()):
        why = (f"the lowest stabilising bound is {lq['stable_at']:.4g} N.m/m for the clipped LQR and "
               f"{mb['stable_at']:.4g} N.m/m for the MBB (Table 13a); at {bound_b:g} N.m/m both are below it")
        lo, hi = mb["stable_at"], lq["unstable_at"]
        rests = (f"the bound: the MBB stabilises and the clipped LQR does not only for u_max between "
                 f"{lo:.4g} and {hi:.4g} N.m/m" if lo < hi else
                 "the bound: no bound found at which the MBB stabilises and the clipped LQR does not")
    else:
        rests = "the bound (the threshold search did not bracket both laws)"
    return [t], why, rests
