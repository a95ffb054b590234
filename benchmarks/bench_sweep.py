"""A sweep of --runs short runs (default 10,000 speeds, 0.5 s at 1 ms) three ways: serial,
local processes, a Dask LocalCluster; each as a fraction of this machine's own ceiling.

The sweep: the closed loop plant + LQR + blast (as benchmarks/bench_peers.py) at --runs
speeds from 0.8 to 1.1 V_F, through wingflap.cosim.sweep.run_variants (the code `wingflap
run` uses) with keep=False and an on_result that keeps only a digest of each run (what the
Parquet store does: the client holds no histories), nothing written to disk.  Runs go in
batches sized by their measured time (wingflap.cosim.batches.Batcher: guided
self-scheduling, at most TARGET_BATCH_S of work each).

The ceiling: --workers warm processes (imports and FMUs loaded) each running the same
--ceiling-runs runs at once and taking each in as the sweep's client does (its sha256), no
dispatch: (one alone) / (slowest of the parallel copies) is the share of linear speedup
this machine gives now (a shared or throttled VM gives less than its core count).  It is
measured before, between and after the parallel ways, and each way is compared with the
mean of the two measurements beside it (other load drifts).
All of it is repeated --repeat times (the machine's noise is large: a ceiling measured
twice a minute apart differed by 20 %); the table shows the first, the targets are
judged on the medians.
Printed per way: wall time, speedup over serial, efficiency = speedup / workers, that as a
fraction of the ceiling (targets: local processes and Dask each >= 90 %), runs per second
per core, the CPU seconds of the client and every worker (against the serial way's: what
dispatch and contention add), and the client's RSS at every 10 % of the runs (flat:
bounded memory).
Both parallel ways are shown twice, as a user meets them: the first sweep, which starts
its workers (local processes: spawned by the timed call, as `wingflap run` does each
time; Dask: workers started but new to wingflap), and the next one on the same workers
(local processes: the pool the first left, wingflap.cosim.pool.kept; Dask: the same
cluster); the targets are judged on the second (steady state), the first printed beside.
Dask runs on two LocalClusters in turn: one with wingflap.cosim.cluster.SHORT_RUNS (the
settings docs/scenarios.md gives for sweeps of short runs: the workers' profiler off, their
monitors slower), on which the target is judged, and one with Dask's defaults.  A cluster's
own start is not in any time.  Other load on the machine shows in the load average printed.
Dask's own floor, measured on the SHORT_RUNS cluster after its sweep: null batches of the
sweep's shape (each run's CPU time, as one warm process alone takes it, spun on the task's
thread; its results' bytes sent back; batched and kept in flight as the sweep's are) with
no wingflap code and a client that takes nothing in: the share of linear that Dask itself
leaves here (its work is known exactly, so no ceiling is needed), an upper bound for any
code on it (real runs also slow each other on the cores; a spin does not).

Usage: python benchmarks/bench_sweep.py [--runs 10000] [--stop 0.5] [--workers N] [--ceiling-runs 1000]
       [--repeat 3]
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
# Nothing more is imported at the top: a spawned worker imports this file again (as
# __mp_main__), and bench_peers' imports (SSP export, physics) cost each worker 0.4 s that
# `wingflap run`'s workers do not pay (its main module imports almost nothing).


def sweep_toml(stop: float, runs: int) -> str:
    """bench_peers.py's closed loop, swept over V."""
    from bench_peers import scenario_toml

    return scenario_toml(
        stop, 0.001, "gauss-seidel", name="bench_sweep", speeds=f'from = "0.8 V_F"\nto = "1.1 V_F"\nnum = {runs}'
    )


def digest(result) -> str:
    """How every way takes a run in (the ceiling's processes too): its data's sha256."""
    import hashlib

    return hashlib.sha256(result.data.tobytes()).hexdigest()


def _runs_timed(variants) -> float:
    """Seconds this process takes to run the variants one after another, each taken in
    as digest_runs takes a sweep's (:func:`digest`): the work of a sweep but its dispatch."""
    from wingflap.cosim import master

    t0 = time.perf_counter()
    for v in variants:
        digest(master.run(v))
    return time.perf_counter() - t0


