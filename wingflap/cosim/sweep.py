"""Run every variant of a scenario (cases x sweep points): serially, in local
processes, or on a Dask cluster that shares no file system with the client.

``run_variants(variants, workers=None, scheduler=None) -> [RunResult]`` (no files)
``run_all(scenario, out_dir=None, workers=None, scheduler=None, plot=True) -> Summary``

* one variant, or ``workers=1``: in this process;
* ``workers`` local processes (default: all cores), spawned, one BLAS thread
  each, and kept for this process's next sweep (pool.KEEP_IDLE_S; pool.release()
  ends them): every run instantiates its FMUs afresh, no run's state is shared;
* ``scheduler="tcp://host:port"`` (or a distributed.Client): a Dask cluster
  (wingflap.cosim.cluster).  The client sends what a
  run needs: each FMU once per worker, named by its content hash (a worker
  plugin writes it into the worker's own directory, also for workers that
  join later), and the concrete scenarios; workers send back RunResults.

Only the client writes files (wingflap.cosim.outputs into a
wingflap.results.files.ResultsFolder): a worker never needs to see the
client's folders.  Runs go to workers in batches sized by the time their
runs take (wingflap.cosim.batches.Batcher), so that dispatch costs little
beside runs of a millisecond and no worker waits long at the end.  Runs are
deterministic: the three ways give identical numbers.

Ctrl-C or SIGTERM (``Terminated``, raised by the CLI's handler) stops the
workers at once and raises :class:`Interrupted` after keeping the finished
runs in ``<out>.incomplete/``; the target folder keeps the previous results.

Above ``format.STORE_AUTO_RUNS`` runs (or with [results] store = "parquet") the
runs go into one Parquet store (wingflap.results.store) as they arrive, not a
CSV per run; such a sweep stopped by Ctrl-C, SIGTERM, a failed run or a killed
client continues with ``resume=True`` (``wingflap run --resume``): the runs
stored, known by their run key (batches.run_key: the concrete scenario and the
FMUs' contents), are not run again.
"""

from __future__ import annotations

import os
import shutil
import signal
import sys
import threading
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from glob import escape as glob_escape
from pathlib import Path

from wingflap.cosim import outputs as _outputs
from wingflap.cosim.batches import BATCHES_PER_WORKER, batches, run_batch  # noqa: F401
from wingflap.cosim.scenario import Scenario
from wingflap.results.files import ResultsFolder

_run_batch = run_batch  # the old private name


class Terminated(BaseException):
    """SIGTERM arrived (raised in the main thread by the CLI's signal handler)."""


class Interrupted(Exception):
    """A sweep stopped by Ctrl-C or SIGTERM: ``done`` of ``total`` runs finished,
    kept in ``kept`` (None when nothing was written); ``signal`` is SIGINT or SIGTERM."""

    def __init__(self, done: int, total: int, kept, sig: int, resumable: bool = False):
        self.done, self.total, self.kept, self.signal = done, total, kept, sig
        where = f"the finished runs are in {kept} (marked incomplete)" if kept else "nothing was written"
        if kept and resumable:
            where += "; continue with --resume"
        super().__init__(f"interrupted: {done} of {total} runs done; {where}")


@dataclass
class Summary:
    results: list  # RunResult in variant order (a store: the first few, no histories)
    files: dict = field(default_factory=dict)
    rows: list = field(default_factory=list)
    n_runs: int = 0  # runs of the scenario (a resumed store: stored before too)
    store: Path | None = None  # the folder of a Parquet store (wingflap.load_results)

    def __post_init__(self):
        self.n_runs = self.n_runs or len(self.results)


# ------------------------------------------------------------------- workers


@contextmanager
def _children_ignore_sigint():
    """Workers started in here are born ignoring SIGINT: Ctrl-C reaches the whole
    process group, and the parent stops the workers itself. Set before the spawn,
    not in a Pool initializer, because a worker still importing when Ctrl-C comes
    would print a KeyboardInterrupt traceback (an ignored disposition survives
    exec, and Python then installs no KeyboardInterrupt handler of its own)."""
    if threading.current_thread() is not threading.main_thread():
        yield  # signal.signal works only there; the caller owns Ctrl-C
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


_BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@contextmanager
def _single_threaded_blas():
    """Spawned workers inherit this environment: one BLAS thread each, so that
    n workers on n cores do not oversubscribe them (OpenBLAS starts a thread per
    core in every process). A value the user set is kept."""
    saved = {k: os.environ.get(k) for k in _BLAS_THREADS}
    for k in _BLAS_THREADS:
        os.environ.setdefault(k, "1")
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)


@contextmanager
def _objects_frozen():
    """The objects alive when the runs start (the sweep's variants, ~60 a run) kept out of
    the cyclic garbage collector's way until they end (gc.freeze / gc.unfreeze): every
    full collection, triggered by the objects each arriving result makes, walked all of
    them (half of the client's cost of taking in a result with 2,000 variants alive)."""
    import gc

    if gc.get_freeze_count():  # the caller froze objects itself: unfreeze would undo that
        yield
        return
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def _local_runs(jobs, n, on_result):
    """Run [(index, variant)] in n spawned processes (wingflap.cosim.pool), in batches
    sized as results come back (batches.Batcher); on_result(index, result) here, per run."""
    from wingflap.cosim.batches import Batcher, landed, pack, run_packed, shipped_size
    from wingflap.cosim.pool import WorkerPool, kept

    batcher = Batcher(jobs, n, in_flight=WorkerPool.DEPTH)
    variant_of = dict(jobs).__getitem__

    def take():
        batch = batcher.take()
        return ([i for i, _ in batch], pack(batch)) if batch else None

    def received(out):  # before the next take(): it is sized by this batch
        seconds, message = out
        batcher.measured(seconds, *shipped_size(message))

    def done(_runs, out):
        for i, res in landed(out[1], variant_of):
            on_result(i, res)

    def start():
        with _single_threaded_blas(), _children_ignore_sigint():
            return WorkerPool(n, run_packed)

    # the workers of this process's previous sweep, if it left them (pool.kept) and they
    # were started alike: the same working directory (relative FMU paths), BLAS threads
    # and Ctrl-C disposition; an exception (Ctrl-C, SIGTERM, a failed run) stops them at once
    started_as = (
        os.getcwd(),
        tuple(os.environ.get(k) for k in _BLAS_THREADS),
        threading.current_thread() is threading.main_thread(),
    )
    with kept((n, run_packed, started_as), start) as pool:
        pool.run(take, done, received)


def _progress(total, desc):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="run", disable=None if total > 1 else True)


def run_variants(
    variants: list,
    workers: int | None = None,
    scheduler: str | None = None,
    desc: str = "runs",
    on_result=None,
    keep: bool = True,
    skip=(),
) -> list:
    """RunResults of concrete scenarios, in order (see the module docstring).

    on_result(index, result): called in this process as each run arrives (once per
    run: a batch that a lost Dask worker had is run again elsewhere, and a run that
    arrives twice is passed on once); keep=False: return no results (a store keeps
    them); skip: indices not to run (already stored)."""
    results = [None] * len(variants)
    skip = set(skip)
    jobs = [(i, v) for i, v in enumerate(variants) if i not in skip]
    bar = _progress(len(jobs), desc)
    seen = set()

    def arrived(i, res):
        if i in seen:
            return
        seen.add(i)
        if keep:
            results[i] = res
        bar.update()
        if on_result is not None:
            on_result(i, res)

    try:
        with _objects_frozen():
            n = min(workers or os.cpu_count() or 1, len(jobs))
            if scheduler:
                from wingflap.cosim.cluster import run_on_cluster

                run_on_cluster(jobs, scheduler, arrived)
            elif n > 1:
                _local_runs(jobs, n, arrived)
            else:
                for batch in batches(jobs, 1):
                    for i, res in run_batch(batch):
                        arrived(i, res)
    finally:
        bar.close()
    return results


