"""Speed of our co-simulation master beside its peers, on one closed loop.

The system: WingFlap plant + LQR controller + Disturbance (explosive blast,
r = 1, P_m = 1 lbf/ft, t_p = 0.05 s) at V = 1.02 V_F, 10 s with a 1 ms macro
step (10 000 steps), no input derivatives (so that every peer runs the same
sampled loop), every FMU native (C). Printed per peer: wall time of the whole
run, the marginal cost of one macro step (runs of two lengths, the difference
divided by the extra steps: load/instantiate/teardown cancel), and that
marginal cost relative to our master's (Gauss-Seidel, compiled loop).

Peers, all in this one process run:
  ours (GS)           wingflap.cosim.master.run, Gauss-Seidel (the default), compiled loop
  ours (Jacobi)       the same, [master] algorithm = "jacobi"
  ours (GS, Python loop)  the same FMI calls from the Python loop (the fallback)
  ours, plant alone   the master stepping the C plant by itself (its own overhead)
  libcosim            the same system exported with wingflap.ssp.export, run by libcosimpy
                      (fixed-step, Jacobi); trajectories agree with ours (Jacobi)
  ecos                the same archive run by ecos (ecospy, the Vico engine; fixed-step,
                      Jacobi), its parameter set named at start-up, the recorded signals
                      written by its own C++ CSV writer every step (no Python per step);
                      states agree with ours (Jacobi), checked on a sampled run
  fmpy                fmpy.simulate_fmu on the plant alone, the control u(t) and
                      the load f_b(t) of our run as an input table
  numpy loop          x+ = (Phi - Gamma0_u K) x + Gamma0_f f_b(t_k): the exactly
                      discretised closed loop (wingflap.physics.model.discretize, the LQR
                      gain of wingflap.physics.control); the floor for a Python loop
  C floor             the same FMUs' own fmi2GetReal/SetReal/DoStep calls, exactly
                      those our Gauss-Seidel loop makes per step (taken from its
                      plan), in a plain C loop with no master logic (FLOOR_C below):
                      what any master calling these FMUs must pay
  C host              the plant's fmi2DoStep alone in wingflap/fmi/host/fmi2_host.c (bench N)

Targets: ours (GS) at least 50x faster per macro step than libcosim, faster than
the numpy loop, within 3x of the C floor.

Usage: python benchmarks/bench_peers.py [--stop 10] [--step 1e-3] [--repeat 3]
       [--profile]   (adds a pyinstrument profile of our master's run, if installed)
"""

from __future__ import annotations

import argparse
import ctypes
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from wingflap.cosim import master, scenario
from wingflap.fmus import native as build_native
from wingflap.physics import control, loads, model
from wingflap.ssp import export as ssp

MODELS = ("WingFlap", "LQR", "Disturbance")  # the native FMUs of the system

SHORT = 0.1  # s: the short run whose cost is subtracted (setup and teardown)


def plant_alone_toml(stop: float, step: float) -> str:
    """The plant by itself (no connections): our master's own cost per step, beside fmpy's."""
    return f"""name = "bench_plant_alone"
record = ["plant.h", "plant.alpha", "plant.beta", "plant.u", "plant.f_b"]
[master]
stop = {stop!r}
step = {step!r}
[parameters]
V = "1.02 V_F"
zeta_beta = 0.02
alpha_0 = 0.01
[fmu.plant]
fmu = "WingFlap"
"""


def scenario_toml(
    stop: float, step: float, algorithm: str, name: str = "bench_peers", speeds: str | None = None
) -> str:
    """The closed loop plant + LQR + blast as a scenario; at V = 1.02 V_F, or swept
    over ``speeds`` (a [sweep] table body, e.g. from/to/num) by bench_sweep.py."""
    conns = "".join(f'[[connection]]\nfrom = "plant.x[{k}]"\nto = "ctrl.x[{k}]"\n' for k in range(1, 11))
    speed = f'[sweep]\nparameter = "V"\n{speeds}\n' if speeds else ""
    fixed_v = "" if speeds else 'V = "1.02 V_F"\n'
    return f'''name = "{name}"
record = ["plant.h", "plant.alpha", "plant.beta", "plant.u", "plant.f_b"]
[master]
stop = {stop!r}
step = {step!r}
algorithm = "{algorithm}"
[parameters]
{fixed_v}zeta_beta = 0.02
{speed}[fmu.plant]
fmu = "WingFlap"
[fmu.load]
fmu = "Disturbance"
parameters = {{ kind = 1, P_m = "1 lbf/ft", t_p = 0.05, r = 1.0 }}
[fmu.ctrl]
fmu = "LQR"
parameters = {{ q_disp = 1.0, r_u = 1e-6 }}
[[connection]]
from = "load.f_b"
to = "plant.f_b"
{conns}[[connection]]
from = "ctrl.u"
to = "plant.u"
'''


