"""The master against a monolithic solution of the same closed loop, its convergence
order, input derivatives, its two step loops (compiled and Python), atomic results,
FMU errors and the CLI.

Monolithic reference: wingflap.physics.model's state space with the velocity-feedback law
of wingflap.physics.control, integrated by scipy's solve_ivp (DOP853, rtol 1e-11), the
blast load wingflap.physics.loads.pulse evaluated continuously. Two references:
- the same sample-and-hold as the co-simulation (u_k = -K x(t_k) held over each
  step): the co-simulation must agree to the integrator's tolerance, because the
  plant FMU steps exactly (ZOH/FOH) and the load is linear in t (first-order hold);
- the continuous loop u(t) = -K x(t): the sample-and-hold error is first order in
  the step, so halving the step halves the error (ratio 2).
The oracle tests run the default loop (the compiled one where a C compiler is
found); the loop tests hold the Python loop to bit-identical results.
Multi-rate and delays: tests/test_multirate.py.
"""

from __future__ import annotations

import json
import textwrap

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from wingflap.cli import run as run_cli
from wingflap.cosim import master, outputs
from wingflap.cosim import scenario as S
from wingflap.physics import control, loads, model
from wingflap.physics.flutter import flutter_speed
from wingflap.results import run as results

ZETA_BETA = 0.02
RATIO = 0.9989
G_H, G_ALPHA = 15.0, 15.0
P_M, T_P = 20.0, 0.25

LOOP = """
name = "loop"
record = ["plant.h", "plant.alpha", "plant.beta", "plant.u", "plant.f_b"]
[master]
stop = {stop}
step = {step}
algorithm = "{algorithm}"
[parameters]
V = "{ratio} V_F"
zeta_beta = {zeta}
[fmu.plant]
fmu = "WingFlap"
[fmu.ctrl]
fmu = "VelocityFeedback"
parameters = {{ g_h = {g_h}, g_alpha = {g_alpha} }}
[fmu.load]
fmu = "Disturbance"
parameters = {{ kind = 1, P_m = {P_m}, t_p = {t_p}, r = 1.0 }}
[[connection]]
from = "plant.h_dot"
to = "ctrl.h_dot"
[[connection]]
from = "plant.alpha_dot"
to = "ctrl.alpha_dot"
[[connection]]
from = "ctrl.u"
to = "plant.u"
[[connection]]
from = "load.f_b"
to = "plant.f_b"
{derivative}
"""


def loop_file(
    tmp_path,
    stop=0.5,
    step=0.002,
    algorithm="gauss-seidel",
    derivative=True,
    g_h=G_H,
    g_alpha=G_ALPHA,
    name="loop.toml",
):
    p = tmp_path / name
    p.write_text(
        LOOP.format(
            stop=stop,
            step=step,
            algorithm=algorithm,
            ratio=RATIO,
            zeta=ZETA_BETA,
            g_h=g_h,
            g_alpha=g_alpha,
            P_m=P_M,
            t_p=T_P,
            derivative='derivative = "load.f_b_dot"' if derivative else "",
        )
    )
    return p


def plant_model():
    V = RATIO * flutter_speed({"zeta_beta": ZETA_BETA})
    return model.state_space({"zeta_beta": ZETA_BETA, "V": V})


def rhs(plant, u_of):
    A, B = plant.A, plant.B

    def f(t, x):
        return A @ x + B @ np.array([u_of(t, x), 0.0, float(loads.pulse(t, P_M, T_P, 1.0))])

    return f


def monolithic_sample_hold(t_grid, K, jacobi=False):
    """States at the grid with u_k = -K x(t_k) held over [t_k, t_k+1] (Jacobi: x(t_k-1))."""
    plant = plant_model()
    X = np.empty((len(t_grid), model.N_STATES))
    X[0] = x = plant.x0.copy()
    u_prev = 0.0
    for k in range(len(t_grid) - 1):
        u_now = float(-K @ x)
        u = u_prev if jacobi else u_now
        sol = solve_ivp(
            rhs(plant, lambda t, x_, u=u: u), (t_grid[k], t_grid[k + 1]), x, method="DOP853", rtol=1e-11, atol=1e-16
        )
        X[k + 1] = x = sol.y[:, -1]
        u_prev = u_now
    return X


def monolithic_continuous(t_grid, K):
    plant = plant_model()
    sol = solve_ivp(
        rhs(plant, lambda t, x: float(-K @ x)),
        (t_grid[0], t_grid[-1]),
        plant.x0,
        method="DOP853",
        rtol=1e-11,
        atol=1e-16,
        t_eval=t_grid,
    )
    return sol.y.T


