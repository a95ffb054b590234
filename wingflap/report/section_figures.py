"""Section: each paper figure (Figs. 2-13) re-made from its shipped scenario, the
paper's caption and text quoted whole beside the figure, the claim checked on the
runs (wingflap.report.checks), every growth rate checked against the model's
eigenvalues where the loop is linear, and the verdict.
"""
from __future__ import annotations

import re

from wingflap import units as U
from wingflap.results.plots import plot_runs
from . import checks as C
from . import doc, extras, linear, paper, runs, studies
from .figures import FIGURES
from .signals import ENVELOPE_WINDOW_S, FIT_START_S, STABLE_RATE


class ReportError(RuntimeError):
    """The figures' data and the scenarios disagree (the message says how)."""


def _check_equivalent_step(spec, sc):
    """Figs. 12, 13 start from the step load's deviation: h_0 must be -P_m/K_h."""
    P_m = U.to_si(spec.equivalent_step, "N/m")
    plant = linear.plant_of(sc.variants()[0])
    h0, K_h = linear.param(plant, "h_0"), linear.param(plant, "K_h")
    if abs(h0 + P_m / K_h) > 1e-12 * abs(P_m / K_h):
        raise ReportError(f"{sc.file}: h_0 = {h0!r} m is not -P_m/K_h = {-P_m / K_h!r} m for P_m = "
                          f"{spec.equivalent_step}: the run would not be that step load's transient")
    return {"P_m_N_per_m": P_m, "h_0_m": h0, "K_h": K_h}


def _load(ctx, spec, change=None):
    probe = runs.load(spec.scenario, ctx.dist, change=change)
    stop = ctx.figure_stop(probe.stop)
    return probe if stop is None else runs.load(spec.scenario, ctx.dist, stop=stop, change=change)


def _display(var, si_unit, plot_units):
    f, label = U.display(si_unit, plot_units.get(var))
    return f, label


def _table(spec, sc, named: dict, res0, which: str = "") -> dict:
    units = sc.plot.get("units", {})
    header = ["run"] + [f"sigma {C.LABEL[v]} (1/s)" for v in spec.variables] + ["model max Re lambda (1/s)"]
    shown = []
    for v in spec.variables:
        f, lab = _display(v, res0.units.get(v), units)
        shown.append((v, f))
        header.append(f"peak {C.LABEL[v]} ({lab})")
    header.append("peak u (N.m/m)")
    bounded = any(r.saturation is not None for r in named.values())
    if bounded:
        header.append("saturated (share of the run)")
    rows = []
    for name, r in named.items():
        cells = [r.label or name]
        for v in spec.variables:
            txt = C.fmt(r.sigma.get(v))
            if r.decayed.get(v) and r.sigma.get(v) is None:
                txt = "decayed"
            if r.flagged(v):
                rc = r.rate_check[v]
                txt += f" ⚠ (band rate {C.fmt(rc['measured'])})" if rc["from_s"] > FIT_START_S else " ⚠"
            cells.append(txt)
        pred = C.fmt(r.predicted)
        if r.predicted is not None and r.bound:
            pred += " (in its band)" if r.rate_check else " (in its band, not reached)"
        cells.append(pred)
        cells += [format(f * r.peak[v], ".4g") if v in r.peak else "—" for v, f in shown]
        cells.append(format(r.peak["plant.u"], ".3g") if "plant.u" in r.peak else "—")
        if bounded:
            s = r.saturation
            cells.append("—" if s is None else f"{100 * s['fraction']:.1f} % (last tenth {100 * s['fraction_last_tenth']:.0f} %)")
        rows.append(cells)
    return doc.table(header, rows, f"Table {spec.number}{which and ' (' + which + ')'}. The runs of Fig. "
                     f"{spec.number}; ⚠: the measured rate disagrees with the model's eigenvalue beyond the "
                     "stated tolerance.")


def _quotes(number) -> list:
    f = paper.load().figures[number]
    out = [doc.quote(paper.display(f.caption_body()), "caption")]
    for p in f.passages:
        out.append(doc.quote(paper.display(p.text()), "text",
                             "(one sentence, which the paper's layout interrupts with a figure caption or Table 1)" if p.split else ""))
    return out


def _items(checks):
    return [{"statement": c.statement, "status": c.status, "evidence": c.evidence, "why": c.why} for c in checks]


