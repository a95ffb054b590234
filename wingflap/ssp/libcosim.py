"""Run an SSP archive in libcosim (libcosimpy): its fixed-step (Jacobi) master.

libcosimpy 0.0.6's ``time_series_real_samples`` trims its result by counting zero
step numbers and so drops one sample: the samples are read through libcosim's C API
directly (wingflap.fmi.adapter). libcosim's time is an integer number of nanoseconds;
it orders its slaves by an unordered map, so instances are looked up by name.
libcosim applies, of each component, its first parameter binding
(wingflap.ssp.parameters).
"""

from __future__ import annotations

import ctypes
from pathlib import Path
from typing import TYPE_CHECKING

from wingflap.fmi import adapter as _fmi
from wingflap.ssp.ssd import SspError, step_count, to_nanoseconds

if TYPE_CHECKING:
    import numpy as np


def _last_error() -> str:
    return _fmi.libcosim_last_error()


def load_libcosim(path: Path, step: float):
    """A libcosim execution of an SSP archive (or .ssd / folder) with a fixed step (s)."""
    from wingflap.extras import require

    require("ssp", "libcosimpy", what="running an SSP archive in libcosim")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    path = Path(path)
    if not path.exists():
        raise SspError(f"no SSP at {path}")
    log_output_level(CosimLogLevel.ERROR)
    step_ns = to_nanoseconds(step, "step")
    if step_ns <= 0:
        raise SspError(f"step must be > 0, got {step!r}")
    try:
        return CosimExecution.from_ssp_file(str(path.resolve()), step_size=step_ns)
    except AssertionError:
        raise SspError(f"libcosim could not load {path}: {_last_error()}") from None


def run_ssp_libcosim(path: Path, step: float, stop: float, outputs) -> np.ndarray:
    """Run an SSP in libcosim's fixed-step (Jacobi) master from its start to ``stop``.

    path: .ssp archive; step: macro step (s); stop: end time (s, from the
    DefaultExperiment start, normally 0); outputs: names "instance.variable".
    Returns an array (N+1, 1 + len(outputs)): time (s) in column 0, then each
    output, one row per communication point t_0, t_0 + step, ..., stop (the
    values right after initialisation, then after each step).
    """
    import numpy as np
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimObserver import CosimObserver

    outputs = list(outputs)
    start, n_steps = step_count(path, step, stop)
    step_ns, stop_ns = to_nanoseconds(step, "step"), to_nanoseconds(stop, "stop")
    ex = load_libcosim(path, step)

    index = {info.name.decode(): info.index for info in ex.slave_infos()}
    refs = []
    for name in outputs:
        inst, _, var = name.partition(".")
        if inst not in index or not var:
            raise SspError(f"output {name!r}: no component {inst!r} in {path} (have {sorted(index)})")
        variables = {v.name.decode(): v for v in ex.slave_variables(index[inst])}
        v = variables.get(var)
        if v is None:
            raise SspError(f"output {name!r}: component {inst!r} has no variable {var!r}")
        if v.type != CosimVariableType.REAL.value:
            raise SspError(f"output {name!r} is not a Real variable")
        refs.append((index[inst], v.reference))

    n = n_steps + 1
    observer = CosimObserver.create_time_series(buffer_size=n + 1)
    ex.add_observer(observer)
    for j, (slave, ref) in enumerate(refs):
        if not observer.start_time_series(slave, ref, CosimVariableType.REAL):
            raise SspError(f"libcosim cannot observe {outputs[j]}: {_last_error()}")
    if not ex.simulate_until(stop_ns):
        raise SspError(f"libcosim failed running {path}: {_last_error()}")

    get = _fmi.libcosim_real_samples()
    result = np.empty((n, 1 + len(refs)))
    values = np.empty(n)
    steps = np.empty(n, dtype=np.int64)
    times = np.empty(n, dtype=np.int64)
    dptr = ctypes.POINTER(ctypes.c_double)
    iptr = ctypes.POINTER(ctypes.c_int64)
    for j, (slave, ref) in enumerate(refs):
        got = get(
            observer.ptr(),
            slave,
            ref,
            0,
            n,
            values.ctypes.data_as(dptr),
            steps.ctypes.data_as(iptr),
            times.ctypes.data_as(iptr),
        )
        if got != n:
            raise SspError(f"libcosim returned {got} samples of {outputs[j]}, expected {n}: {_last_error()}")
        if j == 0:
            result[:, 0] = times * 1e-9
        elif not np.array_equal(times * 1e-9, result[:, 0]):
            raise SspError(f"samples of {outputs[j]} are at other times than those of {outputs[0]}")
        result[:, 1 + j] = values
    if not refs:
        result[:, 0] = (to_nanoseconds(start, "startTime") + np.arange(n) * step_ns) * 1e-9
    del observer, ex
    return result
