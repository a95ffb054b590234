"""Sweeps: identical numbers serial / local processes / a real Dask cluster; summary files.

The cluster test gives its worker its own mount namespace (unshare -m) with
empty tmpfs mounted over dist/ and over the output folder, as a worker on
another machine would see them: the client must send the FMUs, and write every
file itself.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
import threading
import time
from dataclasses import replace

import numpy as np
import pytest
from sweep_text import text

from wingflap.cosim import batches as batches_mod
from wingflap.cosim import scenario as S
from wingflap.cosim import sweep

# the store tests' scenario (tests/sweep_text.py) swept over V alone
TEXT = text("sweep_test", sweep='[sweep]\nparameter = "V"\nvalues = ["0.8 V_F", "0.9 V_F", "1.02 V_F"]\n')


@pytest.fixture(scope="module")
def dist(native_dist):
    return native_dist(["WingFlap", "VelocityFeedback", "Disturbance"])


@pytest.fixture(scope="module")
def sc(tmp_path_factory, dist):
    p = tmp_path_factory.mktemp("sweep") / "s.toml"
    p.write_text(TEXT)
    return S.load(p, dist=dist)


@pytest.fixture(scope="module")
def serial(sc):
    return sweep.run_all(sc, None, workers=1)


def _same(a, b):
    assert [r.label for r in a.results] == [r.label for r in b.results]
    for x, y in zip(a.results, b.results):
        assert x.names == y.names
        assert np.array_equal(x.time, y.time) and np.array_equal(x.data, y.data), x.label
        assert x.metrics == y.metrics
        # rebuilt in the client from its variant and the batch's one list of names and units
        assert x.scenario == y.scenario and x.units == y.units, x.label


def test_serial_runs_are_the_variants(serial, sc):
    labels = [r.label for r in serial.results]
    assert labels == [f"{c}, V = {v} V_F" for c in ("open", "closed") for v in ("0.8", "0.9", "1.02")]
    V = [r.scenario["fmus"]["plant"]["parameters"]["V"] / sc.V_F for r in serial.results]
    assert V == pytest.approx([0.8, 0.9, 1.02] * 2)
    # the swept speed changes the response, the control changes it too
    peaks = [r.metrics["variables"]["plant.h"]["peak"] for r in serial.results]
    assert len(set(peaks)) == 6


def test_processes_give_identical_results(sc, serial, tmp_path):
    out = tmp_path / "proc"
    _same(serial, sweep.run_all(sc, out, workers=2))
    rows = list(csv.DictReader(open(out / "summary.csv")))
    assert len(rows) == 6 and rows[0]["label"] == "open, V = 0.8 V_F"
    assert float(rows[0]["peak |plant.h| [m]"]) == pytest.approx(
        serial.results[0].metrics["variables"]["plant.h"]["peak"]
    )
    assert (out / "sweep_test.png").exists() and (out / "sweep_test_sweep.png").exists()
    assert len(list(out.glob("0*_*.csv"))) == 6


def test_dask_cluster_gives_identical_results(sc, serial):
    """On a LocalCluster started under cluster.SHORT_RUNS (docs/scenarios.md): the
    workers have those settings (every key is one Dask knows: a misspelt key would be
    ignored silently), and the runs equal the serial ones bit for bit (the sweep's own
    client is made under them too, so its results come straight from the workers)."""
    distributed = pytest.importorskip("distributed")
    import dask

    from wingflap.cosim.cluster import SHORT_RUNS

    assert all(dask.config.get(k, default=KeyError) is not KeyError for k in SHORT_RUNS)
    with (
        dask.config.set(SHORT_RUNS),
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
        ) as cluster,
    ):
        with distributed.Client(cluster) as client:
            seen = client.run(lambda: {k: dask.config.get(k) for k in SHORT_RUNS})
        assert list(seen.values()) == [SHORT_RUNS] * 2
        _same(serial, sweep.run_all(sc, None, scheduler=cluster.scheduler_address))


def test_batches_cover_every_run_once_in_order():
    jobs = list(range(64))
    for workers in (1, 2, 3, 8):
        b = sweep.batches(jobs, workers)
        assert [j for batch in b for j in batch] == jobs
        assert len(b) == max(min(64, workers * sweep.BATCHES_PER_WORKER), -(-64 // batches_mod.MAX_BATCH))
        assert max(len(x) for x in b) <= batches_mod.MAX_BATCH


def test_batcher_sizes_batches_by_measured_time_and_shrinks_them_at_the_end():
    """Guided self-scheduling (batches.Batcher): every run handed out once, in order;
    the first batches have FIRST_BATCH runs; once a run is known to take 1 ms, a batch
    holds TARGET_BATCH_S of work but never more than 1/(IN_FLIGHT x workers) of the
    runs left; 1 MB results per run cap it at MAX_BATCH_BYTES."""
    jobs, workers = list(range(10_000)), 2
    b = batches_mod.Batcher(jobs, workers)
    first = [b.take() for _ in range(batches_mod.IN_FLIGHT * workers)]
    assert [len(x) for x in first] == [batches_mod.FIRST_BATCH] * 4
    b.measured(0.001 * 8, 8, 8 * 800)  # 1 ms and 800 bytes a run
    sizes, handed = [], [i for x in first for i in x]
    while batch := b.take():
        sizes.append(len(batch))
        handed += batch
    assert handed == jobs
    left = 10_000 - 8
    assert sizes[0] == min(round(batches_mod.TARGET_BATCH_S / 0.001), -(-left // 4))
    assert max(sizes) <= batches_mod.TARGET_BATCH_S / 0.001 and sizes[-1] == 1
    assert all(x >= y for x, y in zip(sizes, sizes[1:]))  # never grows again: a short tail
    big = batches_mod.Batcher(jobs, workers)
    big.measured(0.001, 1, 1 << 20)  # 1 MB of results a run
    assert len(big.take()) == batches_mod.MAX_BATCH_BYTES // (1 << 20)


def test_a_batch_sends_a_common_time_grid_once_and_different_grids_whole(serial, sc):
    """batches.ship / landed: runs on one grid travel as one time vector ("grid"); a batch
    whose runs have different grids (here one cut short) travels whole ("packed"); both
    come back equal to the runs sent, each with arrays of its own."""
    runs = list(enumerate(serial.results))
    variant_of = dict(enumerate(sc.variants())).__getitem__
    grid = batches_mod.ship(runs)
    assert grid[0] == "grid" and grid[4].shape == serial.results[0].time.shape
    r0 = runs[0][1]
    short = [(0, replace(r0, time=r0.time[:7], data=r0.data[:7])), *runs[1:]]
    packed = batches_mod.ship(short)
    assert packed[0] == "packed" and len(packed[4]) == 7 + sum(len(r.time) for _, r in runs[1:])
    for message, sent in ((grid, runs), (packed, short)):
        back = batches_mod.landed(message, variant_of)
        assert [i for i, _ in back] == [i for i, _ in sent]
        for (_, a), (_, b) in zip(back, sent):
            assert np.array_equal(a.time, b.time) and np.array_equal(a.data, b.data)
        assert not np.shares_memory(back[0][1].time, back[1][1].time)
        # what the client holds once it has given each run its own arrays
        held = sum(r.time.nbytes + r.data.nbytes for _, r in back)
        assert batches_mod.shipped_size(message) == (len(sent), held)
    with pytest.raises(ValueError, match="unknown kind 'future'"):
        batches_mod.landed(("future", *grid[1:]), variant_of)


def test_a_worker_imports_no_unit_parser_and_no_format_checker(sc, tmp_path):
    """A sweep worker runs concrete SI variants: unpacking a batch and running it must not
    import pint (its import and registry were half of a spawned worker's start-up) nor
    pydantic (the scenario format's checker: another 0.2 s), in a fresh process."""
    batch = tmp_path / "batch.bin"
    batch.write_bytes(batches_mod.pack(list(enumerate(sc.variants()))[:2]))
    code = (
        "import sys; from wingflap.cosim import batches; "
        f"out = batches.run_packed(open({str(batch)!r}, 'rb').read()); "
        "print(len(out[1][3]), 'pint' in sys.modules, 'pydantic' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["2", "False", "False"]


def test_worker_pool_moves_arrays_out_of_band_bit_for_bit_and_a_cut_message_is_an_eof():
    """Results cross the pool's pipe as a pickle with the arrays' bytes beside it
    (pool.send / pool.receive): arrays far larger than a socket buffer, of several
    dtypes, come back equal to numpy's own result here, and a peer that ends in the
    middle of a message is an EOFError (which the pool reports as a dead worker)."""
    import pickle
    from multiprocessing import Pipe

    from wingflap.cosim import pool as pool_mod

    rng = np.random.default_rng(7)
    payloads = [rng.standard_normal((40_000, 25)), rng.integers(-9, 9, 3_000_000, dtype=np.int16), np.arange(5.0)]
    got = {}
    pool = pool_mod.WorkerPool(2, np.negative)
    items = iter([([k], a) for k, a in enumerate(payloads)])
    pool.run(lambda: next(items, None), lambda runs, out: got.setdefault(runs[0], out))
    pool.close()
    for k, a in enumerate(payloads):
        assert got[k].dtype == a.dtype and np.array_equal(got[k], -a)

    # out of band: the framed message is the small pickle, the 8 MB follow raw
    mine, theirs = Pipe()
    sender = threading.Thread(target=pool_mod.send, args=(theirs, ("ok", payloads[0])))
    sender.start()
    framed = mine.recv_bytes()
    head, sizes = pickle.loads(framed)
    assert len(framed) < 1000 and sizes == [payloads[0].nbytes]
    raw = bytearray()
    while len(raw) < sizes[0]:
        raw += os.read(mine.fileno(), sizes[0] - len(raw))
    sender.join(timeout=60)
    kind, back = pickle.loads(head, buffers=[raw])
    assert kind == "ok" and np.array_equal(back, payloads[0])
    mine.close(), theirs.close()

    mine, theirs = Pipe()
    head = pickle.dumps(np.zeros(100), protocol=5, buffer_callback=lambda b: None)
    theirs.send_bytes(pickle.dumps((head, [800]), protocol=5))
    theirs.send_bytes(b"x" * 10)  # 14 of the 800 bytes announced, then the end
    theirs.close()
    with pytest.raises(EOFError):
        pool_mod.receive(mine)


def test_worker_pool_runs_reports_errors_and_names_the_runs_of_a_dead_worker():
    """wingflap.cosim.pool with stdlib targets: every payload once; an exception in a
    worker raised here with its traceback; a worker that dies (os._exit) is seen at
    once and the error names its runs and exit code (multiprocessing.Pool would wait
    for ever)."""
    from wingflap.cosim.pool import RemoteTraceback, WorkerDied, WorkerPool

    def feeder(payloads):
        items = iter(payloads)
        return lambda: next(items, None)

    got = {}
    pool = WorkerPool(2, abs)
    pool.run(feeder([([k], -k) for k in range(1, 8)]), lambda runs, out: got.setdefault(runs[0], out))
    pool.close()
    assert got == {k: k for k in range(1, 8)}

    pool = WorkerPool(1, int)
    with pytest.raises(ValueError, match="invalid literal") as e:
        pool.run(feeder([([0], "12"), ([1], "not a number")]), lambda runs, out: None)
    pool.terminate()
    assert isinstance(e.value.__cause__, RemoteTraceback) and "ValueError" in str(e.value.__cause__)

    pool = WorkerPool(1, os._exit)
    with pytest.raises(WorkerDied, match=r"exit code 3\) while running run\(s\) 5, 6"):
        pool.run(feeder([([5, 6], 3)]), lambda runs, out: None)
    pool.terminate()

    pool = WorkerPool(1, time.sleep)  # killed while it holds two batches (DEPTH): both named
    assert WorkerPool.DEPTH == 2
    killer = threading.Timer(1.0, pool.workers[0][0].kill)
    killer.start()
    with pytest.raises(WorkerDied, match=r"while running run\(s\) 5, 6, 7$"):
        pool.run(feeder([([5, 6], 60), ([7], 60), ([8], 60)]), lambda runs, out: None)
    killer.join()
    pool.terminate()

    pool = WorkerPool(1, abs)  # dead before it reads its first batch: the send fails
    pool.workers[0][0].kill()
    pool.workers[0][0].join()
    with pytest.raises(WorkerDied, match=r"while running run\(s\) 9"):
        pool.run(feeder([([9], -1)]), lambda runs, out: None)
    pool.terminate()


def test_a_kept_pool_serves_the_next_sweep_and_ends_on_error_release_or_idle(monkeypatch):
    """pool.kept: the next sweep with the same key gets the same worker processes; one
    with another key, or after an exception, gets new ones and the old end; release()
    and KEEP_IDLE_S unused end them; a sweep while another holds the pool gets its own."""
    from wingflap.cosim import pool as pool_mod

    pool_mod.release()
    made = []

    def start(target=abs):
        made.append(pool_mod.WorkerPool(1, target))
        return made[-1]

    def pids(p):
        return [w.pid for w, _ in p.workers]

    def sweep_on(key, target=abs, payload=-3):
        got, items = [], iter([([0], payload)])
        with pool_mod.kept(key, lambda: start(target)) as p:
            p.run(lambda: next(items, None), lambda runs, out: got.append(out))
        return p, got

    first, got = sweep_on("a")
    again, got2 = sweep_on("a")
    assert again is first and got == got2 == [3] and len(made) == 1
    other, _ = sweep_on("b")
    assert other is not first and len(made) == 2
    first.workers[0][0].join(30)
    assert not first.alive()  # the pool of key "a" ended when "b" needed workers
    with pytest.raises(TypeError):
        sweep_on("b", payload="not a number")
    assert not other.alive() and pool_mod._kept is None  # stopped at once, not kept
    with pool_mod.kept("c", start) as busy:  # another sweep meanwhile: a pool of its own, closed after
        with pool_mod.kept("c", start) as second:
            assert second is not busy
        assert not second.alive()
    pool_mod.release()
    assert not busy.alive()
    monkeypatch.setattr(pool_mod, "KEEP_IDLE_S", 0.2)
    idle, _ = sweep_on("d")
    deadline = time.time() + 30
    while idle.alive() and time.time() < deadline:
        time.sleep(0.05)
    assert not idle.alive() and pool_mod._kept is None


def test_kept_workers_are_closed_at_exit_and_remove_the_fmus_they_unzipped(sc, dist, tmp_path):
    """A process that ends with a kept pool closes its workers before multiprocessing
    would kill them (SIGTERM skips their atexit clean-up): the FMUs they unzipped into
    the temporary directory are gone after it exits, and were there before."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    code = (
        "import tempfile, pathlib\n"
        "from wingflap.cosim import scenario, sweep\n"
        f"sc = scenario.load({str(sc.file)!r}, dist={str(dist)!r})\n"
        "sweep.run_variants(sc.variants(), workers=2)\n"
        "print(len(list(pathlib.Path(tempfile.gettempdir()).glob('*/modelDescription.xml'))))\n"
    )
    env = {**os.environ, "TMPDIR": str(tmp)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 0, out.stderr
    assert int(out.stdout.split()[-1]) >= 6  # 3 FMUs unzipped by each of the 2 workers
    assert list(tmp.glob("*/modelDescription.xml")) == []


def test_an_fmu_replaced_keeping_its_modification_time_is_read_again(dist, tmp_path):
    """A kept worker's caches (modelDescription, unzipped folder) know a file by
    info.file_stamp, not by its modification time alone: an FMU copied over another
    with the old time kept (cp -p, rsync -a) is read again."""
    import shutil as sh

    from wingflap.fmi import adapter, info

    x = tmp_path / "x.fmu"
    sh.copyfile(dist / "WingFlap.fmu", x)
    before, folder = info.model_info(x), adapter.extract(x)
    stamp = x.stat().st_mtime_ns
    sh.copyfile(dist / "VelocityFeedback.fmu", x)
    os.utime(x, ns=(stamp, stamp))
    assert x.stat().st_mtime_ns == stamp
    assert before.model_identifier == "WingFlap"
    assert info.model_info(x).model_identifier == "VelocityFeedback"
    assert adapter.extract(x) != folder


def test_the_next_local_sweep_reuses_the_workers_and_gives_the_same_numbers(sc, serial):
    """Two sweeps in a row in local processes: the second runs on the first's worker
    processes (pool.kept), and both equal the serial runs bit for bit."""
    from wingflap.cosim import pool as pool_mod

    pool_mod.release()
    variants = sc.variants()
    one = sweep.run_variants(variants, workers=2)
    kept_pids = [w.pid for w, _ in pool_mod._kept[1].workers]
    two = sweep.run_variants(variants, workers=2)
    assert [w.pid for w, _ in pool_mod._kept[1].workers] == kept_pids
    for res in (one, two):
        for x, y in zip(res, serial.results):
            assert np.array_equal(x.data, y.data) and np.array_equal(x.time, y.time)
    pool_mod.release()


def test_an_exception_that_does_not_unpickle_reaches_the_client_by_name(sc):
    """ScenarioError(file, key, message) pickles but does not unpickle (pickle calls its
    __init__ with one argument): a worker raising it must still give the client its type,
    its message and the worker's traceback, not a TypeError from unpickling."""
    from wingflap.cosim import master
    from wingflap.cosim.pool import RemoteTraceback, WorkerPool

    with pytest.raises(Exception) as here:
        master.run(sc)  # a sweep, not one run: a ScenarioError, raised here for the oracle
    pool = WorkerPool(1, master.run)
    items = iter([([0], sc)])
    with pytest.raises(RuntimeError) as there:
        pool.run(lambda: next(items, None), lambda runs, out: None)
    pool.terminate()
    assert type(here.value).__name__ == "ScenarioError"
    assert str(there.value) == f"ScenarioError: {here.value}"
    assert isinstance(there.value.__cause__, RemoteTraceback) and "ScenarioError" in str(there.value.__cause__)


def _wait_for(path, seconds=60):
    deadline = time.time() + seconds
    while time.time() < deadline:
        if path.is_file() and path.stat().st_size:
            return json.loads(path.read_text())
        time.sleep(0.1)
    raise TimeoutError(f"{path} did not appear")


@pytest.mark.skipif(
    not hasattr(os, "geteuid") or os.geteuid() != 0 or not shutil.which("unshare"),
    reason="needs root and unshare (its own mount namespace for the worker)",
)
def test_a_worker_that_cannot_see_the_client_files(sc, serial, dist, tmp_path):
    pytest.importorskip("distributed")
    out = tmp_path / "results" / "sweep"
    out.parent.mkdir()
    local = tmp_path / "worker-space"
    local.mkdir()
    sfile = tmp_path / "scheduler.json"
    scheduler = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "distributed.cli.dask_scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--no-dashboard",
            "--scheduler-file",
            str(sfile),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    worker = None
    try:
        address = _wait_for(sfile)["address"]
        hide = f"mount -t tmpfs tmpfs {dist} && mount -t tmpfs tmpfs {out.parent}"
        worker = subprocess.Popen(
            [
                "unshare",
                "-m",
                "--propagation",
                "private",
                "sh",
                "-c",
                f"{hide} && exec {sys.executable} -m distributed.cli.dask_worker {address} "
                f"--nworkers 1 --nthreads 1 --no-dashboard --local-directory {local}",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        from distributed import Client

        with Client(address) as client:
            client.wait_for_workers(1, timeout=60)
            seen = client.run(lambda: (os.listdir(dist), os.path.exists(out.parent)))
        assert list(seen.values()) == [([], True)], "the worker sees the client's dist/"
        summary = sweep.run_all(sc, out, scheduler=address)
        _same(serial, summary)
        assert len(list(out.glob("0*_*.csv"))) == 6 and (out / "summary.json").is_file()
    finally:
        for p in (worker, scheduler):
            if p is not None:
                p.terminate()
                try:
                    p.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    p.kill()