def build(ctx) -> doc.Section:
    V_F = ctx.found["V_F"]
    jobs, batch = [], []
    with ctx.timed("figure_runs_s"):
        for spec in FIGURES:
            for lm in (spec.load_models or (None,)):
                if lm is not None and lm.peak_factor is not None:
                    continue            # derived from the shipped runs (linear scaling)
                sc = _load(ctx, spec, lm.change if lm is not None else None)
                vs = sc.variants()
                idx = runs.keyed(vs, spec.runs, f"Fig. {spec.number} ({spec.scenario})")
                jobs.append((spec, lm, sc, vs, idx, len(batch)))
                batch += vs
        lin12 = studies.fig12_linear(V_F, 1.0219, ctx.quick)
        fig12_v = studies.fig12_variants(lin12, ctx.dist, ctx.figure_stop(5.0), ctx.quick)
        v12_at = len(batch)
        batch += [v for *_, v in fig12_v]
        results = runs.run_all(batch, ctx.workers)
    with ctx.timed("fig13_thresholds_s"):
        sc13 = next(j[2] for j in jobs if j[0].number == 13)
        th13 = studies.fig13_thresholds(ctx.dist, sc13.stop, ctx.workers, 4 if ctx.quick else 8)
    s = doc.Section("figures", "The paper's figures, re-made")
    s.add(doc.p(
        "Each figure is its shipped scenario ([docs/scenarios.md]({scenarios})) run by the co-simulation master "
        "(WingFlap.fmu with the controller and load FMUs, 1 ms steps). Common mapping: speeds as fractions of our "
        "V_F (456.5 -> 0.9989, 467 -> 1.0219, 400 -> 0.8753, 440 -> 0.9628 V_F), 2 % flap damping, P_m = 1 lbf/ft, "
        "t_p = 10 s. The paper's control magnitudes have no consistent unit ([docs/physics.md]({physics}) "
        "section 7): the gains and bounds here are tuning choices, each stated with its figure (velocity gains "
        "20 times the paper's numbers in SI; bounds 1 and 0.1 N.m/m). Setup decisions with their numbers: "
        "[docs/report-notes.md]({notes})."))
    s.add(doc.p(
        "**How the verdicts are computed.** sigma is the envelope growth rate of a signal (1/s): a log-linear fit "
        f"of the oscillation amplitude in {ENVELOPE_WINDOW_S} s windows, each about its own straight line (which "
        "removes the quasi-static response to the linear pulses and the step), from "
        f"{FIT_START_S} s to the end of the run or to the first load event after the onset (a pulse's end at "
        f"r t_p). 'decays': sigma <= {STABLE_RATE} 1/s or the envelope fell below 1e-3 of its maximum; 'grows': "
        f"sigma > {-STABLE_RATE} 1/s; 'stabilises' (Figs. 12, 13): over the second half of the run alpha and "
        "beta both decay or fall below 1e-3 of their maximum. **Growth-rate check**: where the loop is linear (for a bounded law: inside "
        "its bound, after its last saturated sample) the model predicts max Re(lambda) of A - BK; a measured sigma "
        f"that differs from it by more than {runs.RATE_TOL_ABS} 1/s + {100 * runs.RATE_TOL_REL:.0f} % is "
        "flagged ⚠, and a check resting on it is 'unverified', not passed. A verdict is 'reproduced' when every "
        "check holds."))
    figs, summary = [], []
    by_fig = {}
    for spec, lm, sc, vs, idx, at in jobs:
        res = results[at:at + len(vs)]
        named = {n: runs.measure(n, vs[i], res[i], spec.variables) for n, i in idx.items()}
        by_fig.setdefault(spec.number, []).append((lm, sc, vs, res, named))
    meas12 = [runs.measure(f"{g}, {label}", v, results[v12_at + j], ("plant.alpha", "plant.beta"))
              for j, (g, label, _, v) in enumerate(fig12_v)]
    for spec in FIGURES:
        entries = by_fig[spec.number]
        _, sc, vs, res, named = entries[0]
        desc = re.sub(rf"^Fig\. {spec.number}:\s*", "", sc.description)
        desc = desc[:1].upper() + desc[1:]
        figures = []
        groups = spec.plot_groups or (("", "", tuple(spec.runs)),)
        pos = {n: i for n, i in runs.keyed(vs, spec.runs, f"Fig. {spec.number}").items()}
        for key, caption, names in groups:
            png = f"fig{spec.number:02d}{key}.png"
            plot_runs(ctx.out / png, [res[pos[n]] for n in names], sc.plot["variables"], sc.plot["units"],
                      res[0].units, title="", labels=sc.plot.get("labels"))
            text = f"Figure {spec.number}{caption and ' ' + caption} (re-made)." + ("" if figures else f" {desc}.")
            figures.append(doc.figure(png, text, f"Fig. {spec.number}{caption and ' ' + caption} re-made"))
        # the load models: the shipped runs, runs of a changed scenario, or the shipped ones scaled
        models = []
        for lm in (spec.load_models or (None,)):
            if lm is None:
                models.append((None, named))
            elif lm.peak_factor is not None:
                ks = [r.V_over_V_F for r in named.values()]
                models.append((lm, {n: C.peak_scaled(r, lm.peak_factor(r.V_over_V_F, ks)) for n, r in named.items()}))
            else:
                e = next(x for x in entries if x[0] is lm)
                models.append((lm, e[4]))
                if lm.plot and e[0] is not entries[0][0]:
                    png2 = f"fig{spec.number:02d}_{lm.key}.png"
                    plot_runs(ctx.out / png2, e[3], e[1].plot["variables"], e[1].plot["units"], e[3][0].units,
                              title="", labels=e[1].plot.get("labels"))
                    figures.append(doc.figure(png2, f"Figure {spec.number}, {lm.label}.", f"Fig. {spec.number}, {lm.label}"))
        extra_blocks, rests, ctx_extra, data_extra = [], "", {}, {}
        if spec.equivalent_step:
            data_extra["equivalent_step"] = _check_equivalent_step(spec, sc)
        if spec.number == 12:
            extra_blocks, rests = extras.fig12_blocks(lin12, fig12_v, meas12)
            data_extra.update(linear_study=lin12, variants=[m.as_dict() for m in meas12])
        if spec.number == 13:
            blocks13, why_b, rests = extras.fig13_blocks(th13, named["LQR b"].bound, 4 if ctx.quick else 8)
            extra_blocks = blocks13
            ctx_extra["why_b"] = why_b
            data_extra["thresholds"] = th13
        aside = _quotes(spec.number)
        verdicts, all_checks = [], []
        units = sc.plot.get("units", {})
        display = {v: _display(v, res[0].units.get(v), units) for v in ("plant.x[4]", "plant.alpha", "plant.beta")
                   if v in res[0].units}
        for lm, rs in models:
            cx = {"V_F": V_F, "display": display, **ctx_extra}
            if lm is not None:
                cx["load_model"] = extras.load_model_context(spec, lm, rs)
            cks = C.apply_rate_flags(spec.check(rs, cx), rs)
            v = C.verdict(cks)
            label = "Verdict" if lm is None else f"Verdict, {lm.label}"
            if lm is not None:
                aside.append(doc.p(f"**With the {lm.label}:**"))
            aside += [doc.checks(_items(cks)), doc.verdict(v, label)]
            verdicts.append({"load_model": None if lm is None else lm.label, "verdict": v})
            all_checks.append({"load_model": None if lm is None else lm.label,
                               "checks": [dict(c.__dict__, status=c.status) for c in cks],
                               "context": cx.get("load_model")})
        if spec.load_models and not rests:
            rests = _load_model_dependence(all_checks)
        s.add(doc.h(f"Fig. {spec.number}: {spec.title}", f"fig{spec.number}"),
              doc.panel(figures, aside))
        setup = [f"Scenario `{runs_rel(sc.file)}`: {len(vs)} run{'s' if len(vs) > 1 else ''}, {sc.stop:g} s."]
        setup += list(spec.setup)
        tables = [_table(spec, sc, named, res[0], "" if len(entries) == 1 else entries[0][0].label)]
        tables += [_table(spec, e[1], e[4], e[3][0], e[0].label) for e in entries[1:]]
        s.add(doc.p("**Setup.** " + " ".join(setup)), *tables, *extra_blocks)
        if rests:
            s.add(doc.p(f"**The verdict rests on** {rests}."))
        figs.append({"figure": spec.number, "scenario": runs_rel(sc.file), "stop_s": sc.stop,
                     "runs": {n: r.as_dict() for n, r in named.items()}, "verdicts": verdicts,
                     "runs_other_load_models": {e[0].label: {n: r.as_dict() for n, r in e[4].items()}
                                                for e in entries[1:]},
                     "checks": all_checks, "png": [f["src"] for f in figures], "rests_on": rests, **data_extra})
        summary.append([f"[Fig. {spec.number}](#fig{spec.number})", spec.title,
                        "; ".join(x["verdict"] if x["load_model"] is None else f"{x['load_model']}: {x['verdict']}"
                                  for x in verdicts), rests or "—"])
    s.data = {"figures": figs}
    ctx.found["figure_summary"] = summary
    return s


def _load_model_dependence(all_checks: list) -> str:
    """Which checks change status between the load models."""
    first = all_checks[0]["checks"]
    changed = [c["statement"] for i, c in enumerate(first)
               if len({x["checks"][i]["status"] for x in all_checks}) > 1]
    if not changed:
        return "not the load model: every check holds or fails alike under both"
    return "the load model, for: " + "; ".join(changed) + " (the other checks come out alike under both)"


def runs_rel(path) -> str:
    from ..paths import REPO
    from pathlib import Path
    try:
        return str(Path(path).resolve().relative_to(REPO))
    except ValueError:
        return str(path)
