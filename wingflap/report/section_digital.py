"""Section: the digital loop.  For each law, the closed-loop flutter boundary
against the controller's sample rate, a computational delay of 0-2 samples and
the flap servo's bandwidth: from the eigenvalues of the exact sampled-data loop
(wingflap.report.digital_linear) over dense grids, and co-simulated with the
multi-rate master at a subset (wingflap.report.digital_runs), the two compared
for the linear laws (wingflap.report.digital_study)."""
from __future__ import annotations

import os

from wingflap.physics import actuator

from ..paths import REPO
from . import digital_plots as P
from . import digital_runs as R
from . import digital_study as St
from . import digital_thresholds as TH
from . import doc
from .signals import ENVELOPE_WINDOW_S, FLOOR, STABLE_RATE

TABLE_RATES = St.TABLE_RATES
TABLE_SERVOS = (10.0, 25.0, 50.0)


def _stop(ctx) -> float:
    return R.run_stop(ctx.stop if ctx.stop is not None else (4.0 if ctx.quick else 10.0))


_MISSING = object()


def _cell(eV, f, agree) -> str:
    """eigen boundary (co-simulated bracket) and a flag where they disagree."""
    if eV is _MISSING:
        return "—"
    txt = St.fmt_b(eV)
    if f is not None:
        txt += f" ({St.fmt_cosim(f)})"
        if agree is not None and not agree["agrees"]:
            txt += " ⚠"
    return txt


def _law_table(name: str, e: dict, cos: dict, agree: dict, delays) -> dict:
    rows = [["continuous", "none", St.fmt_b(e["continuous"]), "", ""]]
    by_rate = {k: {x["rate_hz"]: x["V"] for x in e["rates"][k]} for k in e["rates"]}
    for f in TABLE_RATES:
        cells = []
        for k in (0, 1, 2):
            s = R.Setup(f, k)
            cells.append(_cell(by_rate[str(k)].get(f, _MISSING), cos.get(s.label()), agree.get(s.label())))
        rows.append([f"{f:g} Hz", "none", *cells])
    for key, sv in e["servo"].items():
        rate, k = key.split(" Hz, delay ")
        by_fn = {x["f_n_hz"]: x["V"] for x in sv["by_f_n"]}
        for fn in TABLE_SERVOS:
            s = R.Setup(float(rate), int(k), fn)
            cells = ["—"] * 3
            cells[int(k)] = _cell(by_fn.get(fn, _MISSING), cos.get(s.label()), agree.get(s.label()))
            rows.append([f"{rate} Hz", f"{fn:g} Hz", *cells])
    kind = "linearised law" if name in ("MBB", "FLC") else "exact sampled-data loop"
    return doc.table(["sample rate", "servo f_n", "delay 0", "delay 1", "delay 2"], rows,
                     f"Table D-{name}. Highest stable speed V/V_F: eigenvalues of the {kind} (in brackets: "
                     "co-simulation, last stable - first unstable speed run; ⚠ where the runs disagree with the "
                     "eigenvalues).")


