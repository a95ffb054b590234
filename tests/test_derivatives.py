"""Exact directional derivatives of the native FMUs (docs/layer/directional_derivatives.md):
fmi2GetDirectionalDerivative and fmi3GetDirectionalDerivative, called through fmpy.

Who provides them: the plant (WingFlap: x' = A x + B w, y = C x + D w, so the
Jacobian is A, B, C, D), VelocityFeedback (linear), LQR (linear inside the
clip band, zero outside it) and the Actuator (linear in its free mode, constant
when rate- or position-limited). MBB, FLC, FuzzyPD and Disturbance do not:
their modelDescription says so, and the call returns fmi2Error/fmi3Error with
a log line.

Oracles, none sharing the C code under test:
- wingflap.physics.model.state_space (numpy): A, B, C, D to 1e-9 (relative to each
  entry, with an absolute floor of 1e-12 of the matrix's largest entry);
- central differences through fmpy of the FMU's own derivative function
  (fmi2GetDerivatives with fmi2SetContinuousStates) and outputs (fmi2GetReal with
  fmi2SetReal on the inputs), at a nonzero operating point: the plant is linear,
  so the differences are exact up to rounding (eps |f| / h): held to 1e-7 of
  each column's largest entry;
- closed forms for the laws: du/d(h_dot, alpha_dot) = -(g_h, g_alpha); the
  LQR's -K with K its published gain K[1..10] (itself held to the numpy design),
  and 0 where the clip holds u; the free servo's
  [[0, 1], [-omega_n^2, -2 zeta omega_n]] and (0, omega_n^2), 0 rate-limited.
Also: the ModelStructure's declared dependencies cover every nonzero entry,
bad value references, parameters as knowns, inputs as unknowns, states as
knowns in Initialization Mode, non-finite seeds and wrong lengths (FMI 3.0) are
each refused with fmi2Error/fmi3Error and one log line naming the problem.
"""

from __future__ import annotations

from ctypes import c_double
from pathlib import Path

import numpy as np
import pytest

from wingflap.physics import model as pm

fmpy = pytest.importorskip("fmpy")
from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi2 import (  # noqa: E402
    FMU2Model,
    FMU2Slave,
    calloc,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    free,
)
from fmpy.fmi3 import FMU3Model, FMU3Slave  # noqa: E402

PROVIDING = ("WingFlap", "VelocityFeedback", "LQR", "Actuator")
NOT_PROVIDING = ("MBB", "FLC", "FuzzyPD", "Disturbance")
RTOL_EXACT = 1e-9
RTOL_FD = 1e-7
# A second operating point of the plant away from Table 1: another speed and
# elastic axis, a uniform-pressure load (f_b acts on pitch and flap) and a
# Kussner fit with psi(0) = 0.2 (the gust acts at once: w_G columns of B, D).
OTHER = {"V": 150.0, "x_EA": -0.4, "f_b_distribution": 1, "kussner_alpha_1": 0.4, "kussner_alpha_2": 0.4}


@pytest.fixture(scope="module")
def fmi3_fmu(tmp_path_factory):
    from wingflap.fmus import fmi3 as build_fmi3

    built: dict = {}

    def get(model: str) -> Path:
        if model not in built:
            folder = tmp_path_factory.mktemp(f"fmi3_dd_{model}")
            built[model] = build_fmi3.ensure_built(folder, models=[model])[model]
        return built[model]

    return get


