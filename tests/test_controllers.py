"""Controller FMUs of the pythonfmu flavour (dist/pythonfmu/) in closed loop with the
native plant FMU, and the laws.

Every closed-loop number is measured twice, independently: from the eigenvalues
of the linear model (wingflap.physics.model, continuous A - B K and the exact sampled-data
loop Phi - Gamma0 K of the co-simulation) and from a co-simulation of
WingFlap.fmu with the controller FMU through fmpy (a short Python loop, step
h = 1 ms: plant outputs at t -> controller -> u held over [t, t + h]).
Decay rates are fitted to the envelope of the pitch response (log of its peaks).
"""

from __future__ import annotations

import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from raw_fmi import RawSlave

from wingflap.physics import control, model

H = 1e-3
CONTROLLERS = ("VelocityFeedback", "LQR", "MBB", "FLC", "Disturbance")
PAPER = [f"x[{k}]" for k in range(1, 11)]


# ------------------------------------------------------------------ helpers


@pytest.fixture(scope="module")
def v_flutter() -> float:
    """Bending-torsion flutter speed (m/s) of Table 1 (wingflap.physics.flutter, eigenvalues)."""
    try:
        from wingflap.physics.flutter import flutter_speed

        return flutter_speed(model.default_parameters())
    except ImportError:  # local bisection on the low-frequency (< 80 rad/s) modes

        def growth(V):
            ev = model.eigenvalues(V=V)
            return max(e.real for e in ev if 0 < abs(e.imag) < 80)

        lo, hi = 100.0, 150.0
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if growth(mid) > 0 else (mid, hi)
        return lo


class Fmu:
    """An instantiated FMU2Slave with name-based get/set."""

    def __init__(self, path: Path, name: str, params: dict | None = None, logs=None):
        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        self.md = md
        logs = logs if logs is not None else []
        self.logs = logs
        self.slave = FMU2Slave(
            guid=md.guid,
            unzipDirectory=extract(str(path)),
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.slave.instantiate(loggingOn=False)
        self.slave.setupExperiment(startTime=0.0)
        self.slave.enterInitializationMode()
        for k, v in (params or {}).items():
            self.set(k, v)
        self.slave.exitInitializationMode()

    def set(self, name, value):
        if self.types[name] == "Integer":
            self.slave.setInteger([self.vr[name]], [int(value)])
        else:
            self.slave.setReal([self.vr[name]], [float(value)])

    def get(self, names):
        return np.array(self.slave.getReal([self.vr[n] for n in names]))

    def close(self):
        self.slave.terminate()
        self.slave.freeInstance()


def cosim(plant_fmu, ctrl_fmu, plant_params, ctrl_params, inputs, n_steps, name="c"):
    """Co-simulate plant + memoryless controller; returns t, the plant outputs
    alpha (rad) and every u (N.m/m) applied."""
    plant = Fmu(plant_fmu, f"plant_{name}", plant_params)
    ctrl = Fmu(ctrl_fmu, f"ctrl_{name}", ctrl_params) if ctrl_fmu else None
    t = np.arange(n_steps + 1) * H
    alpha = np.empty(n_steps + 1)
    us = np.empty(n_steps)
    for k in range(n_steps):
        y = plant.get(inputs + ["alpha"])
        alpha[k] = y[-1]
        if ctrl:
            ctrl.slave.setReal([ctrl.vr[n] for n in inputs], list(y[:-1]))
            u = ctrl.get(["u"])[0]
        else:
            u = 0.0
        us[k] = u
        plant.set("u", u)
        plant.slave.doStep(currentCommunicationPoint=t[k], communicationStepSize=H)
        if ctrl:
            ctrl.slave.doStep(currentCommunicationPoint=t[k], communicationStepSize=H)
    alpha[-1] = plant.get(["alpha"])[0]
    plant.close()
    if ctrl:
        ctrl.close()
    return t, alpha, us


def envelope_rate(t, y, t_from):
    """Slope (1/s) of log|peaks| of y for t >= t_from (parabolic peak refinement).
    Positive: decay. A least-squares line through the peaks of |y|."""
    a = np.abs(y)
    i = np.where((a[1:-1] > a[:-2]) & (a[1:-1] >= a[2:]))[0] + 1
    i = i[t[i] >= t_from]
    assert len(i) >= 6, "too few peaks to fit an envelope"
    y0, y1, y2 = np.log(a[i - 1]), np.log(a[i]), np.log(a[i + 1])
    d = 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)
    tp = t[i] + d * (t[1] - t[0])
    lp = y1 - 0.25 * (y0 - y2) * d
    return -np.polyfit(tp, lp, 1)[0]