def _agreement_text(pts, found, agree, eig) -> tuple:
    """(text, data) of the co-simulation against the eigenvalues for the linear laws."""
    n = ok = runs_ok = inside = finite = runs = runs_ok_n = 0
    below = above = ok_out = 0
    miss, width, diffs, coupled, where = 0.0, [], [], 0.0, ""
    for (law, s), f, a in zip(pts, found, agree):
        if a is None:
            continue
        n += 1
        ok += a["agrees"]
        runs_ok += a["runs_agree"]
        runs += len(f["runs"])
        runs_ok_n += len(f["runs"]) - len(a["disagreeing_speeds"])
        if a["speed_miss"] is None:
            # no finite bracket to hold the eigenvalue speed: the boundary outside the range (or no match)
            Vc = eig[law]["points"][s.label()]["at_criterion"]
            if f["stable_up_to"] is None and Vc is not None and Vc <= St.LO:
                below += 1
                ok_out += a["agrees"]
            elif f["first_unstable"] is None and Vc is None:
                above += 1
                ok_out += a["agrees"]
        if a["max_sigma_minus_eigen_near_boundary"] is not None:
            diffs.append(a["max_sigma_minus_eigen_near_boundary"])
        m = a["speed_miss"]
        if m is not None:
            finite += 1
            inside += m["miss"] == 0
            miss = max(miss, m["miss"])
            width.append(m["width"])
    for law in R.LAWS:
        for label, p in eig[law]["points"].items():
            if ("rho_1_coupled" in p and p["rho_1"] is not None and p["rho_1"] > St.LO
                    and p["rho_1_coupled"] is not None):
                d = abs(p["rho_1"] - p["rho_1_coupled"])
                if d > coupled:
                    coupled, where = d, f"{law}, {label}: {p['rho_1']:.4f} exact, {p['rho_1_coupled']:.4f} coupled"
    data = {"points": n, "agree": ok, "runs_agree": runs_ok, "runs": runs, "runs_verdict_agree": runs_ok_n,
            "outside_range_both_below": below, "outside_range_both_above": above, "outside_range_agree": ok_out,
            "finite_agree": ok - ok_out, "finite_brackets": finite, "eigen_inside_bracket": inside,
            "max_miss_V_over_V_F": miss, "min_bracket_width": min(width) if width else None,
            "max_sigma_minus_eigen_near_boundary": max(diffs) if diffs else None, "near_1_s": St.NEAR,
            "max_servo_coupling_effect_V_over_V_F": coupled, "servo_coupling_worst": where,
            "tolerance_1_s": St.AGREE_TOL}
    text = (f"**Co-simulation against the eigenvalues** (velocity feedback and LQR are linear: the two must agree). "
            f"{n} co-simulated points holding {runs} runs: at **{finite} of them** both put the boundary inside "
            f"{St.LO:g}-{St.HI:g} V_F, and **{ok - ok_out} of these {finite}** agree; at the other {n - finite} the "
            f"agreement is only that both put the boundary outside the range ({below} unstable already at "
            f"{St.LO:g} V_F, {above} stable to {St.HI:g} V_F"
            + (f", {n - finite - below - above} where only one of them does" if n - finite - below - above else "")
            + f"; {ok_out} of {n - finite} agree so). ⚠ in the tables "
            "marks a point that disagrees. Two checks, both on "
            "the co-simulation's own criterion: (1) every run's verdict matches the rate log(rho)/T of its loop's "
            f"eigenvalues, a stable run having rate <= {STABLE_RATE} + {St.AGREE_TOL} 1/s and an unstable one rate "
            f">= {STABLE_RATE} - {St.AGREE_TOL} 1/s ({St.AGREE_TOL} 1/s: twice the envelope estimator's error on a "
            f"clean damped sine): {runs_ok_n} of {runs} runs, all runs of {runs_ok} of {n} points; (2) the eigenvalue "
            f"speed where the rate is {STABLE_RATE} "
            "1/s lies within the co-simulated bracket widened by its own width (the bisection's resolution, here "
            f"{min(width) if width else 0:.2g} V_F and more): inside it at {inside} of the {finite} points with a "
            f"bracket in the range, at most {miss:.2g} V_F outside. Where the eigenvalue rate is within "
            f"{St.NEAR} 1/s of the criterion, the measured sigma (alpha, beta) differs from it by at most "
            f"{data['max_sigma_minus_eigen_near_boundary'] or 0:.3f} 1/s. The brackets lie a little below the rho = 1 "
            f"boundaries because the criterion asks for a decay of {-STABLE_RATE} 1/s. With a servo, the master "
            "couples it to the plant every 1 ms by a first-order hold of (u, u'), which the eigenvalues of the "
            "checks model exactly; against the exact continuous coupling of the tables this moves a boundary by at "
            f"most {coupled:.2g} V_F ({where}).")
    return text, data


def _notes_link(ctx) -> str:
    """The notes' path relative to the output folder (docs/report/ -> ../report-digital-notes.md)."""
    return os.path.relpath(REPO / "docs" / "report-digital-notes.md", ctx.out.resolve())


