"""Runs in batches, the same in this process, a local worker process or a Dask worker
(wingflap.cosim.sweep and wingflap.cosim.cluster both import it, neither the other).

A batch is [(index, variant)]; each variant runs with wingflap.cosim.master.run
and comes back as (index, RunResult).  [results] record_interval thins the
stored time history here, in the worker, so that less crosses the wire; the
metrics were computed by the run on every communication point.

Batch sizes (:class:`Batcher`): a sweep's runs take anything from a millisecond
to minutes, so a batch is sized by the time its runs take, measured on the first
ones, not by a count: guided self-scheduling (Polychronopoulos & Kuck 1987, as
OpenMP's ``schedule(guided)``): each new batch takes 1/(in_flight x workers) of
the runs not yet handed out, at most TARGET_BATCH_S seconds and MAX_BATCH_BYTES
of results, so that dispatch (a few ms a batch) is a small share of a long sweep,
the batches get smaller towards the end (no worker waits on the last big one)
and the client holds at most in_flight x workers batches of results at once
(local processes: WorkerPool.DEPTH per worker, wingflap.cosim.pool; Dask: IN_FLIGHT per thread).
"""

from __future__ import annotations

import copyreg
import hashlib
import io
import json
import math
import pickle
import time

import numpy as np

BATCHES_PER_WORKER = 2
MAX_BATCH = 32  # runs per batch of batches() (a fixed split: the serial sweep; workers get Batcher's)
IN_FLIGHT = 2  # batches handed to each Dask worker thread at once: one running, one waiting
FIRST_BATCH = 2  # runs in each of the first batches, which measure a run's time
TARGET_BATCH_S = 0.5  # seconds of work per batch once a run's time is known
MAX_BATCH_BYTES = 16 << 20  # results of one batch: what the client holds per batch


def batches(jobs: list, workers: int, per_worker: int = BATCHES_PER_WORKER, max_batch: int = MAX_BATCH) -> list:
    """Split [(index, variant)] into about per_worker batches per worker, at most
    max_batch runs each (order kept)."""
    n = max(1, min(len(jobs), workers * per_worker))
    size = max(1, min(math.ceil(len(jobs) / n), max_batch))
    return [jobs[k : k + size] for k in range(0, len(jobs), size)]


class Batcher:
    """Hands out [(index, variant)] in batches sized as the module docstring says.

    ``take()`` -> the next batch (in order), or [] when every run is handed out;
    ``measured(seconds, runs, nbytes)`` after each batch: its time in its worker, its
    run count and the bytes of its results (:func:`shipped_size`), which replace the
    cost of one run known so far (the latest batch is the best estimate: see below)."""

    def __init__(
        self,
        jobs: list,
        workers: int,
        target_s: float = TARGET_BATCH_S,
        max_bytes: int = MAX_BATCH_BYTES,
        in_flight: int = IN_FLIGHT,
    ):
        self.jobs, self.workers, self.in_flight = list(jobs), max(1, workers), in_flight
        self.target_s, self.max_bytes = target_s, max_bytes
        self.next = 0
        self.runs_measured, self.seconds, self.bytes = 0, 0.0, 0

    def take(self) -> list:
        left = len(self.jobs) - self.next
        size = min(left, max(1, math.ceil(left / (self.in_flight * self.workers))))
        if self.runs_measured:
            per_s = self.seconds / self.runs_measured
            per_b = self.bytes / self.runs_measured
            size = min(size, max(1, int(self.target_s / per_s) if per_s > 0 else size))
            size = min(size, max(1, int(self.max_bytes / per_b) if per_b > 0 else size))
        else:
            size = min(size, FIRST_BATCH)
        batch = self.jobs[self.next : self.next + size]
        self.next += size
        return batch

    def measured(self, seconds: float, runs: int, nbytes: int) -> None:
        """The cost of a run from the latest batch (the first ones carry each worker's
        start-up: loading the FMUs; an average over all would keep that for long)."""
        if runs:
            self.runs_measured, self.seconds, self.bytes = runs, seconds, nbytes


def thin(result, interval):
    """The RunResult keeping every interval-th point (an int) or one point per interval
    (seconds: the first point at or after each multiple from the start); the last point
    is always kept.  None: unchanged."""
    if interval is None or len(result.time) < 2:
        return result
    t = result.time
    if isinstance(interval, int):
        keep = np.arange(0, len(t), interval)
    else:
        marks = t[0] + interval * np.arange(0, math.floor((t[-1] - t[0]) / interval + 1e-9) + 1)
        keep = np.unique(np.searchsorted(t, marks - 1e-9 * interval))
    if keep[-1] != len(t) - 1:
        keep = np.append(keep, len(t) - 1)
    result.time, result.data = t[keep], result.data[keep]
    return result


def run_batch(batch):
    """[(index, variant)] -> [(index, RunResult)] (in a worker or here)."""
    from wingflap.cosim import master

    return [(i, thin(master.run(v, out_dir=None), v.results.get("record_interval"))) for i, v in batch]


