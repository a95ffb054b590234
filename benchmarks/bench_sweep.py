"""A sweep of 64 speeds three ways: serial, local processes, a Dask LocalCluster.

The sweep: the closed loop plant + LQR + blast (as benchmarks/bench_peers.py)
at 64 speeds from 0.8 to 1.1 V_F, each run --stop s (default 10 s, the system of bench_peers) at 1 ms,
through wingflap.cosim.sweep.run_variants (the code `wingflap run` uses), nothing
written to disk. Printed: wall time of each way, speedup over serial and the
parallel efficiency speedup / workers (target: >= 90 % of linear for Dask on
this machine's cores), runs per second per core, and a check that the three ways
give identical numbers.  Then the memory of one long-lived process: RSS while it
makes --rss-runs runs (default 2,000) of --rss-stop s each (default 0.05 s), one
after another (what a Dask worker does), printed every 10 % of them.

The process pool and the Dask workers are spawned fresh by the timed call
(their start-up, imports and FMU unpacking are part of the cost, as for a
user); the LocalCluster's own start is timed separately. Other load on the
machine shows in the 1-minute load average printed beside the numbers.

Usage: python benchmarks/bench_sweep.py [--runs 64] [--stop 10] [--workers N]
                                      [--rss-runs 2000] [--rss-stop 0.05]
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))

from bench_peers import cpu_model  # noqa: E402
from wingflap.fmus import build  # noqa: E402
from wingflap.cosim import scenario, sweep


def sweep_toml(stop: float, runs: int) -> str:
    """bench_peers.py's closed loop, swept over V."""
    from bench_peers import scenario_toml
    return scenario_toml(stop, 0.001, "gauss-seidel", name="bench_sweep",
                         speeds=f'from = "0.8 V_F"\nto = "1.1 V_F"\nnum = {runs}')


def _runs_timed(variants) -> float:
    """Seconds this process takes to run the variants one after another."""
    from wingflap.cosim import master
    t0 = time.perf_counter()
    for v in variants:
        master.run(v)
    return time.perf_counter() - t0


