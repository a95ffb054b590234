"""Time and size limits of `wingflap check`: every program a check starts runs
in its own process group under a time limit, and the whole group is killed when
it is reached; a run never makes more than MAX_STEPS communication steps.

A hanging FMU costs one limit per FMU interface: the checker keeps a
:class:`Budget` per FMU, and once a run of an interface ("cs", "me", or
"static" for the modelDescription checks) timed out, the remaining checks of
that interface are skipped, naming the one that hit it.  Times in s.
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading
from dataclasses import dataclass, field
from pathlib import Path

# Default limit per program run, s.  The slowest good run seen (a pythonfmu FMU
# in the C host, 9 runs to its stop time; valgrind on the plant) takes ~10 s.
DEFAULT_TIMEOUT_S = 60.0
# At most this many communication steps per run: the Reference-FMUs' Roberts
# declares a 1e8 s run with no step (1e-3 s its fixedInternalStepSize, 1e-6 s
# the step it makes inside); a check of the FMI calls needs far fewer.  10^4:
# this project's plant runs its default 10 s at 1 ms in full.
MAX_STEPS = 10_000


class Timeout(Exception):
    """A program hit its time limit (its process group was killed).  where:
    the last FMI call it started, when it said (the C hosts' progress file)."""

    def __init__(self, what: str, seconds: float, where: str = ""):
        self.what, self.seconds, self.where = what, seconds, where
        super().__init__(self.message())

    def message(self) -> str:
        if self.where:
            return f"no return from {self.where} after {self.seconds:g} s ({self.what}, killed)"
        return f"{self.what} did not finish in {self.seconds:g} s (killed)"


def run(
    cmd: list,
    *,
    timeout: float,
    env: dict | None = None,
    what: str | None = None,
    progress: Path | None = None,
    cwd: Path | None = None,
) -> subprocess.CompletedProcess:
    """subprocess.run(cmd, capture_output, text) in a new process group, killed
    (the whole group: what it started too) after timeout s, raising Timeout;
    progress: a file the program overwrites with the call it is in."""
    p = subprocess.Popen(
        [str(c) for c in cmd],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        errors="replace",
        env=env,
        cwd=cwd,
        start_new_session=True,
    )
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        p.communicate()
        raise Timeout(what or Path(str(cmd[0])).name, timeout, last_call(progress)) from None
    except BaseException:  # Ctrl-C: nothing started here outlives the checker
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        raise
    return subprocess.CompletedProcess(p.args, p.returncode, out, err)


def last_call(progress: Path | None) -> str:
    """What a C host's progress file says it was doing ("fmi2DoStep at t = 0.3 s"), or ""."""
    if progress is None:
        return ""
    try:
        text = Path(progress).read_bytes().split(b"\0", 1)[0].decode(errors="replace").strip()
    except OSError:
        return ""
    return text


def bounded_stop(start: float, stop: float, step: float) -> tuple[float, bool]:
    """(stop, capped): stop, or start + MAX_STEPS steps when the run would be longer."""
    if step > 0 and (stop - start) / step > MAX_STEPS:
        return start + MAX_STEPS * step, True
    return stop, False


@dataclass
class Budget:
    """Which interfaces of one FMU have already cost a time limit."""

    timeout: float = DEFAULT_TIMEOUT_S
    spent: dict = field(default_factory=dict)  # interface -> the check that hit the limit
    lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    def blocked(self, interface: str) -> str | None:
        with self.lock:
            return self.spent.get(interface)

    def charge(self, interface: str, check: str, message: str) -> None:
        with self.lock:
            self.spent.setdefault(interface, check)