def states(res):
    return np.column_stack([res["plant.h"], res["plant.alpha"], res["plant.beta"]])


K = control.velocity_feedback_gain(G_H, G_ALPHA)


@pytest.fixture(scope="module")
def loop_dist(native_dist):
    """The native FMUs of the Table 1 loop, and nothing else."""
    return native_dist(["WingFlap", "VelocityFeedback", "Disturbance"])


@pytest.fixture(scope="module")
def pythonfmu_vf(tmp_path_factory):
    """Path of the pythonfmu VelocityFeedback alone (a scenario takes it as a path)."""
    from wingflap.fmus import pythonfmu as build_controllers

    return build_controllers.build_one("VelocityFeedback", tmp_path_factory.mktemp("pythonfmu"))


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_master_equals_monolithic_sample_and_hold(tmp_path, loop_dist, algorithm):
    sc = S.load(loop_file(tmp_path, stop=0.2, step=0.004, algorithm=algorithm), dist=loop_dist)
    res = master.run(sc)
    X = monolithic_sample_hold(res.time, K, jacobi=algorithm == "jacobi")
    scale = np.abs(X[:, :3]).max(axis=0)
    err = np.abs(states(res) - X[:, :3]).max(axis=0) / scale
    assert scale.min() > 0
    assert err.max() < 1e-9, err
    # the held control the plant saw is the law applied to the sampled state
    u_expect = -(X[:-1] @ K)
    if algorithm == "jacobi":
        u_expect = np.concatenate([[0.0], u_expect[:-1]])
    assert np.allclose(res["plant.u"][1:], u_expect, rtol=1e-6, atol=1e-6 * np.abs(u_expect).max())


def test_sample_and_hold_error_is_first_order(tmp_path, loop_dist):
    """Against the continuous closed loop: error(h) / error(h/2) -> 2 (first order)."""
    errors = {}
    for alg in ("gauss-seidel", "jacobi"):
        for h in (0.004, 0.002, 0.001):
            sc = S.load(loop_file(tmp_path, stop=0.4, step=h, algorithm=alg), dist=loop_dist)
            res = master.run(sc)
            X = monolithic_continuous(res.time, K)
            errors[alg, h] = np.abs(res["plant.alpha"] - X[:, 1]).max() / np.abs(X[:, 1]).max()
    for alg in ("gauss-seidel", "jacobi"):
        r1 = errors[alg, 0.004] / errors[alg, 0.002]
        r2 = errors[alg, 0.002] / errors[alg, 0.001]
        assert 1.7 < r1 < 2.3 and 1.8 < r2 < 2.2, (alg, r1, r2, errors)
    # Jacobi adds one step of delay in the loop: a larger error constant
    assert errors["jacobi", 0.001] > 1.5 * errors["gauss-seidel", 0.001]


def test_input_derivatives_make_a_linear_load_exact(tmp_path, loop_dist):
    """Open loop (g = 0): with f_b_dot passed the plant's first-order hold follows the
    linear blast exactly; without it (zero-order hold) the error is O(h)."""
    zero = control.velocity_feedback_gain(0.0, 0.0)
    err = {}
    for with_d in (True, False):
        sc = S.load(loop_file(tmp_path, stop=0.2, step=0.005, derivative=with_d, g_h=0.0, g_alpha=0.0), dist=loop_dist)
        res = master.run(sc)
        X = monolithic_continuous(res.time, zero)
        err[with_d] = np.abs(res["plant.h"] - X[:, 0]).max() / np.abs(X[:, 0]).max()
    assert err[True] < 1e-8, err
    assert err[False] > 1e-4, err


def test_run_writes_csv_json_png(tmp_path, loop_dist):
    sc = S.load(loop_file(tmp_path, stop=0.1, step=0.002), dist=loop_dist)
    out = tmp_path / "out"
    res = master.run(sc, out_dir=out)
    t, names, data = results.read_csv(out / "run.csv")
    assert names == res.names and np.allclose(t, res.time) and np.allclose(data, res.data, rtol=1e-9)
    assert (out / "run.csv").read_text().splitlines()[0].startswith('"time [s]","plant.h [m]"')
    summary = json.loads((out / "run.json").read_text())
    m = summary["metrics"]
    assert m["variables"]["plant.h"]["peak"] == pytest.approx(np.abs(res["plant.h"]).max())
    u = res["plant.u"]
    assert m["control"]["control_energy"] == pytest.approx(np.sum(u[1:] ** 2 * 0.002), rel=1e-12)
    assert (out / "run.png").stat().st_size > 1000