class Inst:
    """One fmpy instance (FMI 2.0 or 3.0, ME or CS) with its log kept."""

    def __init__(self, fmu: Path, work: Path, kind: str = "me"):
        self.md = read_model_description(str(fmu))
        self.v3 = self.md.fmiVersion.startswith("3")
        self.var = {v.name: v for v in self.md.modelVariables}
        self.vr = {n: v.valueReference for n, v in self.var.items()}
        self.log: list = []
        iface = self.md.modelExchange if kind == "me" else self.md.coSimulation
        kw = dict(
            guid=self.md.guid,
            unzipDirectory=extract(str(fmu), str(work / f"{kind}{len(list(work.iterdir()))}")),
            modelIdentifier=iface.modelIdentifier,
            instanceName=kind,
        )
        if self.v3:
            self.fmu = (FMU3Model if kind == "me" else FMU3Slave)(**kw)
            self.fmu.instantiate(
                loggingOn=True, logMessage=lambda env, st, cat, msg: self.log.append((int(st), msg.decode()))
            )
        else:
            self.fmu = (FMU2Model if kind == "me" else FMU2Slave)(**kw)
            cb = fmi2CallbackFunctions()
            cb.logger = fmi2CallbackLoggerTYPE(lambda env, inst, st, cat, msg: self.log.append((int(st), msg.decode())))
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            self.cb = cb
            self.fmu.instantiate(callbacks=cb, loggingOn=True)
        self.kind = kind
        self.nx = self.md.numberOfContinuousStates
        self.states = [d.variable.derivative.name for d in self.md.derivatives]
        self.ders = [d.variable.name for d in self.md.derivatives]
        self.inputs = [
            v.name
            for v in self.md.modelVariables
            if v.causality == "input" and v.type in ("Real", "Float64") and getattr(v, "derivative", None) is None
        ]
        self.outputs = [o.variable.name for o in self.md.outputs]

    def set(self, values: dict):
        for n, x in values.items():
            if self.var[n].type in ("Integer", "Int32"):
                (self.fmu.setInt32 if self.v3 else self.fmu.setInteger)([self.vr[n]], [int(x)])
            else:
                self.setr([n], [x])

    def setr(self, names, xs):
        (self.fmu.setFloat64 if self.v3 else self.fmu.setReal)([self.vr[n] for n in names], [float(x) for x in xs])

    def getr(self, names) -> np.ndarray:
        return np.array((self.fmu.getFloat64 if self.v3 else self.fmu.getReal)([self.vr[n] for n in names]))

    def enter_init(self, params: dict | None = None):
        if self.v3:
            self.fmu.enterInitializationMode(startTime=0.0)
            self.set(params or {})
        else:
            self.fmu.setupExperiment(startTime=0.0)
            self.set(params or {})
            self.fmu.enterInitializationMode()

    def start(self, params: dict | None = None):
        self.enter_init(params)
        self.fmu.exitInitializationMode()
        if self.kind == "me":
            while (self.fmu.updateDiscreteStates() if self.v3 else self.fmu.newDiscreteStates())[0]:
                pass
            self.fmu.enterContinuousTimeMode()
        return self

    def x(self):
        buf = (c_double * self.nx)()
        self.fmu.getContinuousStates(buf, self.nx)
        return np.array(buf[:])

    def set_x(self, x):
        self.fmu.setContinuousStates((c_double * self.nx)(*x), self.nx)

    def dx(self):
        buf = (c_double * self.nx)()
        (self.fmu.getContinuousStateDerivatives if self.v3 else self.fmu.getDerivatives)(buf, self.nx)
        return np.array(buf[:])

    def dd(self, unknowns, knowns, seed) -> np.ndarray:
        return np.array(
            self.fmu.getDirectionalDerivative([self.vr[n] for n in unknowns], [self.vr[n] for n in knowns], list(seed))
        )

    def jacobian(self, unknowns, knowns) -> np.ndarray:
        """One call per column (unit seed), as a Jacobian-building importer does."""
        return np.array([self.dd(unknowns, [k], [1.0]) for k in knowns]).T.reshape(len(unknowns), len(knowns))

    def errors(self) -> list:
        return [m for s, m in self.log if s >= 3]

    def refused(self, fn, *args) -> str:
        """fn(*args) must fail (fmi2Error/fmi3Error) with one logged error: its text."""
        n = len(self.errors())
        with pytest.raises(Exception, match="status 3|rror"):
            fn(*args)
        new = self.errors()[n:]
        assert len(new) == 1, new
        return new[0]


def assert_matrix(J, ref, rtol=RTOL_EXACT, what=""):
    floor = 1e-12 * max(np.abs(ref).max(), 1e-300)
    np.testing.assert_allclose(J, ref, rtol=rtol, atol=floor, err_msg=what)


def plant_reference(params: dict):
    p = pm.state_space(pm.parameters(**params))
    return np.block([[p.A, p.B], [p.C, p.D]])


# ----------------------------------------------------------- declared or not


