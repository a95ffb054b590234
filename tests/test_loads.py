"""The paper's loads (wingflap.physics.loads) and the Disturbance FMU that outputs them.

Formulas are checked against values written out by hand from the paper's
definition; the FMU against wingflap.physics.loads at every communication point,
including the jump at t = t_0 + r t_p (right-continuous convention), and its
derivative outputs against finite differences of its value outputs.
"""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from wingflap.physics import loads


def test_blast_is_a_triangle_from_P_m_to_zero():
    t = np.array([-0.5, 0.0, 0.25, 0.5, 0.75, 1.0, 1.5])
    assert np.array_equal(loads.pulse(t, 100.0, 1.0, 1.0), [0, 100, 75, 50, 25, 0, 0])


@pytest.mark.parametrize("r", [1.5, 2.0])
def test_n_wave_jumps_back_to_zero_at_r_t_p(r):
    P_m, t_p, t_0 = 200.0, 0.4, 0.1
    tau = np.linspace(0, r * t_p, 9)[:-1]
    t = t_0 + tau
    assert np.allclose(loads.pulse(t, P_m, t_p, r, t_0), P_m * (1 - tau / t_p), rtol=1e-13)
    end = t_0 + r * t_p
    # left limit P_m (1 - r) just before the jump, 0 at and after it
    assert loads.pulse(end - 1e-6, P_m, t_p, r, t_0) == pytest.approx(P_m * (1 - r), abs=1e-3)
    assert loads.pulse(end, P_m, t_p, r, t_0) == 0.0
    assert loads.pulse(end + 1e-6, P_m, t_p, r, t_0) == 0.0
    # symmetric sonic boom: the negative peak mirrors the positive one
    if r == 2.0:
        assert loads.pulse(end - 1e-8, P_m, t_p, r, t_0) == pytest.approx(-P_m, rel=1e-6)
    assert np.allclose(loads.pulse_rate(t, P_m, t_p, r, t_0), -P_m / t_p)
    assert loads.pulse_rate(end, P_m, t_p, r, t_0) == 0.0


def test_jump_seen_at_a_time_accumulated_in_floating_point():
    t = sum([0.1] * 3)  # 0.30000000000000004, "the" communication point 0.3
    assert loads.pulse(t, 1.0, 0.15, 2.0) == 0.0
    assert loads.step_pulse(0.3 - 1e-12, 5.0, 0.3) == 5.0  # within TIME_TOL = 1 ns
    assert loads.step_pulse(0.3 - 1e-6, 5.0, 0.3) == 0.0


def test_step_pulse_and_sharp_edged_gust():
    t = np.array([0.0, 0.999, 1.0, 7.0])
    assert np.array_equal(loads.step_pulse(t, 3.0, 1.0), [0, 0, 3, 3])
    assert np.array_equal(loads.sharp_edged_gust(t, -2.0, 1.0), [0, 0, -2, -2])


def test_graded_gust_is_one_minus_cosine_over_the_gust_length():
    w_0, L_g, V = 4.0, 30.0, 120.0
    t_g = loads.gust_duration(L_g, V)
    assert t_g == 0.25
    t = np.array([-0.1, 0.0, t_g / 4, t_g / 2, 3 * t_g / 4, t_g, 2 * t_g])
    assert np.allclose(loads.graded_gust(t, w_0, t_g), [0, 0, 2, 4, 2, 0, 0], atol=1e-12)
    tt = np.linspace(0.001, t_g - 0.001, 50)
    fd = (loads.graded_gust(tt + 1e-7, w_0, t_g) - loads.graded_gust(tt - 1e-7, w_0, t_g)) / 2e-7
    assert np.allclose(loads.graded_gust_rate(tt, w_0, t_g), fd, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize(
    "bad, match",
    [
        (dict(kind=1, t_p=0.0), "t_p"),
        (dict(kind=1, r=2.5), "r = 2.5"),
        (dict(kind=4, L_g=-1.0), "L_g"),
        (dict(kind=4, V=0.0), "V"),
        (dict(kind=9), "kind = 9"),
        (dict(kind=2, P_m=np.nan), "P_m"),
    ],
)
def test_bad_load_parameters_are_named(bad, match):
    with pytest.raises(ValueError, match=match):
        loads.load(t=0.0, **{"kind": 1, **bad})


def disturbance(dist, params):
    path = str(dist / "Disturbance.fmu")
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier="Disturbance", instanceName="d")
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    for k, v in params.items():
        if k == "kind":
            s.setInteger([vr[k]], [v])
        else:
            s.setReal([vr[k]], [v])
    s.exitInitializationMode()
    return s, vr


OUTS = ["f_b", "f_b_dot", "w_G", "w_G_dot"]


