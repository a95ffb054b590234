"""The master's step loops: the compiled one (wingflap/fmi/host/cosim_loop.c over ctypes)
and its Python twin, call for call, and the choice between them.

Both make the same FMI calls with the same values (bit-identical results,
tests/test_master.py); ``auto`` falls back to the Python loop with one RuntimeWarning
per process when no C compiler is there (docs/master.md, "Loops").
"""

from __future__ import annotations

import ctypes
import os
import warnings

from wingflap.cosim.plan import RunError, _CFmu, _CLink, _CPlan, _CRecord, _Plan
from wingflap.fmi.adapter_fmi3 import fmi3_trampolines

LOOPS = ("auto", "native", "python")
CHUNK = 1 << 16  # master steps per native call: Ctrl-C is seen between calls
_CALL_NAMES = (
    "fmi2GetReal",
    "fmi2GetReal (derivative)",
    "fmi2SetReal",
    "fmi2SetRealInputDerivatives",
    "fmi2DoStep",
    "fmi2GetReal (record)",
)  # cosim_loop.c's CALL_* codes


def _python_loop(plan: _Plan, on_step):
    """The step loop in Python: cosim_loop.c's twin, call for call."""
    slaves, links, grid, data = plan.slaves, plan.links, plan.grid, plan.data
    order, inputs, pre, post = plan.order, plan.inputs, plan.pre, plan.post
    ratios, seg_end, records, jacobi = plan.ratios, plan.segment_end, plan.records, plan.jacobi
    n = len(slaves)
    nxt, count, due = [0] * n, [0] * n, [False] * n
    segment = [0]

    def fetch(lk, k):
        s = slaves[lk.sender]
        vals, ders = lk.slots[(count[lk.sender] - 1) % (lk.delay + 1)]
        st = s.get_real(s.c, lk.src_vr, lk.n, vals)
        if st > 1:
            raise plan.fail(lk.sender, "fmi2GetReal", st, k)
        if lk.nd:
            st = s.get_real(s.c, lk.d_src_vr, lk.nd, ders)
            if st > 1:
                raise plan.fail(lk.sender, "fmi2GetReal (derivative)", st, k)
            lk.t_fetch = float(grid[k])

    def set_inputs(r, k):
        R = slaves[r]
        t = float(grid[k])
        for j in inputs[r]:
            lk = links[j]
            if lk.delay:
                i = count[lk.sender] - 1 - lk.delay
                vals, ders = (lk.initial, None) if i < 0 else lk.slots[i % (lk.delay + 1)]
            else:
                vals, ders = lk.slots[0]
            if lk.nd and t != lk.t_fetch:
                ctypes.memmove(lk.scratch, vals, ctypes.sizeof(vals))
                dt = t - lk.t_fetch
                for m, a in enumerate(lk.d_value):
                    lk.scratch[a] = vals[a] + ders[m] * dt
                vals = lk.scratch
            st = R.set_real(R.c, lk.dst_vr, lk.n, vals)
            if st > 1:
                raise plan.fail(r, "fmi2SetReal", st, k)
            if lk.nd:
                st = R.set_der(R.c, lk.d_dst_vr, lk.nd, lk.d_order, ders)
                if st > 1:
                    raise plan.fail(r, "fmi2SetRealInputDerivatives", st, k)

    def begin_step(k):
        while segment[0] < len(seg_end) - 1 and k >= seg_end[segment[0]]:
            segment[0] += 1
        for i in range(n):
            due[i] = nxt[i] == k
            if due[i]:
                count[i] += 1
        for i in range(n):
            if due[i]:
                for j in pre[i]:
                    fetch(links[j], k)

    def step(i, k):
        s = slaves[i]
        k2 = k + ratios[i][segment[0]]
        st = s.do_step(s.c, float(grid[k]), float(grid[k2] - grid[k]), 1)
        if st > 1:
            raise plan.fail(i, "fmi2DoStep", st, k)
        nxt[i] = k2

    def record(row):
        for rec in records:
            s = slaves[rec.fmu]
            b = rec.col + len(rec.vr)
            if (nxt[rec.fmu] == row) if rec.at_point else due[rec.fmu]:
                st = s.get_real(s.c, rec.vr_c, len(rec.vr), rec.buf)
                if st > 1:
                    raise plan.fail(rec.fmu, "fmi2GetReal (record)", st, row)
                data[row, rec.col : b] = rec.view
            else:
                data[row, rec.col : b] = data[row - 1, rec.col : b]

    begin_step(0)
    for i in order:
        set_inputs(i, 0)
        for j in post[i]:
            if links[j].delay == 0:
                fetch(links[j], 0)
    record(0)
    for k in range(plan.N):
        if jacobi:
            if k:
                begin_step(k)
                for i in order:
                    if due[i]:
                        set_inputs(i, k)
            for i in order:
                if due[i]:
                    step(i, k)
        else:
            if k:
                begin_step(k)
            for i in order:
                if due[i]:
                    set_inputs(i, k)
                    step(i, k)
                    for j in post[i]:
                        fetch(links[j], k)
        record(k + 1)
        if on_step is not None:
            on_step(k, float(grid[k + 1]))