def _flags(path: Path) -> dict:
    import xml.etree.ElementTree as ET
    import zipfile

    with zipfile.ZipFile(path) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    out = {}
    for el in ("ModelExchange", "CoSimulation"):
        e = root.find(el)
        if e is not None:
            out[el] = e.get("providesDirectionalDerivative", e.get("providesDirectionalDerivatives"))
    return out


@pytest.mark.parametrize("model", PROVIDING + NOT_PROVIDING)
def test_the_flag_says_who_provides_them(model, native_fmu, fmi3_fmu):
    want = "true" if model in PROVIDING else "false"
    for path in (native_fmu(model), fmi3_fmu(model)):
        flags = _flags(path)
        assert set(flags) == {"ModelExchange", "CoSimulation"}
        assert set(flags.values()) == {want}, (path, flags)


@pytest.mark.parametrize("model", NOT_PROVIDING)
@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_a_model_without_them_refuses_with_a_log_line(model, version, native_fmu, fmi3_fmu, tmp_path):
    m = Inst(native_fmu(model) if version == "2.0" else fmi3_fmu(model), tmp_path, "cs").start()
    out = m.outputs[0]
    known = m.inputs[0] if m.inputs else out
    msg = m.refused(m.dd, [out], [known], [1.0])
    assert f"{model} does not provide directional derivatives" in msg
    assert (
        "providesDirectionalDerivative=false" if version == "2.0" else "providesDirectionalDerivatives = false"
    ) in msg


# ----------------------------------------------------- the plant: exactness


@pytest.mark.parametrize("params", [{}, OTHER], ids=["table1", "other"])
@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_plant_me_jacobian_equals_the_numpy_model(params, version, plant_fmu, fmi3_fmu, tmp_path):
    m = Inst(plant_fmu if version == "2.0" else fmi3_fmu("WingFlap"), tmp_path, "me").start(params)
    assert m.states == [f"state.{n}" for n in pm.STATE_NAMES] and m.inputs == list(pm.INPUT_NAMES)
    assert m.outputs == list(pm.OUTPUT_NAMES)
    J = m.jacobian(m.ders + m.outputs, m.states + m.inputs)
    assert_matrix(J, plant_reference(params))
    # all columns in one call with an arbitrary seed: J @ seed
    seed = np.linspace(-1.0, 2.0, len(m.states + m.inputs))
    assert_matrix(m.dd(m.ders + m.outputs, m.states + m.inputs, seed), plant_reference(params) @ seed)


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_plant_me_jacobian_equals_central_differences_of_the_fmu(version, plant_fmu, fmi3_fmu, tmp_path):
    """Against the FMU's own derivative function and outputs, differenced at a
    point with every state and input nonzero."""
    m = Inst(plant_fmu if version == "2.0" else fmi3_fmu("WingFlap"), tmp_path, "me").start(OTHER)
    rng = np.random.default_rng(16)
    x0 = rng.normal(size=m.nx) * np.array([0.01, 0.02, 0.03, 0.1, 1.0, 2.0, 0.01, 0.01, 1e-3, 1e-3])
    w0 = np.array([0.3, 0.5, 40.0])
    m.set_x(x0)
    m.setr(m.inputs, w0)

    def f():
        return np.concatenate([m.dx(), m.getr(m.outputs)])

    cols = []
    for j in range(m.nx):
        h = 1e-6 * max(abs(x0[j]), 1e-3)
        plus, minus = x0.copy(), x0.copy()
        plus[j] += h
        minus[j] -= h
        m.set_x(plus)
        fp = f()
        m.set_x(minus)
        cols.append((fp - f()) / (2 * h))
    m.set_x(x0)
    for j, name in enumerate(m.inputs):
        h = 1e-6 * max(abs(w0[j]), 1.0)
        m.setr([name], [w0[j] + h])
        fp = f()
        m.setr([name], [w0[j] - h])
        cols.append((fp - f()) / (2 * h))
        m.setr([name], [w0[j]])
    fd = np.array(cols).T
    J = m.jacobian(m.ders + m.outputs, m.states + m.inputs)
    scale = np.abs(fd).max(axis=0)
    assert np.all(np.abs(J - fd) <= RTOL_FD * scale), np.max(np.abs(J - fd) / scale)
    # and a directional derivative of the derivative function is its difference along the seed
    seed = rng.normal(size=m.nx)
    h = 1e-7
    m.set_x(x0 + h * seed)
    fp = m.dx()
    m.set_x(x0 - h * seed)
    fm = m.dx()
    np.testing.assert_allclose(
        m.dd(m.ders, m.states, seed), (fp - fm) / (2 * h), rtol=0, atol=RTOL_FD * np.abs(fp - fm).max() / (2 * h)
    )


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_plant_cs_jacobian_after_steps(version, plant_fmu, fmi3_fmu, tmp_path):
    """Co-simulation: the same Jacobian after steps (the ModelStructure lists the
    derivatives in co-simulation too), and D held to central differences of the
    outputs in the inputs."""
    m = Inst(plant_fmu if version == "2.0" else fmi3_fmu("WingFlap"), tmp_path, "cs").start(OTHER)
    m.setr(m.inputs, [0.2, 0.4, 30.0])
    for k in range(50):
        m.fmu.doStep(k * 1e-3, 1e-3)
    assert np.abs(m.getr(m.states)).max() > 0
    J = m.jacobian(m.ders + m.outputs, m.states + m.inputs)
    assert_matrix(J, plant_reference(OTHER))
    w0 = m.getr(m.inputs)
    for j, name in enumerate(m.inputs):
        # y is linear in w: no truncation error, so a large step keeps the
        # rounding eps |y| / h of the large loads far below the small D entries
        h = 1e-2 * max(abs(w0[j]), 1.0)
        m.setr([name], [w0[j] + h])
        yp = m.getr(m.outputs)
        m.setr([name], [w0[j] - h])
        ym = m.getr(m.outputs)
        m.setr([name], [w0[j]])
        fd = (yp - ym) / (2 * h)
        col = J[len(m.ders) :, m.nx + j]
        assert np.all(np.abs(col - fd) <= RTOL_FD * max(np.abs(fd).max(), 1e-300)), name


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_plant_in_initialization_mode_inputs_only(version, plant_fmu, fmi3_fmu, tmp_path):
    m = Inst(plant_fmu if version == "2.0" else fmi3_fmu("WingFlap"), tmp_path, "me")
    m.enter_init(OTHER)
    ref = plant_reference(OTHER)
    assert_matrix(m.jacobian(m.ders + m.outputs, m.inputs), ref[:, m.nx :])
    msg = m.refused(m.dd, m.outputs, ["state.alpha"], [1.0])
    assert "state.alpha is a continuous state" in msg and "Initialization Mode" in msg


