"""FMI 3.0 co-simulation FMUs behind the FMI 2.0 shapes the master's loops call.

:class:`Fmu3Slave` is fmpy's FMU3Slave with :class:`wingflap.fmi.adapter.Fmu2Slave`'s
methods; :func:`fmi3_trampolines` compiles the C trampolines that give the compiled
step loop FMI 2.0 signatures over an FMI 3.0 instance. Like the adapter, the one
place that reaches into fmpy's FMI 3.0 internals (docs/layer/fmi3.md).
"""

from __future__ import annotations

import ctypes
import os
import shutil

from wingflap.fmi.adapter import LOG_LINES, _acquire, _Slave, status_name

# The compiled step loop (wingflap/fmi/host/cosim_loop.c) calls FMI 2.0 signatures
# through function pointers.  For an FMI 3.0 FMU it is handed these
# trampolines instead: each takes a wf3_t (the FMU's instance and its fmi3
# functions) as the component and forwards the call (fmi3GetFloat64 with
# nValues = nvr, fmi3SetFloat64 for values and the der(<input>) variables,
# fmi3DoStep with its out arguments; a step that sets terminateSimulation,
# earlyReturn or eventHandlingNeeded returns fmi3Discard and leaves why in the
# wf3_t).  fmi3Status values are fmi2Status's.  Compiled at first use into
# wingflap.fmi.host.cache_dir(), as the loop itself.
FMI3_TRAMPOLINES_SOURCE = r"""
#include <stdint.h>
#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"

typedef char wf3_vr_sizes_agree[sizeof(fmi2ValueReference) == sizeof(fmi3ValueReference) ? 1 : -1];

typedef struct {
    fmi3Instance instance;
    fmi3GetFloat64TYPE *get;
    fmi3SetFloat64TYPE *set;
    fmi3DoStepTYPE *step;
    int64_t why;                /* last failed step: 1 terminateSimulation, 2 earlyReturn, 3 eventHandlingNeeded */
    double last_successful_time;
} wf3_t;

int64_t wf3_layout(void) { return (int64_t)sizeof(wf3_t); }

fmi2Status wf3_get_real(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[])
{
    wf3_t *s = (wf3_t *)c;
    return (fmi2Status)s->get(s->instance, (const fmi3ValueReference *)vr, n, value, n);
}

fmi2Status wf3_set_real(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[])
{
    wf3_t *s = (wf3_t *)c;
    return (fmi2Status)s->set(s->instance, (const fmi3ValueReference *)vr, n, value, n);
}

/* vr: the der(<input>) variables; order 1 (the only one the master passes) */
fmi2Status wf3_set_der(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[],
                       const fmi2Real value[])
{
    wf3_t *s = (wf3_t *)c;
    (void)order;
    return (fmi2Status)s->set(s->instance, (const fmi3ValueReference *)vr, n, value, n);
}

fmi2Status wf3_do_step(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_set)
{
    wf3_t *s = (wf3_t *)c;
    fmi3Boolean event = false, terminate = false, early = false;
    fmi3Float64 last = t;
    fmi3Status st = s->step(s->instance, t, h, no_set ? true : false, &event, &terminate, &early, &last);
    s->last_successful_time = last;
    if (st <= fmi3Warning && (terminate || early || event)) {
        s->why = terminate ? 1 : early ? 2 : 3;
        return fmi2Discard;
    }
    return (fmi2Status)st;
}
"""
FMI3_TRAMPOLINES_CFLAGS = ["-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror"]
_TRAMPOLINE_NAMES = {
    "fmi2GetReal": "wf3_get_real",
    "fmi2SetReal": "wf3_set_real",
    "fmi2SetRealInputDerivatives": "wf3_set_der",
    "fmi2DoStep": "wf3_do_step",
}
_WHY = {1: "terminateSimulation", 2: "earlyReturn", 3: "eventHandlingNeeded"}
_TRAMPOLINES: dict = {}


class _Wf3(ctypes.Structure):  # wf3_t
    _fields_ = [
        ("instance", ctypes.c_void_p),
        ("get", ctypes.c_void_p),
        ("set", ctypes.c_void_p),
        ("step", ctypes.c_void_p),
        ("why", ctypes.c_int64),
        ("last_successful_time", ctypes.c_double),
    ]


