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

from wingflap.cosim import master
from wingflap.cosim import scenario as S
from wingflap.physics import control, flutter, model
from wingflap.report import digital_linear as DL
from wingflap.report import digital_runs as R
from wingflap.report import digital_study as St
from wingflap.report import digital_thresholds as TH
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
        _, Gam = DL.zoh(A, B, T)  # from rest, a unit command held over T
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
        return {
            "fmu": "VelocityFeedback",
            "inputs": [("h_dot", "h_dot"), ("alpha_dot", "alpha_dot")],
            "parameters": {"g_h": 6.0, "g_alpha": 6.0},
            "linear": DL.LinearLaw("vf", (6.0, 6.0)),
            "bounded": False,
        }
    return {
        "fmu": "LQR",
        "inputs": [(f"x[{i}]", f"x[{i}]") for i in range(1, 11)],
        "parameters": {"q_disp": 1.0, "r_u": 1e-6},
        "linear": DL.LinearLaw("lqr", (1.0, 1e-6)),
        "bounded": False,
    }


@pytest.mark.parametrize(
    "law_name, setup, k",
    [
        ("LQR", R.Setup(200.0, 1), 1.2),
        ("velocity feedback", R.Setup(50.0, 2, 25.0), 1.0),
    ],
)
def test_cosimulation_is_the_sampled_data_loop(dist, law_name, setup, k):
    t, X, h_0 = _states_at_samples(law_name, setup, k, 0.6, dist)
    p = dict(P0, V=k * V_F, h_0=h_0)
    lin = _law(law_name)["linear"]
    M = DL.loop_matrix(p, lin.gain(p, V_F), setup.T, setup.delay, setup.servo, R.MASTER_STEP if setup.servo else None)
    w = np.zeros(M.shape[0])
    w[: DL.N_AERO] = model.initial_state(p)[: DL.N_AERO]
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
    (a,) = St.agreement(
        spec,
        V_F,
        [(law_name, setup)],
        [f],
        {
            law_name: {
                "points": {
                    setup.label(): {"at_criterion": DL.boundary(lin, V_F, setup.T, setup.delay, target=STABLE_RATE)}
                }
            }
        },
    )
    assert a["agrees"], a
    for r in f["runs"]:
        assert r["sigma_alpha"] == pytest.approx(r["eigen_rate"], abs=St.AGREE_TOL)


def test_boundary_text_and_ranges():
    assert St.fmt_b(None) == "> 2.5" and St.fmt_b(0.5) == "< 0.5" and St.fmt_b(1.01234) == "1.0123"
    assert St.fmt_cosim({"stable_up_to": None, "first_unstable": 0.5}) == "< 0.5"
    iv = TH.intervals(lambda x: x < 3.0 or 5.0 < x < 7.0, 1.0, 10.0, 21, xtol=1e-3)
    assert len(iv) == 2 and iv[0][0] == 1.0 and iv[1][1] != 10.0
    assert np.allclose([iv[0][1], iv[1][0], iv[1][1]], [3.0, 5.0, 7.0], rtol=0, atol=5e-4), iv
    assert TH.intervals(lambda x: x > 4.0, 1.0, 10.0, 21)[-1][1] == 10.0
    assert TH.fmt_set([(83.17, 1000.0)], 50.0, 1000.0) == "from 83.2 Hz"
    assert TH.fmt_set([(50.0, 1000.0)], 50.0, 1000.0) == "at every rate from 50 Hz"
    assert TH.fmt_set([(50.0, 54.49)], 50.0, 1000.0) == "up to 54.5 Hz"
    assert TH.fmt_set([(50.0, 54.49), (73.18, 261.01)], 50.0, 1000.0) == "at 50-54.5 Hz and 73.2-261.0 Hz"
    assert TH.fmt_set([], 4.0, 200.0, "f_n") == "at no f_n in 4-200 Hz"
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