def test_failed_run_leaves_no_file(tmp_path, loop_dist):
    """A run that fails mid-way writes nothing; a failure while writing leaves the old file."""
    sc = S.load(loop_file(tmp_path, stop=0.2, step=0.002), dist=loop_dist)
    out = tmp_path / "out"

    def boom(k, t):
        if k == 40:
            raise RuntimeError("stop here")

    with pytest.raises(RuntimeError, match="stop here"):
        master.run(sc, out_dir=out, on_step=boom)
    assert not out.exists() or list(out.iterdir()) == []

    res = master.run(sc, out_dir=out, plot=False)
    before = (out / "run.csv").read_bytes()

    real = np.savetxt

    def half_then_fail(f, block, **kw):
        real(f, block[: len(block) // 2], **kw)
        raise OSError("disk full")

    np.savetxt = half_then_fail
    try:
        with pytest.raises(OSError, match="disk full"):
            outputs.write_run(res, sc, out, plot=False)
    finally:
        np.savetxt = real
    assert (out / "run.csv").read_bytes() == before
    assert sorted(p.name for p in out.iterdir()) == ["run.csv", "run.json"]  # no temp files


@pytest.mark.parametrize("loop", ["native", "python"])
def test_fmu_error_is_reported(tmp_path, loop_dist, loop):
    """A non-physical parameter: the plant returns fmi2Error; the RunError names it."""
    p = tmp_path / "bad.toml"
    p.write_text(
        textwrap.dedent("""
        [master]
        stop = 0.01
        step = 0.001
        [fmu.plant]
        fmu = "WingFlap"
        parameters = { b = -1.0 }
    """)
    )
    sc = S.load(p, dist=loop_dist)
    with pytest.raises(master.RunError, match=r"plant: .*returned Error") as e:
        master.run(sc, loop=loop)
    assert "b" in str(e.value)


def _overflow_message(tmp_path, loop_dist, loop) -> str:
    sc = S.load(loop_file(tmp_path, stop=0.1, step=0.002, g_h=1e300, g_alpha=0.0), dist=loop_dist)
    with pytest.raises(master.RunError) as e:
        master.run(sc, loop=loop)
    return str(e.value)


def test_error_in_the_step_loop_names_instance_call_time_and_log(tmp_path, loop_dist):
    """A feedback gain of 1e300: u overflows after a few steps and the controller
    refuses to return it; the failure comes from inside the loop, compiled or not,
    with the same message (the FMU's own log line included)."""
    msgs = {loop: _overflow_message(tmp_path, loop_dist, loop) for loop in ("native", "python")}
    msg = msgs["native"]
    assert msg.startswith("ctrl: fmi2GetReal returned Error at t = 0.004 s; FMU log:"), msg
    assert "u = " in msg and "not finite" in msg, msg
    assert msgs["python"] == msg


def _loops(sc):
    nat, py = master.run(sc, loop="native"), master.run(sc, loop="python")
    assert (nat.metrics["loop"], py.metrics["loop"]) == ("native", "python")
    return nat, py


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("flavour", ["native", "pythonfmu"])
def test_compiled_and_python_loops_are_bit_identical(tmp_path, loop_dist, algorithm, flavour, pythonfmu_vf):
    """Wiring check (the loop against its twin, not an oracle): same FMI calls with the
    same values, so the same bits; the pythonfmu controller runs inside the compiled loop
    (it takes the GIL itself)."""
    path = loop_file(tmp_path, stop=0.2, step=0.002, algorithm=algorithm)
    if flavour == "pythonfmu":
        path.write_text(path.read_text().replace('fmu = "VelocityFeedback"', f'fmu = "{pythonfmu_vf}"'))
    sc = S.load(path, dist=loop_dist)
    nat, py = _loops(sc)
    assert np.array_equal(nat.data, py.data) and np.array_equal(nat.time, py.time)
    assert np.abs(nat["plant.u"]).max() > 1e-3  # the loop is closed


def test_on_step_sees_every_step_in_both_loops(tmp_path, loop_dist):
    sc = S.load(loop_file(tmp_path, stop=0.02, step=0.002), dist=loop_dist)
    for loop in ("native", "python"):
        seen = []
        master.run(sc, loop=loop, on_step=lambda k, t: seen.append((k, t)))
        assert seen == [(k, pytest.approx(0.002 * (k + 1), abs=1e-15)) for k in range(10)]


def test_loop_choice(tmp_path, loop_dist, monkeypatch):
    """loop=None reads $WINGFLAP_LOOP (default auto); auto falls back to Python, with a
    warning, when the loop cannot be compiled; native then refuses; bad names are named."""
    sc = S.load(loop_file(tmp_path, stop=0.01, step=0.002), dist=loop_dist)
    monkeypatch.setenv("WINGFLAP_LOOP", "python")
    assert master.run(sc).metrics["loop"] == "python"
    monkeypatch.setenv("WINGFLAP_LOOP", "fast")
    with pytest.raises(master.RunError, match="WINGFLAP_LOOP = 'fast'.*auto, native, python"):
        master.run(sc)
    monkeypatch.delenv("WINGFLAP_LOOP")
    # no compiler: an empty cache and a compiler that does not exist
    from wingflap.cosim import loops

    monkeypatch.setattr(loops, "_NATIVE", {})
    monkeypatch.setenv("WINGFLAP_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("CC", "no-such-cc")
    with pytest.warns(RuntimeWarning, match="no C compiler 'no-such-cc'.*Python loop"):
        res = master.run(sc)
    assert res.metrics["loop"] == "python"
    with pytest.raises(master.RunError, match="compiled step loop is unavailable"):
        master.run(sc, loop="native")


def test_cli(tmp_path, loop_dist, capsys, monkeypatch):
    monkeypatch.setenv("WINGFLAP_LOOP", "auto")  # restored after the test: main sets it
    path = loop_file(tmp_path)
    out = tmp_path / "cli"
    rc = run_cli.main(
        [
            str(path),
            "--out",
            str(out),
            "--stop",
            "0.05",
            "--no-plot",
            "--dist",
            str(loop_dist),
            "--set",
            "ctrl.g_h=3",
            "--set",
            "V=400 ft/s",
        ]
    )
    assert rc == 0
    summary = json.loads((out / "run.json").read_text())
    assert summary["scenario"]["fmus"]["ctrl"]["parameters"]["g_h"] == 3.0
    assert summary["scenario"]["fmus"]["plant"]["parameters"]["V"] == pytest.approx(400 * 0.3048)
    assert summary["scenario"]["stop"] == 0.05
    assert not list(out.glob("*.png"))
    bad = tmp_path / "bad.toml"
    bad.write_text("[master\n")
    assert run_cli.main([str(bad)]) == 2  # a scenario that cannot run: usage error
    assert "bad TOML" in capsys.readouterr().err
    # --loop goes to $WINGFLAP_LOOP (the sweep's workers inherit it); the run says which ran
    out2 = tmp_path / "cli_python"
    assert (
        run_cli.main(
            [str(path), "--out", str(out2), "--stop", "0.01", "--no-plot", "--dist", str(loop_dist), "--loop", "python"]
        )
        == 0
    )
    assert json.loads((out2 / "run.json").read_text())["metrics"]["loop"] == "python"
    with pytest.raises(SystemExit) as e:  # argparse: a usage error
        run_cli.main([str(path), "--loop", "fast"])
    assert e.value.code == 2 and "invalid choice: 'fast'" in capsys.readouterr().err


# ------------------------------------------------------------------ metrics


def test_metrics_on_known_signals():
    t = np.linspace(0.0, 20.0, 200001)
    x = np.exp(-t) * np.cos(2 * np.pi * 5 * t)
    m = results.signal_metrics(t, x, 0.1)
    assert m["peak"] == 1.0 and m["t_peak"] == 0.0
    # |x| last reaches 0.1 at a cosine crest just before t = ln 10
    assert np.log(10) - 0.2 < m["decay_time"] <= np.log(10) + 1e-4
    s = np.sin(2 * np.pi * t)
    assert results.signal_metrics(t, s)["rms"] == pytest.approx(1 / np.sqrt(2), rel=1e-6)
    # an undamped oscillation does not decay (|x(t_N)| is at a crest here)
    assert results.signal_metrics(t, np.cos(2 * np.pi * t))["decay_time"] is None
    assert results.signal_metrics(t, np.cos(2 * np.pi * t))["tail_ratio"] == pytest.approx(1.0)
    c = results.control_metrics(t, np.full_like(t, 3.0))
    assert c["peak_u"] == 3.0 and c["control_energy"] == pytest.approx(9.0 * 20.0)