def fmi3_trampolines():
    """The trampolines' ctypes.CDLL, compiled (unless cached) and loaded once per process.

    Raises FileNotFoundError (no C compiler), RuntimeError (it did not compile, or
    its layout differs from _Wf3) or OSError (it did not load): what the master
    treats as "the compiled loop is unavailable"."""
    if "lib" in _TRAMPOLINES:
        return _TRAMPOLINES["lib"]
    if "error" in _TRAMPOLINES:
        raise _TRAMPOLINES["error"]
    import hashlib
    import subprocess
    import tempfile

    from wingflap.fmi import host

    try:
        cc = os.environ.get("CC", "cc")
        compiler = shutil.which(cc)
        if not compiler:
            raise FileNotFoundError(f"no C compiler {cc!r} on PATH")
        headers = host.fmi_headers()
        key = hashlib.sha256()
        for part in (
            FMI3_TRAMPOLINES_SOURCE.encode(),
            (headers / "fmi2FunctionTypes.h").read_bytes(),
            (headers / "fmi3FunctionTypes.h").read_bytes(),
            compiler.encode(),
            " ".join(FMI3_TRAMPOLINES_CFLAGS).encode(),
        ):
            key.update(part)
            key.update(b"\0")
        folder = host.cache_dir()
        folder.mkdir(parents=True, exist_ok=True)
        out = folder / f"fmi3_trampolines-{key.hexdigest()[:16]}.so"
        if not out.is_file():  # each first use compiles into its own file, then renames it into place
            src_fd, src = tempfile.mkstemp(prefix=".fmi3_trampolines-", suffix=".c", dir=folder)
            fd, tmp = tempfile.mkstemp(prefix=".fmi3_trampolines-", suffix=".so", dir=folder)
            os.close(fd)
            try:
                with os.fdopen(src_fd, "w") as f:
                    f.write(FMI3_TRAMPOLINES_SOURCE)
                cmd = [compiler, *FMI3_TRAMPOLINES_CFLAGS, f"-I{headers}", src, "-o", tmp]
                r = subprocess.run(cmd, capture_output=True, text=True)
                if r.returncode:
                    raise RuntimeError(f"compiling the FMI 3.0 trampolines failed: {' '.join(cmd)}\n{r.stderr}")
                os.replace(tmp, out)
            finally:
                for x in (src, tmp):
                    if os.path.exists(x):
                        os.unlink(x)
        lib = ctypes.CDLL(str(out))
        lib.wf3_layout.restype = ctypes.c_int64
        if lib.wf3_layout() != ctypes.sizeof(_Wf3):
            raise RuntimeError(
                f"the FMI 3.0 trampolines' wf3_t has {lib.wf3_layout()} bytes, "
                f"fmi_adapter's mirror {ctypes.sizeof(_Wf3)}"
            )
    except (OSError, RuntimeError) as e:
        _TRAMPOLINES["error"] = e
        raise
    _TRAMPOLINES["lib"] = lib
    return lib