def machine_ceiling(variants, workers: int) -> tuple[float, float, float]:
    """What this machine gives ``workers`` processes running the same work at once:
    (efficiency, seconds alone, seconds of the slowest of the parallel copies).
    Warm workers (imports and FMUs loaded), one task each, no dispatch: the
    ceiling of any parallel sweep of these runs here (a shared or throttled
    virtual machine gives less than its core count)."""
    from multiprocessing import get_context
    with get_context("spawn").Pool(workers) as pool:
        pool.map(_runs_timed, [variants[:1]] * workers, chunksize=1)        # warm every worker
        alone = pool.apply(_runs_timed, (variants,))
        together = max(pool.map(_runs_timed, [variants] * workers, chunksize=1))
    return alone / together, alone, together


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=64)
    ap.add_argument("--stop", type=float, default=10.0, help="s per run (1 ms steps; 10 s: the issue's closed loop)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--rss-runs", type=int, default=2000, help="runs of the memory test (0: skip it)")
    ap.add_argument("--rss-stop", type=float, default=0.05, help="s per run of the memory test")
    args = ap.parse_args(argv)
    from distributed import LocalCluster

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        dist = tmp / "dist"
        from wingflap.fmus import native as build_native
        build_native.ensure_built(dist, models=["WingFlap", "LQR", "Disturbance"])
        path = tmp / "sweep.toml"
        path.write_text(sweep_toml(args.stop, args.runs))
        t_load, sc = timed(lambda: scenario.load(path, dist=dist))
        variants = sc.variants()
        # the FMUs and the V_F computation are ready; time only the runs
        rows = []
        load0 = os.getloadavg()[0]
        t_serial, serial = timed(lambda: sweep.run_variants(variants, workers=1, desc="serial"))
        rows.append(("serial (1 process)", 1, t_serial, os.getloadavg()[0], serial))
        t_proc, procs = timed(lambda: sweep.run_variants(variants, workers=args.workers, desc="processes"))
        rows.append((f"local processes ({args.workers})", args.workers, t_proc, os.getloadavg()[0], procs))
        t_start, cluster = timed(lambda: LocalCluster(n_workers=args.workers, threads_per_worker=1,
                                                      processes=True, host="127.0.0.1",
                                                      dashboard_address=None))
        from distributed import Client
        client = Client(cluster)
        try:
            # the first sweep on fresh workers pays their imports, FMU upload and loads; a
            # cluster and its client live on: the second sweep is the steady state
            t_cold, _ = timed(lambda: sweep.run_variants(variants, scheduler=client, desc="dask, cold"))
            t_dask, dasked = timed(lambda: sweep.run_variants(variants, scheduler=client, desc="dask"))
        finally:
            client.close()
            cluster.close()
        rows.append((f"dask, first sweep on new workers", args.workers, t_cold, os.getloadavg()[0], dasked))
        rows.append((f"dask LocalCluster ({args.workers} workers)", args.workers, t_dask, os.getloadavg()[0],
                     dasked))
        ceiling = machine_ceiling(variants[:max(1, args.runs // args.workers)], args.workers)
        rss = rss_over_runs(tmp, args.rss_runs, args.rss_stop, dist) if args.rss_runs else []

    identical = all(np.array_equal(a.data, b.data) and np.array_equal(a.data, c.data)
                    for a, b, c in zip(serial, procs, dasked))
    steps = round(args.stop / 1e-3)
    print(f"Sweep of {args.runs} speeds (0.8 .. 1.1 V_F), plant + LQR + blast, {args.stop:g} s at 1 ms "
          f"({steps} steps per run)")
    print(f"machine: {cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
          f"load average before: {load0:.2f}")
    print(f"scenario load (V_F, {args.runs} variants resolved): {t_load:.2f} s; "
          f"LocalCluster start: {t_start:.2f} s (not in the dask time)\n")
    print(f"{'way':<32} {'wall s':>8} {'s/run':>7} {'speedup':>8} {'efficiency':>11} {'runs/s/core':>12} "
          f"{'run s':>7} {'busy':>6} {'load avg':>9}")
    for name, workers, t, la, res in rows:
        speedup = t_serial / t
        inside = [r.elapsed_s for r in res]
        print(f"{name:<32} {t:8.2f} {t / args.runs:7.3f} {speedup:8.2f} {speedup / workers:10.0%} "
              f"{args.runs / t / workers:12.2f} {np.mean(inside):7.3f} {sum(inside) / (workers * t):6.0%} {la:9.2f}")
    print("run s: mean time of one run measured inside its process (grows when cores are contended);"
          "\nbusy: sum of those / (workers x wall) (the rest is start-up and dispatch)")
    print(f"\nserial, processes and dask results identical: {identical}")
    eff = [t_serial / t / w for _, w, t, _, _ in rows[1:]]
    print(f"machine ceiling: {args.workers} warm processes each running the same "
          f"{max(1, args.runs // args.workers)} runs at once take {ceiling[2]:.2f} s, one alone {ceiling[1]:.2f} s: "
          f"{ceiling[0]:.0%} of linear is all this machine gives now")
    print(f"target: Dask >= 90 % of linear speedup: {'met' if eff[2] >= 0.9 else 'MISSED'} "
          f"(dask {eff[2]:.0%}, its first sweep on new workers {eff[1]:.0%}; processes {eff[0]:.0%}; "
          f"dask / machine ceiling {eff[2] / ceiling[0]:.0%})")
    if rss:
        print(f"\nmemory of one process over {args.rss_runs} runs of {args.rss_stop:g} s "
              "(RSS, MiB, after the run count shown):")
        print("  " + "  ".join(f"{n}: {m:.1f}" for n, m in rss))
        grow = (rss[-1][1] - rss[1][1]) * 1024 / max(1, rss[-1][0] - rss[1][0])
        print(f"  growth after the first 10 %: {grow:.2f} kB per run")
    return 0 if identical else 1


def rss_mib() -> float:
    """Resident set size of this process (MiB), from /proc."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def rss_over_runs(tmp: Path, runs: int, stop: float, dist: Path) -> list:
    """[(runs done, RSS MiB)] while this process makes ``runs`` runs one after another."""
    from wingflap.cosim import master
    path = tmp / "rss.toml"
    path.write_text(sweep_toml(stop, 2).replace('from = "0.8 V_F"\nto = "1.1 V_F"\nnum = 2', 'values = ["1.0 V_F"]'))
    variant = scenario.load(path, dist=dist).variants()[0]
    out = [(0, rss_mib())]
    for k in range(1, runs + 1):
        master.run(variant)
        if k % max(1, runs // 10) == 0:
            out.append((k, rss_mib()))
    return out


if __name__ == "__main__":
    sys.exit(main())