def machine_ceiling(variants, workers: int) -> tuple[float, float, float]:
    """What this machine gives ``workers`` processes running the same work at once:
    (efficiency, seconds alone, seconds of the slowest of the parallel copies).
    Warm workers (imports and FMUs loaded), one task each, no dispatch: the
    ceiling of any parallel sweep of these runs here (a shared or throttled
    virtual machine gives less than its core count)."""
    from multiprocessing import get_context

    with get_context("spawn").Pool(workers) as pool:
        pool.map(_runs_timed, [variants[:1]] * workers, chunksize=1)  # warm every worker
        alone = pool.apply(_runs_timed, (variants,))
        together = max(pool.map(_runs_timed, [variants] * workers, chunksize=1))
    return alone / together, alone, together


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def digest_runs(variants, **kw):
    """Run the variants through run_variants keeping only a digest per run; the client's
    RSS (MiB) at every 10 % of the arrivals.
    -> (wall s, {index: digest}, [(done, MiB)], [run s], CPU s of client and workers)"""
    from wingflap.cosim import sweep

    digests, rss, inside = {}, [(0, rss_mib())], []
    step = max(1, len(variants) // 10)

    def arrived(i, res):
        digests[i] = digest(res)
        inside.append(res.elapsed_s)
        if len(digests) % step == 0:
            rss.append((len(digests), rss_mib()))

    cpu0 = cpu_seconds()
    t0 = time.perf_counter()
    sweep.run_variants(variants, on_result=arrived, keep=False, **kw)
    wall = time.perf_counter() - t0
    return wall, digests, rss, inside, cpu_seconds() - cpu0


def _null_batch(runs: int, run_s: float, run_bytes: int, grid_bytes: int):
    """A batch of :func:`dask_floor`: the CPU time of ``runs`` runs spun on this thread and
    results of their size (a time grid once, as batches.ship sends it); no wingflap code."""
    t0 = time.thread_time()
    while time.thread_time() - t0 < runs * run_s:
        pass
    return runs, runs * run_s, (np.ones(runs * run_bytes // 8), np.ones(grid_bytes // 8))


def dask_floor(client, runs: int, run_s: float, run_bytes: int, grid_bytes: int) -> float:
    """Null batches of a sweep's shape on a Dask client: ``runs`` runs of ``run_s`` CPU
    seconds and ``run_bytes`` of results each, batched (batches.Batcher) and kept IN_FLIGHT
    per worker thread as wingflap.cosim.cluster.run_on_cluster does, the client taking
    nothing in: -> their work / (worker threads x wall), the share of linear that Dask itself
    leaves such a sweep here (its own work is known exactly: CPU time, spun)."""
    from distributed import as_completed

    from wingflap.cosim.batches import IN_FLIGHT, Batcher

    threads = sum(client.nthreads().values())
    batcher = Batcher(list(range(runs)), threads)
    running = as_completed(with_results=True)

    def submit():
        batch = batcher.take()
        if batch:
            running.add(client.submit(_null_batch, len(batch), run_s, run_bytes, grid_bytes, pure=False))
        return bool(batch)

    t0 = time.perf_counter()
    for _ in range(IN_FLIGHT * threads):
        submit()
    for _f, (n, seconds, (data, grid)) in running:
        batcher.measured(seconds, n, data.nbytes + grid.nbytes)
        submit()
    return runs * run_s / threads / (time.perf_counter() - t0)


def cpu_seconds() -> float:
    """CPU seconds used so far by this process (every thread: a LocalCluster's scheduler
    runs here), by its children that ended (a sweep's worker processes) and by those
    alive (a LocalCluster's nannies and workers, psutil)."""
    import resource

    import psutil

    own = time.process_time()
    ended = resource.getrusage(resource.RUSAGE_CHILDREN)
    alive = 0.0
    for child in psutil.Process().children(recursive=True):
        try:
            t = child.cpu_times()
            alive += t.user + t.system
        except psutil.Error:  # ended meanwhile: counted in RUSAGE_CHILDREN once reaped
            pass
    return own + ended.ru_utime + ended.ru_stime + alive


def repetition(variants, per: int, workers: int, with_serial: bool, shape: tuple):
    """One measurement of every way, each between two ceiling measurements, and of Dask's
    floor (:func:`dask_floor`; shape: bytes of one run's results and of its time grid):
    -> (ways {name: (workers, wall s, digests, rss, run times, load)}, [3 ceilings],
    cluster start s, {direct: (Dask's floor as a share of linear, client process CPU s)})."""
    from distributed import Client, LocalCluster

    ways = {}
    if with_serial:
        ways["serial (1 process)"] = (1, *digest_runs(variants, workers=1, desc="serial"), os.getloadavg()[0])
    from wingflap.cosim import pool

    ceilings = [machine_ceiling(variants[:per], workers)]
    pool.release()  # the first sweep spawns its workers, as `wingflap run` does
    ways["local processes, first sweep"] = (
        workers,
        *digest_runs(variants, workers=workers, desc="processes, new"),
        os.getloadavg()[0],
    )
    ways[f"local processes ({workers})"] = (  # on the workers the first one kept (pool.kept)
        workers,
        *digest_runs(variants, workers=workers, desc="processes"),
        os.getloadavg()[0],
    )
    pool.release()
    ceilings.append(machine_ceiling(variants[:per], workers))
    import dask

    from wingflap.cosim.cluster import SHORT_RUNS

    t_start = {}
    for settings, config, suffix in (("short-run settings", SHORT_RUNS, ""), ("Dask's defaults", {}, ", defaults")):
        with dask.config.set(config):  # a LocalCluster's workers take the client's config
            t_start[settings], cluster = timed(
                lambda: LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
                )
            )
            client = Client(cluster)
            try:
                ways[f"dask, first sweep on new workers{suffix}"] = (
                    workers,
                    *digest_runs(variants, scheduler=client, desc=f"dask, cold{suffix}"),
                    os.getloadavg()[0],
                )
                ways[f"dask LocalCluster ({workers} workers){suffix}"] = (
                    workers,
                    *digest_runs(variants, scheduler=client, desc=f"dask{suffix}"),
                    os.getloadavg()[0],
                )
                if not suffix:  # Dask's own cost of this sweep, on the same workers
                    run_s = ceilings[1][1] / per  # one run alone, taken in (digest)
                    floor = {}
                    # as SHORT_RUNS has it (results straight from the workers), then
                    # through the scheduler (Dask's default), which is in this process
                    for direct in (True, False):
                        with Client(cluster, direct_to_workers=direct) as c:
                            cpu0 = time.process_time()
                            share = dask_floor(c, len(variants), run_s, *shape)
                            floor[direct] = (share, time.process_time() - cpu0)
            finally:
                client.close()
                cluster.close()
    ceilings.append(machine_ceiling(variants[:per], workers))
    return ways, ceilings, t_start, floor


def of_ceiling(name: str, runs: int, wall: float, workers: int, ceilings: list, per: int) -> float:
    """runs/s of a way over those of the warm processes with no dispatch, measured just
    before and after it (serial: over one warm process alone)."""
    a, b = (1, 2) if name.startswith("dask") else (0, 1)
    alone = np.mean([ceilings[a][1], ceilings[b][1]])
    together = np.mean([ceilings[a][2], ceilings[b][2]])
    rate = workers * per / together if workers > 1 else per / alone
    return (runs / wall) / rate


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=10_000)
    ap.add_argument("--stop", type=float, default=0.5, help="s per run (1 ms steps)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument(
        "--ceiling-runs",
        type=int,
        default=None,
        help="runs per process of each ceiling measurement (default: each worker's share of the sweep)",
    )
    ap.add_argument("--repeat", type=int, default=3, help="measurements of every way (the targets use the median)")
    args = ap.parse_args(argv)
    from bench_peers import cpu_model

    from wingflap.cosim import scenario
    from wingflap.cosim.batches import TARGET_BATCH_S

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        dist = tmp / "dist"
        from wingflap.fmus import native as build_native

        build_native.ensure_built(dist, models=["WingFlap", "LQR", "Disturbance"])
        path = tmp / "sweep.toml"
        path.write_text(sweep_toml(args.stop, args.runs).replace("[sweep]", "[sweep]\nmax_runs = 1000000"))
        t_load, sc = timed(lambda: scenario.load(path, dist=dist))
        variants = sc.variants()
        load0 = os.getloadavg()[0]
        # as long as each worker's share of the sweep: a VM's throughput over a 1-s burst
        # and over the sweep's length differ (1,000 runs gave 80-98 % of linear a minute apart)
        per = max(1, min(len(variants), args.ceiling_runs or len(variants) // args.workers))
        from wingflap.cosim import master

        probe = master.run(variants[0])
        shape = (probe.data.nbytes, probe.time.nbytes)
        reps = [repetition(variants, per, args.workers, with_serial=(k == 0), shape=shape) for k in range(args.repeat)]
    ways, ceilings, t_start, _floor = reps[0]

    serial = ways["serial (1 process)"]
    identical = all(w[2] == serial[2] for w in ways.values())
    t_serial = serial[1]
    print(
        f"Sweep of {args.runs} speeds (0.8 .. 1.1 V_F), plant + LQR + blast, {args.stop:g} s at 1 ms "
        f"({round(args.stop / 1e-3)} steps per run), batches sized by time (at most {TARGET_BATCH_S:g} s each)"
    )
    print(
        f"machine: {cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
        f"load average before: {load0:.2f}"
    )
    print(
        f"scenario load (V_F, {args.runs} variants resolved): {t_load:.2f} s; "
        "LocalCluster start: " + ", ".join(f"{v:.2f} s ({k})" for k, v in t_start.items()) + " (not in the dask times)"
    )
    print(
        f"machine ceiling: {args.workers} warm processes each running the same {per} runs at once, against one "
        "alone: "
        + ", ".join(f"{c[0]:.0%} of linear ({c[2]:.2f} s vs {c[1]:.2f} s)" for c in ceilings)
        + " (before the processes, between them and dask, after dask)\n"
    )
    print(
        f"{'way':<44} {'wall s':>8} {'speedup':>8} {'efficiency':>11} {'of ceiling':>11} {'runs/s/core':>12} "
        f"{'run s':>7} {'CPU s':>7} {'serial CPU / CPU':>17} {'load avg':>9}"
    )
    frac = {}
    cpu_serial = serial[5]
    for name, (workers, t, _d, _rss, inside, cpu, la) in ways.items():
        speedup = t_serial / t
        frac[name] = of_ceiling(name, args.runs, t, workers, ceilings, per)
        print(
            f"{name:<44} {t:8.2f} {speedup:8.2f} {speedup / workers:10.0%} {frac[name]:10.0%} "
            f"{args.runs / t / workers:12.1f} {np.mean(inside):7.4f} {cpu:7.2f} {cpu_serial / cpu:16.0%} {la:9.2f}"
        )
    print(
        "of ceiling: runs/s over those of the warm processes running at once with no dispatch, measured "
        "before and after the way (serial: over one warm process alone)\nrun s: mean time of one run "
        "measured inside its process (grows when cores are contended)\nCPU s: of the client (all its "
        "threads: a LocalCluster's scheduler is one) and of every worker process; serial CPU / CPU: the "
        "serial way's CPU over this way's: below 100 % from dispatch and from runs slowed by their "
        "neighbours on the cores (run s)"
    )
    print(f"\nserial, processes and dask results identical (sha256 of every run's data): {identical}")
    print("client RSS (MiB) at every 10 % of the runs:")
    for name, (_w, _t, _d, rss, _i, _c, _la) in ways.items():
        print(f"  {name:<44} " + " ".join(f"{m:.0f}" for _, m in rss))
    p_key = f"local processes ({args.workers})"
    d_key = f"dask LocalCluster ({args.workers} workers)"
    shown = [p_key, d_key, f"{d_key}, defaults", "local processes, first sweep", "dask, first sweep on new workers"]
    shown.append("dask, first sweep on new workers, defaults")
    fr = {k: [of_ceiling(k, args.runs, w[k][1], w[k][0], c, per) for w, c, _, _ in reps] for k in shown}
    print(f"\nof ceiling in each of {args.repeat} measurements (each way between its own two ceilings):")
    for k, v in fr.items():
        print(f"  {k:<44} " + " ".join(f"{x:.0%}" for x in v) + f"   median {np.median(v):.0%}")
    print("serial CPU / CPU in each measurement:")
    for k in fr:
        v = [cpu_serial / w[k][5] for w, _c, _t, _f in reps]
        print(f"  {k:<44} " + " ".join(f"{x:.0%}" for x in v) + f"   median {np.median(v):.0%}")
    identical = identical and all(w[k][2] == serial[2] for w, _c, _t, _f in reps for k in w)
    floors = [f[True][0] for _w, _c, _t, f in reps]
    print(
        f"Dask's own floor (null batches of this sweep's shape on the SHORT_RUNS cluster: each run's CPU time "
        f"spun, {shape[0] / 1024:.1f} KiB of results a run, batched and in flight as a sweep's; no wingflap code): "
        + " ".join(f"{x:.0%}" for x in floors)
        + f" of linear, median {np.median(floors):.0%} (the ceilings above: the machine's own share of linear); "
        "the client process's CPU s, results straight from the workers (SHORT_RUNS) / through the scheduler: "
        + ", ".join(f"{f[True][1]:.2f} / {f[False][1]:.2f}" for _w, _c, _t, f in reps)
        + " (floor "
        + ", ".join(f"{f[True][0]:.0%} / {f[False][0]:.0%}" for _w, _c, _t, f in reps)
        + ")"
    )
    med = {k: float(np.median(v)) for k, v in fr.items()}
    ok = med[p_key] >= 0.9 and med[d_key] >= 0.9
    print(
        f"targets (median >= 90 % of the machine's ceiling, the second sweep on the same workers): processes "
        f"{med[p_key]:.0%} {'met' if med[p_key] >= 0.9 else 'MISSED'}, dask (cluster.SHORT_RUNS settings) "
        f"{med[d_key]:.0%} {'met' if med[d_key] >= 0.9 else 'MISSED'} (Dask's own floor {np.median(floors):.0%}); "
        f"with Dask's defaults "
        f"{med[shown[2]]:.0%}; first sweeps: spawning their processes {med[shown[3]]:.0%}, on new dask "
        f"workers {med[shown[4]]:.0%} ({med[shown[5]]:.0%} with the defaults); "
        f"results identical in every measurement: {identical}"
    )
    return 0 if identical and ok else 1


def rss_mib() -> float:
    """Resident set size of this process (MiB), from /proc."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


if __name__ == "__main__":
    sys.exit(main())
