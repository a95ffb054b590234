"""Section: the flutter analysis of Table 1 (wingflap.physics.flutter): every crossing by
both methods, the V-g plot, p-k against the eigenvalues, the paper's 457 ft/s."""
from __future__ import annotations

from wingflap.physics import flutter, flutter_plot, model
from wingflap.declarations import ft_per_s
from . import doc, paper
from .linear import PLANT_ZETA_BETA


def _rows(cs):
    return [{"mode": c.mode, "direction": c.direction, "method": c.method, "V_m_s": c.speed_m_s,
             "V_ft_s": c.speed_ft_s, "omega_rad_s": c.frequency_rad_s} for c in cs]


def cases():
    """The parameter sets of the section: (label, overrides)."""
    return [("Table 1 as printed", {}),
            (f"the figures' plant (zeta_beta = {PLANT_ZETA_BETA})", {"zeta_beta": PLANT_ZETA_BETA}),
            ("x_EA = -0.4, c = 1.0 (c_T = 0.6): the 457 ft/s hypothesis", {"x_EA": -0.4})]


def analysis(n: int) -> dict:
    out = {"cases": []}
    for label, over in cases():
        p = model.parameters(over)
        out["cases"].append({"label": label, "overrides": over,
                             "crossings": _rows(flutter.eigen_crossings(p, n=n)) + _rows(flutter.pk_crossings(p, n=n))})
    # p-k fed the model's own Jones fit must land on the eigen crossing: the two methods
    # then differ only by C(k)
    p = model.parameters()
    out["pk_jones"] = _rows(flutter.pk_crossings(p, n=n, C=lambda k: flutter.jones_fit(k, p)))
    out["V_F_table1_eigen"] = flutter.flutter_speed(p)
    out["V_F_table1_pk"] = flutter.flutter_speed(p, method="pk")
    out["V_F_plant"] = flutter.flutter_speed(model.parameters(zeta_beta=PLANT_ZETA_BETA))
    q = model.parameters(x_EA=-0.4)
    out["V_F_hyp_eigen"] = flutter.flutter_speed(q)
    out["V_F_hyp_pk"] = flutter.flutter_speed(q, method="pk")
    return out


