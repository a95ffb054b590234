"""Multi-rate co-simulation and computational delays against the exact sampled-data solution.

Oracle (independent of the FMUs' C code and of the master): wingflap.physics.model's state
space discretised exactly with scipy's expm (wingflap.physics.model.discretize) over the
controller's period T = r h and over j h for the instants between; the control law
of wingflap.physics.control applied at the controller instants and held:

    x(t_k + j h) = Phi_{jh} x_k + Gamma_{jh} u_k,   j = 1..r   (x_{k+1} = Phi_T x_k + Gamma_T u_k)
    u_k = -K y(x_k)            (delay 0)
    u_k = -K y(x_{k-1})        (one sample of computational delay; u_0 = the law on the
                                controller's start inputs, 0)

The plant FMU steps 1 ms at a time (its own exact ZOH/FOH), the controller every
5 ms (200 Hz): the co-simulated states must equal the oracle to round-off
(~1e-12 of each signal's peak).  The native LQR's gain is designed in C
(fmu_src/LQR), the oracle's by scipy (wingflap.physics.control.lqr_design): an
independent check of the digital LQR loop too.

The master's semantics (module docstring of wingflap.cosim.master): an FMU with ratio r
steps in master steps k % r == 0 over r h; a receiver gets a sender's value of
its latest communication point (a state output: y(t_j) read before the sender
steps; a feedthrough output: read after it stepped); delay N: the value N
sender points earlier, the sender's initial output before that.
"""

from __future__ import annotations

import textwrap
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from wingflap.cosim import master
from wingflap.cosim import scenario as S
from wingflap.fmus import native as build_native
from wingflap.paths import SCENARIOS
from wingflap.physics import control, loads, model

H = 1e-3  # master (and plant) step, s
R = 5  # controller: 5 ms = 200 Hz
ROUND_OFF = 1e-12  # relative to each signal's peak
G_H, G_ALPHA = 15.0, 15.0
PLANT_STATES = [f"plant.x[{k}]" for k in range(1, 11)]


@pytest.fixture(scope="module")
def mr_dist(native_dist):
    return native_dist(["WingFlap", "VelocityFeedback", "Disturbance"])


@pytest.fixture(scope="module")
def lqr_dist(native_dist):
    if "LQR" not in build_native.available_models():
        pytest.skip("the native LQR (fmu_src/LQR/model.c) is not there yet")
    folder = native_dist(["WingFlap", "VelocityFeedback", "Disturbance"])
    try:  # next to the others (ensure_built leaves the up-to-date ones alone)
        build_native.ensure_built(folder, models=["LQR"])
    except build_native.BuildError as e:  # another helper's model, half-written
        pytest.skip(f"the native LQR does not build yet: {e}")
    return folder


def vf_loop(
    path: Path,
    *,
    stop=0.5,
    algorithm="gauss-seidel",
    ctrl_step="5 ms",
    u_delay=0,
    y_delay=0,
    master_step=f"step = {H!r}",
    load: str = "",
) -> Path:
    """Plant (1 kHz) + VelocityFeedback (ctrl_step); u_delay on ctrl.u -> plant.u,
    y_delay on the plant's rates -> ctrl. No load: the response to alpha_0 = 0.01 rad."""
    step = f'step = "{ctrl_step}"' if ctrl_step else ""
    path.write_text(
        textwrap.dedent(f"""
        name = "digital_vf"
        record = {PLANT_STATES + ["plant.u", "ctrl.u", "ctrl.h_dot"]!r}
        [master]
        stop = {stop!r}
        {master_step}
        algorithm = "{algorithm}"
        [parameters]
        V = "0.9989 V_F"
        zeta_beta = 0.02
        [fmu.plant]
        fmu = "WingFlap"
        parameters = {{ alpha_0 = 0.01 }}
        [fmu.ctrl]
        fmu = "VelocityFeedback"
        {step}
        parameters = {{ g_h = {G_H}, g_alpha = {G_ALPHA} }}
        [[connection]]
        from = "plant.h_dot"
        to = "ctrl.h_dot"
        delay = {y_delay}
        [[connection]]
        from = "plant.alpha_dot"
        to = "ctrl.alpha_dot"
        delay = {y_delay}
        [[connection]]
        from = "ctrl.u"
        to = "plant.u"
        delay = {u_delay}
    """).replace("'", '"')
        + load
    )
    return path


def plant_of(sc) -> model.Plant:
    return model.state_space(sc.fmus["plant"].parameters)


def paper_states(sc, X):
    """The plant FMU's outputs x[1..10] for model states X (rows)."""
    P = model.paper_state_matrix(model.parameters(sc.fmus["plant"].parameters))
    return X @ P.T


