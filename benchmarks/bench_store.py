"""A 10,000-run sweep into one Parquet store, as `wingflap run` writes it, and read back.

The sweep: bench_sweep.py's closed loop (plant + LQR + blast, 0.5 s at 1 ms, speeds
0.8 .. 1.1 V_F) through wingflap.cosim.sweep.run_all into a results folder, local
processes (--workers), every step recorded (or every --record-interval-th).  Printed:
the wall time, the client's resident memory sampled every 0.1 s (at each 10 % of the
wall time, and its peak: flat means bounded, whatever the run count), the store's size on
disk, and the time and shape of wingflap.load_results as a pandas summary and as an
xarray Dataset (run, time).

Usage: python benchmarks/bench_store.py [--runs 10000] [--workers N] [--record-interval N]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))

from bench_sweep import rss_mib, sweep_toml  # noqa: E402  (light: a spawned worker imports this file again)


def folder_mib(path: Path) -> float:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file()) / 2**20


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=10_000)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--record-interval", type=int, default=None, help="keep every N-th step")
    args = ap.parse_args(argv)
    from bench_peers import cpu_model

    import wingflap
    from wingflap.cosim import scenario, sweep

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        from wingflap.fmus import native as build_native

        dist = tmp / "dist"
        build_native.ensure_built(dist, models=["WingFlap", "LQR", "Disturbance"])
        text = sweep_toml(0.5, args.runs).replace("[sweep]", "[sweep]\nmax_runs = 1000000")
        results = '[results]\nstore = "parquet"\n'
        if args.record_interval:
            results += f"record_interval = {args.record_interval}\n"
        path = tmp / "store.toml"
        path.write_text(text + "\n" + results)
        sc = scenario.load(path, dist=dist)
        out = tmp / "out"
        samples, stop = [], threading.Event()

        def sample():
            t0 = time.perf_counter()
            while not stop.wait(0.1):
                samples.append((time.perf_counter() - t0, rss_mib()))

        rss0 = rss_mib()
        sampler = threading.Thread(target=sample, daemon=True)
        sampler.start()
        t0 = time.perf_counter()
        summary = sweep.run_all(sc, out, workers=args.workers, plot=False)
        wall = time.perf_counter() - t0
        stop.set()
        sampler.join()
        t1 = time.perf_counter()
        table, _ = wingflap.load_results(out, histories=None)
        t_summary = time.perf_counter() - t1
        t1 = time.perf_counter()
        _, hist = wingflap.load_results(out)
        t_xarray = time.perf_counter() - t1
        size = folder_mib(out)
        print(
            f"{args.runs} runs (plant + LQR + blast, 0.5 s at 1 ms) into one Parquet store, "
            f"{args.workers} local processes, record_interval = {args.record_interval}"
        )
        print(f"machine: {cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}")
        print(f"wall {wall:.1f} s ({args.runs / wall:.0f} runs/s); runs stored: {summary.n_runs}")
        marks = [samples[min(len(samples) - 1, int(k * len(samples) / 10))][1] for k in range(11)] if samples else []
        print(
            f"client RSS (MiB) before {rss0:.0f}; at every 10 % of the wall time: "
            + " ".join(f"{m:.0f}" for m in marks)
            + f"; peak {max((m for _, m in samples), default=rss0):.0f}"
        )
        files = sorted(p.name for p in out.iterdir())
        print(f"store: {size:.0f} MiB on disk ({size * 2**20 / args.runs / 1e3:.1f} kB a run): {', '.join(files)}")
        print(f"load_results summary (pandas): {t_summary:.2f} s, {table.shape[0]} rows x {table.shape[1]} columns")
        print(
            f"load_results histories (xarray): {t_xarray:.2f} s, dims {dict(hist.sizes)}, "
            f"variables {', '.join(hist.data_vars)}"
        )
        ok = summary.n_runs == args.runs and table.shape[0] == args.runs and hist.sizes["run"] == args.runs
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