def test_plant_jacobian_sparsity_is_within_the_declared_dependencies(plant_fmu, fmi3_fmu, tmp_path):
    J = plant_reference(OTHER)
    for path in (plant_fmu, fmi3_fmu("WingFlap")):
        md = read_model_description(str(path))
        cols = [f"state.{n}" for n in pm.STATE_NAMES] + list(pm.INPUT_NAMES)
        rows = {o.variable.name: o for o in md.outputs}
        for i, name in enumerate(pm.OUTPUT_NAMES):
            deps = rows[name].dependencies
            if deps is None:  # no list: every known
                continue
            declared = {d.name for d in deps}
            used = {cols[j] for j in np.flatnonzero(J[pm.N_STATES + i])}
            assert used <= declared, (path.name, name, used - declared)
        for d in md.derivatives:  # no list (FMI 2.0) or every state and input (FMI 3.0)
            assert d.dependencies is None or {v.name for v in d.dependencies} >= set(cols)


# ----------------------------------------------------------------- the laws


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_velocity_feedback_is_minus_its_gains(version, native_fmu, fmi3_fmu, tmp_path):
    for kind in ("me", "cs"):
        m = Inst(
            native_fmu("VelocityFeedback") if version == "2.0" else fmi3_fmu("VelocityFeedback"), tmp_path, kind
        ).start({"g_h": 3.5, "g_alpha": -0.25})
        m.setr(["h_dot", "alpha_dot"], [0.7, -2.0])
        np.testing.assert_array_equal(m.jacobian(["u"], ["h_dot", "alpha_dot"]), [[-3.5, 0.25]])


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_lqr_is_minus_k_in_the_band_and_zero_clipped(version, native_fmu, fmi3_fmu, tmp_path):
    path = native_fmu("LQR") if version == "2.0" else fmi3_fmu("LQR")
    xs = [f"x[{k}]" for k in range(1, 11)]
    ks = [f"K[{k}]" for k in range(1, 11)]
    m = Inst(path, tmp_path, "me").start({"u_max": 0.5})
    K = m.getr(ks)
    # oracle: the numpy design of the same gain (wingflap.physics.control)
    from wingflap.physics import control

    K_py = np.ravel(control.lqr_design(pm.parameters()).K10)
    np.testing.assert_allclose(K, K_py, rtol=1e-6, atol=1e-9 * np.abs(K_py).max())
    x_band = 1e-4 * np.ones(10)
    assert abs(K @ x_band) < 0.5
    m.setr(xs, x_band)
    J = m.jacobian(["u"] + ks, xs)
    np.testing.assert_array_equal(J[0], -K)
    assert not J[1:].any()  # the gains depend on the parameters only
    # central differences of u agree (u is linear in the band)
    h = 1e-9
    for j, name in enumerate(xs):
        m.setr([name], [x_band[j] + h])
        up = m.getr(["u"])[0]
        m.setr([name], [x_band[j] - h])
        um = m.getr(["u"])[0]
        m.setr([name], [x_band[j]])
        assert abs((up - um) / (2 * h) + K[j]) <= 1e-6 * np.abs(K).max()
    x_clip = np.sign(K) * 1.0  # K x = sum |K| >> u_max: u = -u_max, flat
    m.setr(xs, x_clip)
    assert m.getr(["u"])[0] == -0.5
    assert not m.jacobian(["u"], xs).any()


