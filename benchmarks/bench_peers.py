"""Speed of our co-simulation master beside its peers, on one closed loop.

The system: WingFlap plant + LQR controller + Disturbance (explosive blast,
r = 1, P_m = 1 lbf/ft, t_p = 0.05 s) at V = 1.02 V_F, 10 s with a 1 ms macro
step (10 000 steps), no input derivatives (so that every peer runs the same
sampled loop). Printed per peer: wall time of the whole run, the marginal cost
of one macro step (runs of two lengths, the difference divided by the extra
steps: load/instantiate/teardown cancel), and that marginal cost relative to
our master's (Gauss-Seidel).

Peers, all in this one process run:
  ours (GS)      wingflap.master.run, Gauss-Seidel (the default)
  ours (Jacobi)  wingflap.master.run, [master] algorithm = "jacobi"
  ours, plant alone  the master stepping the C plant by itself (its own overhead)
  libcosim       the same system exported with wingflap.ssp, run by libcosimpy
                 (fixed-step, Jacobi); trajectories agree with ours (Jacobi)
  fmpy           fmpy.simulate_fmu on the plant alone, the control u(t) and
                 the load f_b(t) of our run as an input table
  numpy loop     x+ = (Phi - Gamma0_u K) x + Gamma0_f f_b(t_k): the exactly
                 discretised closed loop (wingflap.model.discretize, the LQR
                 gain of wingflap.control); the floor for a Python loop
  C host         the plant's fmi2DoStep alone in wingflap/host/fmi2_host.c (bench N)

Usage: python benchmarks/bench_peers.py [--stop 10] [--step 1e-3] [--repeat 3]
       [--profile]   (adds a pyinstrument profile of our master's run, if installed)
"""
from __future__ import annotations

import argparse
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from wingflap import build, control, loads, master, model, scenario, ssp

SHORT = 0.1   # s: the short run whose cost is subtracted (setup and teardown)


def plant_alone_toml(stop: float, step: float) -> str:
    """The plant by itself (no connections): our master's own cost per step, beside fmpy's."""
    return f'''name = "bench_plant_alone"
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
'''


def scenario_toml(stop: float, step: float, algorithm: str, name: str = "bench_peers",
                  speeds: str | None = None) -> str:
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
    path.write_text(plant_alone_toml(stop, step) if algorithm == "plant-alone"
                    else scenario_toml(stop, step, algorithm))
    return scenario.load(path, dist=dist, build=False)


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
    return {"total_s": t_long, "per_step_s": (t_long - t_short) / (n_long - n_short),
            "wall_per_step_s": t_long / n_long, "result": out}


# ---------------------------------------------------------------- peers

def peer_master(tmp, dist, stop, step, algorithm, repeat):
    sc_long = load(tmp, dist, stop, step, algorithm)
    sc_short = load(tmp, dist, SHORT, step, algorithm)
    n, m = round(stop / step), round(SHORT / step)
    return marginal(lambda: master.run(sc_long, plot=False), lambda: master.run(sc_short, plot=False),
                    n, m, repeat)


def peer_libcosim(tmp, dist, stop, step, repeat, names):
    sc_long = load(tmp, dist, stop, step, "jacobi")
    sc_short = load(tmp, dist, SHORT, step, "jacobi")
    a_long = ssp.export_ssp(sc_long, tmp / "long.ssp")
    a_short = ssp.export_ssp(sc_short, tmp / "short.ssp")
    n, m = round(stop / step), round(SHORT / step)
    return marginal(lambda: ssp.run_ssp_libcosim(a_long, step, stop, names),
                    lambda: ssp.run_ssp_libcosim(a_short, step, SHORT, names), n, m, repeat)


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
        return simulate_fmu(str(plant_fmu), validate=False, start_time=0.0, stop_time=t_end,
                            step_size=step, output_interval=step, fmi_type="CoSimulation",
                            start_values={"V": V, "zeta_beta": zeta_beta}, input=table,
                            output=["h", "alpha", "beta"])
    return marginal(lambda: run(stop), lambda: run(SHORT), n, m, repeat)


