"""The one door to fmpy's and libcosimpy's private internals.

wingflap drives FMUs through fmpy (loading, extraction, the FMI 2.0 API) and
runs SSP archives in libcosim through libcosimpy.  Both libraries keep some of
what a fast master needs behind private names: fmpy's raw ctypes entry points
(``FMU2Slave._functions``), its shared-library handle (``.dll``), its
``calloc``/``free`` callbacks and the native logger proxy
(``fmpy.logging.addLoggerProxy``, which formats the variadic message of the
FMU's logger before it reaches Python); libcosimpy's ``_internal`` C binding.
Every use of those is here and in :mod:`wingflap.fmi.adapter_fmi3` (the same for
FMI 3.0 FMUs), so that a new release of either library is adapted in these two
modules.

API
    extract(path) -> str                 an FMU unzipped once per process (per path and mtime)
    Fmu2Slave(path, guid, model_identifier, instance_name)
        .instantiate(logging_on=False), .setup_experiment(start, stop),
        .enter_initialization_mode(), .exit_initialization_mode(),
        .set_value(vr, type, value), .get_reals(vrs) -> (status, values),
        .close()                         terminate + free; the library stays loaded for the next instance (idempotent)
        .get_real / .set_real / .do_step / .set_real_input_derivatives
                                         raw ctypes functions, returning the fmi2Status
        .component                       the fmi2Component handle (ctypes c_void_p value, int)
        .address(name) -> int            the C address of an fmi2 function (for compiled loops)
        .log                             the FMU's last log lines, "[Status] message"
    adapter_fmi3.Fmu3Slave(path, guid, model_identifier, instance_name)
                                         an FMI 3.0 co-simulation instance (fmpy's FMU3Slave) with
                                         the same methods, its entry points in the FMI 2.0 shapes
                                         (get_real(c, vr, n, values) ...) for the master's Python
                                         loop; .address(fmi2 name) and .handle give C trampolines
                                         with the FMI 2.0 signatures (adapter_fmi3.fmi3_trampolines()) that the
                                         compiled loop calls
    callbacks(log, name) -> (cb, key)    fmi2CallbackFunctions logging into a list (any fmpy FMU2 instance);
    forget_callbacks(key, name, log)     after its FreeInstance
    STATUS                               fmi2Status names by value (fmi3Status: the same values)
    libcosim_real_samples() / libcosim_last_error()
"""

from __future__ import annotations

import atexit
import ctypes
import itertools
import os
import shutil
from pathlib import Path

from wingflap.extras import require
from wingflap.fmi.info import file_stamp

STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
LOG_LINES = 50  # an FMU's log lines kept (the messages of a RunError quote the last ones)

_UNZIPPED: dict = {}
_CALLBACKS: dict = {}  # key -> the ctypes callback structure of a live instance (freed at close)
_MEMORY: list = []  # [allocateMemory, freeMemory] ctypes functions, made once per process
_KEYS = itertools.count(1)  # never 0: a NULL environment arrives as None
# (an FMU may keep the pointers until its library is unloaded)


def status_name(status) -> str:
    return STATUS[status] if isinstance(status, int) and 0 <= status < len(STATUS) else str(status)


def extract(path) -> str:
    """Unzip an FMU once per process (per path and info.file_stamp); the folder."""
    from fmpy import extract as _extract

    path = Path(path)
    key = (str(path.resolve()), file_stamp(path))
    if key not in _UNZIPPED:
        _UNZIPPED[key] = _extract(str(path))
    return _UNZIPPED[key]


@atexit.register
def _cleanup_unzipped():
    for d in _UNZIPPED.values():
        shutil.rmtree(d, ignore_errors=True)
    _UNZIPPED.clear()


# fmpy's logger proxy keeps ONE Python logger for the whole process (a C static:
# addLoggerProxy stores the callback it finds and puts its formatter in its
# place), so a logger per FMU would receive every FMU's messages in the one
# registered last.  Instead one router is registered; each instance's callbacks
# carry its own componentEnvironment (an integer key), which the FMU passes back
# with every message, and the router appends the message to that instance's log.
_LOGS: dict = {}  # componentEnvironment -> log list
_BY_NAME: dict = {}  # instance name -> log list (FMUs that do not pass the environment back)
_ROUTER: list = []  # [the ctypes logger]


def _route(env, instance_name, status, category, message):
    try:
        name = instance_name.decode(errors="replace") if instance_name else ""
        log = _LOGS.get(env) if env else None
        if log is None:
            log = _BY_NAME.get(name)
        if log is None:
            return
        msg = message.decode(errors="replace") if message else ""
        log.append(f"[{status_name(status)}] {msg}")
        del log[:-LOG_LINES]
    except Exception:  # a logger must never raise into the FMU
        pass