@pytest.mark.parametrize(
    "params",
    [
        dict(kind=1, P_m=150.0, t_p=0.02, r=1.0, t_0=0.005),
        dict(kind=1, P_m=150.0, t_p=0.02, r=1.5, t_0=0.005),
        dict(kind=1, P_m=-80.0, t_p=0.02, r=2.0, t_0=0.0),
        dict(kind=2, P_m=60.0, t_0=0.01),
        dict(kind=3, w_0=2.0, t_0=0.01),
        dict(kind=4, w_0=3.0, L_g=3.0, V=100.0, t_0=0.005),
    ],
)
def test_disturbance_fmu_outputs_the_formulas_at_t_plus_h(dist, params):
    s, vr = disturbance(dist, params)
    h, n = 1e-3, 60
    got = [s.getReal([vr[o] for o in OUTS])]  # t = 0, before any step
    for k in range(n):
        s.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
        got.append(s.getReal([vr[o] for o in OUTS]))
    s.terminate()
    s.freeInstance()
    got = np.array(got)
    t = np.arange(n + 1) * h
    want = np.array(loads.load(params["kind"], t, **{k: v for k, v in params.items() if k != "kind"})).T
    assert np.allclose(got, want, rtol=1e-12, atol=1e-12)
    if params["kind"] == 1:  # the jump at t_0 + r t_p is a communication point here
        k_end = int(round((params["t_0"] + params["r"] * params["t_p"]) / h))
        assert got[k_end, 0] == 0.0 and got[k_end - 1, 0] != 0.0
        k0 = int(round(params["t_0"] / h))
        assert got[k0, 0] == params["P_m"]  # H(0) = 1
    # The derivative outputs are what first-order hold needs: f(t+h) = f + h f_dot
    # up to h^2 max|f''| / 2 on every step that contains no jump (t_k, t_k+1].
    kind, t_0 = params["kind"], params["t_0"]
    if kind == 1:
        breaks, curv = [t_0, t_0 + params["r"] * params["t_p"]], 0.0
    elif kind == 4:
        t_g = params["L_g"] / params["V"]
        breaks, curv = [t_0, t_0 + t_g], 0.5 * params["w_0"] * (2 * np.pi / t_g) ** 2
    else:
        breaks, curv = [t_0], 0.0
    ok = np.array([not any(t[k] + 1e-9 < b <= t[k + 1] + 1e-9 for b in breaks) for k in range(n)])
    col = 0 if kind in (1, 2) else 2
    pred = got[:-1, col] + h * got[:-1, col + 1]
    err = np.abs(pred - got[1:, col])[ok]
    assert err.max() <= 0.5 * h * h * curv + 1e-9
    assert ok.sum() >= n - len(breaks)


def test_disturbance_state_survives_a_restore(dist):
    s, vr = disturbance(dist, dict(kind=1, P_m=10.0, t_p=0.005, r=2.0))
    s.doStep(0.0, 0.002)
    state = s.getFMUstate()
    a = s.getReal([vr["f_b"]])[0]
    s.doStep(0.002, 0.005)
    assert s.getReal([vr["f_b"]])[0] != a
    s.setFMUstate(state)
    assert s.getReal([vr["f_b"]])[0] == a == pytest.approx(10.0 * (1 - 0.002 / 0.005))
    s.freeFMUstate(state)
    s.freeInstance()


@pytest.mark.parametrize(
    "params",
    [
        dict(kind=0),
        dict(kind=1, P_m=150.0, t_p=0.02, r=1.0, t_0=0.005),
        dict(kind=1, P_m=1.7, t_p=0.013, r=1.37, t_0=0.0031),
        dict(kind=1, P_m=-80.0, t_p=0.02, r=2.0),
        dict(kind=2, P_m=-60.0, t_0=0.01),
        dict(kind=3, w_0=2.0, t_0=0.01),
        dict(kind=4, w_0=3.0, L_g=3.0, V=100.0, t_0=0.005),
    ],
)
def test_scalar_load_function_equals_the_vectorised_load_bit_for_bit(params):
    """loads.load_function (what the FMU evaluates, plain floats) against loads.load
    (numpy) at communication points, accumulated times, times within TIME_TOL of
    the jumps and random times: every bit equal, the sign of zeros included."""
    kind = params["kind"]
    p = {k: v for k, v in params.items() if k != "kind"}
    t0 = p.get("t_0", 0.0)
    ends = [t0, t0 + p.get("r", 1.0) * p.get("t_p", 1.0), t0 + p.get("L_g", 1.0) / p.get("V", 1.0)]
    near = [e + d for e in ends for d in (-2e-9, -1e-9, -5e-10, 0.0, 5e-10, 2e-9)]
    t = np.concatenate(
        [
            np.arange(0, 0.1, 1e-3),
            np.cumsum(np.full(100, 1e-3)),
            near,
            np.random.default_rng(kind).uniform(-0.01, 0.1, 500),
        ]
    )
    f = loads.load_function(kind, **p)
    got = np.array([f(float(x)) for x in t])
    want = np.array(loads.load(kind, t, **p)).T
    assert np.array_equal(got.view(np.int64), want.view(np.int64))


@pytest.mark.parametrize(
    "bad, match",
    [
        (dict(kind=1, t_p=0.0), "t_p"),
        (dict(kind=1, r=2.5), "r = 2.5"),
        (dict(kind=4, L_g=-1.0), "L_g"),
        (dict(kind=4, V=0.0), "V"),
        (dict(kind=9), "kind = 9"),
        (dict(kind=2, P_m=np.nan), "P_m"),
        (dict(kind=3, t_0=np.inf), "t_0"),
    ],
)
def test_scalar_load_function_checks_its_parameters_once(bad, match):
    with pytest.raises(ValueError, match=match):
        loads.load_function(**{"kind": 1, **bad})


def test_disturbance_fmu_refuses_a_bad_parameter_at_initialisation(dist):
    with pytest.raises(Exception, match="fmi2ExitInitializationMode failed"):
        disturbance(dist, dict(kind=1, t_p=-1.0))