def sampled_decay(plant: model.Plant, K8) -> float:
    """Decay rate (1/s) of the exact sampled-data loop x+ = (Phi - Gamma0 b K) x."""
    Phi, G0, _ = model.discretize(plant.A[:8, :8], plant.B[:8, :1], H)
    z = np.linalg.eigvals(Phi - G0 @ np.atleast_2d(K8))
    return -np.max(np.log(np.abs(z))) / H


def plant_param_dict(V, **extra):
    p = {"V": V, "alpha_0": 0.01}
    p.update(extra)
    return p


# --------------------------------------------------------- FMU quality checks


@pytest.mark.parametrize("name", CONTROLLERS)
def test_fmpy_validate_reports_no_problems(pythonfmu_dist, name):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(pythonfmu_dist / f"{name}.fmu")) == []


def test_model_description_units_and_dependencies(pythonfmu_dist):
    lqr = read_model_description(str(pythonfmu_dist / "LQR.fmu"))
    by = {v.name: v for v in lqr.modelVariables}
    assert by["u"].unit == "N.m/m" and by["K_h"].unit == "N/m2" and by["V"].unit == "m/s"
    assert float(by["V"].start) == pytest.approx(model.default_parameters()["V"], rel=1e-15)
    (out,) = lqr.outputs
    assert out.variable.name == "u"
    assert sorted(v.name for v in out.dependencies) == sorted(PAPER)  # feedthrough from all 10
    vf = read_model_description(str(pythonfmu_dist / "VelocityFeedback.fmu"))
    assert {v.name for v in vf.outputs[0].dependencies} == {"h_dot", "alpha_dot"}
    assert {v.name: v.unit for v in vf.modelVariables}["g_h"] == "N.s/m"
    dis = read_model_description(str(pythonfmu_dist / "Disturbance.fmu"))
    assert [o.variable.name for o in dis.outputs] == ["f_b", "f_b_dot", "w_G", "w_G_dot"]
    assert all(o.dependencies == [] for o in dis.outputs)  # a source: no input
    assert {v.name: v.unit for v in dis.modelVariables}["f_b_dot"] == "N/m/s"
    with zipfile.ZipFile(pythonfmu_dist / "Disturbance.fmu") as z:
        xml = z.read("modelDescription.xml").decode()
    assert "<InitialUnknowns>" in xml
    assert dis.generationDateAndTime.endswith("Z") and dis.coSimulation.canGetAndSetFMUstate


@pytest.mark.parametrize("name", ["LQR", "Disturbance"])
def test_fmu_state_round_trip_through_fmpy(pythonfmu_dist, name):
    """Get/set and (de)serialise the FMU state; the LQR's u depends on its inputs,
    the disturbance's outputs on its time (pythonfmu stores the state as JSON)."""
    params = {"kind": 1, "r": 1.5, "t_p": 0.01} if name == "Disturbance" else {}
    f = Fmu(pythonfmu_dist / f"{name}.fmu", "state", params)
    outs = [o.variable.name for o in f.md.outputs]
    ins = [v.name for v in f.md.modelVariables if v.causality == "input"]
    if ins:
        f.slave.setReal([f.vr[n] for n in ins], list(np.linspace(0.01, 0.1, len(ins))))
    f.slave.doStep(0.0, 0.004)
    before = f.get(outs)
    state = f.slave.getFMUstate()
    blob = f.slave.serializeFMUstate(state)
    if ins:
        f.slave.setReal([f.vr[n] for n in ins], [1.0] * len(ins))
    f.slave.doStep(0.004, 0.01)
    assert not np.allclose(f.get(outs), before)
    f.slave.setFMUstate(state)
    assert np.array_equal(f.get(outs), before)
    f.slave.doStep(0.004, 0.01)
    restored = f.slave.deSerializeFMUstate(blob)
    f.slave.setFMUstate(restored)
    assert np.array_equal(f.get(outs), before)
    f.slave.freeFMUstate(state)
    f.slave.freeFMUstate(restored)
    f.close()


