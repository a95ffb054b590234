"""The controller comparison: the four laws on one disturbance at the same speeds,
and the highest speed each keeps stable (eigenvalues for the linear laws,
co-simulation sweeps for all four).

The disturbance is Figs. 12-13's: the step pulse P_m = 1 lbf/ft about its static
equilibrium (the free response from h_0 = -P_m/K_h), so that a bounded law is not
spent holding the static deflection.  The laws carry the settings of the figures,
read from their scenario files (one source for each number).  Scenarios are built
as dictionaries (``wingflap.cosim.scenario.from_dict``).
"""
from __future__ import annotations

import math

import numpy as np

from wingflap.physics import control, model
from wingflap.cosim import scenario as S
from . import linear, runs, signals

SPEEDS = (0.9, 1.0, 1.0219)
RECORD = ["plant.x[4]", "plant.alpha", "plant.beta", "plant.h_dot", "plant.alpha_dot", "plant.u"]
STATE = [f"x[{k}]" for k in range(1, 11)]


def laws() -> dict:
    """law -> {"fmu", "parameters", "inputs": [(plant output, controller input)], "setting"}."""
    f12 = runs.scenario_dict("fig12_mbb_vs_flc")
    mbb, flc = f12["fmu"]["mbb"]["parameters"], f12["fmu"]["flc"]["parameters"]
    flc_in = [(c["from"].split(".", 1)[1], c["to"].split(".", 1)[1]) for c in f12["connection"]
              if c["to"].startswith("flc.")]
    f2 = runs.scenario_dict("fig02_blast_velocity_feedback")
    g = next(c for c in f2["case"] if c["label"] == "g_alpha = g_h = 6")["parameters"]
    return {
        "velocity feedback": {"fmu": "VelocityFeedback", "inputs": [("h_dot", "h_dot"), ("alpha_dot", "alpha_dot")],
                              "parameters": {"g_h": g["ctrl.g_h"], "g_alpha": g["ctrl.g_alpha"]},
                              "setting": f"g_h = g_alpha = {g['ctrl.g_h']:g} (Fig. 2's combined law)"},
        "LQR": {"fmu": "LQR", "inputs": [(x, x) for x in STATE], "parameters": {"q_disp": 1.0, "r_u": 1e-6},
                "setting": "q_disp = 1, r_u = 1e-6, unbounded, designed at each run's V (Figs. 5, 11)"},
        "MBB": {"fmu": "MBB", "inputs": [(x, x) for x in STATE], "parameters": dict(mbb),
                "setting": f"u_max = {mbb['u_max']:g} N.m/m, linear band delta = {mbb['delta']:g} N.m/m, "
                           "Riccati P at each V (Fig. 12)"},
        "FLC": {"fmu": flc_fmu(f12), "inputs": flc_in, "parameters": dict(flc),
                "setting": f"fuzzy PD on {flc_in[0][0]}, {flc_in[1][0]}: sc1 = {flc['sc1']:g} 1/rad, "
                           f"sc2 = {flc['sc2']:g} s/rad, sc3 = {flc['sc3']:g} N.m/m (Fig. 12)"},
    }


def flc_fmu(f12: dict) -> str:
    return f12["fmu"]["flc"]["fmu"]


def scenario_dict(law: str | None, V: str, stop: float, spec: dict) -> dict:
    """One run: the plant (+ the law) from the figures' initial deviation at V."""
    f12 = runs.scenario_dict("fig12_mbb_vs_flc")
    d = {"name": "report_comparison", "record": list(RECORD), "master": {"stop": stop, "step": 1e-3},
         "parameters": {"zeta_beta": f12["parameters"]["zeta_beta"], "V": V, "h_0": f12["parameters"]["h_0"]},
         "fmu": {"plant": {"fmu": "WingFlap"}}, "connection": []}
    if law is not None:
        s = spec[law]
        d["fmu"]["ctrl"] = {"fmu": s["fmu"], "parameters": dict(s["parameters"])}
        d["connection"] = [{"from": f"plant.{a}", "to": f"ctrl.{b}"} for a, b in s["inputs"]]
        d["connection"].append({"from": "ctrl.u", "to": "plant.u"})
    return d


def _variants(points: list, stop, dist, spec) -> list:
    return [S.from_dict(scenario_dict(law, f"{k!r} V_F", stop, spec), dist=dist) for law, k in points]


def table(stop, dist, workers, spec) -> list:
    points = [(None, k) for k in SPEEDS] + [(law, k) for law in spec for k in SPEEDS]
    vs = _variants(points, stop, dist, spec)
    out = []
    for (law, k), v, res in zip(points, vs, runs.run_all(vs, workers)):
        t = res.time
        m = runs.measure(law or "open loop", v, res, ["plant.alpha", "plant.x[4]"])
        u = res["plant.u"] if "plant.u" in res.names else np.zeros_like(t)
        out.append({"law": law or "open loop", "V_over_V_F": m.V_over_V_F, "sigma_alpha": m.sigma["plant.alpha"],
                    "predicted_re_lambda": m.predicted, "stable": m.stable,
                    "settling_time_alpha": m.settling_time_alpha,
                    "peak_alpha": m.peak["plant.alpha"], "peak_h_over_b": m.peak["plant.x[4]"],
                    "peak_u": float(np.max(np.abs(u))),
                    "rms_u": float(math.sqrt(np.trapezoid(u * u, t) / (t[-1] - t[0]))),
                    "saturated_fraction": None if m.saturation is None else m.saturation["fraction"],
                    "rate_check": m.rate_check.get("plant.alpha")})
    return out