def sampled_data(plant, n_steps: int, r: int, h: float, law, delay: int, u_init: float = 0.0):
    """States at every master step (plant at h) under u = law(m, X) computed at controller
    instants m r and applied `delay` controller samples later (u_init before), held.
    Returns (X, u_applied per step, u_computed per step)."""
    A, B = plant.A, plant.B
    trans = [model.discretize(A, B, j * h)[:2] for j in range(r + 1)]  # Phi_{jh}, Gamma_{jh}
    X = np.empty((n_steps + 1, model.N_STATES))
    X[0] = plant.x0
    computed, applied, made = [], np.empty(n_steps), np.empty(n_steps)
    for m in range(n_steps // r):
        k = m * r
        computed.append(law(m, X))
        u = computed[m - delay] if m >= delay else u_init
        for j in range(1, r + 1):
            Phi, G = trans[j]
            X[k + j] = Phi @ X[k] + G[:, 0] * u
        applied[k : k + r] = u
        made[k : k + r] = computed[m]
    return X, applied, made


def rel_err(a, b):
    peak = np.abs(b).max(axis=0)
    assert peak.min() > 0
    return float((np.abs(a - b).max(axis=0) / peak).max())


def run_both(sc):
    """The compiled loop's result, after checking the Python loop gives the same bits
    (a wiring check of the two loops, not an oracle)."""
    nat, py = master.run(sc, loop="native"), master.run(sc, loop="python")
    assert nat.metrics["loop"] == "native"
    assert np.array_equal(nat.data, py.data)
    return nat


@pytest.mark.parametrize(
    "algorithm, u_delay, oracle_delay",
    [
        ("gauss-seidel", 0, 0),
        ("gauss-seidel", 1, 1),
        # Jacobi: the controller's output is read at t_k before it steps, from the inputs
        # of its previous sample -- one more sample of delay
        ("jacobi", 0, 1),
        ("jacobi", 1, 2),
    ],
)
def test_velocity_feedback_at_200_hz_is_the_exact_sampled_data_loop(
    tmp_path, mr_dist, algorithm, u_delay, oracle_delay
):
    sc = S.load(vf_loop(tmp_path / "vf.toml", algorithm=algorithm, u_delay=u_delay), dist=mr_dist)
    assert sc.fmus["ctrl"].ratio(H) == R
    res = run_both(sc)
    K = control.velocity_feedback_gain(G_H, G_ALPHA)
    X, applied, made = sampled_data(
        plant_of(sc), len(res.time) - 1, R, H, lambda m, X: float(-K @ X[m * R]), oracle_delay
    )
    got = np.column_stack([res[q] for q in PLANT_STATES])
    assert rel_err(got, paper_states(sc, X)) < ROUND_OFF
    # row k+1 shows the input held over (t_k, t_k+1]; the controller's output its latest command
    assert rel_err(res["plant.u"][1:], applied) < ROUND_OFF
    assert np.abs(applied).max() > 1e-2  # the loop is closed (N.m/m)
    if algorithm == "gauss-seidel":
        assert rel_err(res["ctrl.u"][1:], made) < ROUND_OFF
    # the controller's input changes only at its instants (it reads at t = 5 m ms)
    hd = res["ctrl.h_dot"][1:].reshape(-1, R)
    assert np.all(hd == hd[:, :1])


def test_the_hold_matters(tmp_path, mr_dist):
    """The same loop at 1 ms, and at 5 ms with a delay, differ from the 5 ms loop far
    above round-off (so the exact agreement above says something)."""
    runs = {}
    for key, kw in {"1ms": dict(ctrl_step=None), "5ms": {}, "5ms+delay": dict(u_delay=1)}.items():
        sc = S.load(vf_loop(tmp_path / f"{key}.toml", stop=0.3, **kw), dist=mr_dist)
        runs[key] = np.column_stack([master.run(sc)[q] for q in PLANT_STATES])
    assert rel_err(runs["1ms"], runs["5ms"]) > 1e-4
    assert rel_err(runs["5ms+delay"], runs["5ms"]) > 1e-4


def test_delay_on_a_state_output_counts_sender_points(tmp_path, mr_dist):
    """Delay 2 on plant -> ctrl (the plant's points are every 1 ms): the controller at
    t_5m reads the plant's rates of t_5m-2 (its initial output for m = 0)."""
    sc = S.load(vf_loop(tmp_path / "ydelay.toml", stop=0.3, y_delay=2), dist=mr_dist)
    res = run_both(sc)
    K = control.velocity_feedback_gain(G_H, G_ALPHA)
    X, applied, _ = sampled_data(
        plant_of(sc), len(res.time) - 1, R, H, lambda m, X: float(-K @ X[max(m * R - 2, 0)]), 0
    )
    got = np.column_stack([res[q] for q in PLANT_STATES])
    assert rel_err(got, paper_states(sc, X)) < ROUND_OFF
    assert rel_err(res["plant.u"][1:], applied) < ROUND_OFF


def test_segments_change_the_ratio(tmp_path, mr_dist):
    """master.steps = 1 ms to 0.1 s, then 0.5 ms: the 5 ms controller has ratio 5, then 10,
    and still samples every 5 ms (step-wise exact oracle on the master's grid)."""
    sc = S.load(
        vf_loop(tmp_path / "seg.toml", stop=0.2, master_step="steps = [[0.1, 1e-3], [0.2, 5e-4]]"), dist=mr_dist
    )
    assert [sc.fmus["ctrl"].ratio(h) for _, h in sc.segments] == [5, 10]
    res = run_both(sc)
    plant = plant_of(sc)
    K = control.velocity_feedback_gain(G_H, G_ALPHA)
    t = res.time
    steps = {h: model.discretize(plant.A, plant.B, h)[:2] for h in (1e-3, 5e-4)}
    X = np.empty((len(t), model.N_STATES))
    X[0] = plant.x0
    u = 0.0
    for k in range(len(t) - 1):
        if abs(t[k] / 5e-3 - round(t[k] / 5e-3)) < 1e-9:  # a controller instant
            u = float(-K @ X[k])
        h = 1e-3 if k < 100 else 5e-4
        Phi, G = steps[h]
        X[k + 1] = Phi @ X[k] + G[:, 0] * u
    got = np.column_stack([res[q] for q in PLANT_STATES])
    assert rel_err(got, paper_states(sc, X)) < ROUND_OFF


BLAST = """
[fmu.load]
fmu = "Disturbance"
{step}
parameters = {{ kind = 1, P_m = 20.0, t_p = 0.05, r = 1.0 }}
[[connection]]
from = "load.f_b"
to = "plant.f_b"
{derivative}
"""


def open_loop(path: Path, load_step: str | None, derivative: bool, plant_step: str | None = None) -> Path:
    path.write_text(
        textwrap.dedent(f"""
        name = "slow_load"
        record = {PLANT_STATES + ["plant.f_b", "load.f_b"]!r}
        [master]
        stop = 0.2
        step = {H!r}
        [parameters]
        V = "0.9 V_F"
        zeta_beta = 0.02
        [fmu.plant]
        fmu = "WingFlap"
        {f'step = "{plant_step}"' if plant_step else ""}
    """).replace("'", '"')
        + BLAST.format(
            step=f'step = "{load_step}"' if load_step else "",
            derivative='derivative = "load.f_b_dot"' if derivative else "",
        )
    )
    return path


def exact_foh(plant, t, h_plant: float):
    """Plant states at its points t (spacing h_plant) under the blast, first-order hold (exact:
    the blast is linear between its breaks, which fall on the points)."""
    Phi, G0, G1 = model.discretize(plant.A, plant.B, h_plant)
    f, fd = loads.pulse(t, 20.0, 0.05, 1.0), loads.pulse_rate(t, 20.0, 0.05, 1.0)
    X = np.empty((len(t), model.N_STATES))
    X[0] = plant.x0
    for k in range(len(t) - 1):
        X[k + 1] = Phi @ X[k] + G0[:, 2] * f[k] + G1[:, 2] * fd[k]
    return X


def test_slow_sender_with_derivative_continues_its_line(tmp_path, mr_dist):
    """The Disturbance at 5 ms with its derivative, the plant at 1 ms: between the load's
    points the plant gets f(t_j) + (t_k - t_j) f'(t_j), which for the blast (linear, break
    at t_p = 50 ms, a load point) is the exact load: the response is the exact one."""
    sc = S.load(open_loop(tmp_path / "d.toml", "5 ms", True), dist=mr_dist)
    res = run_both(sc)
    X = exact_foh(plant_of(sc), res.time, H)
    got = np.column_stack([res[q] for q in PLANT_STATES])
    assert rel_err(got, paper_states(sc, X)) < ROUND_OFF


def test_slow_state_output_is_held_from_its_latest_point(tmp_path, mr_dist):
    """The Disturbance at 5 ms without derivative: the plant gets f(t_5m) over [t_5m, t_5m+5)
    (never the load's next value, which the FMU has already computed), and the recorded
    load.f_b shows f at the load's latest point."""
    sc = S.load(open_loop(tmp_path / "z.toml", "5 ms", False), dist=mr_dist)
    res = run_both(sc)
    t = res.time
    latest = t[(np.arange(len(t)) // R) * R]  # the load's latest point <= t_k
    f_latest = loads.pulse(latest, 20.0, 0.05, 1.0)
    np.testing.assert_array_equal(res["load.f_b"], f_latest)
    # plant.f_b at row k+1: the value held over (t_k, t_k+1], i.e. f at the point <= t_k
    np.testing.assert_array_equal(res["plant.f_b"][1:], f_latest[:-1])


def test_slow_receiver_extrapolates_over_its_step(tmp_path, mr_dist):
    """The plant at 5 ms, the load at 1 ms with its derivative: the plant's first-order
    hold over its 5 ms step is exact for the blast; its state outputs hold their value of
    its latest point between its points."""
    sc = S.load(open_loop(tmp_path / "p5.toml", None, True, plant_step="5 ms"), dist=mr_dist)
    res = run_both(sc)
    t5 = res.time[::R]
    X = exact_foh(plant_of(sc), t5, R * H)
    got = np.column_stack([res[q] for q in PLANT_STATES])
    held = np.repeat(paper_states(sc, X), R, axis=0)[: len(res.time)]
    assert rel_err(got, held) < ROUND_OFF


def test_a_delay_breaks_an_algebraic_loop():
    """Two feedthrough outputs in a cycle cannot be ordered; one sample of delay on
    either connection removes that constraint."""

    def var(ft):
        return SimpleNamespace(depends_on_inputs=ft)

    fmus = {n: SimpleNamespace(model=SimpleNamespace(variables={"y": var(True), "u": var(None)})) for n in ("a", "b")}

    def conn(src, dst, delay):
        return SimpleNamespace(src=(src, "y"), dst=(dst, "u"), delay=delay, source=f"{src}.y", target=f"{dst}.u")

    sc = SimpleNamespace(file="<test>", fmus=fmus, connections=[conn("a", "b", 0), conn("b", "a", 0)])
    with pytest.raises(S.ScenarioError, match="algebraic loop.*delay = 1"):
        master.step_order(sc)
    sc.connections[1] = conn("b", "a", 1)
    assert master.step_order(sc) == ["a", "b"]


# ------------------------------------------------------------------ digital LQR

SHIPPED = SCENARIOS / "digital_lqr_200hz.toml"


def test_shipped_digital_lqr_is_its_exact_sampled_data_solution(lqr_dist):
    """scenarios/digital_lqr_200hz.toml: plant at 1 kHz, LQR at 200 Hz with one sample of
    computational delay, blast load with its derivative.  Against the exact sampled-data
    solution with the gain of wingflap.physics.control.lqr_design (scipy), the blast entering
    through the first-order hold."""
    sc = S.load(SHIPPED, dist=lqr_dist, stop=1.0)
    r = sc.fmus["ctrl"].ratio(H)
    delay = {c.target: c.delay for c in sc.connections}["plant.u"]
    assert (r, delay, sc.segments[0][1]) == (5, 1, H)
    res = run_both(sc)
    p = model.parameters(sc.fmus["plant"].parameters)
    plant = model.state_space(p)
    c = sc.fmus["ctrl"].parameters
    design = control.lqr_design(
        p, q_disp=c.get("q_disp", 1.0), q_vel=c.get("q_vel", 0.0), q_lag=c.get("q_lag", 0.0), r_u=c.get("r_u", 1e-6)
    )
    K = design.K10 @ model.paper_state_matrix(p)
    lp = sc.fmus["load"].parameters
    t = res.time
    f = loads.pulse(t, lp["P_m"], lp["t_p"], lp["r"], lp.get("t_0", 0.0))
    fd = loads.pulse_rate(t, lp["P_m"], lp["t_p"], lp["r"], lp.get("t_0", 0.0))
    Phi, G0, G1 = model.discretize(plant.A, plant.B, H)
    X = np.empty((len(t), model.N_STATES))
    X[0] = plant.x0
    commands, applied = [], np.empty(len(t) - 1)
    for k in range(len(t) - 1):
        if k % r == 0:
            commands.append(float(-K @ X[k]))
        m = k // r
        u = commands[m - delay] if m >= delay else 0.0
        applied[k] = u
        X[k + 1] = Phi @ X[k] + G0[:, 0] * u + G0[:, 2] * f[k] + G1[:, 2] * fd[k]
    got = np.column_stack([res[q] for q in PLANT_STATES if q in res.names])
    assert got.shape[1] == 10, "the scenario records plant.x[1..10]"
    # the gains (Riccati solved in C and by scipy) agree to ~1e-12: measured 3.6e-12 in the
    # states, 1.5e-12 in u
    assert rel_err(got, paper_states(sc, X)) < 2e-11
    assert rel_err(res["plant.u"][1:], applied) < 2e-11
    assert np.abs(applied).max() > 1e-3
