"""Run every variant of a scenario (cases x sweep points): serial, local processes or Dask.

``run_all(scenario, out_dir, workers=None, scheduler=None, plot=True) -> Summary``

* one variant: run in this process;
* ``workers`` processes (default: all cores), one run per task, with a
  concurrent.futures ProcessPoolExecutor (spawned processes: every run loads
  its FMUs afresh, no state is shared);
* ``scheduler="tcp://host:port"``: on a Dask distributed cluster.

Every run writes ``NN_<label>.csv`` / ``.json`` in ``out_dir`` from its own
process; this process then writes ``summary.csv`` (one row per run: the
metrics), ``summary.json``, ``<name>.png`` (the variants overlaid, like the
paper's figure) and, for a sweep, ``<name>_sweep.png`` (metrics vs the swept
parameter). Runs are deterministic: the three ways give identical numbers.
"""
from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path

from . import results as _results
from .scenario import Scenario


@dataclass
class Summary:
    results: list                 # RunResult in variant order
    files: dict = field(default_factory=dict)
    rows: list = field(default_factory=list)


def _job(args):
    """One run in a worker: (variant, out_dir or None, stem, plot) -> RunResult."""
    from . import master

    variant, out, stem, plot = args
    res = master.run(variant, out_dir=None)
    if out is not None:
        master.write_run(res, variant, Path(out), plot=plot, stem=stem)
    return res


@contextmanager
def _single_threaded_blas():
    """Spawned workers inherit this environment: one BLAS thread each, so that
    n workers on n cores do not oversubscribe them (OpenBLAS starts a thread per
    core in every process). A value the user set is kept."""
    names = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
    saved = {k: os.environ.get(k) for k in names}
    for k in names:
        os.environ.setdefault(k, "1")
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)


def _progress(total, desc):
    from tqdm import tqdm
    return tqdm(total=total, desc=desc, unit="run", disable=None if total > 1 else True)


def run_variants(variants: list, out_dir=None, workers: int | None = None,
                 scheduler: str | None = None, plot_each: bool = False, stems=None, desc="runs") -> list:
    """RunResults of concrete scenarios, in order (see module docstring for the modes)."""
    out = None if out_dir is None else str(out_dir)
    stems = stems or [f"{i:02d}" for i in range(len(variants))]
    jobs = [(v, out, s, plot_each) for v, s in zip(variants, stems)]
    results = [None] * len(jobs)
    bar = _progress(len(jobs), desc)
    try:
        if scheduler:
            from distributed import Client, as_completed as dask_completed

            with Client(scheduler) as client:
                futures = client.map(_job, jobs, pure=False)
                index = {f.key: i for i, f in enumerate(futures)}
                for f in dask_completed(futures):
                    results[index[f.key]] = f.result()
                    bar.update()
        elif (workers or os.cpu_count() or 1) > 1 and len(jobs) > 1:
            n = min(workers or os.cpu_count() or 1, len(jobs))
            with _single_threaded_blas(), \
                    ProcessPoolExecutor(max_workers=n, mp_context=get_context("spawn")) as ex:
                futures = {ex.submit(_job, j): i for i, j in enumerate(jobs)}
                for f in as_completed(futures):
                    results[futures[f]] = f.result()
                    bar.update()
        else:
            for i, j in enumerate(jobs):
                results[i] = _job(j)
                bar.update()
    finally:
        bar.close()
    return results


def run_all(sc: Scenario, out_dir=None, workers: int | None = None, scheduler: str | None = None,
            plot: bool = True) -> Summary:
    """Every variant of ``sc``; files in out_dir (None: nothing written)."""
    from . import master

    variants = sc.variants()
    single = len(variants) == 1
    stems = [master.run_stem(v) if single else f"{i:02d}_{master.run_stem(v)}"
             for i, v in enumerate(variants)]
    results = run_variants(variants, out_dir, workers, scheduler, plot_each=single and plot,
                           stems=stems, desc=sc.name)
    summary = Summary(results)
    summary.rows = [_results.summary_row(r, sc.plot["variables"]) for r in results]
    if out_dir is None:
        return summary
    out = Path(out_dir)
    files = {"runs": [r.files for r in results]}
    files["summary_csv"] = str(_results.write_table(out / "summary.csv", summary.rows))
    files["summary_json"] = str(_results.write_json(out / "summary.json", {
        "scenario": sc.name, "file": str(sc.file), "description": sc.description,
        "V_F_m_s": sc.V_F, "runs": [{"label": r.label, "scenario": r.scenario, "metrics": r.metrics,
                                      "files": r.files, "elapsed_s": r.elapsed_s} for r in results]}))
    if plot and not single:
        units = master.unit_of(variants[0])
        files["png"] = str(_results.plot_runs(
            out / f"{sc.name}.png", results, sc.plot["variables"], sc.plot["units"], units,
            title=sc.plot.get("title") or sc.description or sc.name, labels=sc.plot.get("labels")))
    if plot and sc.sweep is not None and len(sc.sweep.values) > 1:
        param = sc.sweep.parameter
        scale, xlabel = 1.0, param
        if sc.V_F and all(isinstance(v, str) and "V_F" in v for v in sc.sweep.values):
            scale, xlabel = 1.0 / sc.V_F, f"{param} / V_F (V_F = {sc.V_F:.2f} m/s)"
        cols = [f"{q}:peak" for q in sc.plot["variables"][:3]] + [f"{sc.plot['variables'][0]}:tail_ratio"]
        if any("peak_u" in r for r in summary.rows):
            cols.append("peak_u")
        rows = [dict(r, **{param: res.scenario["sweep"]["value"]}) for r, res in zip(summary.rows, results)]
        files["sweep_png"] = str(_results.plot_sweep(out / f"{sc.name}_sweep.png", rows, param, cols,
                                                     title=sc.name, x_label=xlabel, x_scale=scale))
    summary.files = files
    return summary