def _divergence(ctx, V_F: float) -> str:
    """' (the open loop diverges statically at X V_F)' from the flutter section, if it ran."""
    cases = ctx.found.get("flutter", {}).get("cases") or []
    div = [c["V_m_s"] for c in (cases[1]["crossings"] if len(cases) > 1 else []) if c["mode"] == "divergence"]
    return f" (the open loop of the figures' plant diverges statically at {min(div) / V_F:.2f} V_F)" if div else ""


def build(ctx) -> doc.Section:
    with ctx.timed("digital_s"):
        return _build(ctx)


def _build(ctx) -> doc.Section:
    V_F = ctx.found["V_F"]
    g = St.grids(ctx.quick)
    stop = _stop(ctx)
    with ctx.timed("digital_eigen_s"):
        spec = R.laws(V_F)
        eig = St.eigen(spec, V_F, g)
    with ctx.timed("digital_cosim_s"):
        pts = [(law, s) for law in R.LAWS for s in St.cosim_points(g)]
        found = R.search(pts, spec, V_F, g.speeds, g.bisections, stop, ctx.dist, ctx.workers)
        agree = St.agreement(spec, V_F, pts, found, eig)
    cos = {law: {} for law in R.LAWS}
    ag = {law: {} for law in R.LAWS}
    pairs = {law: [] for law in R.LAWS}
    for (law, s), f, a in zip(pts, found, agree):
        cos[law][s.label()] = f
        ag[law][s.label()] = a
        pairs[law].append((s, f))
    P.plot_rates(ctx.out / "digital_rates.png", eig, pairs, list(R.LAWS))
    P.plot_servo(ctx.out / "digital_servo.png", eig, pairs, list(R.LAWS))
    real = actuator.REALISTIC["omega_n"] / (2 * 3.141592653589793)
    agree_text, agree_data = _agreement_text(pts, found, agree, eig)
    readings = {law: St.reading(law, eig[law], cos[law], spec[law], round(real, 2)) for law in R.LAWS}
    s = doc.Section("digital", "The digital loop", data={
        "laws": {k: v["setting"] for k, v in spec.items()}, "eigen": eig,
        "cosim": [{"law": law, "setup": s.label(), "rate_hz": s.rate_hz, "delay": s.delay, "servo_hz": s.servo_hz,
                   **f, "agreement": a} for (law, s), f, a in zip(pts, found, agree)],
        "agreement": agree_data, "readings": readings, "stop_s": stop,
        "grids": {"rates_hz": g.rates, "servo_hz": g.servos, "speeds": g.speeds, "bisections": g.bisections,
                  "scan_points": g.scan}})
    s.add(doc.p(
        "A flutter-suppression law runs on a computer: it samples the section at f_s, needs time to compute, "
        "and drives the flap through a servo. Here each law's closed-loop flutter boundary (the highest speed "
        "it keeps stable, scanning up from 0.5 V_F) is found for sample rates from 50 Hz to 1 kHz, a computational "
        "delay of 0, 1 or 2 samples (the command computed from the samples of t_j acts from t_j+d) and a servo "
        f"u'' = omega_n^2 (u_c - u) - 2 zeta omega_n u' (zeta = {R.SERVO_ZETA:g}, f_n = omega_n/2 pi varied, no "
        "position or rate limit: the linear servo). Choices and their numbers: "
        f"[docs/report-digital-notes.md]({_notes_link(ctx)})."))
    s.add(doc.p(
        "**Eigenvalues** (an oracle of its own: numpy/scipy, no FMU): the plant's 8 aeroelastic states "
        "(the Kussner states are driven only by gusts), with the servo's 2 states when there is one, discretised "
        "exactly over T = 1/f_s with the command held; d held commands as d extra states; the loop "
        "w_j+1 = M w_j is stable iff the spectral radius rho(M) < 1. The boundary is the lowest speed in "
        f"{St.LO:g}-{St.HI:g} V_F where rho reaches 1 ({g.scan} speeds scanned, then brentq to 1e-5 V_F); "
        f"'< {St.LO:g}': unstable already there, '> {St.HI:g}': stable over the whole range{_divergence(ctx, V_F)}. "
        "Gains: velocity feedback and LQR as in the comparison (the LQR "
        "designed by the CARE at each speed, as the FMU does; designed once at V_F below). MBB and FLC are not "
        "linear: their lines are the small-motion loop, the MBB inside its band u = -(u_max/delta) s (the LQR "
        "gain times u_max/delta), the FLC's slope about the origin k0 sc3 (sc1 alpha + sc2 alpha_dot) "
        "(k0 = `control.flc_slope()`, the rule base's same-sign term left out). **Thresholds** in the designer's "
        "readings (the rate or servo f_n from which a law keeps 90 % of its margin, the rates at which it is "
        "unstable already at 0.5 V_F) are bisected on the same loop, not read off a grid: each property sampled "
        f"at {TH.N_QUICK if ctx.quick else TH.N_FULL} log-spaced rates (f_n) over the range, every change between "
        f"neighbours bisected to {TH.XTOL_HZ:g} Hz; where the set is not one interval, the intervals are given."))
    s.add(doc.p(
        "**Co-simulation** (WingFlap, the controller FMU at its own step T, the Actuator FMU between them, "
        f"1 ms master step): the free response from the step pulse's deviation h_0 = -P_m/K_h (the comparison's "
        f"disturbance), {stop:g} s runs at speeds {', '.join(f'{k:g}' for k in g.speeds)} V_F, in that order up to "
        f"the first unstable one, then {g.bisections} bisections. Stable: over the second half of the run the "
        f"envelope of alpha and of beta ({ENVELOPE_WINDOW_S} s windows) falls below {FLOOR:g} of its maximum or "
        f"decays at sigma <= {STABLE_RATE} 1/s (the comparison's criterion). The delay sits on the controller's "
        "output connection (`delay = d`), the servo's u and u' drive the plant (first-order hold). Settings: "),
        doc.ul(f"**{k}**: {v['setting']}" for k, v in spec.items()))
    s.add(doc.figure("digital_rates.png", "Figure D1. Highest stable speed against the sample rate, for 0, 1 and 2 "
                     "samples of delay, no servo: eigenvalues (lines; MBB and FLC linearised) and co-simulation "
                     "(markers: the bracket last stable - first unstable; ▽ unstable at 0.5 V_F, △ stable to "
                     "2.5 V_F).", "boundary against sample rate"),
          doc.figure("digital_servo.png", "Figure D2. Highest stable speed against the servo's natural frequency, "
                     "at 1 kHz without delay and at 200 Hz with one sample (dotted: the same without servo).",
                     "boundary against servo bandwidth"))
    s.add(doc.p(agree_text))
    for law in R.LAWS:
        s.add(doc.h(f"{law}"), _law_table(law, eig[law], cos[law], ag[law], g.cosim_delays),
              doc.p(f"**For a designer ({law}).** {readings[law]}"))
    fixed = eig["LQR designed once at V_F"]
    fp = fixed["points"]
    rows = [[f"{f:g} Hz"] + [St.fmt_b(fp[R.Setup(f, k).label()]["rho_1"]) if R.Setup(f, k).label() in fp else "—"
                             for k in (0, 1, 2)] for f in TABLE_RATES]
    s.add(doc.h("The LQR's design speed"), doc.p(
        "The LQR above is designed at each speed (the FMU solves the CARE for the V it is given: gain scheduling "
        f"on airspeed). Designed once at V_F and flown at other speeds, its continuous boundary is "
        f"{St.fmt_b(fixed['continuous'])} V_F, and the digital loop (eigenvalues, no servo):"),
        doc.table(["sample rate", "delay 0", "delay 1", "delay 2"], rows,
                  "Table D-LQR-fixed. The LQR designed once at V_F: highest stable speed V/V_F."))
    return s
