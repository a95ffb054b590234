"""The digital-loop section (wingflap.report.digital_*): its sampled-data oracle against
closed forms, and against the co-simulation.

Closed forms (share no code with the oracle):
  * a scalar plant x' = a x + b u held over T: phi = e^(aT), gamma = b (e^(aT) - 1)/a,
    and u_j = -k x_(j-d): characteristic polynomials z - (phi - gamma k),
    z^2 - phi z + gamma k, z^3 - phi z^2 + gamma k (d = 0, 1, 2);
  * the servo's step response (zeta < 1): u = 1 - e^(-zeta w t) (cos w_d t +
    zeta/sqrt(1 - zeta^2) sin w_d t), u' = w/sqrt(1 - zeta^2) e^(-zeta w t) sin w_d t.
Co-simulation (the FMUs in C, the multi-rate master): the plant's states at the
controller's instants equal the oracle's loop map M^j w_0 to round-off (with a
delay, and with the Actuator FMU coupled as the master couples it), and the
co-simulated verdict on both sides of an eigenvalue boundary is the eigenvalues'.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from wingflap.physics import control, flutter, model
from wingflap.cosim import master
from wingflap.cosim import scenario as S
from wingflap.report import digital_linear as DL
from wingflap.report import digital_runs as R
from wingflap.report import digital_study as St
from wingflap.report import linear
from wingflap.report.signals import STABLE_RATE

P0 = model.parameters(zeta_beta=linear.PLANT_ZETA_BETA)
V_F = flutter.flutter_speed(P0)
MECH = ["plant.h", "plant.alpha", "plant.beta", "plant.h_dot", "plant.alpha_dot", "plant.beta_dot"]


@pytest.mark.parametrize("a", [3.0, -2.0])
def test_scalar_loop_closed_form(a):
    b, k, T = 2.0, 4.0, 0.05
    Phi, Gam = DL.zoh(np.array([[a]]), np.array([[b]]), T)
    phi, gam = math.exp(a * T), b * math.expm1(a * T) / a
    assert Phi[0, 0] == pytest.approx(phi, rel=1e-14)
    assert Gam[0, 0] == pytest.approx(gam, rel=1e-13)
    for d, poly in ((0, [1, -(phi - gam * k)]), (1, [1, -phi, gam * k]), (2, [1, -phi, 0, gam * k])):
        got = np.sort_complex(np.linalg.eigvals(DL.closed_loop(Phi, Gam, [k], d)))
        want = np.sort_complex(np.roots(poly).astype(complex))
        assert np.allclose(got, want, rtol=0, atol=1e-12), (d, got, want)


def test_servo_step_response_closed_form():
    sv = DL.Servo(2 * math.pi * 25.0, 0.7)
    A, B, n = DL.plant_servo(dict(P0, V=V_F), sv)
    w, z = sv.omega_n, sv.zeta
    wd = w * math.sqrt(1 - z * z)
    for T in (1e-3, 5e-3, 20e-3):
        _, Gam = DL.zoh(A, B, T)           # from rest, a unit command held over T
        u = 1 - math.exp(-z * w * T) * (math.cos(wd * T) + z / math.sqrt(1 - z * z) * math.sin(wd * T))
        du = w / math.sqrt(1 - z * z) * math.exp(-z * w * T) * math.sin(wd * T)
        assert Gam[n, 0] == pytest.approx(u, rel=1e-12)
        assert Gam[n + 1, 0] == pytest.approx(du, rel=1e-12)


def test_one_ms_sampled_loop_is_the_comparisons():
    """Wiring check: the oracle's delay-free 1 ms loop equals report.linear's sample-and-hold
    rate (another code path over the same model.discretize idea)."""
    K = control.velocity_feedback_gain(6.0, 6.0)
    p = dict(P0, V=1.003 * V_F)
    assert DL.rate(p, K, 1e-3) == pytest.approx(linear.closed_loop_rate(p, K, sampled_h=1e-3), abs=1e-9)


def test_master_coupling_converges_to_the_exact_servo_loop():
    """The master's coupling (servo's (u, u') at each step start, first-order hold into the plant)
    tends to the exact continuous coupling at second order in the master step."""
    p = dict(P0, V=1.5 * V_F)
    K = control.lqr_design(p).K_state
    sv = DL.Servo(2 * math.pi * 50.0, 0.7)
    exact = DL.loop_matrix(p, K, 8e-3, 0, sv)
    err = [np.max(np.abs(DL.loop_matrix(p, K, 8e-3, 0, sv, coupled_at=h) - exact)) for h in (1e-3, 5e-4, 2.5e-4)]
    for e1, e2 in zip(err, err[1:]):
        assert 3.0 < e1 / e2 < 9.0, err


def test_lqr_gain_cache_is_the_design():
    law = DL.LinearLaw("lqr", (1.0, 1e-6))
    p = dict(P0, V=1.1 * V_F)
    assert np.array_equal(law.gain(p, V_F), control.lqr_design(p, q_disp=1.0, r_u=1e-6).K_state)
    band = DL.LinearLaw("band", (1.0, 1e-6, 10.0))
    assert np.allclose(band.gain(p, V_F), 10 * law.gain(p, V_F), rtol=1e-15, atol=0)


# ------------------------------------------------------------------ against the co-simulation

@pytest.fixture(scope="module")
def dist(native_dist):
    return native_dist(["WingFlap", "VelocityFeedback", "LQR", "Actuator"])


def _states_at_samples(law_name, setup, k, stop, dist):
    law = _law(law_name)
    d = R.scenario_dict(law_name, law, setup, k * V_F, stop)
    d["record"] = MECH
    res = master.run(S.from_dict(d, dist=dist), plot=False)
    r = int(round(setup.T / R.MASTER_STEP))
    idx = np.arange(0, len(res.time), r)
    return res.time[idx], np.column_stack([res[v][idx] for v in MECH]), d["parameters"]["h_0"]


def _law(name):
    if name == "velocity feedback":
        return {"fmu": "VelocityFeedback", "inputs": [("h_dot", "h_dot"), ("alpha_dot", "alpha_dot")],
                "parameters": {"g_h": 6.0, "g_alpha": 6.0}, "linear": DL.LinearLaw("vf", (6.0, 6.0)), "bounded": False}
    return {"fmu": "LQR", "inputs": [(f"x[{i}]", f"x[{i}]") for i in range(1, 11)],
            "parameters": {"q_disp": 1.0, "r_u": 1e-6}, "linear": DL.LinearLaw("lqr", (1.0, 1e-6)), "bounded": False}


@pytest.mark.parametrize("law_name, setup, k", [
    ("LQR", R.Setup(200.0, 1), 1.2),
    ("velocity feedback", R.Setup(50.0, 2, 25.0), 1.0),
])
def test_cosimulation_is_the_sampled_data_loop(dist, law_name, setup, k):
    t, X, h_0 = _states_at_samples(law_name, setup, k, 0.6, dist)
    p = dict(P0, V=k * V_F, h_0=h_0)
    lin = _law(law_name)["linear"]
    M = DL.loop_matrix(p, lin.gain(p, V_F), setup.T, setup.delay, setup.servo,
                       R.MASTER_STEP if setup.servo else None)
    w = np.zeros(M.shape[0])
    w[:DL.N_AERO] = model.initial_state(p)[:DL.N_AERO]
    want = []
    for _ in t:
        want.append(w[:6].copy())
        w = M @ w
    want = np.array(want)
    scale = np.max(np.abs(want), axis=0)
    err = np.max(np.abs(X - want) / scale)
    print(f"{law_name}, {setup.label()}: max error / peak {err:.2e}")
    assert err < 1e-9


def test_cosimulated_verdict_matches_the_eigenvalues(dist):
    """Either side of the eigenvalue speed where the loop's rate is the criterion's
    (-0.05 1/s), by +-0.04 1/s: the co-simulation says stable below, unstable above,
    and its measured sigma is the eigenvalue rate to the section's tolerance."""
    law_name, setup = "velocity feedback", R.Setup(50.0, 1)
    lin = _law(law_name)["linear"]
    k_s = DL.boundary(lin, V_F, setup.T, setup.delay, target=STABLE_RATE - 0.04)
    k_u = DL.boundary(lin, V_F, setup.T, setup.delay, target=STABLE_RATE + 0.04)
    assert k_s < k_u
    spec = {law_name: _law(law_name)}
    (f,) = R.search([(law_name, setup)], spec, V_F, [k_s, k_u], 0, 10.0, dist, 1)
    assert f["stable_up_to"] == k_s and f["first_unstable"] == k_u
    (a,) = St.agreement(spec, V_F, [(law_name, setup)], [f],
                        {law_name: {"points": {setup.label(): {"at_criterion": DL.boundary(
                            lin, V_F, setup.T, setup.delay, target=STABLE_RATE)}}}})
    assert a["agrees"], a
    for r in f["runs"]:
        assert r["sigma_alpha"] == pytest.approx(r["eigen_rate"], abs=St.AGREE_TOL)


def test_boundary_text_and_ranges():
    assert St.fmt_b(None) == "> 2.5" and St.fmt_b(0.5) == "< 0.5" and St.fmt_b(1.01234) == "1.0123"
    assert St.fmt_cosim({"stable_up_to": None, "first_unstable": 0.5}) == "< 0.5"
    assert St.keeps_from([(50, 1.001), (100, 1.0095), (200, 1.01)], 0.01) == 100
    assert St.keeps_from([(50, 1.001), (100, 1.002)], 0.01) is None
    with pytest.raises(ValueError, match="delay"):
        DL.closed_loop(np.eye(1), np.ones(1), [1.0], -1)
    with pytest.raises(ValueError, match="whole multiple"):
        DL.loop_matrix(dict(P0, V=V_F), np.zeros(10), 2.5e-3, 0, DL.Servo(100.0, 0.7), coupled_at=1e-3)


def test_section_builds_and_renders(native_dist, tmp_path, monkeypatch):
    """The section end to end on tiny grids (wiring: build, tables, plots, Markdown, HTML, JSON)."""
    from wingflap.report import render, section_digital
    from wingflap.report.context import Context
    from wingflap.results.run import write_json
    folder = native_dist(["WingFlap", "VelocityFeedback", "LQR", "MBB", "FuzzyPD", "Actuator"])
    tiny = St.Grids((100.0, 1000.0), (25.0,), (1000.0,), (0,), ((1000.0, 0, 25.0),), (0.9, 1.0, 1.05), 1, 11)
    monkeypatch.setattr(St, "grids", lambda quick: tiny)
    ctx = Context(out=tmp_path, quick=True, stop=3.0, dist=folder, workers=1)
    ctx.found["V_F"] = V_F
    s = section_digital.build(ctx)
    s.number = 1
    page = {"title": "t", "subtitle": "s", "intro": [], "sections": [s]}
    md = render.render("md", page)
    html = render.render("html", page)
    assert "## 1. The digital loop" in md and "Table D-LQR." in md and "digital_rates.png" in html
    assert (tmp_path / "digital_rates.png").stat().st_size > 0 and (tmp_path / "digital_servo.png").stat().st_size > 0
    assert len(s.data["cosim"]) == 4 * 2 and s.data["agreement"]["points"] == 4
    write_json(tmp_path / "d.json", s.data)
    for law in R.LAWS:
        assert s.data["readings"][law][:1].isupper() and s.data["readings"][law].endswith(".")