def callbacks(log: list, name: str):
    """(fmi2CallbackFunctions, key) whose messages land in ``log`` as "[Status] message"
    lines (the last LOG_LINES kept, printf placeholders filled by fmpy's proxy), for an
    instance named ``name``; :func:`forget_callbacks` after its FreeInstance."""
    from fmpy import calloc, free
    from fmpy.fmi2 import (
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )

    if not _ROUTER:
        _ROUTER.append(fmi2CallbackLoggerTYPE(_route))
        _MEMORY.extend([fmi2CallbackAllocateMemoryTYPE(calloc), fmi2CallbackFreeMemoryTYPE(free)])
    key = next(_KEYS)
    _LOGS[key] = log
    _BY_NAME[name] = log
    cb = fmi2CallbackFunctions()
    cb.logger = _ROUTER[0]
    cb.allocateMemory, cb.freeMemory = _MEMORY
    cb.componentEnvironment = key
    try:  # the native proxy formats printf-style messages (ctypes cannot pass varargs)
        from fmpy.logging import addLoggerProxy

        addLoggerProxy(ctypes.byref(cb))  # (re)makes the router the proxy's one logger
    except Exception:  # without it a message keeps its %-placeholders
        pass
    _CALLBACKS[key] = cb
    return cb, key


def forget_callbacks(key, name: str, log: list) -> None:
    """Drop what routed an instance's log messages (after its FreeInstance)."""
    _LOGS.pop(key, None)
    _CALLBACKS.pop(key, None)  # the FMU kept copies, not the struct
    if _BY_NAME.get(name) is log:
        del _BY_NAME[name]


# Loaded FMU libraries are kept for the next instance of the same file (a sweep,
# a long-lived Dask worker): fmpy's FMU2Slave costs ~10 ms to set up (it wraps
# every fmi2 function), and a dlopen/dlclose per run grew a worker's memory by a
# few kB per run.  Keyed by file, info.file_stamp and GUID: a rebuilt FMU is a
# new library.  Several idle objects of one file hold one dlopen (reference-counted).
_LIBRARIES: dict = {}  # key -> [idle fmpy FMU2Slave objects, their library loaded]


def _acquire(path, guid: str, model_identifier: str, instance_name: str, fmi_version: str = "2.0"):
    """(pool key, an fmpy FMU2Slave, or FMU3Slave for fmi_version "3.0", of this
    FMU with its library loaded)."""
    if fmi_version == "3.0":
        from fmpy.fmi3 import FMU3Slave as slave
    else:
        from fmpy.fmi2 import FMU2Slave as slave

    p = os.path.abspath(path)
    key = (p, file_stamp(p), guid, fmi_version)
    idle = _LIBRARIES.setdefault(key, [])
    if idle:
        fmu = idle.pop()
        fmu.instanceName = instance_name
    else:
        fmu = slave(
            guid=guid, unzipDirectory=extract(path), modelIdentifier=model_identifier, instanceName=instance_name
        )
    return key, fmu


class _Slave:
    """What Fmu2Slave and Fmu3Slave share: the status-returning calls below go to
    self._f[PREFIX + name], PREFIX "fmi2" or "fmi3"."""

    _prefix = "fmi2"

    def get_reals(self, vrs) -> tuple:
        """(status, [values]) of get_real (fmi2GetReal, fmi3GetFloat64) on value references vrs."""
        n = len(vrs)
        buf = (ctypes.c_double * n)()
        st = self.get_real(self.component, (ctypes.c_uint * n)(*vrs), n, buf)
        return st, list(buf)

    def close(self) -> None:
        """Terminate + FreeInstance (if instantiated); the library stays loaded for
        the next instance of the same file (idempotent)."""
        try:
            if self._instantiated:
                self._instantiated = False
                try:
                    self._f[self._prefix + "Terminate"](self.component)
                finally:
                    self._f[self._prefix + "FreeInstance"](self.component)
        finally:
            if self._loaded:
                self._loaded = False
                _LIBRARIES[self._pool_key].append(self._fmu)  # loaded, for the next instance
                self._forget_logger()

    def _forget_logger(self) -> None:
        """Drop what routed this instance's log messages (after FreeInstance)."""

    def _instance_address(self) -> int:
        """The instance (fmi2Component, fmi3Instance) as an integer."""
        c = self.component
        return c if isinstance(c, int) else ctypes.cast(c, ctypes.c_void_p).value