def test_lqr_unbounded_is_linear_everywhere(native_fmu, tmp_path):
    m = Inst(native_fmu("LQR"), tmp_path, "cs").start({"u_max": 0.0})
    xs = [f"x[{k}]" for k in range(1, 11)]
    K = m.getr([f"K[{k}]" for k in range(1, 11)])
    m.setr(xs, 1e3 * np.sign(K))
    np.testing.assert_array_equal(m.jacobian(["u"], xs)[0], -K)


# ------------------------------------------------------------- refusals


def _fresh(path, tmp_path, kind="me"):
    return Inst(path, tmp_path, kind).start()


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_bad_requests_are_refused_with_one_log_line(version, plant_fmu, fmi3_fmu, tmp_path):
    path = plant_fmu if version == "2.0" else fmi3_fmu("WingFlap")
    fn = "fmi2GetDirectionalDerivative" if version == "2.0" else "fmi3GetDirectionalDerivative"
    m = _fresh(path, tmp_path)
    msg = m.refused(m.fmu.getDirectionalDerivative, [m.vr["L"]], [99999], [1.0])
    assert msg == f"{fn}: knowns[0]: unknown value reference 99999"
    m = _fresh(path, tmp_path)
    msg = m.refused(m.fmu.getDirectionalDerivative, [99999], [m.vr["u"]], [1.0])
    assert msg == f"{fn}: unknowns[0]: unknown value reference 99999"
    m = _fresh(path, tmp_path)
    msg = m.refused(m.dd, ["L"], ["V"], [1.0])
    assert msg.startswith(f"{fn}: knowns[0]: V (value reference {m.vr['V']}) is a parameter")
    assert "with respect to parameters are not provided" in msg
    m = _fresh(path, tmp_path)
    msg = m.refused(m.dd, ["u"], ["w_G"], [1.0])
    assert msg == (
        f"{fn}: unknowns[0]: u (value reference {m.vr['u']}) is an input; "
        "the unknowns are the outputs and the state derivatives"
    )
    m = _fresh(path, tmp_path)
    msg = m.refused(m.dd, ["state.h"], ["u"], [1.0])
    assert "state.h" in msg and "continuous state" in msg
    m = _fresh(path, tmp_path)
    msg = m.refused(m.dd, ["L"], ["u"], [float("nan")])
    assert msg == f"{fn}: seed[0] = nan (for u) is not finite"
    m = _fresh(path, tmp_path)
    msg = m.refused(m.dd, ["L"], ["u", "u"], [1e308, 1e308])  # a repeated known: seeds add up
    assert "the derivative of L" in msg and "not finite" in msg


def test_fmi2_before_initialisation_is_an_illegal_call(plant_fmu, tmp_path):
    m = Inst(plant_fmu, tmp_path, "me")
    msg = m.refused(m.dd, ["L"], ["u"], [1.0])
    assert msg == "fmi2GetDirectionalDerivative: illegal call in state Instantiated"


