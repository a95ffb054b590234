"""Runs on a Dask cluster that shares no file system with the client.

The client sends what a run needs: each FMU once per worker, named by its
content hash (:class:`FMUDepot`, a worker plugin: it writes the files into the
worker's own directory on every worker, present and future), and the concrete
scenarios, in batches; workers send back RunResults.  Only the client writes
files.  Imported only when a scheduler is given (it imports distributed).
"""
from __future__ import annotations

import hashlib
import os
from dataclasses import replace
from pathlib import Path

from distributed import Client, WorkerPlugin, as_completed, get_worker

from wingflap.cosim.scenario import Scenario
from wingflap.cosim.sweep import _run_batch, batches


def fmu_hash(path) -> str:
    """sha256 of an FMU file (its identity on the workers)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


class FMUDepot(WorkerPlugin):
    """Puts FMU files (by content hash) into each worker's own directory."""

    def __init__(self, blobs: dict):
        self.blobs = blobs            # hash -> bytes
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


def _on_worker(variant: Scenario, hashes: dict) -> Scenario:
    """The variant with every FMU path replaced by this worker's copy."""
    folder = Path(get_worker().local_directory) / "wingflap-fmus"
    fmus = {k: replace(i, path=folder / f"{hashes[str(i.path)]}.fmu") for k, i in variant.fmus.items()}
    return replace(variant, fmus=fmus)


def _run_batch_remote(batch, hashes):
    return _run_batch([(i, _on_worker(v, hashes)) for i, v in batch])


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
        if name not in registered:      # each FMU once per worker (the plugin runs on joiners too)
            client.register_plugin(FMUDepot({h: Path(p).read_bytes() for p, h in hashes.items()}))
            registered.add(name)
            client._wingflap_depots = registered
        n = max(1, len(client.scheduler_info(n_workers=-1)["workers"]))
        futures = client.map(_run_batch_remote, batches(jobs, n), hashes=hashes, pure=False)
        try:
            for f in as_completed(futures):
                for i, res in f.result():
                    on_result(i, res)
        except BaseException:
            client.cancel(futures)
            raise
    finally:
        if own:
            client.close()
