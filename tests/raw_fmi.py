"""An FMU driven through fmpy's raw ctypes entry points, for the state-machine
and robustness tests (run in a child process so that a crash fails a test
instead of killing pytest).

``RawSlave(path, name)`` loads the FMU with a logger that records
``(status, message)`` in ``.log``; ``instantiate()`` makes an instance,
``drive(c, state)`` takes it from instantiated to one of ``STATES``, and
``status_of(thunk)`` returns the fmi2Status of a call (fmpy raises on error).
"""

from __future__ import annotations

from pathlib import Path

# The four states a synchronous co-simulation FMU can be driven into (FMI 2.0, 4.2.4).
STATES = ("instantiated", "initializationMode", "stepComplete", "terminated")
fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal = range(5)
H = 1e-3  # communication step of the runs (s)


def status_of(thunk) -> int:
    """fmi2Status of a zero-argument call through fmpy (which raises on errors)."""
    from fmpy.fmi1 import FMICallException

    try:
        r = thunk()
        return fmi2OK if r is None else int(r)
    except FMICallException as e:
        return int(e.status)


class RawSlave:
    def __init__(self, fmu_path: str, instance_name: str, logger_proxy: bool = False):
        from ctypes import byref

        from fmpy import extract, read_model_description
        from fmpy.fmi2 import (
            FMU2Slave,
            calloc,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
            free,
        )

        self.md = read_model_description(fmu_path, validate=False)
        self.name = instance_name
        unz = extract(fmu_path)
        self.fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=unz,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=instance_name,
        )
        self.log = []

        def logger(env, name, status, category, message):
            self.log.append((int(status), message.decode("utf-8", "replace")))

        self.cb = fmi2CallbackFunctions()
        self.cb.logger = fmi2CallbackLoggerTYPE(logger)
        self.cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        if logger_proxy:
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(byref(self.cb))
        self.resources = (Path(unz) / "resources").as_uri().encode()

    def instantiate(self, logging_on: bool = False):
        from ctypes import byref

        from fmpy.fmi2 import fmi2CoSimulation

        c = self.fmu.fmi2Instantiate(
            self.name.encode(),
            fmi2CoSimulation,
            self.md.guid.encode(),
            self.resources,
            byref(self.cb),
            0,
            int(logging_on),
        )
        if not c:
            raise RuntimeError("fmi2Instantiate returned NULL")
        return c

    def drive(self, c, state: str) -> float:
        """From instantiated to ``state``; returns the current time."""
        fmu, order = self.fmu, STATES.index(state)
        if order >= 1:
            fmu.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0)
            fmu.fmi2EnterInitializationMode(c)
        if order >= 2:
            fmu.fmi2ExitInitializationMode(c)
            fmu.fmi2DoStep(c, 0.0, H, 1)
        if order >= 3:
            fmu.fmi2Terminate(c)
        return H if order >= 2 else 0.0