def closed_loop_matrices(sc: scenario.Scenario, step: float):
    """(Phi_cl, gamma_f, C, K) of the sampled closed loop x+ = Phi_cl x + gamma_f f_b."""
    p = model.parameters(sc.fmus["plant"].parameters)   # defaults + what the scenario sets
    plant = model.state_space(p)
    Phi, G0, _ = model.discretize(plant.A, plant.B, step)
    ctrl = sc.fmus["ctrl"].parameters
    design = control.lqr_design(p, q_disp=ctrl["q_disp"], q_vel=ctrl.get("q_vel", 0.0),
                                q_lag=ctrl.get("q_lag", 0.0), r_u=ctrl["r_u"])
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
    from wingflap import host as harness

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
        fmus = build.build_all(dist)
        rows = {}
        rows["ours (Gauss-Seidel)"] = gs = peer_master(tmp, dist, stop, step, "gauss-seidel", args.repeat)
        rows["ours (Jacobi)"] = jac = peer_master(tmp, dist, stop, step, "jacobi", args.repeat)
        rows["ours, plant alone (no Python FMU)"] = peer_master(tmp, dist, stop, step, "plant-alone",
                                                                args.repeat)
        names = jac["result"].names
        rows["libcosim (SSP, Jacobi)"] = lc = peer_libcosim(tmp, dist, stop, step, args.repeat, names)
        sc = load(tmp, dist, stop, step, "gauss-seidel")
        p = sc.fmus["plant"].parameters
        rows["fmpy simulate_fmu (plant + table)"] = fm = peer_fmpy(
            fmus["WingFlap"], p["V"], p["zeta_beta"], gs["result"], stop, step, args.repeat)
        rows["numpy loop (monolithic)"] = npl = peer_numpy(sc, stop, step, args.repeat)
        bench = peer_c_host(fmus["WingFlap"], tmp, args.c_steps)

        # Cross-checks: the peers simulate the same thing.
        j_ref = jac["result"].data
        lc_err = np.max(np.abs(lc["result"][:, 1:] - j_ref) / np.max(np.abs(j_ref), axis=0))
        ia = gs["result"].names.index("plant.alpha")
        X = npl["result"]
        alpha_np = X[:, model.STATE_NAMES.index("alpha")]
        a_ref = gs["result"].data[:, ia]
        np_err = np.max(np.abs(alpha_np - a_ref)) / np.max(np.abs(a_ref))
        fm_err = np.max(np.abs(fm["result"]["alpha"] - a_ref)) / np.max(np.abs(a_ref))
        if args.profile:
            profile_master(sc, tmp / "profile.html")

    ours = gs["per_step_s"]
    print(f"Closed loop plant + LQR + blast, V = 1.02 V_F, {stop:g} s at {step:g} s ({n} macro steps)")
    print(f"machine: {cpu_model()}, {__import__('os').cpu_count()} cores, Python {platform.python_version()}, "
          f"{platform.system()} {platform.release()}")
    print(f"best of {args.repeat}; per step = marginal cost (long run minus a {SHORT:g} s run)\n")
    print(f"{'peer':<36} {'total s':>9} {'us/step':>9} {'wall us/step':>13} {'x ours':>8}")
    for name, r in rows.items():
        print(f"{name:<36} {r['total_s']:9.3f} {r['per_step_s'] * 1e6:9.2f} "
              f"{r['wall_per_step_s'] * 1e6:13.2f} {r['per_step_s'] / ours:8.3f}")
    c_ns = bench.get("doStep_ns", float("nan"))
    print(f"{'C host: plant fmi2DoStep only':<36} {'':>9} {c_ns / 1e3:9.3f} {'':>13} {c_ns * 1e-9 / ours:8.4f}")
    c_io = bench.get("doStep_getAllOutputs_ns", float("nan"))
    print(f"{'C host: doStep + get 19 outputs':<36} {'':>9} {c_io / 1e3:9.3f} {'':>13} {c_io * 1e-9 / ours:8.4f}")
    print(f"\nlibcosim vs ours (Jacobi): max relative difference {lc_err:.2e} (of each signal's peak)")
    print(f"numpy loop vs ours (Gauss-Seidel): alpha max relative difference {np_err:.2e}")
    print(f"fmpy (plant fed our u, f_b) vs ours (Gauss-Seidel): alpha max relative difference {fm_err:.2e}")
    print("\ntargets: ours <= libcosim: "
          f"{'met' if ours <= lc['per_step_s'] else 'MISSED'} ({lc['per_step_s'] / ours:.2f}x); "
          f"ours within 3x of the numpy loop: {'met' if ours <= 3 * npl['per_step_s'] else 'MISSED'} "
          f"({ours / npl['per_step_s']:.1f}x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