def timed_batch(batch):
    """(seconds in this process, run_batch(batch)): what a Batcher measures."""
    t0 = time.perf_counter()
    out = run_batch(batch)
    return time.perf_counter() - t0, out


def ship(results: list) -> tuple:
    """[(index, RunResult)] as one message (in the worker): the batch's histories in one
    time and one data array, names and units once, each run's metrics beside, not its
    scenario dict (the client has the variant: :func:`landed` puts it back).  Pickled
    one by one (two arrays and several dicts each), 350 RunResults cost ~45 us a run
    here and ~80 us in the client, which on a 2-core machine shares the workers' cores.
    Runs on one time grid (a sweep's usual case) send it once ("grid"): a sixth of
    the bytes of bench_sweep.py's runs (5 recorded columns beside time)."""
    if not results:
        return ("runs", [])
    first = results[0][1]
    if any(r.names != first.names or r.units != first.units for _, r in results):
        return ("runs", results)
    meta = [(i, r.name, r.label, r.metrics, r.files, r.elapsed_s, len(r.time)) for i, r in results]
    data_all = np.concatenate([r.data for _, r in results])
    if all(np.array_equal(r.time, first.time) for _, r in results):
        return ("grid", first.names, first.units, meta, first.time, data_all)
    time_all = np.concatenate([r.time for _, r in results])
    return ("packed", first.names, first.units, meta, time_all, data_all)


def shipped_size(message: tuple) -> tuple:
    """(runs, bytes of their histories) of a :func:`ship` message (what a Batcher measures)."""
    if message[0] == "runs":
        return len(message[1]), sum(r.time.nbytes + r.data.nbytes for _, r in message[1])
    runs = len(message[3])
    grids = runs if message[0] == "grid" else 1  # the client gives each run its own copy
    return runs, grids * message[4].nbytes + message[5].nbytes


def landed(message: tuple, variant_of) -> list:
    """The [(index, RunResult)] of a :func:`ship` message; variant_of(index): the run's
    variant here (its scenario dict, with this machine's FMU paths)."""
    from wingflap.results.run import RunResult

    if message[0] == "runs":
        return message[1]
    kind, names, units, meta, time_all, data_all = message
    if kind not in ("grid", "packed"):  # a worker of another wingflap version
        raise ValueError(f"a batch of results of unknown kind {kind!r} (is the worker's wingflap another version?)")
    out, at = [], 0
    for i, name, label, metrics, files, elapsed, n in meta:
        # copies, not views: a kept result must not hold its whole batch's arrays
        t = time_all.copy() if kind == "grid" else time_all[at : at + n].copy()
        d = data_all[at : at + n].copy()
        at += n
        res = RunResult(name, label, t, list(names), d, metrics, variant_of(i).as_dict(), files, elapsed, dict(units))
        out.append((i, res))
    return out


def _none():
    return None


def pack(batch, models: bool = True) -> bytes:
    """[(index, variant)] as bytes with each FMU's ModelInfo as a reference to its file
    (models=False: as None, for a Dask worker, which puts its own copy of the FMU in).
    The parsed modelDescriptions are most of a pickled variant and of the cost of
    sending it; a worker reads each file once (wingflap.fmi.info.model_info caches it).
    Done in the pickler's dispatch_table (looked up in C, per ModelInfo only), not by
    copying every variant without it (a dataclasses.replace per FMU and variant, the
    client's largest cost) nor by persistent_id (a Python call per object pickled:
    39 us a variant, against 9 us)."""
    from wingflap.fmi.info import ModelInfo, model_info

    paths = {id(i.model): str(i.path) for _, v in batch for i in v.fmus.values() if i.model is not None}
    buf = io.BytesIO()
    pickler = pickle.Pickler(buf, protocol=pickle.HIGHEST_PROTOCOL)
    pickler.dispatch_table = copyreg.dispatch_table.copy()
    pickler.dispatch_table[ModelInfo] = (lambda m: (model_info, (paths[id(m)],))) if models else (lambda m: (_none, ()))
    pickler.dump(batch)
    return buf.getvalue()


def unpack(data: bytes) -> list:
    """The batch of pack()."""
    return pickle.loads(data)


def run_packed(data: bytes, prepare=None):
    """(seconds, ship(results)) of a packed batch (in a local worker process; on a Dask
    worker prepare(variant) first puts in that worker's copies of the FMUs)."""
    batch = unpack(data)
    if prepare is not None:
        batch = [(i, prepare(v)) for i, v in batch]
    seconds, results = timed_batch(batch)
    return seconds, ship(results)


def fmu_hash(path) -> str:
    """sha256 of an FMU file (its identity in run keys and on Dask workers)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def run_key(variant, fmu_hashes: dict) -> str:
    """sha256 of a concrete run: its resolved scenario (every value in SI, the time
    grid, connections, record) with each FMU named by its content hash, not its path."""
    d = variant.as_dict()
    d.pop("file", None)
    for k, f in d["fmus"].items():
        f["fmu"] = fmu_hashes[str(variant.fmus[k].path)]
    d["record_interval"] = variant.results.get("record_interval")
    text = json.dumps(d, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()
