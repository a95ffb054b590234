"""The time grid of a scenario: [master] step / steps and stop as segments
[(until, step)], their communication points, and an FMU's own step (multi-rate).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # annotations only: pydantic is not on a sweep worker's path
    from wingflap.cosim import format as _fmt
from wingflap.cosim.targets import ScenarioError


def segment_steps(start: float, segments) -> list:
    """Steps of each (until, h) segment from start (s): round((until - t0) / h)."""
    steps, t0 = [], start
    for until, h in segments:
        steps.append(int(round((until - t0) / h)))
        t0 = until
    return steps


def time_grid(start: float, segments) -> np.ndarray:
    """The communication points (s): each segment's steps, its last point exactly until."""
    pts = [np.array([start])]
    t0 = start
    for (until, h), n in zip(segments, segment_steps(start, segments)):
        pts.append(t0 + h * np.arange(1, n + 1))
        pts[-1][-1] = until
        t0 = until
    return np.concatenate(pts)


def _segments(file, m: _fmt.MasterSpec, stop_override):
    """[(until, step)] from [master] step / steps and stop."""
    start, stop = m.start, m.stop
    if m.steps is not None:
        if not m.steps:
            raise ScenarioError(file, "master.steps", "expected a list of [until, step] pairs")
        segs = []
        for i, seg in enumerate(m.steps):
            k = f"master.steps[{i}]"
            if len(seg) != 2:
                raise ScenarioError(file, k, f"expected [until, step], got {seg!r}")
            until, h = seg
            if not h > 0:
                raise ScenarioError(file, k + "[1]", f"step must be > 0, got {h}")
            segs.append((until, h))
        if stop is None:
            stop = segs[-1][0]
    else:
        h = 1e-3 if m.step is None else m.step
        if not h > 0:
            raise ScenarioError(file, "master.step", f"step must be > 0, got {h}")
        if stop is None:
            raise ScenarioError(file, "master.stop", "missing (the end time of the run, s)")
        segs = [(stop, h)]
    if stop_override is not None:
        stop = float(stop_override)
    if not stop > start:
        raise ScenarioError(file, "master.stop", f"stop = {stop} s is not after start = {start} s")
    # cut or check the segments against stop
    out, t0 = [], start
    for i, (until, h) in enumerate(segs):
        k = f"master.steps[{i}]" if m.steps is not None else "master.stop"
        if until <= t0:
            raise ScenarioError(file, k, f"segment end {until} s is not after {t0} s")
        end = min(until, stop)
        n = (end - t0) / h
        if abs(n - round(n)) > 1e-6 * max(1.0, n) or round(n) < 1:
            if end < until:  # cut by --stop: round the cut down onto the grid
                end = t0 + max(1, math.floor(n + 1e-9)) * h
            else:
                raise ScenarioError(file, k, f"step {h} s does not divide the segment [{t0}, {end}] s ({n:.6g} steps)")
        out.append((end, h))
        t0 = end
        if t0 >= stop:
            break
    if t0 < stop - 1e-12:
        raise ScenarioError(file, "master.stop", f"stop = {stop} s is after the last segment end {t0} s")
    return out, t0


def _fmu_step(file, key, h, start: float, segments) -> float | None:
    """An FMU's own communication step (s): a whole multiple of the master's step
    in every segment, and every segment a whole number of them (multi-rate)."""
    if h is None:
        return None
    if not h > 0:
        raise ScenarioError(file, key, f"must be > 0, got {h}")
    t0 = start
    for until, base in segments:
        r = h / base
        if abs(r - round(r)) > 1e-9 * max(1.0, r) or round(r) < 1:
            raise ScenarioError(
                file,
                key,
                f"step {h!r} s is not a whole multiple of the master's step {base!r} s ({r:.6g} master steps)",
            )
        n = (until - t0) / h
        if abs(n - round(n)) > 1e-9 * max(1.0, n):
            raise ScenarioError(
                file, key, f"step {h!r} s does not divide the master's segment [{t0!r}, {until!r}] s ({n:.6g} steps)"
            )
        t0 = until
    return h