def test_fmi3_lengths_and_its_own_variables(fmi3_fmu, tmp_path):
    path = fmi3_fmu("WingFlap")
    m = _fresh(path, tmp_path, "cs")
    msg = m.refused(m.fmu.getDirectionalDerivative, [m.vr["L"]], [m.vr["u"]], [1.0], 2)
    assert "nSensitivity = 2 must equal" in msg
    # der(u), the first-order-hold input of co-simulation: the equations do not depend on it
    m = _fresh(path, tmp_path, "cs")
    assert m.dd(["L", "M"], ["der(u)"], [1.0]).tolist() == [0.0, 0.0]
    both = m.dd(["L"], ["der(u)", "u"], [5.0, 1.0])
    assert both.tolist() == m.dd(["L"], ["u"], [1.0]).tolist()
    msg = m.refused(m.dd, ["der(u)"], ["u"], [1.0])
    assert "der(u)" in msg and "not an unknown" in msg
    m = _fresh(path, tmp_path, "cs")
    msg = m.refused(m.fmu.getDirectionalDerivative, [m.vr["L"]], [m.vr["time"]], [1.0])
    assert "time" in msg and "neither a known nor an unknown" in msg


@pytest.mark.parametrize("model", PROVIDING)
def test_fmi3_equals_fmi2_bit_for_bit(model, native_fmu, fmi3_fmu, tmp_path):
    a = Inst(native_fmu(model), tmp_path, "me").start()
    b = Inst(fmi3_fmu(model), tmp_path, "me").start()
    unknowns = a.ders + a.outputs
    knowns = a.states + a.inputs
    assert b.ders + b.outputs == unknowns and b.states + b.inputs == knowns
    seed = np.linspace(0.5, 1.5, len(knowns))
    assert a.dd(unknowns, knowns, seed).tolist() == b.dd(unknowns, knowns, seed).tolist()


# ---------------------------------------------------------------- the servo


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_actuator_free_closed_form_and_differences(version, native_fmu, fmi3_fmu, tmp_path):
    path = native_fmu("Actuator") if version == "2.0" else fmi3_fmu("Actuator")
    wn, zeta = 120.0, 0.4
    m = Inst(path, tmp_path, "me").start({"omega_n": wn, "zeta": zeta})
    knowns, unknowns = ["state.u", "state.u_dot", "u_c"], ["der(state.u)", "der(state.u_dot)", "u", "u_dot"]
    ref = np.array([[0, 1, 0], [-(wn**2), -2 * zeta * wn, wn**2], [1, 0, 0], [0, 1, 0]], float)
    x0, uc = np.array([0.02, -0.5]), 0.3
    m.set_x(x0)
    m.setr(["u_c"], [uc])
    J = m.jacobian(unknowns, knowns)
    assert_matrix(J, ref)
    # central differences of the derivative function (linear: a large step)
    cols = []
    for j in range(2):
        h = 1e-3
        e = np.eye(2)[j] * h
        m.set_x(x0 + e)
        fp = m.dx()
        m.set_x(x0 - e)
        cols.append((fp - m.dx()) / (2 * h))
    m.set_x(x0)
    m.setr(["u_c"], [uc + 1e-3])
    fp = m.dx()
    m.setr(["u_c"], [uc - 1e-3])
    cols.append((fp - m.dx()) / 2e-3)
    np.testing.assert_allclose(J[:2], np.array(cols).T, rtol=1e-9, atol=1e-9 * wn**2)


def test_actuator_rate_limited_is_constant(native_fmu, tmp_path):
    m = Inst(native_fmu("Actuator"), tmp_path, "cs").start({"u_dot_max": 0.5})
    m.setr(["u_c"], [10.0])  # far away: the servo runs at its rate limit
    for k in range(20):
        m.fmu.doStep(k * 1e-3, 1e-3)
    assert m.getr(["u_dot"])[0] == 0.5
    J = m.jacobian(["der(state.u)", "der(state.u_dot)", "u", "u_dot"], ["state.u", "state.u_dot", "u_c"])
    np.testing.assert_array_equal(J, [[0, 0, 0], [0, 0, 0], [1, 0, 0], [0, 1, 0]])