def load(tmp: Path, dist: Path, stop: float, step: float, algorithm: str) -> scenario.Scenario:
    path = tmp / f"bench_{algorithm}_{stop:g}.toml"
    path.write_text(
        plant_alone_toml(stop, step) if algorithm == "plant-alone" else scenario_toml(stop, step, algorithm)
    )
    return scenario.load(path, dist=dist)


def best_of(fn, repeat: int) -> tuple:
    """(best wall time in s, last result) of fn() over repeat calls."""
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def marginal(fn_long, fn_short, n_long: int, n_short: int, repeat: int) -> dict:
    t_long, out = best_of(fn_long, repeat)
    t_short, _ = best_of(fn_short, repeat)
    return {
        "total_s": t_long,
        "per_step_s": (t_long - t_short) / (n_long - n_short),
        "wall_per_step_s": t_long / n_long,
        "result": out,
    }


# ---------------------------------------------------------------- peers


def peer_master(tmp, dist, stop, step, algorithm, repeat, loop="native"):
    sc_long = load(tmp, dist, stop, step, algorithm)
    sc_short = load(tmp, dist, SHORT, step, algorithm)
    n, m = round(stop / step), round(SHORT / step)
    return marginal(
        lambda: master.run(sc_long, plot=False, loop=loop),
        lambda: master.run(sc_short, plot=False, loop=loop),
        n,
        m,
        repeat,
    )


# ---------------------------------------------------------------- C floor

FLOOR_C = r"""
/* The C floor: a list of FMI calls made in order once per step, nothing else
 * (no due logic, no delays, no buffers but the ones given); stops at the
 * first status above fmi2Warning. */
#include <stddef.h>
#include <stdint.h>
typedef int (*get_t)(void *, const unsigned *, size_t, double *);
typedef int (*set_t)(void *, const unsigned *, size_t, const double *);
typedef int (*step_t)(void *, double, double, int);
typedef struct { int64_t kind; void *fn; void *c; const unsigned *vr; int64_t n; double *buf;
                 int64_t stride; } call_t;   /* kind 0 get, 1 set, 2 doStep; stride: doubles buf moves per step */
int64_t floor_loop(const call_t *calls, int64_t n_calls, int64_t n_steps, double t0, double h)
{
    for (int64_t k = 0; k < n_steps; k++) {
        const double t = t0 + (double)k * h;
        for (int64_t i = 0; i < n_calls; i++) {
            const call_t *c = &calls[i];
            double *buf = c->buf + k * c->stride;
            int st = c->kind == 0 ? ((get_t)c->fn)(c->c, c->vr, (size_t)c->n, buf)
                   : c->kind == 1 ? ((set_t)c->fn)(c->c, c->vr, (size_t)c->n, buf)
                   : ((step_t)c->fn)(c->c, t, h, 1);
            if (st > 1) return k * n_calls + i + 1;
        }
    }
    return 0;
}
"""


class _Call(ctypes.Structure):
    _fields_ = [
        ("kind", ctypes.c_int64),
        ("fn", ctypes.c_void_p),
        ("c", ctypes.c_void_p),
        ("vr", ctypes.c_void_p),
        ("n", ctypes.c_int64),
        ("buf", ctypes.c_void_p),
        ("stride", ctypes.c_int64),
    ]


def compile_floor(tmp: Path):
    cc = shutil.which(os.environ.get("CC", "cc"))
    src, lib = tmp / "c_floor.c", tmp / "c_floor.so"
    src.write_text(FLOOR_C)
    subprocess.run([cc, "-std=c99", "-O2", "-fPIC", "-shared", str(src), "-o", str(lib)], check=True)
    so = ctypes.CDLL(str(lib))
    so.floor_loop.argtypes = [ctypes.POINTER(_Call), ctypes.c_int64, ctypes.c_int64, ctypes.c_double, ctypes.c_double]
    so.floor_loop.restype = ctypes.c_int64
    return so