@pytest.mark.parametrize("name", CONTROLLERS)
def test_loads_and_steps_in_libcosimpy(pythonfmu_dist, name):
    from wingflap.check.checks import check_cosim

    r = check_cosim(pythonfmu_dist / f"{name}.fmu")
    assert r.status == "pass", r.detail


def test_c_host_with_the_python_preload_recipe(pythonfmu_dist, tmp_path):
    """The repo's plain C host (wingflap/fmi/host/fmi2_host.c via wingflap.check.checks) runs the
    LQR FMU (numpy + scipy's LAPACK inside) with LD_PRELOAD=libpython3.11.so,
    PYTHONHOME and PYTHONPATH: instantiate, initialise, step, state round trips,
    reset, two instances. Short run (0.05 s) to keep the test fast."""
    from wingflap.check import checks as check

    fmu = pythonfmu_dist / "LQR.fmu"
    md = check.model_description(fmu)
    unpacked = tmp_path / "LQR"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(unpacked)
    spec = check.host_spec(unpacked, md)
    spec = "\n".join("time 0.0 0.05 0.001" if ln.startswith("time ") else ln for ln in spec.splitlines())
    (tmp_path / "lqr.spec").write_text(spec + "\n")
    env = check.python_preload_env()
    assert "libpython3.11.so" in env["LD_PRELOAD"]
    p = subprocess.run(
        [str(check.build_host(tmp_path)), str(tmp_path / "lqr.spec")],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    lines = p.stdout.strip().splitlines()
    assert lines and lines[-1].startswith("PASS"), p.stdout[-2000:] + p.stderr[-2000:]
    assert not [ln for ln in lines if ln.startswith("FAIL")]
    # The host ends pythonfmu runs with _Exit (spec line quick_exit 1): pythonfmu
    # 0.7.0's exit-time interpreter teardown would corrupt the heap (docs/models/pythonfmu.md).
    assert p.returncode == 0, p.stderr[-500:]


def test_bad_parameter_is_refused_and_named(pythonfmu_dist):
    """A non-physical plant parameter in the LQR: the call fails (pythonfmu 0.7.0
    reports every Python exception as fmi2Fatal) and the log names the parameter."""
    rs = RawSlave(str(pythonfmu_dist / "LQR.fmu"), "bad")
    md, s, messages, cb = rs.md, rs.fmu, rs.log, rs.cb
    s.instantiate(loggingOn=True, callbacks=cb)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setReal([{v.name: v.valueReference for v in md.modelVariables}["m"]], [-1.0])
    with pytest.raises(Exception, match="fmi2ExitInitializationMode failed"):
        s.exitInitializationMode()
    s.freeInstance()
    assert any(status == 3 and "parameter m = -1.0 must be > 0" in m for status, m in messages), messages


# ------------------------------------------------------------------ the laws


def test_lqr_gain_on_the_paper_vector_is_exact_on_its_range(v_flutter):
    d = control.lqr_design(V=1.05 * v_flutter)
    assert np.allclose(d.K10 @ d.paper_map, d.K8, rtol=1e-10, atol=1e-9 * np.abs(d.K8).max())
    # The Riccati residual vanishes and the loop is stable (Riccati optimality).
    X, A, b = d.P8, d.A8, d.B8
    res = A.T @ X + X @ A - np.outer(X @ b, b @ X) / d.R + d.Q8
    assert np.abs(res).max() < 1e-8 * np.abs(X).max() * np.abs(A).max()
    assert control.decay_rate(d.closed_loop_eigenvalues) > 0
    # The paper vector is not minimal: rank 8 (A_i = (b/pi) T12 B_i).
    assert np.linalg.matrix_rank(d.paper_map) == 8


def test_lqr_fmu_gives_minus_k10_x10(pythonfmu_dist, v_flutter):
    f = Fmu(pythonfmu_dist / "LQR.fmu", "lqr", {"V": 1.05 * v_flutter, "u_max": 0.0})
    d = control.lqr_design(V=1.05 * v_flutter)
    rng = np.random.default_rng(1)
    for _ in range(3):
        x10 = rng.normal(size=10) * 0.01
        f.slave.setReal([f.vr[n] for n in PAPER], list(x10))
        assert f.get(["u"])[0] == pytest.approx(-d.K10 @ x10, rel=1e-12)
    f.close()
    g = Fmu(pythonfmu_dist / "LQR.fmu", "lqr_sat", {"V": 1.05 * v_flutter, "u_max": 1.0})
    g.slave.setReal([g.vr[n] for n in PAPER], [0.1] * 10)
    assert abs(g.get(["u"])[0]) == pytest.approx(1.0)
    g.close()


def test_lqr_turns_growing_flutter_into_decay_measured_in_cosimulation(pythonfmu_dist, plant_fmu, v_flutter):
    V = 1.05 * v_flutter
    plant = model.state_space(V=V)
    open_growth = -control.decay_rate(model.eigenvalues(V=V))
    t, a_open, _ = cosim(plant_fmu, None, plant_param_dict(V), {}, PAPER, 2000, "open")
    measured_growth = -envelope_rate(t, a_open, 0.8)
    assert open_growth > 2.0  # flutter: e^{2.5 t}
    assert measured_growth == pytest.approx(open_growth, rel=0.03)

    d = control.lqr_design(V=V)  # q_disp = 1, q_vel = q_lag = 0, r_u = 1e-6
    rate = control.decay_rate(d.closed_loop_eigenvalues)
    t, a, u = cosim(plant_fmu, pythonfmu_dist / "LQR.fmu", plant_param_dict(V), {"V": V}, PAPER, 3000, "lqr")
    measured = envelope_rate(t, a, 1.0)
    assert measured > 2.0
    assert measured == pytest.approx(rate, rel=0.03)  # continuous A - B K
    assert measured == pytest.approx(sampled_decay(plant, d.K8), rel=0.01)  # the loop stepped
    assert abs(a[-1]) < 1e-3 * abs(a[0])


def test_velocity_feedback_sign_and_combined_law(pythonfmu_dist, plant_fmu, v_flutter):
    """At V_F with 2 % flap damping (which removes the flap mode's marginal
    instability, physics notes): g_h alone, g_alpha alone, both; gains 5 each."""
    V, extra = v_flutter, {"zeta_beta": 0.02}
    plant = model.state_space(V=V, **extra)
    G = 5.0
    rates = {}
    for label, (gh, ga) in {"h": (G, 0.0), "alpha": (0.0, G), "both": (G, G)}.items():
        K = control.velocity_feedback_gain(gh, ga)
        rates[label] = control.decay_rate(np.linalg.eigvals(control.closed_loop_matrix(plant, K[:8])))
    open_rate = control.decay_rate(model.eigenvalues(V=V, **extra))
    assert abs(open_rate) < 0.02  # neutral at V_F
    assert 0 < rates["h"] < rates["alpha"] < rates["both"]

    measured = {}
    for label, (gh, ga) in {"alpha": (0.0, G), "both": (G, G)}.items():
        t, a, _ = cosim(
            plant_fmu,
            pythonfmu_dist / "VelocityFeedback.fmu",
            plant_param_dict(V, **extra),
            {"g_h": gh, "g_alpha": ga},
            ["h_dot", "alpha_dot"],
            6000,
            f"vf_{label}",
        )
        measured[label] = envelope_rate(t, a, 2.5)
        K = control.velocity_feedback_gain(gh, ga)
        assert measured[label] == pytest.approx(rates[label], rel=0.05)
        assert measured[label] == pytest.approx(sampled_decay(plant, K[:8]), rel=0.03)
    assert measured["both"] > 1.3 * measured["alpha"]


@pytest.mark.parametrize("ratio", [0.9, 0.95, 1.0, 1.02])
def test_positive_velocity_gains_add_damping_to_the_flutter_mode(v_flutter, ratio):
    """The documented sign: near V_F each positive gain moves the bending-torsion
    pair (20..45 rad/s) left, each negative gain right (Table 1, no flap damping).
    (At 1.05 V_F the plunge gain alone no longer helps: docs/controllers.md.)"""
    plant = model.state_space(V=ratio * v_flutter)

    def flutter_mode_real(gh, ga):
        ev = np.linalg.eigvals(control.closed_loop_matrix(plant, control.velocity_feedback_gain(gh, ga)[:8]))
        return max(e.real for e in ev if 20 < e.imag < 45)

    base = flutter_mode_real(0, 0)
    assert flutter_mode_real(5, 0) < base and flutter_mode_real(0, 5) < base
    assert flutter_mode_real(-5, 0) > base and flutter_mode_real(0, -5) > base
    assert flutter_mode_real(5, 5) < min(flutter_mode_real(5, 0), flutter_mode_real(0, 5))


def test_mbb_bounded_and_stabilising_above_flutter_only_with_enough_authority(pythonfmu_dist, plant_fmu, v_flutter):
    """1.05 V_F, alpha_0 = 0.01 rad, linear band delta = u_max (Riccati P, default
    weights). The unconstrained LQR command starts at |s| = 39 N.m/m; the measured
    threshold (sampled model, bisection) is u_max = 14.97 N.m/m: u_max = 20 N.m/m
    stabilises, u_max = 10 N.m/m does not (the flutter outruns the flap)."""
    V = 1.05 * v_flutter
    results = {}
    for u_max in (20.0, 10.0):
        t, a, u = cosim(
            plant_fmu,
            pythonfmu_dist / "MBB.fmu",
            plant_param_dict(V),
            {"V": V, "u_max": u_max, "delta": u_max},
            PAPER,
            3000,
            f"mbb{u_max}",
        )
        assert np.max(np.abs(u)) <= u_max * (1 + 1e-12)
        results[u_max] = (a, u)
    a, u = results[20.0]
    assert np.max(np.abs(u)) == pytest.approx(20.0)  # it did saturate
    assert np.max(np.abs(a[-500:])) < 1e-2 * 0.01
    a, u = results[10.0]
    assert np.max(np.abs(a[-500:])) > 10 * 0.01


@pytest.mark.parametrize("mode", [0, 1])
def test_mbb_command_law(mode):
    s = np.linspace(-3, 3, 61)
    u = np.array([control.mbb_command(x, 2.0, 1.0, mode) for x in s])
    assert np.all(np.abs(u) <= 2.0)
    assert np.all(np.sign(u) == -np.sign(np.where(np.abs(s) > (1.0 if mode else 0), s, 0)))
    if mode == 0:
        assert np.allclose(u, -2.0 * np.clip(s, -1, 1))
    else:
        assert np.all(u[np.abs(s) <= 1.0] == 0) and np.all(np.abs(u[np.abs(s) > 1.0]) == 2.0)
    assert control.mbb_command(0.3, 2.0, 0.0, 0) == -2.0  # delta 0: pure bang-bang
    with pytest.raises(ValueError, match="u_max"):
        control.mbb_command(0.3, 0.0, 1.0, mode)


def test_flc_inference_agrees_with_scikit_fuzzy(monkeypatch):
    """Our vectorised Mamdani min-max/centroid against skfuzzy's control system
    built from the same sets and rule table, on a 9 x 9 grid of inputs."""
    skfuzzy = pytest.importorskip("skfuzzy")
    from skfuzzy import control as ctrl

    e = np.linspace(-1, 1, 401)
    e1 = ctrl.Antecedent(e, "e1")
    e2 = ctrl.Antecedent(e, "e2")
    z = ctrl.Consequent(control.FLC_UNIVERSE, "z", defuzzify_method="centroid")
    for var in (e1, e2, z):
        for name, c in zip(control.FLC_SETS, control.FLC_CENTRES):
            var[name] = skfuzzy.trimf(var.universe, [c - 0.5, c, c + 0.5])
    rules = [
        ctrl.Rule(e1[a] & e2[b], z[control.FLC_SETS[control.FLC_RULES[i, j]]])
        for i, a in enumerate(control.FLC_SETS)
        for j, b in enumerate(control.FLC_SETS)
    ]
    sim = ctrl.ControlSystemSimulation(ctrl.ControlSystem(rules))
    grid = np.linspace(-0.95, 0.95, 9)
    worst = 0.0
    for x in grid:
        for y in grid:
            sim.input["e1"], sim.input["e2"] = x, y
            sim.compute()
            worst = max(worst, abs(sim.output["z"] - float(control.flc_inference(x, y))))
    assert worst < 2e-3


def test_flc_surface_properties():
    e = np.linspace(-1, 1, 81)
    z = control.flc_inference(e[:, None], e[None, :])
    assert np.abs(z).max() == pytest.approx(1.0) and np.all(np.abs(z) <= 1 + 1e-12)
    assert np.allclose(z, -z[::-1, ::-1]) and np.allclose(z, z.T)
    s = np.add.outer(e, e)
    assert np.all(np.sign(np.round(z, 12)) == np.sign(np.round(s, 12)))
    assert np.all(np.diff(np.diag(z)) >= -1e-12) and np.all(np.diff(z[40]) > 0)
    # Along other lines min-max/centroid may dip: measured at most 0.027 (401^2 grid).
    drop = max(np.max(np.maximum.accumulate(r) - r) for r in z)
    assert 0 < drop < 0.03
    assert control.flc_inference(5.0, 5.0) == pytest.approx(1.0)  # inputs clipped


def test_flc_closed_loop_bounded_and_damping(pythonfmu_dist, plant_fmu, v_flutter):
    """At V_F with 2 % flap damping the FLC (sc1 = sc2 = 0.2, sc3 = 20: near the
    origin velocity feedback with gains k0 sc3 sc ~ 6) damps the motion; |u| <= sc3."""
    V, extra = v_flutter, {"zeta_beta": 0.02}
    sc = {"sc1": 0.2, "sc2": 0.2, "sc3": 20.0}
    t, a, u = cosim(
        plant_fmu,
        pythonfmu_dist / "FLC.fmu",
        plant_param_dict(V, alpha_0=0.05, **extra),
        sc,
        ["h_dot", "alpha_dot"],
        4000,
        "flc",
    )
    assert np.max(np.abs(u)) <= 20.0
    assert np.max(np.abs(u)) > 0.5 * 20.0  # large motion: strongly non-linear
    k0 = control.flc_slope()
    plant = model.state_space(V=V, **extra)
    K = control.velocity_feedback_gain(k0 * 20 * 0.2, k0 * 20 * 0.2)
    linear_rate = control.decay_rate(np.linalg.eigvals(control.closed_loop_matrix(plant, K[:8])))
    measured = envelope_rate(t, a, 1.0)
    # Non-linear: near the origin it acts like the linearisation, larger motion sees
    # a smaller effective gain (saturation); the open loop is neutral here.
    assert 0.5 * linear_rate < measured < 1.1 * linear_rate
    assert abs(control.decay_rate(model.eigenvalues(V=V, **extra))) < 0.02


# ------------------------------------------- per-step fast path (issue 6)

_CALLBACKS: list = []


def logging_slave(fmu: Path, name: str):
    """An FMU2Slave with a logger collecting (status, message); returns (slave, vr, messages)."""
    rs = RawSlave(str(fmu), name)
    md, s, messages, cb = rs.md, rs.fmu, rs.log, rs.cb
    s.instantiate(loggingOn=True, callbacks=cb)
    _CALLBACKS.append(rs)  # callbacks alive until exit, like the master's loggers
    return s, {v.name: v.valueReference for v in md.modelVariables}, messages


def test_lqr_and_mbb_fmus_equal_the_library_laws_bit_for_bit(pythonfmu_dist, v_flutter):
    """The FMUs evaluate u with the gain fetched once; every u equals the library's
    law (control.lqr_command / mbb_command on the same design) exactly, and the
    numpy product -K10 x10 to rounding (fsum vs BLAS)."""
    V = 1.05 * v_flutter
    d = control.lqr_design(V=V)
    rng = np.random.default_rng(7)
    xs = [rng.normal(size=10) * 10.0 ** rng.uniform(-4, 0) for _ in range(20)] + [np.zeros(10)]
    for u_max in (0.0, 5.0):
        f = Fmu(pythonfmu_dist / "LQR.fmu", f"lqr_bits{u_max}", {"V": V, "u_max": u_max})
        for x in xs:
            f.slave.setReal([f.vr[n] for n in PAPER], list(x))
            u = f.get(["u"])[0]
            assert u == control.lqr_command(d, x, u_max)
            if u_max == 0.0:
                assert u == pytest.approx(-d.K10 @ x, rel=1e-13, abs=1e-13 * np.abs(d.K10) @ np.abs(x))
            else:
                assert abs(u) <= u_max
        f.close()
    for mode in (0, 1):
        g = Fmu(pythonfmu_dist / "MBB.fmu", f"mbb_bits{mode}", {"V": V, "u_max": 3.0, "delta": 2.0, "mode": mode})
        for x in xs:
            g.slave.setReal([g.vr[n] for n in PAPER], list(x))
            assert g.get(["u"])[0] == control.mbb_command(d.switching_signal(x), 3.0, 2.0, mode)
        g.close()


def test_tunable_speed_after_initialisation_redesigns(pythonfmu_dist, v_flutter):
    """V is tunable, as on the plant: set after initialisation (seen by its setter)
    it gives the new design's u, setting the old value back the old u."""
    f = Fmu(pythonfmu_dist / "LQR.fmu", "lqr_redesign", {"V": 1.05 * v_flutter})
    x = list(np.linspace(-0.01, 0.02, 10))
    f.slave.setReal([f.vr[n] for n in PAPER], x)
    u1 = f.get(["u"])[0]
    f.set("V", 0.9 * v_flutter)
    u2 = f.get(["u"])[0]
    assert u2 == control.lqr_command(control.lqr_design(V=0.9 * v_flutter), x)
    assert u2 != u1
    f.set("V", 1.05 * v_flutter)
    assert f.get(["u"])[0] == u1
    f.close()


def test_tunable_velocity_gains_and_a_state_restore_with_other_gains(pythonfmu_dist):
    f = Fmu(pythonfmu_dist / "VelocityFeedback.fmu", "vf_tune", {"g_h": 2.0, "g_alpha": 3.0})
    f.slave.setReal([f.vr["h_dot"], f.vr["alpha_dot"]], [0.5, -0.25])
    assert f.get(["u"])[0] == -(2.0 * 0.5 + 3.0 * -0.25)
    state = f.slave.getFMUstate()
    f.set("g_alpha", 7.0)  # tunable: takes effect at once
    assert f.get(["u"])[0] == -(2.0 * 0.5 + 7.0 * -0.25)
    f.slave.setFMUstate(state)  # the gains come back with the state
    assert f.get(["u"])[0] == -(2.0 * 0.5 + 3.0 * -0.25)
    f.slave.freeFMUstate(state)
    f.close()
    g = Fmu(pythonfmu_dist / "FLC.fmu", "flc_tune", {})
    g.slave.setReal([g.vr["h_dot"], g.vr["alpha_dot"]], [0.5, 1.0])
    assert g.get(["u"])[0] == pytest.approx(float(control.flc_command(0.5, 1.0, 0.2, 0.2, 20.0)), rel=1e-15)
    g.set("sc3", 10.0)
    assert g.get(["u"])[0] == pytest.approx(float(control.flc_command(0.5, 1.0, 0.2, 0.2, 10.0)), rel=1e-15)
    g.close()


@pytest.mark.parametrize(
    "name, bad, match",
    [
        ("LQR", "x[3]", "x[3] = nan is not finite"),
        ("VelocityFeedback", "alpha_dot", "alpha_dot = inf is not finite"),
        ("VelocityFeedback", "g_h", "g_h = nan is not finite"),
    ],
)
def test_non_finite_input_or_tuned_gain_is_refused_and_named(pythonfmu_dist, name, bad, match):
    """Finiteness is checked on the result only; a failure still names the culprit."""
    s, vr, messages = logging_slave(pythonfmu_dist / f"{name}.fmu", f"nonfinite_{bad}")
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    s.setReal([vr[bad]], [float(match.split(" = ")[1].split()[0])])
    with pytest.raises(Exception, match="fmi2GetReal failed"):
        s.getReal([vr["u"]])
    s.freeInstance()
    assert any(status == 3 and match in m for status, m in messages), messages