def run_all(
    sc: Scenario,
    out_dir=None,
    workers: int | None = None,
    scheduler: str | None = None,
    plot: bool = True,
    resume: bool = False,
) -> Summary:
    """Every variant of ``sc``; files in out_dir (None: nothing written).

    The folder is replaced as a whole when every run is in (result_files.ResultsFolder);
    on Ctrl-C/SIGTERM the finished runs go to <out_dir>.incomplete/ and Interrupted is raised.
    A sweep of more than format.STORE_AUTO_RUNS runs (or [results] store = "parquet")
    writes the Parquet store (wingflap.results.store); resume: continue an interrupted one."""
    if out_dir is not None and uses_store(sc):
        return _run_into_store(sc, Path(out_dir), workers, scheduler, plot, resume)
    if resume:
        from wingflap.cosim.scenario import ScenarioError

        raise ScenarioError(
            sc.file,
            "--resume",
            f"{sc.n_runs()} run(s) written as a CSV per run: --resume "
            'continues a Parquet store only (set [results] store = "parquet")',
        )
    variants = sc.variants()
    single = len(variants) == 1
    stems = [_outputs.run_stem(v) if single else f"{i:02d}_{_outputs.run_stem(v)}" for i, v in enumerate(variants)]
    if out_dir is None:
        results = run_variants(variants, workers, scheduler, desc=sc.name)
        return Summary(results, rows=_outputs.summary_rows(sc, results))
    done = []
    with ResultsFolder(out_dir) as folder:

        def write(i, res):
            try:
                _outputs.write_run(
                    res, variants[i], folder.path, plot=single and plot, stem=stems[i], final=folder.target
                )
            except BaseException:
                # Ctrl-C in the middle of a run's files: none of them is kept, so a
                # kept folder holds whole runs only, as its INCOMPLETE.json lists them
                for f in folder.path.glob(f"{glob_escape(stems[i])}.*"):
                    f.unlink(missing_ok=True)
                raise
            done.append(i)

        runs_only = None  # the folder's files once every run is in: what Ctrl-C keeps after that
        try:
            results = run_variants(variants, workers, scheduler, desc=sc.name, on_result=write)
            runs_only = set(folder.path.iterdir())
            summary = Summary(results)
            summary.rows = _outputs.summary_rows(sc, results)
            summary.files = _outputs.write_summary(
                sc, results, folder.path, plot=plot and not single, final=folder.target, rows=summary.rows
            )
        except (KeyboardInterrupt, Terminated) as e:
            sig = signal.SIGTERM if isinstance(e, Terminated) else signal.SIGINT
            if runs_only is not None:  # while the summary was written: the runs are kept whole, not it
                for f in set(folder.path.iterdir()) - runs_only:
                    shutil.rmtree(f) if f.is_dir() else f.unlink()
            kept = None
            if done:
                kept = folder.keep_incomplete(
                    {
                        "interrupted_by": signal.Signals(sig).name,
                        "runs_done": len(done),
                        "runs_total": len(variants),
                        "done": [stems[i] for i in sorted(done)],
                        "missing": [stems[i] for i in range(len(variants)) if i not in done],
                    }
                )
            raise Interrupted(len(done), len(variants), kept, sig) from None
        folder.commit()
    return summary


# ------------------------------------------------------------ the Parquet store


def uses_store(sc: Scenario) -> bool:
    """Whether the runs of sc go into the Parquet store ([results] store; auto: above
    format.STORE_AUTO_RUNS runs, so a small scenario keeps its CSV per run)."""
    from wingflap import extras
    from wingflap.cosim.format import STORE_AUTO_RUNS

    store = sc.results.get("store", "auto")
    if store == "parquet":
        extras.require("store", "pyarrow", "pandas", what='[results] store = "parquet"')
        return True
    if store == "auto" and sc.n_runs() > STORE_AUTO_RUNS:
        if extras.have("store"):
            return True
        if not _told_no_store:  # a core install: the runs' files as for a small scenario, said once
            _told_no_store.append(True)
            print(
                f"wingflap: {sc.n_runs()} runs written as a CSV and JSON each: the Parquet store needs "
                "the store extra (pip install 'wingflap[store]')",
                file=sys.stderr,
            )
    return False


_told_no_store: list = []


def _resumable(out: Path):
    """The unfinished store to continue: <out>.incomplete/, else the staging folder
    of a client that died (.NAME.partial-PID whose PID is gone); None if neither."""
    kept = out.parent / f"{out.name}.incomplete"
    if (kept / "manifest.json").is_file():
        return kept
    for p in sorted(out.parent.glob(f".{out.name}.partial-*")):
        try:
            pid = int(p.name.rsplit("-", 1)[1])
            os.kill(pid, 0)
            continue  # a live client owns it
        except (ValueError, ProcessLookupError):
            pass
        except PermissionError:
            continue
        if (p / "manifest.json").is_file():
            return p
    return None


