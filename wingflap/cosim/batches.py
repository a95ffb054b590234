"""Runs in batches, the same in this process, a local worker process or a Dask worker
(wingflap.cosim.sweep and wingflap.cosim.cluster both import it, neither the other).

A batch is [(index, variant)]; each variant runs with wingflap.cosim.master.run
and comes back as (index, RunResult).  [results] record_interval thins the
stored time history here, in the worker, so that less crosses the wire; the
metrics were computed by the run on every communication point.
"""

from __future__ import annotations

import hashlib
import json
import math

import numpy as np

BATCHES_PER_WORKER = 2
MAX_BATCH = 32  # runs per batch at most: a batch's results are what the client holds at once


def batches(jobs: list, workers: int, per_worker: int = BATCHES_PER_WORKER, max_batch: int = MAX_BATCH) -> list:
    """Split [(index, variant)] into about per_worker batches per worker, at most
    max_batch runs each (order kept)."""
    n = max(1, min(len(jobs), workers * per_worker))
    size = max(1, min(math.ceil(len(jobs) / n), max_batch))
    return [jobs[k : k + size] for k in range(0, len(jobs), size)]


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