class Fmu3Slave(_Slave):
    """One FMI 3.0 co-simulation instance loaded by fmpy, with Fmu2Slave's methods.

    Its entry points take the FMI 2.0 arguments so that one loop drives both
    versions: get_real(c, vr, n, values) is fmi3GetFloat64(c, vr, n, values, n),
    set_real likewise fmi3SetFloat64, set_real_input_derivatives(c, vr, n, order,
    values) sets the input-derivative variables vr (der(u), order 1) with
    fmi3SetFloat64, do_step(c, t, h, no_set) is fmi3DoStep with its out arguments
    kept here (a step that asks to terminate, returns early or needs event
    handling, none of which the wingflap FMUs do, returns fmi3Discard and says
    why in the log).  fmi3Status values are fmi2Status's (OK 0 ... Fatal 4).
    Every call returns the status; nothing raises on a bad status.

    FMI 3.0's logMessage takes a finished string: each instance has its own
    callback (no router, no printf proxy)."""

    fmi_version = "3.0"
    _prefix = "fmi3"

    def __init__(self, path, guid: str, model_identifier: str, instance_name: str):
        from fmpy.fmi3 import fmi3Boolean, fmi3Float64

        self.name = instance_name
        self.log: list = []
        log = self.log

        def _log(env, status, category, message):
            try:
                log.append(f"[{status_name(status)}] {message.decode(errors='replace') if message else ''}")
                del log[:-LOG_LINES]
            except Exception:  # a logger must never raise into the FMU
                pass

        self._log_function = _log
        self._pool_key, self._fmu = _acquire(path, guid, model_identifier, instance_name, "3.0")
        f = self._fmu._functions
        self._f = f
        get, put, step = f["fmi3GetFloat64"], f["fmi3SetFloat64"], f["fmi3DoStep"]
        event, terminate, early, last = fmi3Boolean(), fmi3Boolean(), fmi3Boolean(), fmi3Float64()
        outs = (ctypes.byref(event), ctypes.byref(terminate), ctypes.byref(early), ctypes.byref(last))

        def do_step(c, t, h, no_set):
            st = step(c, t, h, bool(no_set), *outs)
            if st <= 1 and (terminate.value or early.value or event.value):
                why = (
                    "terminateSimulation"
                    if terminate.value
                    else "earlyReturn"
                    if early.value
                    else "eventHandlingNeeded"
                )
                log.append(
                    f"[Discard] fmi3DoStep({t!r}, {h!r}) set {why} (lastSuccessfulTime = "
                    f"{last.value!r}): the master cannot continue"
                )
                return 2
            return st

        self.get_real = lambda c, vr, n, values: get(c, vr, n, values, n)
        self.set_real = lambda c, vr, n, values: put(c, vr, n, values, n)
        self.set_real_input_derivatives = lambda c, vr, n, order, values: put(c, vr, n, values, n)
        self.do_step = do_step
        self.component = None
        self._wf3 = None
        self._start, self._stop = 0.0, None
        self._instantiated = False
        self._loaded = True

    # ------------------------------------------------------------ life cycle
    def instantiate(self, logging_on: bool = False) -> None:
        """fmi3InstantiateCoSimulation (not visible, no event mode, no early return);
        RuntimeError when it returns NULL."""
        try:
            self._fmu.instantiate(
                visible=False,
                loggingOn=logging_on,
                eventModeUsed=False,
                earlyReturnAllowed=False,
                logMessage=self._log_function,
            )
        except Exception as e:
            raise RuntimeError(f"fmi3InstantiateCoSimulation failed: {e}") from None
        self.component = self._fmu.component
        self._instantiated = True

    def setup_experiment(self, start: float, stop: float | None) -> int:
        """FMI 3.0 passes start and stop to fmi3EnterInitializationMode: kept for it."""
        self._start, self._stop = float(start), stop
        return 0

    def enter_initialization_mode(self) -> int:
        stop = self._stop
        return self._f["fmi3EnterInitializationMode"](
            self.component, False, 0.0, self._start, stop is not None, 0.0 if stop is None else float(stop)
        )

    def exit_initialization_mode(self) -> int:
        return self._f["fmi3ExitInitializationMode"](self.component)

    def set_value(self, vr: int, vtype: str, value) -> int:
        """Set one variable: Real (Float64), Integer (Int32), Enumeration (Int64), Boolean, String."""
        from fmpy.fmi3 import fmi3Boolean, fmi3Float64, fmi3Int32, fmi3Int64, fmi3String, fmi3ValueReference

        ref = (fmi3ValueReference * 1)(vr)
        c = self.component
        if vtype == "Real":
            return self._f["fmi3SetFloat64"](c, ref, 1, (fmi3Float64 * 1)(value), 1)
        if vtype == "Integer":
            return self._f["fmi3SetInt32"](c, ref, 1, (fmi3Int32 * 1)(int(value)), 1)
        if vtype == "Enumeration":
            return self._f["fmi3SetInt64"](c, ref, 1, (fmi3Int64 * 1)(int(value)), 1)
        if vtype == "Boolean":
            return self._f["fmi3SetBoolean"](c, ref, 1, (fmi3Boolean * 1)(bool(value)), 1)
        return self._f["fmi3SetString"](c, ref, 1, (fmi3String * 1)(str(value).encode()), 1)

    # ------------------------------------------------------- compiled loops
    def address(self, name: str) -> int:
        """C address of the trampoline with the signature of FMI 2.0 function
        ``name`` (fmi2GetReal, fmi2SetReal, fmi2SetRealInputDerivatives, fmi2DoStep)
        that forwards to this FMU's FMI 3.0 function; its component is .handle."""
        lib = fmi3_trampolines()
        return ctypes.cast(getattr(lib, _TRAMPOLINE_NAMES[name]), ctypes.c_void_p).value

    @property
    def handle(self) -> int:
        """Address of this instance's wf3_t (the trampolines' component)."""
        if self._wf3 is None or self._wf3.instance != self._instance_address():
            w = _Wf3()
            w.instance = self._instance_address()
            w.get, w.set, w.step = (
                ctypes.cast(self._f[n], ctypes.c_void_p).value
                for n in ("fmi3GetFloat64", "fmi3SetFloat64", "fmi3DoStep")
            )
            self._wf3 = w
        return ctypes.addressof(self._wf3)

    def step_note(self) -> str | None:
        """Why the compiled loop's last step of this FMU returned fmi3Discard (None:
        it did not): the trampoline's record, also appended to .log."""
        w = self._wf3
        if w is None or not w.why:
            return None
        note = (
            f"[Discard] fmi3DoStep set {_WHY.get(w.why, w.why)} (lastSuccessfulTime = "
            f"{w.last_successful_time!r}): the master cannot continue"
        )
        w.why = 0
        self.log.append(note)
        return note
