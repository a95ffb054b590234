"""Linearise any FMU (FMI 2.0 or 3.0; ours or anyone's) at an operating point:
x' = A dx + B du, dy = C dx + D du about the state, inputs and outputs there.

The operating point is the FMU after initialisation: its start values, then
what ``values`` sets (parameters and inputs, before initialisation), the
initial event iteration done; the states are those Model Exchange reports
(fmi2GetContinuousStates).  Columns (one per state, then per input):

- ``directional derivatives`` where the FMU declares them
  (providesDirectionalDerivative): one fmi2/fmi3GetDirectionalDerivative per
  column, unit seed; exact if the FMU is;
- else ``central differences``: (f(z + h) - f(z - h)) / 2h per column, with
  h = RELATIVE_STEP max(|z|, nominal) (cbrt(eps): the step that balances the
  truncation error O(h^2) against rounding O(eps / h)); the state or input is
  restored after each column.

Model Exchange is used when the FMU provides it (states, derivatives and
outputs).  A co-simulation-only FMU shows no states: only D (outputs with
respect to inputs at the initialised point, the FMU unstepped).  Knowns and
unknowns are the continuous Real inputs and outputs (FMI: only those may be
set in Continuous-Time Mode); Integer, Boolean and discrete inputs are held.
Values are SI as the FMU's units are; A in 1/s etc. as its variables' units
give.  docs/layer/directional_derivatives.md.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from ctypes import c_double
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from wingflap.fmi.adapter import callbacks, forget_callbacks, status_name

RELATIVE_STEP = float(np.finfo(float).eps) ** (1.0 / 3.0)  # 6.06e-6
METHODS = ("auto", "exact", "differences")


class LinearizeError(Exception):
    """The FMU cannot be linearised as asked; the message says why in one line.
    failed: the FMU itself failed (a call returned an error), not the request."""

    def __init__(self, message: str, failed: bool = False):
        super().__init__(message)
        self.failed = failed


@dataclass(frozen=True)
class Linearization:
    """A, B, C, D at the operating point (x, u, y; dx = x' there), in the FMU's units."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple
    inputs: tuple
    outputs: tuple
    x: np.ndarray
    u: np.ndarray
    y: np.ndarray
    dx: np.ndarray
    method: str  # "directional derivatives" or "central differences"
    interface: str  # "ModelExchange" or "CoSimulation"
    fmi_version: str
    model: str
    units: dict = field(default_factory=dict)

    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of A (1/s)."""
        return np.linalg.eigvals(self.A) if self.A.size else np.zeros(0, complex)

    def to_dict(self) -> dict:
        """A JSON-ready dictionary (matrices as row lists)."""
        ev = self.eigenvalues()
        return {
            "model": self.model,
            "fmi_version": self.fmi_version,
            "interface": self.interface,
            "method": self.method,
            "states": list(self.states),
            "inputs": list(self.inputs),
            "outputs": list(self.outputs),
            "units": dict(self.units),
            "x": self.x.tolist(),
            "u": self.u.tolist(),
            "y": self.y.tolist(),
            "dx": self.dx.tolist(),
            "A": self.A.tolist(),
            "B": self.B.tolist(),
            "C": self.C.tolist(),
            "D": self.D.tolist(),
            "eigenvalues": [[float(e.real), float(e.imag)] for e in ev],
        }


# ------------------------------------------------------------------ the FMU


class _Instance:
    """One fmpy instance (FMI 2.0 or 3.0, ME or CS), its error log kept so that a
    failed call reports the FMU's own message."""

    def __init__(self, fmu: Path, md, me: bool, work: str):
        from fmpy import extract

        self.md, self.me, self.v3 = md, me, md.fmiVersion.startswith("3")
        self.log: list = []
        unzipped = extract(str(fmu), work)
        iface = md.modelExchange if me else md.coSimulation
        kw = dict(
            guid=md.guid, unzipDirectory=unzipped, modelIdentifier=iface.modelIdentifier, instanceName="linearize"
        )
        if self.v3:
            from fmpy.fmi3 import FMU3Model, FMU3Slave

            self.fmu = (FMU3Model if me else FMU3Slave)(**kw)

            def log3(env, status, category, message):
                self.log.append(f"[{status_name(int(status))}] {(message or b'').decode('utf-8', 'replace')}")

            self.fmu.instantiate(loggingOn=False, logMessage=log3)
        else:
            from fmpy.fmi2 import FMU2Model, FMU2Slave

            self.fmu = (FMU2Model if me else FMU2Slave)(**kw)
            self._cb, self._log_key = callbacks(self.log, "linearize")
            self.fmu.instantiate(callbacks=self._cb, loggingOn=False)

    def call(self, what: str, fn, *args):
        """fn(*args); an FMI error becomes LinearizeError with the FMU's last message."""
        try:
            return fn(*args)
        except Exception as e:  # fmpy's FMICallException and the like
            errors = [m.split("] ", 1)[-1] for m in self.log if m.startswith(("[Error]", "[Fatal]"))] or [str(e)]
            raise LinearizeError(f"{what}: {errors[-1].strip()}", failed=True) from None

    def set(self, var, value) -> None:
        t = var.type
        if t in ("Real", "Float64", "Float32"):
            fn = self.fmu.setFloat64 if self.v3 else self.fmu.setReal
            self.call(f"setting {var.name}", fn, [var.valueReference], [float(value)])
        elif t in ("Integer", "Int32", "Enumeration"):
            fn = self.fmu.setInt32 if self.v3 else self.fmu.setInteger
            self.call(f"setting {var.name}", fn, [var.valueReference], [int(value)])
        elif t == "Boolean":
            self.call(f"setting {var.name}", self.fmu.setBoolean, [var.valueReference], [bool(value)])
        else:
            raise LinearizeError(f"{var.name} is of type {t}: only numbers can be set")

    def get(self, vrs: list) -> np.ndarray:
        if not vrs:
            return np.zeros(0)
        fn = self.fmu.getFloat64 if self.v3 else self.fmu.getReal
        return np.array(self.call("reading the outputs", fn, list(vrs)), float)

    def set_real(self, vrs: list, values) -> None:
        fn = self.fmu.setFloat64 if self.v3 else self.fmu.setReal
        self.call("setting an input", fn, list(vrs), [float(v) for v in values])

    def initialise(self, values: dict, t0: float) -> None:
        f = self.fmu
        if self.v3:
            self.call("fmi3EnterInitializationMode", f.enterInitializationMode, None, t0)
        else:
            self.call("fmi2SetupExperiment", f.setupExperiment, None, t0)
        for var, value in values.items():  # parameters and inputs (initial = exact) before init
            self.set(var, value)
        if not self.v3:
            self.call("fmi2EnterInitializationMode", f.enterInitializationMode)
        self.call("exiting Initialization Mode", f.exitInitializationMode)
        if not self.me:
            return
        for _ in range(1000):  # the initial event iteration
            if self.v3:
                again = self.call("fmi3UpdateDiscreteStates", f.updateDiscreteStates)[0]
            else:
                again = self.call("fmi2NewDiscreteStates", f.newDiscreteStates)[0]
            if not again:
                break
        else:
            raise LinearizeError("the initial event iteration did not settle in 1000 iterations")
        self.call("entering Continuous-Time Mode", f.enterContinuousTimeMode)

    def vector(self, name: str, n: int) -> np.ndarray:
        buf = (c_double * max(n, 1))()
        fn = getattr(self.fmu, name)
        self.call(name, fn, buf, n)
        return np.array(buf[:n])

    def states(self, n: int) -> np.ndarray:
        return self.vector("getContinuousStates", n)

    def set_states(self, x: np.ndarray) -> None:
        buf = (c_double * max(len(x), 1))(*x)
        self.call("setting the states", self.fmu.setContinuousStates, buf, len(x))

    def derivatives(self, n: int) -> np.ndarray:
        return self.vector("getContinuousStateDerivatives" if self.v3 else "getDerivatives", n)

    def nominals(self, n: int) -> np.ndarray:
        return self.vector("getNominalsOfContinuousStates", n)

    def directional(self, unknowns: list, known: int) -> np.ndarray:
        if not unknowns:
            return np.zeros(0)
        return np.array(
            self.call("getDirectionalDerivative", self.fmu.getDirectionalDerivative, list(unknowns), [known], [1.0]),
            float,
        )

    def close(self) -> None:
        try:
            self.fmu.terminate()
        except Exception:  # an instance in its error state: freeing it is all that is left
            pass
        try:
            self.fmu.freeInstance()
        except Exception:
            pass
        if not self.v3:
            forget_callbacks(self._log_key, "linearize", self.log)


def _continuous_real(v) -> bool:
    return v.type in ("Real", "Float64") and (v.variability or "continuous") == "continuous"


def _resolve(md, values: Mapping | None) -> dict:
    """{name: value} -> {variable: SI value}: parameters, inputs, and start values
    with initial = exact (e.g. the states of the Reference-FMUs' VanDerPol)."""
    from wingflap.units import UnitError, to_si

    by_name = {v.name: v for v in md.modelVariables}
    out = {}
    for name, value in (values or {}).items():
        var = by_name.get(name)
        if var is None:
            raise LinearizeError(f"{md.modelName} has no variable {name!r}")
        if var.causality not in ("parameter", "input") and var.initial != "exact":
            raise LinearizeError(
                f"{name} has causality {var.causality}: only parameters, inputs and "
                "start values with initial = exact can be set"
            )
        if var.causality == "parameter" and var.variability == "constant":
            raise LinearizeError(f"{name} is a constant")
        try:
            out[var] = to_si(
                value, getattr(var, "unit", None) or getattr(getattr(var, "declaredType", None), "unit", None)
            )
        except UnitError as e:
            raise LinearizeError(f"{name}: {e}") from None
    return out


def _provides_directional_derivatives(fmu: Path, me: bool) -> bool:
    """The interface's flag, read from the XML: fmpy 0.3.32 reads FMI 3.0's
    providesDirectionalDerivatives under FMI 2.0's name, so always False there."""
    import xml.etree.ElementTree as ET
    import zipfile

    with zipfile.ZipFile(fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    el = root.find("ModelExchange" if me else "CoSimulation")
    flag = el.get("providesDirectionalDerivatives", el.get("providesDirectionalDerivative", "false"))
    return flag.strip().lower() in ("true", "1")


def linearize(
    fmu,
    values: Mapping | None = None,
    method: str = "auto",
    relative_step: float = RELATIVE_STEP,
    start_time: float | None = None,
) -> Linearization:
    """Linearise ``fmu`` (a path) at the operating point its start values and
    ``values`` ({name: value}, SI numbers or strings with units) give.

    method: "auto" (directional derivatives if the FMU provides them, else
    central differences), "exact" (directional derivatives, refused when not
    provided), "differences" (central differences, whatever it provides).
    relative_step: h / max(|z|, nominal) of the differences (default cbrt(eps)).
    Raises LinearizeError (one line) on a bad request or a failing FMU."""
    import tempfile

    from fmpy import read_model_description

    if method not in METHODS:
        raise LinearizeError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if not (relative_step > 0 and math.isfinite(relative_step)):
        raise LinearizeError(f"relative_step must be a positive number, got {relative_step!r}")
    fmu = Path(fmu)
    if not fmu.is_file():
        raise LinearizeError(f"{fmu}: no such file")
    try:
        md = read_model_description(str(fmu))
    except Exception as e:
        raise LinearizeError(f"{fmu}: not a readable FMU ({str(e).splitlines()[0] if str(e) else e})") from None
    me = md.modelExchange is not None
    iface = md.modelExchange if me else md.coSimulation
    if iface is None:
        raise LinearizeError(f"{fmu}: neither Model Exchange nor co-simulation")
    provides = _provides_directional_derivatives(fmu, me)
    if method == "exact" and not provides:
        raise LinearizeError(
            f"{fmu.name}: does not provide directional derivatives "
            f"(providesDirectionalDerivative = false); use method 'differences'"
        )
    exact = provides and method != "differences"
    settable = _resolve(md, values)
    t0 = (
        start_time
        if start_time is not None
        else (float(md.defaultExperiment.startTime) if md.defaultExperiment and md.defaultExperiment.startTime else 0.0)
    )

    ders = [d.variable for d in md.derivatives] if me else []
    states = [d.derivative for d in ders]
    # an input that is the derivative of another (FMI 3.0 der(u): first-order
    # hold in co-simulation) is not an input of the model's equations
    inputs = [
        v
        for v in md.modelVariables
        if v.causality == "input" and _continuous_real(v) and getattr(v, "derivative", None) is None
    ]
    outputs = [u.variable for u in md.outputs if _continuous_real(u.variable)]
    arrays = [v.name for v in states + inputs + outputs if getattr(v, "dimensions", None)]
    if arrays:
        raise LinearizeError(
            f"{fmu.name}: {', '.join(arrays)} are arrays (FMI 3.0 Dimension): only scalar variables are linearised"
        )
    nx, nu, ny = len(states), len(inputs), len(outputs)
    # An output that is a state is a known (FMI: its dependencies are empty): its
    # rows of C and D are the identity's, whatever the FMU's derivatives say of it.
    state_row = {i: states.index(v) for i, v in enumerate(outputs) if v in states}
    out_vrs = [v.valueReference for v in outputs]
    in_vrs = [v.valueReference for v in inputs]

    with tempfile.TemporaryDirectory(prefix="wingflap-linearize-") as work:
        inst = _Instance(fmu, md, me, work)
        try:
            inst.initialise(settable, t0)
            x0 = inst.states(nx) if nx else np.zeros(0)
            dx0 = inst.derivatives(nx) if nx else np.zeros(0)
            u0, y0 = inst.get(in_vrs), inst.get(out_vrs)
            J = np.zeros((nx + ny, nx + nu))
            if exact:
                unknowns = [d.valueReference for d in ders] + out_vrs
                for j, known in enumerate(states + inputs):
                    J[:, j] = inst.directional(unknowns, known.valueReference)
            else:

                def f() -> np.ndarray:
                    return np.concatenate([inst.derivatives(nx) if nx else np.zeros(0), inst.get(out_vrs)])

                nominal = inst.nominals(nx) if nx else np.zeros(0)
                for j in range(nx):
                    h = relative_step * max(abs(x0[j]), abs(nominal[j]) or 1.0)
                    cols = []
                    for s in (h, -h):
                        x = x0.copy()
                        x[j] += s
                        inst.set_states(x)
                        cols.append(f())
                    inst.set_states(x0)
                    J[:, j] = (cols[0] - cols[1]) / (2 * h)
                for j, var in enumerate(inputs):
                    scale = abs(float(var.nominal)) if getattr(var, "nominal", None) else 1.0
                    h = relative_step * max(abs(u0[j]), scale)
                    cols = []
                    for s in (h, -h):
                        inst.set_real([in_vrs[j]], [u0[j] + s])
                        cols.append(f())
                    inst.set_real([in_vrs[j]], [u0[j]])
                    J[:, nx + j] = (cols[0] - cols[1]) / (2 * h)
        finally:
            inst.close()
    for i, k in state_row.items():
        J[nx + i, :] = 0.0
        J[nx + i, k] = 1.0
    if not np.all(np.isfinite(J)):
        raise LinearizeError(f"{fmu.name}: the Jacobian is not finite at the operating point", failed=True)
    units = {}
    for v in states + inputs + outputs:
        unit = getattr(v, "unit", None) or getattr(getattr(v, "declaredType", None), "unit", None)
        if unit:
            units[v.name] = unit
    return Linearization(
        A=J[:nx, :nx],
        B=J[:nx, nx:],
        C=J[nx:, :nx],
        D=J[nx:, nx:],
        states=tuple(v.name for v in states),
        inputs=tuple(v.name for v in inputs),
        outputs=tuple(v.name for v in outputs),
        x=x0,
        u=u0,
        y=y0,
        dx=dx0,
        method="directional derivatives" if exact else "central differences",
        interface="ModelExchange" if me else "CoSimulation",
        fmi_version=md.fmiVersion,
        model=md.modelName,
        units=units,
    )