# ------------------------------------------------------------------ the bisected thresholds, recomputed


def _independent_rho(k: float, f_s: float, delay: int) -> float:
    """Spectral radius of the LQR's sampled-data loop at k V_F, f_s Hz, `delay` samples, built
    here from scipy.signal.cont2discrete (zero-order hold) and numpy's eigenvalues, not from the
    report's digital_linear: x_(j+1) = Ad x_j + Bd u_(j-d), u_j = -K x_j."""
    import scipy.signal

    p = dict(P0, V=k * V_F)
    ss = model.state_space(p)
    A, B = ss.A[:8, :8], ss.B[:8, :1]
    K = control.lqr_design(p, q_disp=1.0, r_u=1e-6).K_state[:8]
    Ad, Bd, *_ = scipy.signal.cont2discrete((A, B, np.eye(8), np.zeros((8, 1))), 1.0 / f_s, method="zoh")
    if delay == 0:
        M = Ad - Bd @ K[None, :]
    else:
        M = np.block(
            [
                [Ad, np.zeros((8, delay - 1)), Bd],
                [-K[None, :], np.zeros((1, delay))],
                [np.zeros((delay - 1, 8)), np.eye(delay - 1), np.zeros((delay - 1, 1))],
            ]
        )
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def _root(k, delay, a, b):
    import scipy.optimize

    return scipy.optimize.brentq(lambda f: _independent_rho(k, f, delay) - 1.0, a, b, xtol=1e-6)


LQR_LIN = DL.LinearLaw("lqr", (1.0, 1e-6))


def test_lqr_keep_threshold_is_the_independent_loops():
    """The rate from which the LQR with one sample of delay keeps 90 % of its margin (its
    continuous loop is stable to 2.5 V_F: margin 1.5, kept when the boundary is >= 2.35 V_F),
    against the rate at which the independently built loop reaches rho = 1 at 2.35 V_F."""
    with DL.one_blas_thread():
        t = TH.rate_thresholds(LQR_LIN, V_F, None, 1, St.KEEP, 41)
    assert t["keep_V"] == pytest.approx(2.35, abs=1e-12)
    ((a, b),) = t["keeps"]
    assert b == 1000.0
    f_star = _root(2.35, 1, 240.0, 290.0)
    print(f"LQR, delay 1: keeps 90 % from {a:.4f} Hz (bisected), independent {f_star:.4f} Hz")
    assert abs(a - f_star) <= TH.XTOL_HZ / 2 + 1e-4
    # what it means: just above, stable at every speed up to 2.35 V_F; just below, unstable there
    assert all(_independent_rho(k, f_star + 0.5, 1) < 1 for k in np.arange(0.5, 2.351, 0.05))
    assert _independent_rho(2.35, f_star - 0.5, 1) > 1


def test_lqr_two_sample_stability_at_half_v_f_is_a_window():
    """With two samples of delay the LQR at 0.5 V_F is unstable up to ~54.5 Hz, stable in a
    window up to ~73.2 Hz, unstable again up to ~261 Hz: the report's intervals against the
    independently built loop's rho = 1 crossings."""
    with DL.one_blas_thread():
        t = TH.rate_thresholds(LQR_LIN, V_F, None, 2, St.KEEP, 41)
    dead = t["dead"]
    assert len(dead) == 2 and dead[0][0] == 50.0, dead
    want = [_root(0.5, 2, 50.0, 60.0), _root(0.5, 2, 65.0, 80.0), _root(0.5, 2, 200.0, 300.0)]
    print(f"LQR, delay 2, unstable at 0.5 V_F: {dead}; independent edges {want}")
    assert np.allclose([dead[0][1], dead[1][0], dead[1][1]], want, rtol=0, atol=TH.XTOL_HZ / 2 + 1e-4)
    assert _independent_rho(0.5, 0.5 * (want[0] + want[1]), 2) < 1 < _independent_rho(0.5, 100.0, 2)