def eigen_boundaries(V_F: float, quick: bool, spec) -> dict:
    """Closed-loop flutter speeds (V/V_F) of the linear laws (and the FLC's
    small-motion PD part) from the model's eigenvalues, continuous and 1 ms sampled."""
    p0 = model.parameters(zeta_beta=linear.PLANT_ZETA_BETA)
    n = 41 if quick else 201
    vf, flc = spec["velocity feedback"]["parameters"], spec["FLC"]["parameters"]
    K_vf = control.velocity_feedback_gain(vf["g_h"], vf["g_alpha"])
    K_fix = control.lqr_design(p0, V=V_F).K_state
    k0 = control.flc_slope()
    y = spec["FLC"]["inputs"][0][0]
    flc_gains = [k0 * flc["sc3"] * flc["sc1"], k0 * flc["sc3"] * flc["sc2"]]
    K_flc = linear.two_gain_K((y, y + "_dot"), flc_gains) if y in model.STATE_NAMES else None
    cases = {"velocity feedback": lambda V: K_vf,
             "LQR": lambda V: control.lqr_design(p0, V=V).K_state,
             "LQR designed at V_F only": lambda V: K_fix}
    if K_flc is not None:
        cases["FLC, its PD part (small motion, same-sign term left out)"] = lambda V: K_flc
    out = {}
    for name, K in cases.items():
        out[name] = {"continuous": linear.eigen_boundary(K, V_F, n=n),
                     "sampled_1ms": linear.eigen_boundary(K, V_F, n=n, sampled_h=1e-3)}
    if K_flc is not None:
        out["FLC, its PD part (small motion, same-sign term left out)"]["gains"] = flc_gains
    return out


def _stable(r) -> tuple:
    """(stable on alpha and beta, sigma of alpha over the second half)."""
    ok, sig = signals.is_stable(r.time, r["plant.alpha"])
    return ok and signals.is_stable(r.time, r["plant.beta"])[0], sig


def sweep_boundary(spec, grid: list, bisections: int, stop: float, dist, workers) -> dict:
    """Highest stable V/V_F of each law from co-simulation runs (the sweep criterion
    on alpha and beta): every law at every grid speed, then bisection between the last stable
    grid speed (counting up from the lowest) and the next."""
    names = list(spec)
    points = [(law, k) for law in names for k in grid]
    res = runs.run_all(_variants(points, stop, dist, spec), workers)
    tab = {law: {} for law in names}
    for (law, k), r in zip(points, res):
        tab[law][k] = _stable(r)
    out, brackets = {}, {}
    for law in names:
        ks = sorted(tab[law])
        up_to = None
        for k in ks:
            if not tab[law][k][0]:
                break
            up_to = k
        nxt = [k for k in ks if up_to is not None and k > up_to]
        out[law] = {"grid": [[k, tab[law][k][0], tab[law][k][1]] for k in ks], "stable_up_to": up_to,
                    "first_unstable": nxt[0] if nxt else (ks[0] if up_to is None else None)}
        if up_to is not None and nxt:
            brackets[law] = [up_to, nxt[0]]
    for _ in range(bisections):
        if not brackets:
            break
        mids = {law: 0.5 * (a + b) for law, (a, b) in brackets.items()}
        pts = [(law, mids[law]) for law in brackets]
        for (law, k), r in zip(pts, runs.run_all(_variants(pts, stop, dist, spec), workers)):
            ok, sig = _stable(r)
            out[law]["grid"].append([k, ok, sig])
            brackets[law][0 if ok else 1] = k
    for law, (a, b) in brackets.items():
        out[law]["stable_up_to"], out[law]["first_unstable"] = a, b
    for law in names:
        out[law]["grid"].sort()
    return out


def summary(lin: dict, sw: dict, rate_pair_limit: float | None, divergence: float | None) -> str:
    """The section's reading, every number from the arguments."""
    vf = lin["velocity feedback"]["sampled_1ms"]
    lq = lin["LQR"]["sampled_1ms"]
    fix = lin["LQR designed at V_F only"]["sampled_1ms"]
    parts = []
    if vf is not None:
        parts.append(f"velocity feedback (Fig. 2's gains) adds damping below V_F but moves the flutter "
                     f"boundary only to {vf:.4f} V_F ({100 * (vf - 1):+.2f} %)")
    if rate_pair_limit is not None:
        parts.append(f"no pair of rate gains found stabilises above {rate_pair_limit:.4f} V_F")
    if lq is None:
        parts.append("the LQR redesigned at each speed is stable over the whole scanned range (0.5-2.5 V_F" +
                     ("" if divergence is None else f"; the open loop's static divergence is at {divergence:.2f} V_F")
                     + ")")
    else:
        parts.append(f"the LQR redesigned at each speed is stable up to {lq:.3f} V_F")
    if fix is not None:
        parts.append(f"an LQR designed once at V_F keeps the section stable up to {fix:.4f} V_F")
    for law in ("MBB", "FLC"):
        d = sw.get(law)
        if not d:
            continue
        a, b = d["stable_up_to"], d["first_unstable"]
        if a is None:
            parts.append(f"the {law} is unstable at every speed tried for this deviation")
        elif b is None:
            parts.append(f"the {law} keeps this deviation stable at every speed tried (up to {a:g} V_F)")
        else:
            parts.append(f"the {law} keeps this deviation stable up to {a:.4f} V_F (unstable at {b:.4f} V_F)")
    return "; ".join(parts) + "."
