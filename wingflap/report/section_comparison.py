"""Section: the controller comparison (wingflap.report.comparison) on one page."""
from __future__ import annotations

from wingflap.declarations import ft_per_s
from . import comparison as K
from . import doc, studies
from .checks import fmt
from .signals import FLOOR, STABLE_RATE


def _f(x, spec=".3f", none="—"):
    if x is None:
        return none
    if isinstance(x, bool):
        return "yes" if x else "no"
    return format(x, spec)


def build(ctx) -> doc.Section:
    V_F = ctx.found["V_F"]
    spec = K.laws()
    with ctx.timed("comparison_runs_s"):
        rows = K.table(ctx.compare_stop, ctx.dist, ctx.workers, spec)
    with ctx.timed("eigen_boundaries_s"):
        lin = K.eigen_boundaries(V_F, ctx.quick, spec)
        from wingflap.physics import model
        from .linear import PLANT_ZETA_BETA
        rate_limit = studies.highest_speed_two_gains(model.parameters(zeta_beta=PLANT_ZETA_BETA), V_F,
                                                     studies.RATE_PAIR, steps=5 if ctx.quick else 10)
    with ctx.timed("stability_sweeps_s"):
        sw = K.sweep_boundary(spec, ctx.sweep_grid, ctx.bisections, ctx.compare_stop, ctx.dist, ctx.workers)
    flutter = ctx.found.get("flutter", {})
    div = [c["V_m_s"] for c in (flutter.get("cases") or [{}, {"crossings": []}])[1]["crossings"]
           if c["mode"] == "divergence"]
    text = K.summary(lin, sw, rate_limit, min(div) / V_F if div else None)
    s = doc.Section("comparison", "Controller comparison",
                    data={"rows": rows, "eigen_boundaries": lin, "sweeps": sw, "rate_pair_highest_speed": rate_limit,
                          "stop_s": ctx.compare_stop, "laws": {k: v["setting"] for k, v in spec.items()},
                          "summary": text})
    s.add(doc.p(
        "Same disturbance for all: the step pulse P_m = 1 lbf/ft about its static equilibrium (the free response "
        "from h_0 = -P_m/K_h, as in Figs. 12 and 13: the laws act on the deviation from the static deflection), "
        f"{ctx.compare_stop:g} s runs, 1 ms steps, the figures' plant, speeds " +
        ", ".join(f"{k} V_F" for k in K.SPEEDS) + ". The laws with the settings of the paper's figures (laws in "
        "[docs/controllers.md]({controllers})):"),
        doc.ul(f"**{k}**: {v['setting']}" for k, v in spec.items()),
        doc.p("Columns: sigma = envelope growth rate of alpha over the run; 'model' = max Re lambda of A - BK for "
              "the linear laws (⚠ where they disagree beyond the page's tolerance); settling time = when alpha "
              "stays within 10 % of its largest deviation from its final value (stable runs only); peaks over the "
              "run; RMS of the hinge moment u over the run; saturated = share of the run at the bound."))
    trows = []
    for r in rows:
        rc = r.get("rate_check")
        flag = " ⚠" if rc and rc["agrees"] is False else ""
        trows.append([r["law"], f"{r['V_over_V_F']:.4f}", _f(r["sigma_alpha"], "+.3f") + flag,
                      _f(r["predicted_re_lambda"], "+.3f"), _f(r["stable"]), _f(r["settling_time_alpha"], ".2f"),
                      f"{r['peak_alpha'] * 57.29577951308232:.4f}", f"{r['peak_h_over_b']:.4g}", f"{r['peak_u']:.3g}",
                      f"{r['rms_u']:.3g}", "—" if r["saturated_fraction"] is None else f"{100 * r['saturated_fraction']:.0f} %"])
    s.add(doc.table(["law", "V/V_F", "sigma alpha (1/s)", "model (1/s)", "stable", "settling time (s)",
                     "peak alpha (deg)", "peak h/b (1)", "peak u (N.m/m)", "RMS u (N.m/m)", "saturated"], trows,
                    "Table C1. The four laws on one disturbance."))
    s.add(doc.h("The highest speed each law keeps stable"))
    flc = lin.get("FLC, its PD part (small motion, same-sign term left out)")
    s.add(doc.p(
        "**From eigenvalues** (linear laws): the lowest V above which max Re lambda of the closed loop is >= 0, "
        "scanned over 0.5-2.5 V_F and refined by brentq; 'continuous' is A - BK, 'sampled' the sample-and-hold "
        "loop the co-simulation runs (Phi - Gamma0 K, h = 1 ms). The LQR is designed at each V (the FMU "
        "redesigns when V changes) and, for comparison, once at V_F and then flown at other speeds." +
        ("" if flc is None else
         f" The FLC's PD part is u = -(k0 sc3 sc1 y + k0 sc3 sc2 y_dot) with gains {flc['gains'][0]:.4g}, "
         f"{flc['gains'][1]:.4g} (k0 = `control.flc_slope()`); the rule base adds a same-sign term, so this row "
         "is an approximation.")))
    s.add(doc.p(
        f"**From co-simulation sweeps** (all four laws, the non-linear MBB and FLC included): runs at V/V_F = "
        f"{', '.join(f'{k:g}' for k in ctx.sweep_grid)} from the same deviation, then {ctx.bisections} bisection "
        "steps between the last stable speed (counting up) and the next. **Stability criterion**: over the second "
        f"half of the run the envelope of alpha either falls below {FLOOR:g} of its maximum or decays with sigma "
        f"<= {STABLE_RATE} 1/s, in alpha and in beta (a flap limit cycle under a quiet alpha is not stable); "
        "so a sweep's boundary lies a little below the eigenvalue boundary, where sigma = 0. For the bounded "
        "laws the boundary holds for THIS deviation: a bounded command has a bounded region of attraction, "
        "which shrinks as V grows."))

    def fk(k, none):
        return none if k is None else f"{k:.4f} V_F ({ft_per_s(k * V_F):.1f} ft/s)"

    brows = [["open loop", "eigen (time-domain model)", fk(1.0, ""), "+0.0 %"],
             ["rate feedback, best gains", "eigen, continuous (best of a gain search)", fk(rate_limit, ""),
              f"{100 * (rate_limit - 1):+.2f} %"]]
    for name, d in lin.items():
        for kind in ("continuous", "sampled_1ms"):
            k = d[kind]
            brows.append([name, f"eigen, {kind.replace('_', ' ')}",
                          fk(k, "stable over 0.5-2.5 V_F") if k != 0.5 else "unstable at every speed >= 0.5 V_F",
                          "—" if k is None or k == 0.5 else f"{100 * (k - 1):+.2f} %"])
    for law, d in sw.items():
        a, b = d["stable_up_to"], d["first_unstable"]
        if a is None:
            txt, gain = f"unstable at every speed tried (>= {ctx.sweep_grid[0]:g} V_F)", "—"
        elif b is None:
            txt, gain = f">= {a:g} V_F (stable at every speed tried)", f">= {100 * (a - 1):+.0f} %"
        else:
            txt, gain = f"{fk(a, '')}; unstable at {b:.4f} V_F", f"{100 * (a - 1):+.2f} %"
        brows.append([law, "co-simulation sweep", txt, gain])
    s.add(doc.table(["law", "method", "highest stable speed", "above open-loop V_F"], brows,
                    "Table C2. Closed-loop flutter boundaries."))
    s.add(doc.table(["law", "sweep points V/V_F: S stable / U unstable (sigma of the second half, 1/s)"],
                    [[law, ", ".join(f"{k:.3f}: {'S' if ok else 'U'} ({fmt(sg, '+.2f') if sg is not None else 'decayed'})"
                                     for k, ok, sg in d["grid"])] for law, d in sw.items()]))
    s.add(doc.p("**Reading.** " + text[:1].upper() + text[1:]))
    return s