def build(ctx) -> doc.Section:
    paper_V_F = paper.load().V_F_ft_s
    with ctx.timed("flutter_s"):
        fa = analysis(ctx.flutter_points)
        p = model.parameters()
        flutter_plot.plot(p, ctx.out / "flutter.png", vmin=flutter.default_speed_range(p)[0],
                     vmax=1.45 * flutter.flutter_speed(p), n=ctx.flutter_points,
                     marks={"paper 457": paper_V_F}, dpi=100)
    ctx.found["V_F"] = fa["V_F_plant"]
    ctx.found["flutter"] = fa
    s = doc.Section("flutter", "Flutter analysis of Table 1", data=fa)
    s.add(doc.p("Computed by `wingflap.physics.flutter` (`wingflap flutter`): **eigen** = eigenvalues of the 8 "
                "aeroelastic states of the time-domain model (Wagner's function as the paper's two-term Jones "
                "fit, its Eq. 18); **pk** = the p-k method with the exact Theodorsen function C(k). Every "
                "crossing of Re p = 0 by every mode, refined to 1e-5 m/s. Structural damping 0 unless stated. "
                "Equations and conventions: [docs/physics.md]({physics})."))
    rows = [[c["label"], x["method"], x["mode"], x["direction"], f"{x['V_m_s']:.3f}", f"{x['V_ft_s']:.2f}",
             f"{x['omega_rad_s']:.2f}"] for c in fa["cases"] for x in c["crossings"]]
    s.add(doc.table(["case", "method", "mode", "direction", "V (m/s)", "V (ft/s)", "omega (rad/s)"], rows,
                    "Table A. Every crossing of the stability boundary."))
    s.add(doc.panel([doc.figure("flutter.png", "Figure A. V-g, V-omega and root locus of Table 1 (eigen: lines, "
                                "p-k: dashed) up to 1.45 V_F, the paper's 457 ft/s marked.",
                                "V-g, V-omega and root locus of Table 1")],
                    [doc.p("The p-k method follows the oscillatory modes only (no divergence row). The flap mode's "
                           "crossing is a tiny negative damping (|zeta| < 4e-4) of the undamped ~140 rad/s flap; "
                           "2 % flap damping removes it. **V_F** everywhere on this page is the bending-torsion "
                           f"(pitch) onset of the figures' plant: {fa['V_F_plant']:.3f} m/s = "
                           f"{ft_per_s(fa['V_F_plant']):.2f} ft/s.")]))
    s.add(doc.h("p-k against the eigenvalues"))
    by = {}
    for c in fa["cases"][0]["crossings"]:
        by.setdefault(c["mode"], {})[c["method"]] = c
    jones = {c["mode"]: c for c in fa["pk_jones"]}
    rows = []
    for mode, d in by.items():
        if "eigen" in d and "pk" in d:
            e, k, j = d["eigen"], d["pk"], jones.get(mode)
            rows.append([mode, f"{e['V_ft_s']:.2f}", f"{k['V_ft_s']:.2f}", f"{100 * (k['V_m_s'] / e['V_m_s'] - 1):+.2f} %",
                         "—" if j is None else f"{j['V_ft_s']:.3f}", "—" if j is None else f"{j['V_m_s'] - e['V_m_s']:+.1e}"])
    s.add(doc.table(["mode", "eigen (Jones fit), ft/s", "p-k (exact C(k)), ft/s", "p-k vs eigen",
                     "p-k fed the Jones fit, ft/s", "minus eigen, m/s"], rows))
    e, k = ft_per_s(fa["V_F_table1_eigen"]), ft_per_s(fa["V_F_table1_pk"])
    s.add(doc.p("Fed the model's own rational fit instead of the exact C(k), the p-k method lands on the "
                "eigenvalue crossing: the two methods agree where they should, and the remaining difference "
                f"({100 * (k / e - 1):+.1f} % on the bending-torsion speed) is the error of the two-term Jones "
                "approximation of Wagner's function, not of either solver."))
    s.add(doc.h("The paper's V_F = 457 ft/s"))
    he, hk = ft_per_s(fa["V_F_hyp_eigen"]), ft_per_s(fa["V_F_hyp_pk"])
    s.add(doc.quote(paper.display(paper.load().V_F_quote), "section 4"))
    s.add(doc.table(["source", "V_F (ft/s)", "vs 457"], [
        ["paper, section 4 (Table 1)", f"{paper_V_F:.0f}", "—"],
        ["ours, Table 1 as printed, eigen (paper's Jones constants)", f"{e:.2f}", f"{100 * (e / paper_V_F - 1):+.1f} %"],
        ["ours, Table 1 as printed, p-k (exact C(k))", f"{k:.2f}", f"{100 * (k / paper_V_F - 1):+.1f} %"],
        ["hypothesis x_EA = -0.4 (c_T = 0.6), eigen", f"{he:.2f}", f"{100 * (he / paper_V_F - 1):+.1f} %"],
        ["hypothesis x_EA = -0.4 (c_T = 0.6), p-k", f"{hk:.2f}", f"{100 * (hk / paper_V_F - 1):+.1f} %"]]))
    s.add(doc.verdict(
        f"not reproduced. Table 1 as printed flutters at {e:.1f} ft/s with the paper's own Jones constants "
        f"({k:.1f} ft/s with the exact C(k)), {100 * (1 - e / paper_V_F):.1f} % below the paper's 457 ft/s; "
        f"the two independent methods agree with each other to {abs(100 * (k / e - 1)):.1f} %, so the gap is "
        "not a solver error. A hypothesis, not a fact ([docs/physics.md]({physics}), section 8): with the "
        f"elastic axis at 30 % chord (x_EA = -0.4) and the same c = 1.0 the section flutters at {he:.1f} ft/s "
        f"(eigen) / {hk:.1f} ft/s (p-k), within {max(abs(1 - he / paper_V_F), abs(1 - hk / paper_V_F)) * 100:.1f} % "
        "of 457: a plausible misprint of x_EA. The figure scenarios therefore give every speed as a fraction "
        "of OUR V_F (the paper's speeds divided by its 457 ft/s).", "Verdict (V_F)"))
    return s
