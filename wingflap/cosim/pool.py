"""Local worker processes for a sweep: n spawned processes, one pipe each.

Why not multiprocessing.Pool: its worker-handler thread waits on the result pipe
as a wake-up sentinel without reading it (CPython Lib/multiprocessing/pool.py,
``_get_sentinels``), so while a batch's results (megabytes) are in the pipe it spins
and takes the GIL from the thread reading them: 2.1 s of client CPU for the 10,000
results of bench_sweep.py, on a 2-core machine a fifth of what the workers had. And a
worker killed in the middle of a task leaves Pool waiting for ever.  Why not
concurrent.futures.ProcessPoolExecutor: before Python 3.14 it cannot stop a running
worker (Ctrl-C must stop a sweep at once) except through its private ``_processes``.

Here each worker has its own pipe and holds DEPTH batches: the one it runs and the
next.  A thread of the worker reads batches as they come and another writes its
results while the next batch runs (the compiled loop runs without the GIL), so a
worker waits neither for the client's next batch nor for the client to read its
results (that had been ~12 ms a batch, ~3 % of a 10,000-run sweep), and the
client is never blocked writing to a worker that is writing to it.  The
client waits on every pipe and every process at once
(multiprocessing.connection.wait), so a worker that dies is seen at once and named
with the runs it had.

A result crosses the pipe as a pickle with its arrays out of band (pickle protocol 5,
PEP 574): the small pickle as a message, then each array's bytes written from its own
memory and read straight into a new array here (:func:`send`, :func:`receive`).
Connection.send/recv pickle a 6 MB batch in band, read it in chunks into a BytesIO and
copy it again when unpickling: ~0.3 s of the client's CPU for bench_sweep.py's 10,000
runs (240 MB), which on a 2-core machine the workers lose.

A pool is kept for the next sweep of the same process (:func:`kept`) for
KEEP_IDLE_S after a sweep that ended normally, as loky keeps its reusable
executor's workers (300 s): a design loop or a notebook that runs many sweeps
spawns its workers once (0.3 s on a 2-core machine: Python, numpy and the
FMUs' loading, ~5 % of a 10,000-run sweep of 1 ms runs).  A kept worker loads
an FMU file again when it changed (wingflap.fmi.adapter keys its libraries by
path, info.file_stamp and GUID); it holds no state of a sweep beside that.
At exit the kept workers are closed, not killed, so that they remove the FMUs
they unzipped.
"""

from __future__ import annotations

import os
import pickle
import queue
import threading
import traceback
from collections import deque
from contextlib import contextmanager
from multiprocessing import get_context, util
from multiprocessing.connection import wait


class WorkerDied(RuntimeError):
    """A worker process ended (killed, or its FMU crashed it) while it had runs."""


class RemoteTraceback(Exception):
    """The traceback of an exception raised in a worker (its __cause__ when raised here)."""

    def __str__(self):
        return self.args[0]


def send(conn, obj) -> None:
    """obj through conn: its pickle as one message, then the raw bytes of each
    out-of-band buffer (numpy arrays) on the same pipe; the peer calls :func:`receive`."""
    buffers = []
    head = pickle.dumps(obj, protocol=5, buffer_callback=buffers.append)
    raws = [b.raw() for b in buffers]
    conn.send_bytes(pickle.dumps((head, [r.nbytes for r in raws]), protocol=5))
    fd = conn.fileno()
    for r in raws:
        done = 0
        while done < r.nbytes:
            done += os.write(fd, r[done:])


def receive(conn):
    """The object of a :func:`send` at the other end (EOFError if the peer ended)."""
    import numpy as np

    head, sizes = pickle.loads(conn.recv_bytes())
    fd, buffers = conn.fileno(), []
    for n in sizes:
        buf = np.empty(n, np.uint8)  # not bytearray(n): that zero-fills first
        view, got = memoryview(buf), 0
        while got < n:
            k = os.readv(fd, [view[got:]])
            if not k:
                raise EOFError("the peer ended in the middle of a message")
            got += k
        buffers.append(buf)
    return pickle.loads(head, buffers=buffers)