def _run_into_store(sc: Scenario, out: Path, workers, scheduler, plot: bool, resume: bool) -> Summary:
    import hashlib
    import json

    from wingflap.cosim.batches import fmu_hash, run_key
    from wingflap.cosim.scenario import ScenarioError
    from wingflap.results import store as _store

    variants = sc.variants()
    hashes = {p: fmu_hash(p) for p in sorted({str(i.path) for v in variants for i in v.fmus.values()})}
    keys = [run_key(v, hashes) for v in variants]
    manifest = {
        "scenario": sc.name,
        "file": str(sc.file),
        "runs": len(variants),
        "sweep_key": hashlib.sha256("\n".join(keys).encode()).hexdigest(),
        "fmus": {Path(p).name: h for p, h in hashes.items()},
        "keys": keys,
    }
    names, units = [], {}
    for v in variants:
        for q, u in _outputs.units_of(v).items():
            if q not in units:
                names.append(q)
                units[q] = u
    swept = [(lab, unit) for _, lab, unit in _outputs.swept(sc)]
    source = _resumable(out) if resume else None
    first = {}
    with ResultsFolder(out) as folder:
        _store_files = folder.path
        from wingflap.results.files import write_json

        write_json(_store_files / "manifest.json", manifest)
        writer = _store.StoreWriter(folder.path, names, units, swept)
        skip = set()
        if source is not None:
            old = json.loads((source / "manifest.json").read_text())
            stored = _store.stored_runs(source)
            if old.get("sweep_key") != manifest["sweep_key"] or any(
                i >= len(keys) or keys[i] != k for k, i in stored.items()
            ):
                raise ScenarioError(
                    sc.file,
                    "--resume",
                    f"{source} holds runs of a different scenario or "
                    "FMUs (the scenario, a value it resolves to or an FMU file changed since): "
                    "run without --resume to start the sweep again",
                )
            _store.adopt(source, folder.path)
            writer.part = len(list((folder.path / _store._PARTS).glob("part-*.parquet")))
            skip = set(stored.values())

        def arrived(i, res):
            v = variants[i]
            row, meta = _outputs.store_row(sc, res)
            point = {
                lab: si
                for (name, lab, _u) in _outputs.swept(sc)
                for nm, (si, _raw) in v.sweep_point.items()
                if nm == name
            }
            writer.add(i, keys[i], res, v.case_label, point, row, meta)
            if len(first) < _outputs.TERMINAL_RUNS:  # metrics only: the histories are stored
                first[i] = replace(res, time=res.time[:0], data=res.data[:0])

        try:
            run_variants(variants, workers, scheduler, desc=sc.name, on_result=arrived, keep=False, skip=skip)
            writer.flush()
            table = _store.summary_table(folder.path)
            figures = {}
            if plot and sc.sweep is not None and len(sc.sweep.points) > 1:
                # from the parts, before they are merged: a Ctrl-C while they are drawn
                # (seconds, for a big sweep) keeps every run for --resume
                columns = _store.headed_columns(table, skip=("run", "key"))
                figures = _outputs.sweep_figures(sc, columns, folder.path, folder.target)
            # in the try too: until its last step finish keeps the parts that --resume adopts
            files = {k: str(folder.target / Path(v).name) for k, v in writer.finish(manifest, table).items()}
            files.update(figures)
        except BaseException as e:
            # whole runs only: flush the buffered ones, keep the store for --resume
            writer.flush()
            done = len(_store.stored_runs(folder.path))
            kept = None
            sig = signal.SIGTERM if isinstance(e, Terminated) else signal.SIGINT
            if done:
                kept = folder.keep_incomplete(
                    {
                        "interrupted_by": signal.Signals(sig).name
                        if isinstance(e, (KeyboardInterrupt, Terminated))
                        else f"{type(e).__name__}: {e}",
                        "runs_done": done,
                        "runs_total": len(variants),
                        "resume": "wingflap run ... --resume",
                    }
                )
            if isinstance(e, (KeyboardInterrupt, Terminated)):
                raise Interrupted(done, len(variants), kept, sig, resumable=True) from None
            raise
        folder.commit()
    if source is not None:
        shutil.rmtree(source, ignore_errors=True)
    return Summary([first[i] for i in sorted(first)], files, n_runs=len(variants), store=out)
