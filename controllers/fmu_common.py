"""Shared plumbing of the wingflap controller and disturbance FMUs (pythonfmu 0.7.0).

Bundled into every FMU next to the slave script, and the base class of a
controller of one's own (controllers/template.py; ``python build_fmu.py
--python my_slave.py``). The control laws themselves are in wingflap.physics.control /
wingflap.physics.loads (bundled too); this file only registers variables, validates
parameters and reports errors the FMI way: a Python
exception inside a callback is logged (status fmi2Error, category logStatusError,
the message naming the bad value) and re-raised. pythonfmu 0.7.0's C layer turns
every Python exception into fmi2Fatal (its handle_py_exception throws cppfmu's
FatalError), so the host sees fmi2Fatal for that call -- a status, never a crash.

Interfaces (one source of truth): ``declare("LQR")`` registers every variable of
fmu_src/LQR/model.toml in its value-reference order, with its causality,
variability, type, start, description and unit, so the pythonfmu flavour has the
interface of the native FMU of the same name. A slave of one's own registers its
variables one by one (``parameter``, ``input``, ``output``, ``calculated_parameter``),
optionally with a unit (a name from fmu_src/common/units.toml) and, for an
output, the inputs it depends on. pythonfmu 0.7.0 writes neither units nor
dependencies, so ``to_xml`` (build time) adds them to the model description it
writes, with exact (repr) start values; wingflap.fmus.description.repair then
adds what FMI 2.0 needs around them (UnitDefinitions, InitialUnknowns, ...).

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
  dictionary lookup per value.

FMI 2.0 state guard (FMI 2.0.4 section 4.2.4), as far as pythonfmu's Python hooks
see the calls: ``fmi_state`` is instantiated -> initializationMode (fmi2Enter...)
-> stepComplete (fmi2Exit...) -> terminated (fmi2Terminate). A call the standard
forbids in the current state is refused through ``fail`` (logged with status
fmi2Error naming the function and the state; the host sees fmi2Fatal) and leaves
the state unchanged. fmi2Reset needs nothing here: pythonfmu 0.7.0 answers it by
creating a new slave object (measured: parameters are back at their starts), which
starts in "instantiated". The per-step path pays one attribute test, in do_step:
fmi2GetReal and fmi2SetReal of inputs stay dictionary lookups because the lookup
tables are empty in the states where those calls are forbidden (no Real is
readable before fmi2EnterInitializationMode, no input settable after
fmi2Terminate), so such calls fall through to the slow path, which refuses them.
"""

from __future__ import annotations

import ctypes
import math

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

AUTHOR = "wingflap"
LICENSE = "MIT"
VERSION = "0.1.0"
# The plant's default experiment (wingflap/plant_variables.toml [model]).
DEFAULT_EXPERIMENT = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=1e-3)