def floor_calls(plan):
    """The FMI calls of one Gauss-Seidel master step of the plan (single rate, no delays),
    in the order the master makes them; the record writes row by row."""
    calls, keep = [], []

    def call(kind, slave, fn, vr=None, n=0, buf=None, stride=0):
        calls.append(
            (
                kind,
                slave.fmu.address(fn),
                slave.fmu.handle,
                ctypes.cast(vr, ctypes.c_void_p).value if vr is not None else None,
                n,
                buf if isinstance(buf, int) or buf is None else ctypes.cast(buf, ctypes.c_void_p).value,
                stride,
            )
        )

    for i in range(len(plan.slaves)):  # links read at the start of the step
        for j in plan.pre[i]:
            lk = plan.links[j]
            call(0, plan.slaves[lk.sender], "fmi2GetReal", lk.src_vr, lk.n, lk.ring)
    for i in plan.order:
        for j in plan.inputs[i]:
            lk = plan.links[j]
            call(1, plan.slaves[i], "fmi2SetReal", lk.dst_vr, lk.n, lk.ring)
        call(2, plan.slaves[i], "fmi2DoStep")
        for j in plan.post[i]:
            lk = plan.links[j]
            call(0, plan.slaves[i], "fmi2GetReal", lk.src_vr, lk.n, lk.ring)
    base, cols = plan.data.ctypes.data, plan.data.shape[1]
    for rec in plan.records:
        call(
            0,
            plan.slaves[rec.fmu],
            "fmi2GetReal",
            rec.vr_c,
            len(rec.vr),
            base + plan.data.itemsize * (cols + rec.col),
            cols,
        )  # row k+1 after step k
    arr = (_Call * len(calls))(*[_Call(*c) for c in calls])
    keep.append(arr)
    return arr, keep


def _initialised(sc):
    """The master's own set-up of a scenario: (slaves, plan), FMUs initialised."""
    order = master.step_order(sc)
    slaves = {}
    try:
        for name in order:
            slaves[name] = sl = master._Slave(sc.fmus[name])
            sl.start(sc.start, sc.stop)
            sl.set_parameters(sc.fmus[name].parameters)
        for name in order:
            slaves[name].initialize()
        plan = master._Plan(sc, slaves, order)
        plan.read_initial_outputs()
    except BaseException:
        for sl in slaves.values():
            sl.close()
        raise
    return slaves, plan


def peer_loops_alone(tmp, dist, stop, step, repeat):
    """Best of repeat, on freshly initialised FMUs, the whole run's loop alone (no set-up):
    {"C floor": ..., "ours (GS), loop alone": ...}, measured the same way."""
    so, lib = compile_floor(tmp), master.native_loop()
    sc = load(tmp, dist, stop, step, "gauss-seidel")
    if any(c.delay or c.derivative for c in sc.connections) or any(i.step for i in sc.fmus.values()):
        raise ValueError("the C floor replays a single-rate loop without delays or derivatives")
    n = round(stop / step)
    best = {"C floor": np.inf, "ours (GS), loop alone": np.inf}
    for _ in range(repeat):
        for row in best:
            slaves, plan = _initialised(sc)
            try:
                if row == "C floor":
                    calls, keep = floor_calls(plan)
                    t0 = time.perf_counter()
                    rc = so.floor_loop(calls, len(calls), n, float(plan.grid[0]), step)
                    dt = time.perf_counter() - t0
                    if rc:
                        raise RuntimeError(
                            f"C floor: call {(rc - 1) % len(calls)} of step {(rc - 1) // len(calls)} failed"
                        )
                else:
                    p = plan.c_plan()
                    t0 = time.perf_counter()
                    rc = lib.wf_loop_start(ctypes.byref(p)) or lib.wf_loop_run(ctypes.byref(p), 0, n)
                    dt = time.perf_counter() - t0
                    if rc:
                        raise RuntimeError("our loop failed")
                best[row] = min(best[row], dt)
            finally:
                for sl in slaves.values():
                    sl.close()
    return {
        row: {"total_s": b, "per_step_s": b / n, "wall_per_step_s": b / n, "calls": len(calls)}
        for row, b in best.items()
    }


