"""wingflap report: the time-series measures against exact signals, the quoted captions
against the paper, and one --quick report (files, verdict lines, the comparison table,
the HTML's references)."""
from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from wingflap import control, model, report


# ------------------------------------------------------------- time-series measures

def _damped(sigma, omega=32.8, T=10.0, dt=1e-3, drift=0.0, offset=0.0):
    t = np.arange(0.0, T + dt / 2, dt)
    return t, offset + drift * t + 1e-3 * np.exp(sigma * t) * np.sin(omega * t + 0.3)


@pytest.mark.parametrize("sigma", [-1.5, -0.3, 0.0, 0.4, 1.3])
def test_growth_rate_recovers_the_exponent_of_a_damped_sine(sigma):
    t, x = _damped(sigma)
    g = report.growth_rate(t, x)
    assert g["sigma"] == pytest.approx(sigma, abs=0.01)


def test_growth_rate_ignores_a_quasi_static_ramp_and_offset():
    # the paper's pulse f = P_m (1 - t/t_p) gives a quasi-static ramp; a step gives an offset
    # far larger than the oscillation: the window line removes both
    t, x = _damped(-0.5, drift=-2e-3, offset=5e-3)
    assert report.growth_rate(t, x)["sigma"] == pytest.approx(-0.5, abs=0.01)
    # without the detrending the ramp would dominate: the plain half peak-to-peak is flat
    tc, amp = report.envelope(t, x)
    assert amp[-1] < 0.05 * amp[1]


def test_growth_rate_of_a_two_mode_signal_is_the_slowest_decay():
    t = np.arange(0.0, 10.0, 1e-3)
    x = np.exp(-3.0 * t) * np.sin(26 * t) + 0.2 * np.exp(-0.4 * t) * np.sin(33 * t)
    assert report.growth_rate(t, x, t0=3.0)["sigma"] == pytest.approx(-0.4, abs=0.02)


def test_stability_criterion_and_settling_time():
    t, x = _damped(-1.0, offset=2e-3)
    ok, _ = report.is_stable(t, x)
    assert ok
    # |x - x_end| <= 0.1 max|x - x_end|: the envelope 1e-3 e^{-t} against the largest
    # deviation (the first peak from the static value 2e-3 is ~3e-3)
    ts = report.settling_time(t, x)
    assert 0.5 < ts < math.log(30.0) + 0.1
    t, x = _damped(+0.2)
    assert report.is_stable(t, x)[0] is False
    assert report.settling_time(t, x) is None
    t, x = _damped(0.0)       # neutral: not stable
    assert report.is_stable(t, x)[0] is False


def test_envelope_refuses_a_run_shorter_than_a_window():
    with pytest.raises(ValueError, match="shorter than one envelope window"):
        report.envelope(np.arange(0, 0.1, 1e-3), np.zeros(100))


def test_eigen_boundary_of_the_open_loop_is_V_F():
    # the boundary search with K = 0 must land on wingflap.flutter's V_F (independent code)
    from wingflap import flutter
    V_F = flutter.flutter_speed(model.parameters(zeta_beta=report.PLANT_ZETA_BETA))
    k = report._eigen_boundary(lambda V: np.zeros(model.N_STATES), V_F, lo=0.8, hi=1.2, n=9)
    assert k == pytest.approx(1.0, abs=1e-4)
    # a velocity-feedback law that only adds damping near V_F moves it up, a little
    K = control.velocity_feedback_gain(6.0, 6.0)
    k6 = report._eigen_boundary(lambda V: K, V_F, lo=0.8, hi=1.2, n=9)
    assert 1.0 < k6 < 1.05


# ------------------------------------------------------------------- the quotes

PAPER = report.PAPER_FILE


@pytest.mark.skipif(not PAPER.exists(), reason="the paper text is not on this machine")
def test_captions_and_claims_are_verbatim_quotes_of_the_paper():
    text = PAPER.read_text()
    for n in range(2, 14):
        assert report.CAPTIONS[n] in text, f"Fig. {n} caption is not a verbatim quote"
        assert report.CLAIMS[n] in text, f"Fig. {n} claim is not a verbatim quote"
    assert "V_F = 457" in text


def test_every_figure_has_a_spec_caption_and_claim():
    assert [f.number for f in report.FIGURES] == list(range(2, 14))
    assert set(report.CAPTIONS) == set(report.CLAIMS) == set(range(2, 14))


# ------------------------------------------------------------ one quick report

