"""The report's model-side numbers (wingflap.report.linear, .runs, .studies) against
independent results: closed forms, wingflap.physics.flutter, scipy's eigenvalues of the
sampled loop, the statics of a spring."""

from __future__ import annotations

import numpy as np
import pytest

from wingflap import units as U
from wingflap.physics import control, flutter, model
from wingflap.report import linear, runs, studies

P0 = model.parameters(zeta_beta=linear.PLANT_ZETA_BETA)
V_F = flutter.flutter_speed(P0)


def test_eigen_boundary_of_the_open_loop_is_V_F():
    # the boundary search with K = 0 lands on wingflap.physics.flutter's V_F (independent code)
    k = linear.eigen_boundary(lambda V: np.zeros(model.N_STATES), V_F, lo=0.8, hi=1.2, n=9)
    assert k == pytest.approx(1.0, abs=1e-4)
    K = control.velocity_feedback_gain(6.0, 6.0)
    assert 1.0 < linear.eigen_boundary(lambda V: K, V_F, lo=0.8, hi=1.2, n=9) < 1.05


def test_static_response_to_a_plunge_load_is_the_spring_alone():
    # with f_b on the plunge equation only, the static state is h = F/K_h, alpha = beta = 0
    # at every speed (Q = V alpha + ... carries no h): the closed form of a spring
    F = U.to_si("1 lbf/ft", "N/m")
    for k in (0.5, 0.8753, 1.0):
        s = linear.static_response(dict(P0, V=k * V_F), F)
        assert s["h"] == pytest.approx(F / P0["K_h"], rel=1e-10)
        assert abs(s["alpha"]) < 1e-12 and abs(s["beta"]) < 1e-12
    # a uniform pressure pitches the section nose up (resultant aft of the EA: a < 0),
    # and the lift of that pitch takes more of the load as V grows: h falls, alpha rises
    u = [linear.static_response(dict(P0, f_b_distribution=1, V=k * V_F), F) for k in (0.8753, 0.9628, 1.0)]
    assert u[0]["alpha"] > 0 and all(np.diff([x["h"] for x in u]) < 0) and all(np.diff([x["alpha"] for x in u]) > 0)


def test_the_sampled_rate_is_the_log_of_the_discrete_eigenvalue():
    # closed_loop_rate(sampled_h) against scipy.linalg.expm of the closed loop's
    # zero-order-hold discretisation written out here
    import scipy.linalg

    p = dict(P0, V=V_F)
    K = control.lqr_design(P0, V=V_F).K_state[:8]
    pl = model.state_space(p)
    A, B, h = pl.A[:8, :8], pl.B[:8, :1], 1e-3
    E = scipy.linalg.expm(np.block([[A, B], [np.zeros((1, 9))]]) * h)
    Phi, G = E[:8, :8], E[:8, 8:]
    ref = np.log(np.max(np.abs(np.linalg.eigvals(Phi - G @ K[None, :])))) / h
    assert linear.closed_loop_rate(p, K, sampled_h=h) == pytest.approx(ref, abs=1e-9)


def test_rate_feedback_cannot_stabilise_above_flutter_but_pitch_and_rate_can():
    # Fig. 12's argument: at 1.0219 V_F no pair of rate gains is stable, a displacement
    # and its rate is. The search's best point is checked with plain eigenvalues.
    p = dict(P0, V=1.0219 * V_F)
    rates = linear.best_two_gain_rate(p, ("h_dot", "alpha_dot"))
    pitch = linear.best_two_gain_rate(p, ("alpha", "alpha_dot"))
    assert rates["rate"] > 0.3 and pitch["rate"] < -1.0
    K = linear.two_gain_K(("alpha", "alpha_dot"), pitch["gains"])
    ev = np.linalg.eigvals(control.closed_loop_matrix(model.state_space(p), K[:8]))
    assert np.max(ev.real) == pytest.approx(pitch["rate"], abs=1e-9)
    # the highest speed rate gains reach lies just above V_F (velocity feedback: 1.0065)
    assert 1.0065 < studies.highest_speed_two_gains(P0, V_F, studies.RATE_PAIR, steps=6) < 1.01


def test_mbb_band_gain_is_the_riccati_gain_times_u_max_over_delta():
    class Inst:
        def __init__(self, name, params):
            self.parameters = params
            self.model = type("M", (), {"model_name": name, "variables": {}})()

    p = dict(P0, V=V_F)
    base = {k: p[k] for k in model.PARAMETER_NAMES}
    mbb = Inst("MBB", dict(base, q_disp=1.0, q_vel=0.0, q_lag=0.0, r_u=1e-6, u_max=1.0, delta=0.1, mode=0, design=0))
    v = type("V", (), {"fmus": {"plant": Inst("WingFlap", base), "c": mbb}})()
    law = linear.law_of(v)
    K = control.lqr_design(P0, V=V_F).K_state
    assert law.kind == "MBB" and law.bound == 1.0
    assert np.allclose(law.K, 10.0 * K, rtol=1e-12, atol=0)
    mbb.parameters["mode"] = 1  # a dead zone has no linear band
    assert linear.law_of(v).K is None


def test_rate_agreement_tolerance():
    assert runs.rates_agree(-1.0, -1.05) is True
    assert runs.rates_agree(-0.438, -1.148) is False  # the old Fig. 6 run
    assert runs.rates_agree(None, -1.0) is None and runs.rates_agree(-1.0, None) is None