class Fmu2Slave(_Slave):
    """One FMI 2.0 co-simulation instance loaded by fmpy, with raw entry points.

    Every call returns the FMU's fmi2Status (an int); nothing raises on a bad
    status: the caller decides (wingflap.cosim.master turns it into a RunError)."""

    def __init__(self, path, guid: str, model_identifier: str, instance_name: str):
        self.name = instance_name
        self.log: list = []
        self._cb, self._log_key = callbacks(self.log, instance_name)
        self._pool_key, self._fmu = _acquire(path, guid, model_identifier, instance_name)
        f = self._fmu._functions
        self._f = f
        self.get_real = f["fmi2GetReal"]
        self.set_real = f["fmi2SetReal"]
        self.do_step = f["fmi2DoStep"]
        self.set_real_input_derivatives = f["fmi2SetRealInputDerivatives"]
        self.component = None
        self._instantiated = False
        self._loaded = True

    # ------------------------------------------------------------ life cycle
    def instantiate(self, logging_on: bool = False) -> None:
        """fmi2Instantiate (co-simulation, not visible); RuntimeError when it returns NULL."""
        try:
            self._fmu.instantiate(visible=False, callbacks=self._cb, loggingOn=logging_on)
        except Exception as e:
            raise RuntimeError(f"fmi2Instantiate failed: {e}") from None
        self.component = self._fmu.component
        self._instantiated = True

    def setup_experiment(self, start: float, stop: float | None) -> int:
        return self._f["fmi2SetupExperiment"](
            self.component, 0, 0.0, start, 0 if stop is None else 1, 0.0 if stop is None else stop
        )

    def enter_initialization_mode(self) -> int:
        return self._f["fmi2EnterInitializationMode"](self.component)

    def exit_initialization_mode(self) -> int:
        return self._f["fmi2ExitInitializationMode"](self.component)

    def set_value(self, vr: int, vtype: str, value) -> int:
        """Set one variable of an FMI type (Real, Integer, Enumeration, Boolean, String)."""
        ref = (ctypes.c_uint * 1)(vr)
        if vtype == "Real":
            return self._f["fmi2SetReal"](self.component, ref, 1, (ctypes.c_double * 1)(value))
        if vtype in ("Integer", "Enumeration"):
            return self._f["fmi2SetInteger"](self.component, ref, 1, (ctypes.c_int * 1)(int(value)))
        if vtype == "Boolean":
            return self._f["fmi2SetBoolean"](self.component, ref, 1, (ctypes.c_int * 1)(1 if value else 0))
        return self._f["fmi2SetString"](self.component, ref, 1, (ctypes.c_char_p * 1)(str(value).encode()))

    def _forget_logger(self) -> None:
        forget_callbacks(self._log_key, self.name, self.log)

    # ------------------------------------------------------- compiled loops
    def address(self, name: str) -> int:
        """C address of an fmi2 function of this FMU's library (e.g. "fmi2DoStep")."""
        return ctypes.cast(self._f[name], ctypes.c_void_p).value

    @property
    def handle(self) -> int:
        """The fmi2Component as an integer (for a C loop)."""
        return self._instance_address()


# ------------------------------------------------------------------ libcosim


def libcosim_real_samples():
    """ctypes binding of cosim_observer_slave_get_real_samples with the real count.

    libcosimpy 0.0.6's wrapper trims its result to (requested - number of zero
    step numbers); the genuine step 0 counts as padding there, so the last
    sample is always lost. This returns what libcosim itself says it copied:
    f(observer_ptr, slave, ref, from_step, n, values*, steps*, times*) -> count.
    """
    require("ssp", "libcosimpy", what="running an SSP archive in libcosim")
    from libcosimpy._internal import libcosimc
    from libcosimpy.CosimObserver import CosimObserver

    f = libcosimc().cosim_observer_slave_get_real_samples
    f.argtypes = [
        ctypes.POINTER(CosimObserver),
        ctypes.c_int,
        ctypes.c_uint32,
        ctypes.c_int64,
        ctypes.c_size_t,
        ctypes.POINTER(ctypes.c_double),
        ctypes.POINTER(ctypes.c_int64),
        ctypes.POINTER(ctypes.c_int64),
    ]
    f.restype = ctypes.c_int64
    return f


def libcosim_last_error() -> str:
    """libcosim's last error message (best effort)."""
    from libcosimpy._internal import get_last_error_message

    try:
        return get_last_error_message()
    except Exception:
        return "(no message from libcosim)"
