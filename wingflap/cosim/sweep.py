"""Run every variant of a scenario (cases x sweep points): serially, in local
processes, or on a Dask cluster that shares no file system with the client.

``run_variants(variants, workers=None, scheduler=None) -> [RunResult]`` (no files)
``run_all(scenario, out_dir=None, workers=None, scheduler=None, plot=True) -> Summary``

* one variant, or ``workers=1``: in this process;
* ``workers`` local processes (default: all cores), spawned (every run loads
  its FMUs afresh, no state is shared), one BLAS thread each;
* ``scheduler="tcp://host:port"`` (or a distributed.Client): a Dask cluster
  (wingflap.cosim.cluster).  The client sends what a
  run needs: each FMU once per worker, named by its content hash (a worker
  plugin writes it into the worker's own directory, also for workers that
  join later), and the concrete scenarios; workers send back RunResults.

Only the client writes files (wingflap.cosim.outputs into a
wingflap.results.files.ResultsFolder): a worker never needs to see the
client's folders.  Runs go to workers in batches (``batches_per_worker``
per worker), so that dispatch costs little beside runs of a fraction of a
second.  Runs are deterministic: the three ways give identical numbers.

Ctrl-C or SIGTERM (``Terminated``, raised by the CLI's handler) stops the
workers at once and raises :class:`Interrupted` after keeping the finished
runs in ``<out>.incomplete/``; the target folder keeps the previous results.
"""
from __future__ import annotations

import math
import os
import signal
from contextlib import contextmanager
from dataclasses import dataclass, field
from glob import escape as glob_escape
from pathlib import Path

from wingflap.cosim import outputs as _outputs
from wingflap.results.files import ResultsFolder
from wingflap.cosim.scenario import Scenario

BATCHES_PER_WORKER = 2


class Terminated(BaseException):
    """SIGTERM arrived (raised in the main thread by the CLI's signal handler)."""


class Interrupted(Exception):
    """A sweep stopped by Ctrl-C or SIGTERM: ``done`` of ``total`` runs finished,
    kept in ``kept`` (None when nothing was written); ``signal`` is SIGINT or SIGTERM."""

    def __init__(self, done: int, total: int, kept, sig: int):
        self.done, self.total, self.kept, self.signal = done, total, kept, sig
        where = f"the finished runs are in {kept} (marked incomplete)" if kept else "nothing was written"
        super().__init__(f"interrupted: {done} of {total} runs done; {where}")


@dataclass
class Summary:
    results: list                 # RunResult in variant order
    files: dict = field(default_factory=dict)
    rows: list = field(default_factory=list)


# ------------------------------------------------------------------- workers

def _run_batch(batch):
    """[(index, variant)] -> [(index, RunResult)] (in a worker or here)."""
    from wingflap.cosim import master
    return [(i, master.run(v, out_dir=None)) for i, v in batch]


@contextmanager
def _children_ignore_sigint():
    """Workers started in here are born ignoring SIGINT: Ctrl-C reaches the whole
    process group, and the parent stops the workers itself. Set before the spawn,
    not in a Pool initializer, because a worker still importing when Ctrl-C comes
    would print a KeyboardInterrupt traceback (an ignored disposition survives
    exec, and Python then installs no KeyboardInterrupt handler of its own)."""
    import threading
    if threading.current_thread() is not threading.main_thread():
        yield                   # signal.signal works only there; the caller owns Ctrl-C
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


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


def batches(jobs: list, workers: int, per_worker: int = BATCHES_PER_WORKER) -> list:
    """Split [(index, variant)] into about per_worker batches per worker (order kept)."""
    n = max(1, min(len(jobs), workers * per_worker))
    size = math.ceil(len(jobs) / n)
    return [jobs[k:k + size] for k in range(0, len(jobs), size)]


def _local_runs(jobs, n, on_result):
    from multiprocessing import get_context

    with _single_threaded_blas(), _children_ignore_sigint():
        pool = get_context("spawn").Pool(n)
    try:
        for batch in pool.imap_unordered(_run_batch, batches(jobs, n)):
            for i, res in batch:
                on_result(i, res)
        pool.close()
    except BaseException:
        pool.terminate()        # Ctrl-C, SIGTERM or a failed run: stop every worker now
        raise
    finally:
        pool.join()


def _progress(total, desc):
    from tqdm import tqdm
    return tqdm(total=total, desc=desc, unit="run", disable=None if total > 1 else True)


def run_variants(variants: list, workers: int | None = None, scheduler: str | None = None,
                 desc: str = "runs", on_result=None) -> list:
    """RunResults of concrete scenarios, in order (see the module docstring).

    on_result(index, result): called in this process as each run arrives."""
    results = [None] * len(variants)
    jobs = list(enumerate(variants))
    bar = _progress(len(jobs), desc)

    def arrived(i, res):
        results[i] = res
        bar.update()
        if on_result is not None:
            on_result(i, res)
    try:
        n = min(workers or os.cpu_count() or 1, len(jobs))
        if scheduler:
            from wingflap.cosim.cluster import run_on_cluster
            run_on_cluster(jobs, scheduler, arrived)
        elif n > 1:
            _local_runs(jobs, n, arrived)
        else:
            for i, res in _run_batch(jobs):
                arrived(i, res)
    finally:
        bar.close()
    return results


def run_all(sc: Scenario, out_dir=None, workers: int | None = None, scheduler: str | None = None,
            plot: bool = True) -> Summary:
    """Every variant of ``sc``; files in out_dir (None: nothing written).

    The folder is replaced as a whole when every run is in (result_files.ResultsFolder);
    on Ctrl-C/SIGTERM the finished runs go to <out_dir>.incomplete/ and Interrupted is raised."""
    variants = sc.variants()
    single = len(variants) == 1
    stems = [_outputs.run_stem(v) if single else f"{i:02d}_{_outputs.run_stem(v)}"
             for i, v in enumerate(variants)]
    if out_dir is None:
        results = run_variants(variants, workers, scheduler, desc=sc.name)
        return Summary(results, rows=_outputs.summary_rows(sc, results))
    done = []
    with ResultsFolder(out_dir) as folder:
        def write(i, res):
            try:
                _outputs.write_run(res, variants[i], folder.path, plot=single and plot, stem=stems[i],
                                   final=folder.target)
            except BaseException:
                # Ctrl-C in the middle of a run's files: none of them is kept, so a
                # kept folder holds whole runs only, as its INCOMPLETE.json lists them
                for f in folder.path.glob(f"{glob_escape(stems[i])}.*"):
                    f.unlink(missing_ok=True)
                raise
            done.append(i)
        try:
            results = run_variants(variants, workers, scheduler, desc=sc.name, on_result=write)
        except (KeyboardInterrupt, Terminated) as e:
            sig = signal.SIGTERM if isinstance(e, Terminated) else signal.SIGINT
            kept = None
            if done:
                kept = folder.keep_incomplete({"interrupted_by": signal.Signals(sig).name,
                                               "runs_done": len(done), "runs_total": len(variants),
                                               "done": [stems[i] for i in sorted(done)],
                                               "missing": [stems[i] for i in range(len(variants))
                                                           if i not in done]})
            raise Interrupted(len(done), len(variants), kept, sig) from None
        summary = Summary(results)
        summary.rows = _outputs.summary_rows(sc, results)
        summary.files = _outputs.write_summary(sc, results, folder.path, plot=plot and not single,
                                               final=folder.target, rows=summary.rows)
        folder.commit()
    return summary