_NATIVE: dict = {}


def native_loop():
    """The compiled loop (ctypes.CDLL), compiled and loaded once per process.

    Raises what wingflap.fmi.host.compile_cosim_loop raises (FileNotFoundError: no
    compiler; RuntimeError: it did not compile) or OSError (it did not load)."""
    if "lib" in _NATIVE:
        return _NATIVE["lib"]
    if "error" in _NATIVE:
        raise _NATIVE["error"]
    from wingflap.fmi import host

    try:
        lib = ctypes.CDLL(str(host.compile_cosim_loop()))
        lib.wf_loop_layout.restype = ctypes.c_int64
        lib.wf_loop_layout.argtypes = [ctypes.c_int64]
        for which, (name, t) in enumerate(
            (("wf_fmu_t", _CFmu), ("wf_link_t", _CLink), ("wf_record_t", _CRecord), ("wf_plan_t", _CPlan))
        ):
            size = lib.wf_loop_layout(which)
            if size != ctypes.sizeof(t):
                raise RuntimeError(
                    f"cosim_loop.c's {name} has {size} bytes, plan.py's mirror "
                    f"{ctypes.sizeof(t)}: the two layouts differ"
                )
        for fn, args in (
            ("wf_loop_start", [ctypes.POINTER(_CPlan)]),
            ("wf_loop_run", [ctypes.POINTER(_CPlan), ctypes.c_int64, ctypes.c_int64]),
        ):
            getattr(lib, fn).argtypes = args
            getattr(lib, fn).restype = ctypes.c_int
    except (OSError, RuntimeError) as e:
        _NATIVE["error"] = e
        raise
    _NATIVE["lib"] = lib
    return lib


def _native_run(lib, plan: _Plan, on_step):
    p = plan.c_plan()
    ref = ctypes.byref(p)

    def check(rc):
        if rc:
            raise plan.fail(p.err_fmu, _CALL_NAMES[p.err_call], int(p.err_status), p.err_step)

    check(lib.wf_loop_start(ref))
    chunk = 1 if on_step is not None else CHUNK
    k = 0
    while k < plan.N:
        k1 = min(plan.N, k + chunk)
        check(lib.wf_loop_run(ref, k, k1))
        if on_step is not None:
            on_step(k, float(plan.grid[k1]))
        k = k1


def _choose_loop(loop, fmi3=()):
    """('native', lib) or ('python', None) for run(loop=...); fmi3: the instances
    that are FMI 3.0 FMUs (the compiled loop needs the FMI 3.0 trampolines too)."""
    choice = loop or os.environ.get("WINGFLAP_LOOP") or "auto"
    if choice not in LOOPS:
        src = "loop" if loop else "WINGFLAP_LOOP"
        raise RunError(f"{src} = {choice!r}: expected one of {', '.join(LOOPS)}")
    if choice == "python":
        return "python", None
    try:
        if fmi3:
            fmi3_trampolines()
        return "native", native_loop()
    except (OSError, RuntimeError) as e:
        if choice == "native":
            raise RunError(f"the compiled step loop is unavailable: {e}") from None
        if not _NATIVE.get("warned"):
            _NATIVE["warned"] = True
            warnings.warn(
                f"wingflap.cosim.master: the compiled step loop is unavailable ({e}); "
                "running the Python loop (same results, slower)",
                RuntimeWarning,
                stacklevel=3,
            )
        return "python", None