def _serve(conn, target):
    """A worker's loop: target(batch) for each batch received; None or a closed pipe ends it.

    After the first batch (which imports what the runs need) the objects alive are moved
    out of the cyclic garbage collector's way (gc.freeze): they live as long as the
    process, and each full collection walked them all again while a batch's results grew."""
    import gc

    inbox = queue.SimpleQueue()

    def read():  # the batches as they come; None: the end
        while True:
            try:
                batch = conn.recv()
            except (EOFError, OSError):
                batch = None
            inbox.put(batch)
            if batch is None:
                return

    outbox = queue.SimpleQueue()

    def write():  # the replies in order, while the next batch runs; None: the end
        while (reply := outbox.get()) is not None:
            try:
                send(conn, reply)
            except OSError:  # the client is gone
                return
            except Exception as e:  # a result that does not pickle (nothing was written yet)
                send(conn, _error_reply(e))

    threading.Thread(target=read, name="wingflap-inbox", daemon=True).start()
    sender = threading.Thread(target=write, name="wingflap-outbox", daemon=True)
    sender.start()
    first = True
    while (batch := inbox.get()) is not None:
        try:
            reply = ("ok", target(batch))
        except Exception as e:
            reply = _error_reply(e)
        outbox.put(reply)
        batch = reply = None  # an idle worker holds neither (a batch's results: up to 16 MiB)
        if first:
            gc.collect()
            gc.freeze()
            first = False
    outbox.put(None)
    sender.join()


def _error_reply(e: Exception) -> tuple:
    """("error", the exception, its traceback text); an exception that would not come
    back whole through pickle (ScenarioError's __init__ takes three arguments, pickle
    calls it with one) goes as a RuntimeError naming its type and message."""
    text = "".join(traceback.format_exception(e))
    try:
        pickle.loads(pickle.dumps(e, protocol=5))
    except Exception:
        e = RuntimeError(f"{type(e).__name__}: {e}")
    return ("error", e, text)


class WorkerPool:
    """n spawned processes running ``target(batch)``; see the module docstring.

    ``run(take, done, received=None)``: ``take()`` gives the next (runs, payload) to
    send, runs the indices it holds (named if its worker dies), or None when there is
    none; ``received(target(payload))`` as each arrives, before its worker is given the
    next (what the next take() should know: a batch's measured time), then
    ``done(runs, target(payload))`` while that worker runs the next; an exception in a
    worker is raised here (its remote traceback as __cause__)."""

    DEPTH = 2  # batches a worker holds: the one it runs and the next

    def __init__(self, n: int, target):
        ctx = get_context("spawn")
        self.workers = []
        for _ in range(n):
            mine, theirs = ctx.Pipe()
            p = ctx.Process(target=_serve, args=(theirs, target), daemon=True)
            p.start()
            theirs.close()
            self.workers.append((p, mine))

    def run(self, take, done, received=None) -> None:
        held = {conn: (p, deque()) for p, conn in self.workers}  # the runs of each batch it holds, in order

        def hand(p, conn) -> bool:
            nxt = take()
            if nxt is None:
                return False
            held[conn][1].append(nxt[0])
            try:
                conn.send(nxt[1])
            except OSError:  # it died before reading (BrokenPipeError, ConnectionResetError)
                raise WorkerDied(self._died(p, held[conn][1])) from None
            return True

        for _ in range(self.DEPTH):
            for p, conn in self.workers:
                hand(p, conn)
        while busy := [c for c, (_p, q) in held.items() if q]:
            ready = wait([*busy, *(held[c][0].sentinel for c in busy)])
            for conn in [c for c in busy if c in ready]:
                p, runs = held[conn]
                try:
                    kind, *out = receive(conn)
                except (EOFError, OSError):
                    raise WorkerDied(self._died(p, runs)) from None
                if kind == "error":
                    raise out[0] from RemoteTraceback(out[1])
                if received is not None:
                    received(out[0])
                done_runs = runs.popleft()
                hand(p, conn)  # its next-but-one batch, before done()
                done(done_runs, out[0])
            for conn in busy:
                p, runs = held[conn]
                if runs and p.sentinel in ready and not conn.poll():
                    raise WorkerDied(self._died(p, runs))

    @staticmethod
    def _died(p, held) -> str:
        """The error of a worker that ended; held: the runs of each batch it had."""
        p.join(1)
        runs = [i for batch in held for i in batch]
        shown = ", ".join(map(str, runs[:8])) + (f" ... ({len(runs)} runs)" if len(runs) > 8 else "")
        return f"a worker process ended (exit code {p.exitcode}) while running run(s) {shown}"

    def alive(self) -> bool:
        """Whether every worker process is still running."""
        return all(p.is_alive() for p, _ in self.workers)

    def close(self, timeout: float | None = None) -> None:
        """Let every worker finish and end (one still running after timeout seconds
        is terminated)."""
        for _p, conn in self.workers:
            try:
                conn.send(None)
            except OSError:
                pass
        for p, conn in self.workers:
            p.join(timeout)
            if p.is_alive():
                p.terminate()
                p.join()
            conn.close()

    def terminate(self) -> None:
        """Stop every worker now (Ctrl-C, SIGTERM, a failed run)."""
        for p, _ in self.workers:
            if p.is_alive():
                p.terminate()
        for p, conn in self.workers:
            p.join()
            conn.close()