# FMI 2.0 co-simulation states the guard tracks (names as in FMI 2.0.4 4.2.4).
INSTANTIATED = "instantiated"
INITIALIZATION = "initializationMode"
STEP = "stepComplete"
TERMINATED = "terminated"
# States in which a parameter may be set (FMI 2.0 2.2.7: fixed until the end of
# initialisation, tunable also between steps; nothing after fmi2Terminate).
SETTABLE = {"fixed": (INSTANTIATED, INITIALIZATION), "tunable": (INSTANTIATED, INITIALIZATION, STEP)}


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
    except AttributeError:  # exceptions without a __dict__: count them anyway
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

    Variables: ``declare(model)`` registers a declared model's (fmu_src/<Model>/model.toml);
    or register them one by one, in the value-reference order wanted. Subclasses
    implement ``outputs() -> tuple`` (one float per output, registration order) and,
    if they have a design or parameters to check, ``prepare()`` (which also sets
    ``self.calculated[name]`` of every calculated parameter).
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
        self.starts: dict = {}  # parameter -> start value
        self.calculated: dict = {}  # calculated parameter -> value, set by prepare()
        self.units: dict = {}  # variable -> SI unit (units.toml name), for to_xml
        self.depends: dict = {}  # output -> names of the inputs it depends on (None: all)
        self.prepared = False  # prepare() must run before the next outputs()
        self._out = None  # cached outputs() tuple, None: stale
        self._n_out = 0
        self.fmi_state = INSTANTIATED
        self._inputs: dict = {}  # value reference -> name, every Real input
        self._getters: dict = {}  # value reference -> getter, every Real
        self._outputs: dict = {}  # value reference -> name, every output
        # The fast-path tables: filled only in the states where the call is allowed.
        self._input_vr = self._inputs  # fmi2SetReal of inputs: not after fmi2Terminate
        self._real_get: dict = {}  # fmi2GetReal: from fmi2EnterInitializationMode on
        self._law = None  # guarded(self.outputs), built once

    # -- registration from a declaration ------------------------------------
    def declare(self, model: str):
        """Register every variable of the declared ``model`` (fmu_src/<model>/model.toml,
        read through wingflap.declarations) in value-reference order; take its description,
        version and default experiment too. Both flavours thus share one interface."""
        from wingflap import declarations as decl

        d = decl.declaration(model)
        meta = d.model
        self.description = meta["description"]
        self.version = meta.get("version", VERSION)
        self.default_experiment = DefaultExperiment(
            start_time=float(meta.get("default_start", 0.0)),
            stop_time=float(meta.get("default_stop", 10.0)),
            step_size=float(meta.get("default_step", 1e-3)),
        )
        inputs = [v.name for v in d.by_causality("input")]
        for v in d.variables:
            if len(self.vars) != v.value_reference:  # a variable registered before declare()
                raise RuntimeError(
                    f"{model}: {v.name} would get value reference {len(self.vars)}, declared {v.value_reference}"
                )
            if v.type not in ("Real", "Integer"):
                raise RuntimeError(f"{model}: {v.name}: type {v.type} is not supported")
            tunable = v.variability == "tunable"
            if v.causality == "parameter":
                if v.type == "Integer":
                    self.integer_parameter(v.name, v.start, v.description, tunable=tunable)
                else:
                    self.parameter(v.name, v.start, v.description, tunable=tunable, unit=v.unit)
            elif v.causality == "input":
                self.input(v.name, v.description, start=v.start, unit=v.unit)
            elif v.causality == "output":
                self.output(v.name, v.description, unit=v.unit, depends_on=v.dependencies(inputs))
            elif v.causality == "calculatedParameter":
                self.calculated_parameter(v.name, v.description, unit=v.unit, tunable=tunable)
            else:
                raise RuntimeError(f"{model}: {v.name}: causality {v.causality} is not supported")

    # -- registration -----------------------------------------------------
    def _register(self, var, name, unit=None):
        if any(v.name == name for v in self.vars.values()):
            raise ValueError(f"variable {name!r} is registered twice")
        self.register_variable(var)
        if unit is not None:
            if not isinstance(unit, str) or not unit:
                raise ValueError(f"variable {name!r}: unit must be a non-empty string, got {unit!r}")
            self.units[name] = unit
        if isinstance(var, Real):
            self._getters[var.value_reference] = var.getter
        if var.causality == Fmi2Causality.output:
            self._outputs[var.value_reference] = name

    def _real(self, name, start, causality, variability, description, setter, unit=None, initial=None):
        var = Real(
            name,
            start=start,
            causality=causality,
            variability=variability,
            description=description,
            initial=initial,
            getter=lambda name=name: self.values[name],
            setter=setter,
        )
        self._register(var, name, unit)
        self.values[name] = float(start)
        return var

    def _parameter_setter(self, name, cast, variability="fixed"):
        function = "fmi2SetInteger" if cast is int else "fmi2SetReal"
        allowed = SETTABLE[variability]

        def setter(v):
            if self.fmi_state not in allowed:
                self.fail(
                    f"{function}({name}) is not allowed in state {self.fmi_state}: "
                    f"{name} is a {variability} parameter (FMI 2.0 section 2.2.7)"
                )
            v = cast(v)
            # A real change only: setting the same value again keeps the design.
            if v != self.values[name]:
                self.values[name] = v
                self.prepared = False

        return setter

    def parameter(self, name: str, start: float, description: str, tunable: bool = False, unit: str | None = None):
        """A Real parameter (fixed: settable until initialisation ends; tunable: also
        between steps, which re-runs prepare()). unit: SI, a name of units.toml."""
        var = Fmi2Variability.tunable if tunable else Fmi2Variability.fixed
        self._real(
            name,
            start,
            Fmi2Causality.parameter,
            var,
            description,
            self._parameter_setter(name, float, var.name),
            unit,
            Fmi2Initial.exact,
        )
        self.parameter_names.append(name)
        self.starts[name] = float(start)

    def integer_parameter(self, name: str, start: int, description: str, tunable: bool = False):
        var = Fmi2Variability.tunable if tunable else Fmi2Variability.fixed
        self._register(
            Integer(
                name,
                start=int(start),
                causality=Fmi2Causality.parameter,
                variability=var,
                description=description,
                initial=Fmi2Initial.exact,
                getter=lambda name=name: self.values[name],
                setter=self._parameter_setter(name, int, var.name),
            ),
            name,
        )
        self.values[name] = int(start)
        self.parameter_names.append(name)
        self.starts[name] = int(start)

    def input(self, name: str, description: str, start: float = 0.0, unit: str | None = None):
        """A Real input (continuous), held at its last value between sets."""

        def setter(v, name=name):
            self.values[name] = float(v)

        var = self._real(name, start, Fmi2Causality.input, Fmi2Variability.continuous, description, setter, unit)
        self._inputs[var.value_reference] = name

    def output(self, name: str, description: str, unit: str | None = None, depends_on=None):
        """Output number i (registration order) of ``outputs()``, computed once per
        change of its inputs/parameters/time (errors are logged, then raised).

        depends_on: names of the inputs the output depends on (direct feedthrough);
        [] for none (a state or a function of time); None: every input (the safe
        statement when unsure: a master then orders the steps for feedthrough).
        """
        i = self._n_out
        self._n_out += 1
        self.depends[name] = None if depends_on is None else tuple(depends_on)

        def getter():
            out = self._out
            if out is None:
                out = self._evaluate()
            return out[i]

        self._register(
            Real(
                name,
                causality=Fmi2Causality.output,
                variability=Fmi2Variability.continuous,
                initial=Fmi2Initial.calculated,
                description=description,
                getter=getter,
            ),
            name,
            unit,
        )

    def calculated_parameter(self, name: str, description: str, unit: str | None = None, tunable: bool = True):
        """A Real calculated parameter (FMI 2.0 causality calculatedParameter): a value
        prepare() computes from the parameters (e.g. a gain) and stores in
        ``self.calculated[name]``; readable from initialisation on. tunable: it changes
        when a tunable parameter does."""

        def getter():
            if not self.prepared:
                self.ensure_prepared()
            try:
                return self.calculated[name]
            except KeyError:
                self.fail(f"calculated parameter {name}: prepare() did not compute it")

        var = Fmi2Variability.tunable if tunable else Fmi2Variability.fixed
        self._register(
            Real(
                name,
                causality=Fmi2Causality.calculatedParameter,
                variability=var,
                initial=Fmi2Initial.calculated,
                description=description,
                getter=getter,
            ),
            name,
            unit,
        )

    # -- the law ----------------------------------------------------------
    def prepare(self):
        """Check the parameters and compute the design (subclasses)."""

    def outputs(self) -> tuple:
        raise NotImplementedError

    def ensure_prepared(self):
        if not self.prepared:
            vals = self.values
            for n in self.parameter_names:  # NaN is never a physical value, used or not
                if vals[n] != vals[n]:
                    self.fail(f"parameter {n} = nan is not finite")
            self.guarded(self.prepare)()
            self.prepared = True

    def changed_parameters(self) -> str:
        """'a = 1, b = 2': the parameters set away from their start values (names the
        likely culprit when a design fails for a reason the law cannot pin on one)."""
        return (
            ", ".join(f"{n} = {self.values[n]!r}" for n in self.parameter_names if self.values[n] != self.starts[n])
            or "all at their start values"
        )

    def _evaluate(self):
        if not self.prepared:
            self.ensure_prepared()
        law = self._law
        if law is None:
            law = self._law = self.guarded(self.outputs)
        out = law()
        try:
            n = len(out)
        except TypeError:
            n = None
        if n != self._n_out:  # the subclass's bug, named instead of an IndexError
            self.fail(f"outputs() must return a tuple of {self._n_out} floats, got {out!r}")
        self._out = out
        return out

    # -- FMI calls on the per-step path --------------------------------------
    def set_real(self, vrs, values):
        self._out = None
        inputs = self._input_vr
        vals = self.values
        for vr, value in zip(vrs, values):
            name = inputs.get(vr)
            if name is None:  # parameter, output, refused input, unknown: slow path
                self._set_real_slow(vr, value)
            else:
                vals[name] = float(value)

    def _set_real_slow(self, vr, value):
        if vr in self._outputs:
            self.fail(
                f"fmi2SetReal({self._outputs[vr]}): an output (initial = calculated) "
                "cannot be set (FMI 2.0 section 2.2.7)"
            )
        var = self.vars.get(vr)
        if var is not None and var.causality == Fmi2Causality.calculatedParameter:
            self.fail(f"fmi2SetReal({var.name}): a calculated parameter cannot be set (FMI 2.0 section 2.2.7)")
        if vr in self._inputs:  # only here after fmi2Terminate
            self.fail(f"fmi2SetReal({self._inputs[vr]}) is not allowed in state {self.fmi_state}")
        self._typed(vr, Real, "fmi2SetReal")
        self.guarded(super().set_real)([vr], [value])  # the parameter's setter checks the state

    def set_integer(self, vrs, values):
        self._out = None
        for vr in vrs:
            self._typed(vr, Integer, "fmi2SetInteger")
        self.guarded(super().set_integer)(vrs, values)

    def get_real(self, vrs):
        getters = self._real_get
        try:
            return [getters[vr]() for vr in vrs]
        except KeyError as missing:  # refused state or not a Real: the slow path
            self.require_readable("fmi2GetReal")
            for vr in vrs:
                self._typed(vr, Real, "fmi2GetReal")
            raise AssertionError("unreachable: every Real has a getter") from missing

    def get_integer(self, vrs):
        self.require_readable("fmi2GetInteger")
        for vr in vrs:
            self._typed(vr, Integer, "fmi2GetInteger")
        return self.guarded(super().get_integer)(vrs)

    # No Boolean or String variables: pythonfmu's versions would raise a bare KeyError.
    def get_boolean(self, vrs):
        self._no_such_type("fmi2GetBoolean", vrs)

    def get_string(self, vrs):
        self._no_such_type("fmi2GetString", vrs)

    def set_boolean(self, vrs, values):
        self._no_such_type("fmi2SetBoolean", vrs)

    def set_string(self, vrs, values):
        self._no_such_type("fmi2SetString", vrs)

    def _no_such_type(self, function, vrs):
        if vrs:
            self.fail(f"{function}: value reference {vrs[0]}: this FMU has no variable of that type")
        return []

    def _typed(self, vr, kind, function):
        var = self.vars.get(vr)
        if not isinstance(var, kind):
            what = "no variable" if var is None else f"{var.name}, of another type"
            self.fail(f"{function}: value reference {vr} is {what}")

    # -- the FMI 2.0 state machine --------------------------------------------
    def to_xml(self, model_options=None):
        """modelDescription.xml (build time, not an FMI call): pythonfmu's builder reads
        the start values through get_real on a just-instantiated slave, so the state
        guard is lifted meanwhile. Added to what pythonfmu 0.7.0 writes: the units,
        the start values in full precision (it writes 16 significant digits, which
        does not round-trip every double, e.g. V = 121.92000000000002 m/s) and each
        output's dependencies (the inputs' 1-based indices in ModelVariables)."""
        state, self.fmi_state, self._real_get = self.fmi_state, INITIALIZATION, self._getters
        try:
            root = super().to_xml(model_options or {})
        finally:
            self.fmi_state, self._real_get = state, {}
        svs = root.find("ModelVariables").findall("ScalarVariable")
        index = {sv.get("name"): i + 1 for i, sv in enumerate(svs)}
        inputs = [sv.get("name") for sv in svs if sv.get("causality") == "input"]
        for sv in svs:
            name, typed = sv.get("name"), sv[0]
            if name in self.units and typed.tag == "Real":
                typed.set("unit", self.units[name])
            if typed.get("start") is not None and name in self.values:
                v = self.values[name]
                typed.set("start", str(v) if typed.tag == "Integer" else repr(float(v)))
        outputs = root.find("ModelStructure/Outputs")
        for unknown in outputs if outputs is not None else ():
            name = svs[int(unknown.get("index")) - 1].get("name")
            deps = self.depends.get(name)
            deps = inputs if deps is None else deps
            for d in deps:
                if d not in inputs:
                    raise ValueError(
                        f"output {name!r} is said to depend on {d!r}, which is not an "
                        f"input (inputs: {', '.join(inputs) or 'none'})"
                    )
            unknown.set("dependencies", " ".join(str(i) for i in sorted(index[n] for n in deps)))
        return root

    def require_state(self, function: str, *allowed: str):
        """Refuse ``function`` unless the FMU is in one of the ``allowed`` states."""
        if self.fmi_state not in allowed:
            self.fail(
                f"{function} is not allowed in state {self.fmi_state} "
                f"(allowed in: {', '.join(allowed)}; FMI 2.0 section 4.2.4)"
            )

    def require_readable(self, function: str):
        self.require_state(function, INITIALIZATION, STEP, TERMINATED)

    def refuse_step(self):
        """do_step outside stepComplete (the one test on the per-step path failed)."""
        self.require_state("fmi2DoStep", STEP)

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.require_state("fmi2SetupExperiment", INSTANTIATED)

    def enter_initialization_mode(self):
        self.require_state("fmi2EnterInitializationMode", INSTANTIATED)
        self.fmi_state = INITIALIZATION
        self._real_get = self._getters

    def exit_initialization_mode(self):
        self.require_state("fmi2ExitInitializationMode", INITIALIZATION)
        self._out = None
        self.prepared = False
        self.ensure_prepared()  # a refused parameter keeps initializationMode
        self.fmi_state = STEP

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self.fmi_state is not STEP:
            self.refuse_step()
        return True

    def terminate(self):
        self.require_state("fmi2Terminate", STEP)
        self.fmi_state = TERMINATED
        self._input_vr = {}  # inputs now go to the slow path, which refuses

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
                message = f"{type(e).__name__}: {e}"
                self.log(f"{self.__class__.__name__} {self.instance_name}: {message}", Fmi2Status.error)
                # Re-raised as FmuError: a KeyError of the law must not look like an
                # unknown value reference to get_real's fast path.
                err = FmuError(message)
                _keep_alive_after_fatal(self, err)
                raise err from e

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
