"""Shared plumbing of the wingflap controller and disturbance FMUs (pythonfmu 0.7.0).

Bundled into every FMU next to the slave script. The control laws themselves are
in wingflap.control / wingflap.loads (bundled too); this file only registers
variables, validates parameters and reports errors the FMI way: a Python
exception inside a callback is logged (status fmi2Error, category logStatusError,
the message naming the bad value) and re-raised. pythonfmu 0.7.0's C layer turns
every Python exception into fmi2Fatal (its handle_py_exception throws cppfmu's
FatalError), so the host sees fmi2Fatal for that call -- a status, never a crash.

Cost per step (issue 6): every fmi2 call is a Python call, so the per-step path does
no more than it must.
- ``prepare()`` (the subclass's design: gains, checked parameters) runs at
  fmi2ExitInitializationMode and again only after a parameter really changed
  (its setter compares the value; ``self.prepared`` is the flag), never per read.
- ``outputs()`` (the subclass's law: a tuple of Python floats, one per registered
  output) is evaluated at most once between two changes of what it depends on:
  any fmi2SetReal/SetInteger, fmi2DoStep or FMU-state restore drops the cached
  tuple, so direct feedthrough (u from the inputs just set) stays exact.
- ``set_real``/``get_real`` override pythonfmu's per-variable loops with a
  dictionary lookup per value (same TypeError for a value reference of another type).
"""
from __future__ import annotations

import ctypes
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


def _keep_alive_after_fatal(slave, exc: BaseException):
    """Compensate pythonfmu 0.7.0's double release after a Python exception.

    Its C++ handle_py_exception calls cleanPyObject(), which Py_XDECREFs the slave
    instance, its class and its log queue without clearing the pointers; the
    instance's destructor (fmi2FreeInstance) calls cleanPyObject() again. Every
    exception that reaches the C layer thus drops one reference too many of each:
    the heap is corrupted later, when the garbage collector meets those objects
    (measured: pytest of tests/test_controllers.py died at a later collection or
    at exit, "corrupted double-linked list" / SIGSEGV, in 4 runs of 5). One extra
    reference per escaping exception restores the count (counted once per
    exception object; the instance then lives until process exit).
    """
    if getattr(exc, "_wingflap_refs_kept", False):
        return
    try:
        exc._wingflap_refs_kept = True
    except AttributeError:   # exceptions without a __dict__: count them anyway
        pass
    incref = ctypes.pythonapi.Py_IncRef
    incref.argtypes = [ctypes.py_object]
    for obj in (slave, type(slave), slave.log_queue):
        incref(obj)