@pytest.fixture(scope="module")
def quick_report(dist, tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    rc = report.main(["--quick", "--out", str(out), "--dist", str(dist)])
    assert rc == 0
    return out


def test_quick_report_writes_markdown_html_and_pngs(quick_report):
    out = quick_report
    for name in ["index.md", "index.html", "report.json", "flutter.png"] + \
            [f"fig{n:02d}.png" for n in range(2, 14)]:
        f = out / name
        assert f.exists() and f.stat().st_size > 0, name
    assert (out / "fig02.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_every_figure_section_has_its_verdict_line(quick_report):
    md = (quick_report / "index.md").read_text()
    sections = re.split(r"^### ", md, flags=re.M)
    for n in range(2, 14):
        sec = [s for s in sections if s.startswith(f"Fig. {n}\n")]
        assert len(sec) == 1, f"no section for Fig. {n}"
        assert re.search(rf"\*\*Verdict \(Fig\. {n}\): (reproduced|not reproduced|partly reproduced"
                         rf" \(\d+ of \d+ checks hold\))\.\*\*", sec[0]), f"Fig. {n} has no verdict line"
        assert report.CAPTIONS[n] in sec[0]
        assert "holds: **" in sec[0]


def test_comparison_table_has_all_four_controllers(quick_report):
    md = (quick_report / "index.md").read_text()
    comp = md.split("## 3. Controller comparison", 1)[1]
    table = comp.split("### The highest speed", 1)[0]
    laws = {line.split("|")[1].strip() for line in table.splitlines() if line.startswith("| ")}
    assert {"open loop", "velocity feedback", "LQR", "MBB", "FLC"} <= laws
    data = json.loads((quick_report / "report.json").read_text())
    sw = data["comparison"]["sweeps"]
    assert set(sw) == {"velocity feedback", "LQR", "MBB", "FLC"}
    # every row carries its numbers
    for r in data["comparison"]["rows"]:
        assert r["peak_u"] >= 0 and r["rms_u"] <= r["peak_u"] + 1e-12
        if r["law"] == "open loop":
            assert r["peak_u"] == 0
    # the MBB bound is respected in every run: |u| <= u_max
    assert max(r["peak_u"] for r in data["comparison"]["rows"] if r["law"] == "MBB") <= 1.0 + 1e-12


def test_linear_runs_agree_with_the_model_eigenvalues(quick_report):
    # the verdicts rest on the envelope rate; where the loop is linear and unstable (fast
    # growth dominates even 2 s runs) it must match max Re(lambda) of the model
    data = json.loads((quick_report / "report.json").read_text())
    fig3 = [f for f in data["figures"] if f["figure"] == 3][0]["runs"][0]
    assert fig3["sigma"]["plant.alpha"] == pytest.approx(fig3["predicted_re_lambda"], abs=0.1)


def test_html_references_only_files_that_exist(quick_report):
    out = quick_report
    page = (out / "index.html").read_text()
    assert "<script" not in page and "stylesheet" not in page
    refs = re.findall(r'(?:src|href)="([^"]+)"', page)
    assert any(r.endswith(".png") for r in refs)
    ids = set(re.findall(r'id="([^"]+)"', page))
    for r in refs:
        assert not re.match(r"^[a-z]+://", r), f"external reference {r}"
        if r.startswith("#"):
            assert r[1:] in ids, f"anchor {r} missing"
        else:
            assert (out / r).resolve().exists(), f"{r} does not exist"
    # the Markdown names the same images
    md_imgs = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", (out / "index.md").read_text())
    assert sorted(md_imgs) == sorted(r for r in refs if r.endswith(".png"))


def test_bad_stop_is_refused_with_a_message(capsys, tmp_path):
    assert report.main(["--stop", "0.1", "--out", str(tmp_path)]) == 2
    assert "--stop" in capsys.readouterr().err


def test_a_fast_growing_run_is_not_taken_for_a_decayed_one():
    # early windows of a fast-growing run lie far below its final amplitude: that is growth
    t, x = _damped(+6.0, T=5.0)
    g = report.growth_rate(t, x, t0=2.5)
    # (a growth of e^3 within one 0.5 s window biases the window maxima: ~6 % here)
    assert g["decayed"] is False and g["sigma"] == pytest.approx(6.0, rel=0.1)
    assert report.is_stable(t, x)[0] is False
    t, x = _damped(+10.0, T=5.0)        # e^25 over the second half: still a rate
    assert report.growth_rate(t, x, t0=2.5)["sigma"] == pytest.approx(10.0, rel=0.1)
    t, x = _damped(-6.0, T=5.0)
    assert report.growth_rate(t, x)["decayed"] is True
    assert report.is_stable(t, x)[0] is True
