"""Runs on a Dask cluster that shares no file system with the client.

The client sends what a run needs: each FMU once per worker, named by its
content hash (:class:`FMUDepot`, a worker plugin: it writes the files into the
worker's own directory on every worker, present and future), and the concrete
scenarios, in batches sized by the time their runs take (batches.Batcher);
workers send back RunResults.  Only the client writes
files.  Imported only when a scheduler is given (it imports distributed).
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import replace
from functools import lru_cache
from pathlib import Path

try:
    from distributed import Client, WorkerPlugin, as_completed, get_worker
except ImportError:  # one line naming the extra to install (wingflap.extras)
    from wingflap.extras import MissingExtra

    raise MissingExtra("cluster", "distributed", "a sweep on a Dask scheduler") from None

from wingflap.cosim.batches import IN_FLIGHT, Batcher, fmu_hash, landed, pack, run_packed, shipped_size
from wingflap.cosim.scenario import Scenario

# Dask settings for a cluster that runs sweeps of short runs (docs/scenarios.md), set where
# its workers start and where the client connects (dask.config.set before a LocalCluster
# and its Client: its workers take the client's config; a YAML file or DASK_* variables
# on each machine of another cluster).
# A worker samples its task thread's stack every 10 ms for the dashboard's profile, and
# measures its memory every 100 ms, its machine every 500 ms and its event loop every
# 20 ms: beside runs of a millisecond that is CPU the runs lose (on the 2 cores of
# bench_sweep.py: a 10,000-run sweep 9.1-10.6 s with Dask's defaults, 8.2-8.9 s with
# these; the client process, where a LocalCluster's scheduler runs, 1.6-2.0 -> 1.3-1.5 s).
# Nothing a sweep needs is lost: memory limits still act (within 1 s), the dashboard
# shows coarser plots and no profile.
# One is the client's: it fetches results from the workers, not through the scheduler,
# which would take in and send out every byte again (in a LocalCluster the scheduler is
# in the client's process: 40 results of 6 MB cost that process 1.0 s of CPU, directly
# 0.62 s). It needs the workers reachable from the client (a LocalCluster, one network);
# behind a gateway that forwards only the scheduler, leave it out.
SHORT_RUNS = {
    "distributed.worker.profile.enabled": False,
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.admin.tick.interval": "200ms",
    "distributed.client.direct-to-workers": True,
}


class FMUDepot(WorkerPlugin):
    """Puts FMU files (by content hash) into each worker's own directory."""

    def __init__(self, blobs: dict):
        self.blobs = blobs  # hash -> bytes
        self.name = self.name_of(blobs)

    @staticmethod
    def name_of(hashes) -> str:
        """The plugin name of a set of FMU hashes (one registration per set)."""
        return "wingflap-fmus-" + hashlib.sha256("".join(sorted(hashes)).encode()).hexdigest()[:16]

    def setup(self, worker):
        folder = Path(worker.local_directory) / "wingflap-fmus"
        folder.mkdir(parents=True, exist_ok=True)
        for h, data in self.blobs.items():
            p = folder / f"{h}.fmu"
            if not p.is_file():
                tmp = folder / f".{h}.{os.getpid()}.tmp"
                tmp.write_bytes(data)
                os.replace(tmp, p)


@lru_cache(maxsize=256)
def _worker_copy(folder: str, h: str):
    """(path, ModelInfo) of this worker's copy of the FMU of content hash h: the file
    never changes (it is named by its content), so it is read once per worker, not
    looked up per run (model_info's cache stats the file: 3 FMUs a run)."""
    from wingflap.fmi.info import model_info

    local = Path(folder) / "wingflap-fmus" / f"{h}.fmu"
    return local, model_info(local)


def _on_worker(variant: Scenario, hashes: dict) -> Scenario:
    """The variant (sent without ModelInfo: batches.pack(models=False)) with every FMU
    path replaced by this worker's copy and its ModelInfo."""
    folder = get_worker().local_directory
    fmus = {}
    for k, i in variant.fmus.items():
        local, model = _worker_copy(folder, hashes[str(i.path)])
        fmus[k] = replace(i, path=local, model=model)
    return replace(variant, fmus=fmus)


def _run_batch_remote(data: bytes, hashes):
    """(seconds, batches.ship(results)) of a packed batch (batches.pack), run on this
    worker's copies of the FMUs."""
    return run_packed(data, prepare=lambda v: _on_worker(v, hashes))


def _threads(client) -> int:
    """The cluster's worker threads now (workers join and leave during a sweep)."""
    return max(1, sum(client.nthreads().values()))


def run_on_cluster(jobs, scheduler, on_result):
    """Run [(index, variant)] on a cluster; on_result(index, result) per run.

    scheduler: its address ("tcp://host:port": a client is made for these runs
    and closed after them) or a distributed.Client the caller keeps (several
    sweeps on one connection: the FMUs then go to the workers once)."""
    paths = sorted({str(i.path) for _, v in jobs for i in v.fmus.values()})
    hashes = {p: fmu_hash(p) for p in paths}
    name = FMUDepot.name_of(hashes.values())
    own = not isinstance(scheduler, Client)
    client = Client(scheduler) if own else scheduler
    try:
        registered = getattr(client, "_wingflap_depots", set())
        if name not in registered:  # each FMU once per worker (the plugin runs on joiners too)
            client.register_plugin(FMUDepot({h: Path(p).read_bytes() for p, h in hashes.items()}))
            registered.add(name)
            client._wingflap_depots = registered
        n = _threads(client)
        batcher = Batcher(jobs, n)
        running = as_completed(with_results=True)  # gathered as each finishes, not when asked
        futures = set()

        def submit() -> bool:
            batch = batcher.take()
            if batch:
                f = client.submit(_run_batch_remote, pack(batch, models=False), hashes, pure=False)
                futures.add(f)
                running.add(f)
            return bool(batch)

        try:
            while len(futures) < IN_FLIGHT * n and submit():
                pass
            variant_of = dict(jobs).__getitem__
            for f, (seconds, message) in running:
                futures.discard(f)
                batcher.measured(seconds, *shipped_size(message))
                # the next batches before handling these (no worker waits on the client),
                # as many as the threads there are now: IN_FLIGHT each
                n = batcher.workers = _threads(client)
                while len(futures) < IN_FLIGHT * n and submit():
                    pass
                for i, res in landed(message, variant_of):
                    on_result(i, res)
        except BaseException:
            client.cancel(list(futures))
            raise
    finally:
        if own:
            client.close()