class WingflapSlave(Fmi2Slave):
    """A Fmi2Slave with helpers for parameters, inputs and computed outputs.

    Values live in ``self.values`` (name -> value), so FMU states are the JSON
    dictionary pythonfmu's _get_fmu_state builds from the registered variables
    plus the names listed in ``extra_state``.

    Subclasses register outputs with ``output(name, description)`` and implement
    ``outputs() -> tuple`` (one float per output, registration order) and, if they
    have a design, ``prepare()``.
    """

    extra_state: tuple = ()

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.author = AUTHOR
        self.license = LICENSE
        self.version = VERSION
        self.default_experiment = DEFAULT_EXPERIMENT
        self.values: dict = {}
        self.parameter_names: list = []
        self.prepared = False        # prepare() must run before the next outputs()
        self._out = None             # cached outputs() tuple, None: stale
        self._n_out = 0
        self._input_vr: dict = {}    # value reference -> name, Real inputs
        self._real_get: dict = {}    # value reference -> getter, every Real
        self._law = None             # guarded(self.outputs), built once

    # -- registration -----------------------------------------------------
    def _register(self, var, name):
        self.register_variable(var)
        if isinstance(var, Real):
            self._real_get[var.value_reference] = var.getter

    def _real(self, name, start, causality, variability, description, setter):
        self.values[name] = float(start)
        var = Real(name, start=start, causality=causality, variability=variability,
                   description=description, getter=lambda name=name: self.values[name],
                   setter=setter)
        self._register(var, name)
        return var

    def _parameter_setter(self, name, cast):
        def setter(v):
            v = cast(v)
            # A real change only: setting the same value again keeps the design.
            if v != self.values[name]:
                self.values[name] = v
                self.prepared = False
        return setter

    def parameter(self, name: str, start: float, description: str, tunable: bool = False):
        var = Fmi2Variability.tunable if tunable else Fmi2Variability.fixed
        self.parameter_names.append(name)
        self._real(name, start, Fmi2Causality.parameter, var, description,
                   self._parameter_setter(name, float))

    def integer_parameter(self, name: str, start: int, description: str):
        self.values[name] = int(start)
        self.parameter_names.append(name)
        self.register_variable(Integer(
            name, start=int(start), causality=Fmi2Causality.parameter,
            variability=Fmi2Variability.fixed, description=description,
            getter=lambda name=name: self.values[name],
            setter=self._parameter_setter(name, int)))

    def input(self, name: str, description: str, start: float = 0.0):
        def setter(v, name=name):
            self.values[name] = float(v)
        var = self._real(name, start, Fmi2Causality.input, Fmi2Variability.continuous,
                         description, setter)
        self._input_vr[var.value_reference] = name

    def output(self, name: str, description: str):
        """Output number i (registration order) of ``outputs()``, computed once per
        change of its inputs/parameters/time (errors are logged, then raised)."""
        i = self._n_out
        self._n_out += 1

        def getter():
            out = self._out
            if out is None:
                out = self._evaluate()
            return out[i]

        self._register(Real(name, causality=Fmi2Causality.output,
                            variability=Fmi2Variability.continuous,
                            description=description, getter=getter), name)

    # -- the law ----------------------------------------------------------
    def prepare(self):
        """Check the parameters and compute the design (subclasses)."""

    def outputs(self) -> tuple:
        raise NotImplementedError

    def ensure_prepared(self):
        if not self.prepared:
            self.guarded(self.prepare)()
            self.prepared = True

    def _evaluate(self):
        if not self.prepared:
            self.ensure_prepared()
        law = self._law
        if law is None:
            law = self._law = self.guarded(self.outputs)
        self._out = out = law()
        return out

    # -- FMI calls on the per-step path --------------------------------------
    def set_real(self, vrs, values):
        self._out = None
        inputs = self._input_vr
        vals = self.values
        for vr, value in zip(vrs, values):
            name = inputs.get(vr)
            if name is None:               # a parameter (or the wrong type): the slow path
                super().set_real([vr], [value])
            else:
                vals[name] = float(value)

    def set_integer(self, vrs, values):
        self._out = None
        super().set_integer(vrs, values)

    def get_real(self, vrs):
        getters = self._real_get
        try:
            return [getters[vr]() for vr in vrs]
        except KeyError:
            return super().get_real(vrs)   # raises pythonfmu's TypeError naming the reference

    def exit_initialization_mode(self):
        self._out = None
        self.prepared = False
        self.ensure_prepared()

    def do_step(self, current_time: float, step_size: float) -> bool:
        return True

    # -- errors -----------------------------------------------------------
    def fail(self, message: str):
        """Log ``message`` (category logStatusError) and abort the FMI call."""
        self.log(f"{self.__class__.__name__} {self.instance_name}: {message}", Fmi2Status.error)
        e = FmuError(message)
        _keep_alive_after_fatal(self, e)
        raise e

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
                _keep_alive_after_fatal(self, e)
                raise
        return call

    def require_finite(self, *names):
        for n in names:
            v = self.values[n]
            if not math.isfinite(v):
                self.fail(f"{n} = {v} is not finite")

    def finite_result(self, u: float, names) -> float:
        """u if finite; else fail naming the first non-finite input of ``names``
        (a non-finite input always makes a weighted sum non-finite, so checking
        the result is enough on the per-step path)."""
        if math.isfinite(u):
            return u
        self.require_finite(*names)
        self.fail(f"the command {u} is not finite (overflow of finite inputs)")

    # -- FMU state --------------------------------------------------------
    def _get_fmu_state(self):
        state = {"values": dict(self.values)}
        for n in self.extra_state:
            state[n] = getattr(self, n)
        return state

    def _set_fmu_state(self, state):
        before = [self.values[n] for n in self.parameter_names]
        self.values.update(state["values"])
        for n in self.extra_state:
            if n in state:
                setattr(self, n, state[n])
        if [self.values[n] for n in self.parameter_names] != before:
            self.prepared = False
        self._out = None