KEEP_IDLE_S = 300.0  # how long a pool is kept unused after a sweep (loky: 300 s)
_state = threading.Lock()  # guards the two below, held only for a moment
_kept = None  # (key, WorkerPool, the Timer that ends it): idle, left by this process's last sweep
_in_use = False  # a sweep runs on the pool that will be kept after it


@contextmanager
def kept(key, start):
    """A WorkerPool for one sweep: the one the previous sweep of this process left, if
    it was made for the same key and every worker is alive, else ``start()``.  Kept
    for the next sweep KEEP_IDLE_S after this one ends normally; stopped at once after
    an exception (Ctrl-C, SIGTERM, a failed run, a dead worker).  A sweep that starts
    while another runs (another thread) gets a pool of its own, closed after it.  The
    kept workers are closed (not killed: they remove their unzipped FMUs) when this
    process exits, before multiprocessing terminates its daemon children."""
    global _kept, _in_use
    with _state:
        mine, taken = not _in_use, None
        if mine:
            _in_use, taken, _kept = True, _kept, None
    try:
        pool = None
        if taken is not None:
            old_key, old, timer = taken
            timer.cancel()
            if old_key == key and old.alive():
                pool = old
            else:
                old.close(timeout=10)
        if pool is None:
            pool = start()
        try:
            yield pool
        except BaseException:
            pool.terminate()
            raise
        if not mine:
            pool.close()
            return
        timer = threading.Timer(KEEP_IDLE_S, _expire, args=(pool,))
        timer.daemon = True
        with _state:
            _kept = (key, pool, timer)
        timer.start()
    finally:
        if mine:
            with _state:
                _in_use = False


def _expire(pool) -> None:
    """The timer's end of a kept pool (unless a sweep has taken it meanwhile)."""
    global _kept
    with _state:
        if _kept is None or _kept[1] is not pool or _kept[2] is not threading.current_thread():
            return
        _kept = None
    pool.close(timeout=10)


def release() -> None:
    """End the pool kept for the next sweep now (its workers finish and exit); a sweep
    running meanwhile keeps its own pool after it."""
    global _kept
    with _state:
        taken, _kept = _kept, None
    if taken is not None:
        taken[2].cancel()
        taken[1].close(timeout=10)


# At exit, before multiprocessing's own exit function terminates daemon children
# (SIGTERM: their atexit handlers, which delete the FMUs they unzipped, would not run):
# multiprocessing runs finalizers of priority >= 0 first.
_at_exit = util.Finalize(None, release, exitpriority=10)
