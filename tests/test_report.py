"""wingflap report end to end: one --quick report (files, a verdict per figure, the
page's hygiene: no raw LaTeX or tags, no repeated titles, only local references),
the figures' data against the shipped scenarios, the step-load equivalence Figs.
12 and 13 rest on, and the growth-rate check turning a check 'unverified'."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from wingflap import units as U
from wingflap.cli import main as wingflap_cli
from wingflap.cli.report import main
from wingflap.cosim import master
from wingflap.cosim import scenario as S
from wingflap.paths import SCENARIOS
from wingflap.physics import model
from wingflap.report import checks, runs
from wingflap.report.figures import FIGURES

# the report uses them all
MODELS = ["WingFlap", "VelocityFeedback", "LQR", "MBB", "FLC", "FuzzyPD", "Disturbance", "Actuator"]


@pytest.fixture(scope="module")
def dist(native_dist):
    return native_dist(MODELS)


@pytest.fixture(scope="module")
def quick_report(dist, tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    assert main(["--quick", "--out", str(out), "--dist", str(dist)]) == 0
    return out


def test_the_figures_data_names_every_run_of_every_scenario(dist):
    # keyed by exact (case label, sweep value): a renamed case or a new run fails here
    for f in FIGURES:
        sc = S.load(SCENARIOS / f"{f.scenario}.toml", dist=dist)
        idx = runs.keyed(sc.variants(), f.runs, f"Fig. {f.number}")
        assert sorted(idx.values()) == list(range(len(sc.variants())))
    with pytest.raises(KeyError, match="no run with case 'MBB, u_max = 0.2'"):
        sc = S.load(SCENARIOS / "fig13_mbb_vs_lqr_bounds.toml", dist=dist)
        runs.keyed(sc.variants(), {"x": ("MBB, u_max = 0.2", None)}, "Fig. 13")


def test_the_step_load_transient_is_the_free_response_from_its_deviation(dist):
    """Figs. 12 and 13 start from h_0 = -P_m/K_h without a load: by linearity that is
    the step pulse's response minus its static deflection P_m/K_h (alpha, beta
    unchanged). Checked on the native plant at 0.9 V_F against a step-load run."""
    P_m = U.to_si("1 lbf/ft", "N/m")
    K_h = model.parameters()["K_h"]
    base = {
        "record": ["plant.h", "plant.alpha", "plant.beta"],
        "master": {"stop": 3.0, "step": 1e-3},
        "parameters": {"zeta_beta": 0.02, "V": "0.9 V_F"},
        "fmu": {"plant": {"fmu": "WingFlap"}},
    }
    step = dict(
        base,
        fmu={
            "plant": {"fmu": "WingFlap"},
            "load": {"fmu": "Disturbance", "parameters": {"kind": 2, "P_m": "1 lbf/ft"}},
        },
        connection=[{"from": "load.f_b", "to": "plant.f_b", "derivative": "load.f_b_dot"}],
    )
    free = dict(base, parameters=dict(base["parameters"], h_0=-P_m / K_h))
    a = master.run(S.from_dict(step, dist=dist), out_dir=None, plot=False)
    b = master.run(S.from_dict(free, dist=dist), out_dir=None, plot=False)
    scale = np.max(np.abs(a["plant.h"]))
    assert np.max(np.abs(a["plant.h"] - (b["plant.h"] + P_m / K_h))) < 1e-9 * scale
    for v in ("plant.alpha", "plant.beta"):
        assert np.max(np.abs(a[v] - b[v])) < 1e-9 * np.max(np.abs(a[v]))
    # the shipped Figs. 12 and 13 start there
    for stem in ("fig12_mbb_vs_flc", "fig13_mbb_vs_lqr_bounds"):
        assert S.read_file(SCENARIOS / f"{stem}.toml")["parameters"]["h_0"] == pytest.approx(-P_m / K_h, rel=1e-12)


def test_a_check_resting_on_a_flagged_rate_is_not_passed():
    r = runs.Run(
        "open",
        "open loop",
        0.88,
        "open loop",
        None,
        {"plant.alpha": -0.438},
        {},
        (0.5, 20.0),
        -1.148,
        rate_check={
            "plant.alpha": {
                "measured": -0.438,
                "predicted": -1.148,
                "agrees": runs.rates_agree(-0.438, -1.148),
                "from_s": 0.5,
            }
        },
    )
    c = checks.Check("it decays", True, "sigma -0.438", rests_on=[("open", "plant.alpha")])
    checks.apply_rate_flags([c], {"open": r})
    assert c.holds is None and c.status == "unverified" and "-1.148" in c.why
    assert checks.verdict([c]) == "partly reproduced (0 of 1 checks hold; 1 unverified)"


def test_quick_report_writes_its_files(quick_report):
    out = quick_report
    figs = json.loads((out / "report.json").read_text())["figures"]["figures"]
    pngs = [p for f in figs for p in f["png"]]
    assert all(f["png"] for f in figs)
    # a growing run would flatten the decaying ones: Fig. 13's bounds get a picture each,
    # and Figs. 6, 7 one per load model
    assert {"fig13a.png", "fig13b.png", "fig06_uniform.png", "fig07_uniform.png", "fig02.png"} <= set(pngs)
    for name in ["index.md", "index.html", "report.json", "flutter.png"] + pngs:
        f = out / name
        assert f.exists() and f.stat().st_size > 0, name
    assert (out / "fig02.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_every_figure_has_one_section_its_quotes_and_a_verdict(quick_report):
    md = (quick_report / "index.md").read_text()
    sections = re.split(r"^### ", md, flags=re.M)
    for n in range(2, 14):
        sec = [s for s in sections if s.startswith(f"Fig. {n}:")]
        assert len(sec) == 1, f"no single section for Fig. {n}"
        assert re.search(
            r"\*\*Verdict[^*]*: (reproduced|not reproduced|partly reproduced \(\d+ of \d+ checks "
            r"hold(; \d+ unverified)?\))\*\*",
            sec[0],
        ), f"Fig. {n} has no verdict line"
        assert "> **Paper, caption:**" in sec[0] and "> **Paper, text:**" in sec[0]
        assert f"Fig. {n} re-made: Fig. {n}" not in sec[0]
    for n in (4, 6, 7):  # the load models, each with its own verdict
        sec = [s for s in sections if s.startswith(f"Fig. {n}:")][0]
        assert len(re.findall(r"\*\*Verdict, ", sec)) == 2


def test_the_page_has_no_raw_latex_tags_or_external_references(quick_report):
    out = quick_report
    page = (out / "index.html").read_text()
    visible = re.sub(r"<svg.*?</svg>", "", page, flags=re.S)
    assert "$" not in visible and "\\text" not in visible and "\\dot" not in visible
    assert "&lt;sub" not in visible and "&lt;sup" not in visible
    assert "<script" not in page and "stylesheet" not in page and "@import" not in page
    assert page.count("<svg") > 10
    ids = re.findall(r'\bid="([^"]+)"', page)
    assert len(ids) == len(set(ids))
    refs = re.findall(r'(?:src|href)="([^"]+)"', page)
    assert any(r.endswith(".png") for r in refs)
    for r in refs:
        assert not re.match(r"^[a-z]+://", r), f"external reference {r}"
        if r.startswith("#"):
            assert r[1:] in ids, f"anchor {r} missing"
        elif not r.endswith(".md"):
            assert (out / r).resolve().exists(), f"{r} does not exist"
    md = (out / "index.md").read_text()
    assert "<sub>" not in md and "<sup>" not in md
    md_imgs = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    assert sorted(md_imgs) == sorted(r for r in refs if r.endswith(".png"))


def test_report_json_holds_the_numbers_the_verdicts_rest_on(quick_report):
    data = json.loads((quick_report / "report.json").read_text())
    figs = {f["figure"]: f for f in data["figures"]["figures"]}
    assert sorted(figs) == list(range(2, 14))
    # Figs. 12 and 13: the step load's deviation, and the saturated share of every bounded run
    for n in (12, 13):
        assert figs[n]["equivalent_step"]["h_0_m"] < 0
        for r in figs[n]["runs"].values():
            assert r["saturation"] is not None and 0 <= r["saturation"]["fraction"] <= 1
    assert set(figs[13]["thresholds"]) == {"LQR", "MBB"}
    # every linear run carries its growth-rate check
    r3 = figs[3]["runs"]["run"]
    assert r3["predicted"] == pytest.approx(1.318, abs=0.01)
    assert r3["rate_check"]["plant.alpha"]["agrees"] is True
    comp = data["comparison"]
    assert set(comp["sweeps"]) == {"velocity feedback", "LQR", "MBB", "FLC"}
    assert max(r["peak_u"] for r in comp["rows"] if r["law"] == "MBB") <= 1.0 + 1e-12
    for r in comp["rows"]:
        assert r["rms_u"] <= r["peak_u"] + 1e-12 and (r["law"] != "open loop" or r["peak_u"] == 0)


def test_bad_arguments_are_refused_with_a_message(capsys, tmp_path):
    assert main(["--stop", "0.1", "--out", str(tmp_path)]) == 2
    assert "--stop" in capsys.readouterr().err
    assert main(["--workers", "0", "--out", str(tmp_path)]) == 2
    assert "--workers" in capsys.readouterr().err
    assert wingflap_cli.main(["report", "--stop", "0.1", "--out", str(tmp_path)]) == 2