def peer_libcosim(tmp, dist, stop, step, repeat, names):
    sc_long = load(tmp, dist, stop, step, "jacobi")
    sc_short = load(tmp, dist, SHORT, step, "jacobi")
    a_long = ssp.export_ssp(sc_long, tmp / "long.ssp")
    a_short = ssp.export_ssp(sc_short, tmp / "short.ssp")
    n, m = round(stop / step), round(SHORT / step)
    return marginal(
        lambda: ssp.run_ssp_libcosim(a_long, step, stop, names),
        lambda: ssp.run_ssp_libcosim(a_short, step, SHORT, names),
        n,
        m,
        repeat,
    )


def peer_ecos(tmp, dist, stop, step, repeat, names):
    """ecos on the archives of peer_libcosim: load, initialise, step, record every step
    with ecos's CSV writer (C++), terminate. None where ecos cannot load (a line says why)."""
    try:
        import ecospy  # noqa: F401
    except (ImportError, OSError) as e:
        print(f"(ecos row left out: {e})")
        return None
    a_long, a_short = tmp / "long.ssp", tmp / "short.ssp"
    ids = [n.replace(".", "::", 1) for n in names]
    n, m = round(stop / step), round(SHORT / step)

    def run(archive, steps, tag):
        sim = ssp.load_ecos(archive, step)
        try:
            sim.add_csv_writer(str(tmp / f"ecos_{tag}.csv"), identifiers=ids)
            sim.step(steps)
            sim.terminate()
        finally:
            sim.free()

    out = marginal(lambda: run(a_long, n, "long"), lambda: run(a_short, m, "short"), n, m, repeat)
    out["result"] = ssp.run_ssp_ecos(a_long, step, stop, names)  # sampled exactly, for the check
    return out


def peer_fmpy(plant_fmu, V, zeta_beta, res, stop, step, repeat):
    """fmpy's own loop on the plant, fed u and f_b of our run as a table."""
    from fmpy import simulate_fmu

    iu, ifb = res.names.index("plant.u"), res.names.index("plant.f_b")
    # plant.u at row k+1 is the value held over (t_k, t_k+1]: table value at t_k
    table = np.zeros(len(res.time), dtype=[("time", float), ("u", float), ("w_G", float), ("f_b", float)])
    table["time"] = res.time
    table["u"][:-1], table["f_b"][:-1] = res.data[1:, iu], res.data[1:, ifb]
    table["u"][-1], table["f_b"][-1] = table["u"][-2], table["f_b"][-2]
    n, m = round(stop / step), round(SHORT / step)

    def run(t_end):
        return simulate_fmu(
            str(plant_fmu),
            validate=False,
            start_time=0.0,
            stop_time=t_end,
            step_size=step,
            output_interval=step,
            fmi_type="CoSimulation",
            start_values={"V": V, "zeta_beta": zeta_beta},
            input=table,
            output=["h", "alpha", "beta"],
        )

    return marginal(lambda: run(stop), lambda: run(SHORT), n, m, repeat)


def closed_loop_matrices(sc: scenario.Scenario, step: float):
    """(Phi_cl, gamma_f, C, K) of the sampled closed loop x+ = Phi_cl x + gamma_f f_b."""
    p = model.parameters(sc.fmus["plant"].parameters)  # defaults + what the scenario sets
    plant = model.state_space(p)
    Phi, G0, _ = model.discretize(plant.A, plant.B, step)
    ctrl = sc.fmus["ctrl"].parameters
    design = control.lqr_design(
        p, q_disp=ctrl["q_disp"], q_vel=ctrl.get("q_vel", 0.0), q_lag=ctrl.get("q_lag", 0.0), r_u=ctrl["r_u"]
    )
    # The FMU applies u = -K10 x10 with x10 = paper_state_matrix(p) x (the plant's x[1..10]).
    K = design.K10 @ model.paper_state_matrix(p)
    return Phi - np.outer(G0[:, 0], K), G0[:, 2].copy(), plant, K


