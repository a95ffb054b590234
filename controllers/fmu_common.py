"""Shared plumbing of the wingflap controller and disturbance FMUs (pythonfmu 0.7.0).

Bundled into every FMU next to the slave script. The control laws themselves are
in wingflap.control / wingflap.loads (bundled too); this file only registers
variables, validates parameters and reports errors the FMI way: a Python
exception inside a callback is logged (status fmi2Error, category logStatusError,
the message naming the bad value) and re-raised. pythonfmu 0.7.0's C layer turns
every Python exception into fmi2Fatal (its handle_py_exception throws cppfmu's
FatalError), so the host sees fmi2Fatal for that call -- a status, never a crash.
"""
from __future__ import annotations

import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

AUTHOR = "wingflap"
LICENSE = "MIT"
VERSION = "0.1.0"
# The plant's default experiment (wingflap/plant_variables.toml [model]).
DEFAULT_EXPERIMENT = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=1e-3)


class FmuError(ValueError):
    """A refused input or parameter; the message names it and is already logged."""


class WingflapSlave(Fmi2Slave):
    """A Fmi2Slave with helpers for parameters, inputs and computed outputs.

    Values live in ``self.values`` (name -> value), so FMU states are the JSON
    dictionary pythonfmu's _get_fmu_state builds from the registered variables
    plus the names listed in ``extra_state``.
    """

    extra_state: tuple = ()

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.author = AUTHOR
        self.license = LICENSE
        self.version = VERSION
        self.default_experiment = DEFAULT_EXPERIMENT
        self.values: dict = {}

    # -- registration -----------------------------------------------------
    def _real(self, name, start, causality, variability, description):
        self.values[name] = float(start)

        def setter(v, name=name):
            self.values[name] = float(v)

        self.register_variable(Real(
            name, start=start, causality=causality, variability=variability,
            description=description, getter=lambda name=name: self.values[name], setter=setter))

    def parameter(self, name: str, start: float, description: str, tunable: bool = False):
        var = Fmi2Variability.tunable if tunable else Fmi2Variability.fixed
        self._real(name, start, Fmi2Causality.parameter, var, description)

    def integer_parameter(self, name: str, start: int, description: str):
        self.values[name] = int(start)

        def setter(v, name=name):
            self.values[name] = int(v)

        self.register_variable(Integer(
            name, start=int(start), causality=Fmi2Causality.parameter,
            variability=Fmi2Variability.fixed, description=description,
            getter=lambda name=name: self.values[name], setter=setter))

    def input(self, name: str, description: str, start: float = 0.0):
        self._real(name, start, Fmi2Causality.input, Fmi2Variability.continuous, description)

    def output(self, name: str, compute, description: str):
        """An output computed on every fmi2GetReal from the current inputs
        (direct feedthrough for memoryless laws; errors are logged, then raised)."""
        self.register_variable(Real(
            name, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
            description=description, getter=self.guarded(compute)))

    # -- errors -----------------------------------------------------------
    def fail(self, message: str):
        """Log ``message`` (category logStatusError) and abort the FMI call."""
        self.log(f"{self.__class__.__name__} {self.instance_name}: {message}", Fmi2Status.error)
        raise FmuError(message)

    def guarded(self, fn):
        """fn, with any unexpected exception logged before it aborts the FMI call."""
        def call(*args):
            try:
                return fn(*args)
            except FmuError:
                raise
            except Exception as e:  # noqa: BLE001 -- every failure must reach the log
                self.log(f"{self.__class__.__name__} {self.instance_name}: "
                         f"{type(e).__name__}: {e}", Fmi2Status.error)
                raise
        return call

    def require_finite(self, *names):
        for n in names:
            v = self.values[n]
            if not math.isfinite(v):
                self.fail(f"{n} = {v} is not finite")

    # -- FMU state --------------------------------------------------------
    def _get_fmu_state(self):
        state = {"values": dict(self.values)}
        for n in self.extra_state:
            state[n] = getattr(self, n)
        return state

    def _set_fmu_state(self, state):
        self.values.update(state["values"])
        for n in self.extra_state:
            if n in state:
                setattr(self, n, state[n])

    def do_step(self, current_time: float, step_size: float) -> bool:
        return True