def peer_numpy(sc, stop, step, repeat):
    Phi_cl, g_f, plant, K = closed_loop_matrices(sc, step)
    lp = sc.fmus["load"].parameters
    n, m = round(stop / step), round(SHORT / step)
    t = np.arange(n) * step
    f = loads.pulse(t, lp["P_m"], lp["t_p"], lp["r"], lp.get("t_0", 0.0))

    def run(steps):
        X = np.empty((steps + 1, plant.x0.size))
        x = plant.x0.copy()
        X[0] = x
        for k in range(steps):
            x = Phi_cl @ x + g_f * f[k]
            X[k + 1] = x
        return X

    out = marginal(lambda: run(n), lambda: run(m), n, m, repeat)
    out["K"] = K
    return out


def peer_c_host(plant_fmu, tmp, steps):
    from wingflap.fmi import host as harness

    unzipdir = harness.unzip(plant_fmu, tmp / "plant_unzipped")
    exe = harness.compile_host(tmp)
    res = harness.run_host(exe, unzipdir, stop=1.0, step=1e-3, bench=steps, timeout=600)
    if not res.ok:
        raise RuntimeError(f"C host failed:\n{res.stdout[-2000:]}\n{res.stderr[-2000:]}")
    return res.bench


def cpu_model() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def profile_master(sc, out_html: Path | None):
    try:
        from pyinstrument import Profiler
    except ImportError:
        print("\n(pyinstrument not installed: pip install pyinstrument for --profile)")
        return
    prof = Profiler(interval=0.0005)
    prof.start()
    master.run(sc, plot=False)
    prof.stop()
    print("\nProfile of our master (Gauss-Seidel, the long run):")
    print(prof.output_text(unicode=False, color=False, show_all=False))
    if out_html:
        out_html.write_text(prof.output_html())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--stop", type=float, default=10.0)
    ap.add_argument("--step", type=float, default=1e-3)
    ap.add_argument("--repeat", type=int, default=3, help="best of N runs per peer")
    ap.add_argument("--c-steps", type=int, default=1_000_000, help="doSteps timed in the C host")
    ap.add_argument("--profile", action="store_true", help="profile our master with pyinstrument")
    args = ap.parse_args(argv)
    stop, step = args.stop, args.step
    n = round(stop / step)

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        dist = tmp / "dist"
        fmus = build_native.ensure_built(dist, models=list(MODELS))
        rows = {}
        rows["ours (Gauss-Seidel)"] = gs = peer_master(tmp, dist, stop, step, "gauss-seidel", args.repeat)
        rows["ours (Jacobi)"] = jac = peer_master(tmp, dist, stop, step, "jacobi", args.repeat)
        rows["ours (GS, Python loop)"] = gs_py = peer_master(
            tmp, dist, stop, step, "gauss-seidel", args.repeat, loop="python"
        )
        rows["ours, plant alone"] = peer_master(tmp, dist, stop, step, "plant-alone", args.repeat)
        alone = peer_loops_alone(tmp, dist, stop, step, args.repeat)
        rows["ours (GS), loop alone"] = ours_alone = alone["ours (GS), loop alone"]
        rows["C floor"] = floor = alone["C floor"]
        names = jac["result"].names
        rows["libcosim (SSP, Jacobi)"] = lc = peer_libcosim(tmp, dist, stop, step, args.repeat, names)
        ec = peer_ecos(tmp, dist, stop, step, args.repeat, names)
        if ec is not None:
            rows["ecos (SSP, Jacobi)"] = ec
        sc = load(tmp, dist, stop, step, "gauss-seidel")
        p = sc.fmus["plant"].parameters
        rows["fmpy simulate_fmu (plant + table)"] = fm = peer_fmpy(
            fmus["WingFlap"], p["V"], p["zeta_beta"], gs["result"], stop, step, args.repeat
        )
        rows["numpy loop (monolithic)"] = npl = peer_numpy(sc, stop, step, args.repeat)
        bench = peer_c_host(fmus["WingFlap"], tmp, args.c_steps)

        # Cross-checks: the peers simulate the same thing.
        if not np.array_equal(gs_py["result"].data, gs["result"].data):
            raise RuntimeError("the Python loop and the compiled loop differ")
        j_ref = jac["result"].data
        lc_err = np.max(np.abs(lc["result"][:, 1:] - j_ref) / np.max(np.abs(j_ref), axis=0))
        # ecos samples an input-dependent signal after setting the new inputs (tests/test_ssp.py):
        # compare the states, which it samples as we do
        states = [j for j, nm in enumerate(names) if nm in ("plant.h", "plant.alpha", "plant.beta")]
        ec_err = (
            np.max(np.abs(ec["result"][:, 1:][:, states] - j_ref[:, states]) / np.max(np.abs(j_ref[:, states]), axis=0))
            if ec is not None
            else float("nan")
        )
        ia = gs["result"].names.index("plant.alpha")
        X = npl["result"]
        alpha_np = X[:, model.STATE_NAMES.index("alpha")]
        a_ref = gs["result"].data[:, ia]
        np_err = np.max(np.abs(alpha_np - a_ref)) / np.max(np.abs(a_ref))
        fm_err = np.max(np.abs(fm["result"]["alpha"] - a_ref)) / np.max(np.abs(a_ref))
        if args.profile:
            profile_master(sc, tmp / "profile.html")

    ours = gs["per_step_s"]
    print(f"Closed loop plant + LQR + blast (native FMUs), V = 1.02 V_F, {stop:g} s at {step:g} s ({n} macro steps)")
    print(
        f"machine: {cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"{platform.system()} {platform.release()}, load average {os.getloadavg()[0]:.2f} at the end"
    )
    print(
        f"best of {args.repeat}; per step = marginal cost (long run minus a {SHORT:g} s run), but for "
        f"the two 'loop alone' rows: the whole {n}-step loop timed by itself on initialised FMUs "
        f"({floor['calls']} FMI calls per step)\n"
    )
    print(f"{'peer':<36} {'total s':>9} {'us/step':>9} {'wall us/step':>13} {'x ours':>8}")
    for name, r in rows.items():
        print(
            f"{name:<36} {r['total_s']:9.3f} {r['per_step_s'] * 1e6:9.3f} "
            f"{r['wall_per_step_s'] * 1e6:13.3f} {r['per_step_s'] / ours:8.3f}"
        )
    c_ns = bench.get("doStep_ns", float("nan"))
    print(f"{'C host: plant fmi2DoStep only':<36} {'':>9} {c_ns / 1e3:9.3f} {'':>13} {c_ns * 1e-9 / ours:8.4f}")
    c_io = bench.get("doStep_getAllOutputs_ns", float("nan"))
    print(f"{'C host: doStep + get 19 outputs':<36} {'':>9} {c_io / 1e3:9.3f} {'':>13} {c_io * 1e-9 / ours:8.4f}")
    print(f"\nlibcosim vs ours (Jacobi): max relative difference {lc_err:.2e} (of each signal's peak)")
    print(f"ecos vs ours (Jacobi): states h, alpha, beta max relative difference {ec_err:.2e}")
    print(f"numpy loop vs ours (Gauss-Seidel): alpha max relative difference {np_err:.2e}")
    print(f"fmpy (plant fed our u, f_b) vs ours (Gauss-Seidel): alpha max relative difference {fm_err:.2e}")
    print("ours, compiled vs Python loop: bit-identical")
    lc_x, np_x = lc["per_step_s"] / ours, npl["per_step_s"] / ours
    if ec is not None:
        print(
            f"ecos per step: {ec['per_step_s'] / ours:.1f}x ours (Gauss-Seidel), "
            f"{ec['per_step_s'] / jac['per_step_s']:.1f}x ours (Jacobi), "
            f"{ec['per_step_s'] / lc['per_step_s']:.2f}x libcosim, in this run"
        )
    fl_x = ours_alone["per_step_s"] / floor["per_step_s"]  # the same measurement on both sides
    print(
        f"\ntargets: ours >= 50x faster than libcosim: {'met' if lc_x >= 50 else 'MISSED'} ({lc_x:.1f}x); "
        f"ours faster than the numpy loop: {'met' if np_x > 1 else 'MISSED'} ({np_x:.2f}x); "
        f"ours within 3x of the C floor: {'met' if fl_x <= 3 else 'MISSED'} ({fl_x:.2f}x loop alone vs "
        f"floor; marginal vs floor {ours / floor['per_step_s']:.2f}x)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
