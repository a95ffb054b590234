"""The FMI 3.0 FMUs (wingflap.fmus.fmi3, fmu_src/common/fmi3_glue.c) of every
native model: valid, run by fmpy and fmusim (co-simulation and Model Exchange),
and the same model as the FMI 2.0 FMU.

Oracles and what is only wiring:
- CS against FMI 2.0 CS: the same model code behind two glues, so equality is a
  wiring check of the FMI 3.0 glue (its variables, value references, the input
  derivatives as der(<input>) variables, tunable parameters, outputs), asserted
  bit for bit (np.array_equal: the README's "bit-identical");
- Model Exchange against co-simulation: CVODE (fmpy's and fmusim's, rtol 1e-10)
  integrating the FMU's derivatives, events and time events against the FMI 2.0
  CS step (exact discretisation of the plant and the servo, closed forms of the
  laws and loads), an independent method: agreement within 1e-6 of the signal's
  scale (measured: below 1e-7);
- fmusim's CS run (an importer nobody here wrote, C, its own CSV writer)
  against fmpy's FMI 2.0 run of the same settings, to 1e-12;
- the master with FMI 3.0 FMUs against the same scenario with FMI 2.0 FMUs,
  bit for bit, in both step loops.

Each model's settings are its declaration's [test] table: a new model folder
is tested with no edit here.
"""

from __future__ import annotations

import ctypes
import math
import subprocess
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from wingflap import declarations as decl
from wingflap.cosim import master
from wingflap.cosim import scenario as S
from wingflap.fmi import adapter as fmi_adapter
from wingflap.fmi.adapter_fmi3 import Fmu3Slave
from wingflap.fmus import fmi3 as build_fmi3
from wingflap.fmus import native as build_native

MODELS = build_native.available_models()
TOOLS = Path(__file__).resolve().parents[2] / "shared" / "fmi-tools"
FMUSIM = TOOLS / "fmusim"
needs_fmusim = pytest.mark.skipif(not FMUSIM.is_file(), reason=f"no {FMUSIM} (the independent FMI hosts)")

H = 1e-3  # communication step (s)
N_STEPS = 300
OMEGA = 2 * math.pi * 3.0  # inputs a + b sin(OMEGA t)


def settings(model: str) -> dict:
    """The model's test settings, from its declaration's [test] table
    (fmu_src/<Model>/model.toml): non-default parameters, inputs (a, b) for
    a + b sin(OMEGA t), a tunable parameter changed half way (or None).  A model
    without a [test] table runs with its defaults, constant start inputs plus a
    wiggle of 10 % of max(1, |start|), and no tune."""
    d = decl.declaration(model)
    t = d.test
    inputs = t.get("inputs")
    if inputs is None:
        inputs = {v.name: (v.start, 0.1 * max(1.0, abs(v.start))) for v in d.by_causality("input") if v.type == "Real"}
    tune = t.get("tune")
    return dict(
        params=dict(t.get("parameters", {})),
        inputs={k: tuple(v) for k, v in inputs.items()},
        tune=tuple(tune) if tune else None,
    )


# ------------------------------------------------------------------ builds


@pytest.fixture(scope="session")
def fmi3_fmu(tmp_path_factory):
    """fmi3_fmu("LQR") -> a freshly built FMI 3.0 FMU of that model alone."""
    built: dict = {}

    def get(model: str) -> Path:
        if model not in built:
            folder = tmp_path_factory.mktemp(f"fmi3_{model}")
            built[model] = build_fmi3.ensure_built(folder, models=[model])[model]
        return built[model]

    return get


@pytest.fixture(scope="session")
def both(native_fmu, fmi3_fmu):
    """both(model) -> (FMI 2.0 FMU, FMI 3.0 FMU); every model's pair is built up
    front on two threads (the compiler runs outside the GIL: the builds take
    half the time)."""
    with ThreadPoolExecutor(max_workers=2) as pool:
        jobs = [pool.submit(f, m) for m in MODELS for f in (native_fmu, fmi3_fmu)]
        for j in jobs:
            j.result()
    return lambda model: (native_fmu(model), fmi3_fmu(model))


def md_of(path):
    from fmpy import read_model_description

    return read_model_description(str(path))


# ---------------------------------------------------------------- validity


@pytest.mark.parametrize("model", MODELS)
def test_model_description_is_valid_and_keeps_the_fmi2_interface(both, model):
    """fmpy validate finds no problem; every FMI 2.0 variable is there with its
    value reference, causality, variability, unit and start; time is the one
    independent variable; der(<input>) exists exactly for interpolating models
    (wiring: both descriptions come from the one declaration)."""
    from fmpy.validation import validate_fmu

    f2, f3 = both(model)
    assert validate_fmu(str(f3)) == []
    md2, md3 = md_of(f2), md_of(f3)
    assert md3.fmiVersion == "3.0" and md3.guid == md2.guid
    v3 = {v.name: v for v in md3.modelVariables}
    types = {"Real": "Float64", "Integer": "Int32"}
    for v in md2.modelVariables:
        w = v3[v.name]
        assert (w.valueReference, w.causality, w.variability, w.type, w.unit, w.start) == (
            v.valueReference,
            v.causality,
            v.variability,
            types[v.type],
            v.unit,
            v.start,
        ), v.name
    extra = {n: v for n, v in v3.items() if n not in {v.name for v in md2.modelVariables}}
    assert extra.pop("time").causality == "independent"
    d = decl.declaration(model)
    ders = {n: v for n, v in extra.items() if v.causality == "input"}
    if d.model.get("interpolates_inputs"):
        assert sorted(ders) == sorted(f"der({v.name})" for v in d.by_causality("input"))
        for n, v in ders.items():
            assert v.derivative.name == n[4:-1] and v.start == "0.0"
    else:
        assert not ders
    # ModelExchange exactly where the FMI 2.0 FMU has it, with its states
    assert (md3.modelExchange is None) == (md2.modelExchange is None)
    assert [u.variable.name for u in md3.derivatives] == [u.variable.name for u in md2.derivatives]
    assert len(md3.eventIndicators) == md2.numberOfEventIndicators
    # the units: FMI 3.0 UnitDefinitions with the FMI 2.0 base units and display factors
    u2 = {u.name: u for u in md2.unitDefinitions}
    for u in md3.unitDefinitions:
        if u.name in u2:
            b2, b3 = u2[u.name].baseUnit, u.baseUnit
            assert all(getattr(b2, k, 0) == getattr(b3, k, 0) for k in ("kg", "m", "s", "rad"))
            assert [(x.name, x.factor) for x in u.displayUnits] == [(x.name, x.factor) for x in u2[u.name].displayUnits]


# ------------------------------------------------------- CS: FMI 3 == FMI 2


def _cs_run(cls, path, model: str):
    """A fixed CS run through wingflap.fmi.adapter (Fmu2Slave or Fmu3Slave: the
    same calls in FMI 2.0 or 3.0 terms): the model's settings, inputs
    a + b sin(OMEGA t) with their derivatives (first-order hold) where the model
    interpolates, a tunable parameter changed half way; every Real output,
    calculated parameter and local after each step, shape (N_STEPS + 1, n)."""
    from fmpy import read_model_description

    md = read_model_description(str(path))
    info = S.model_info(path)
    st = settings(model)
    s = cls(path, md.guid, md.coSimulation.modelIdentifier, f"{model}_{cls.__name__}")
    try:
        s.instantiate()
        assert s.setup_experiment(0.0, N_STEPS * H) == 0
        for name, value in st["params"].items():
            v = info.variables[name]
            assert s.set_value(v.value_reference, v.type, value) == 0, (name, s.log)
        assert s.enter_initialization_mode() == 0 and s.exit_initialization_mode() == 0, s.log
        reads = [
            v.valueReference
            for v in md.modelVariables
            if v.causality in ("output", "calculatedParameter", "local")
            and v.type in ("Real", "Float64")
            and not v.name.startswith("event_indicator")
        ]
        names = list(st["inputs"])
        n = len(names)
        in_vr = (ctypes.c_uint * max(1, n))(*[info.variables[x].value_reference for x in names])
        der_vr = (ctypes.c_uint * max(1, n))(
            *[info.input_derivative_vrs.get(x, info.variables[x].value_reference) for x in names]
        )
        order = (ctypes.c_int * max(1, n))(*([1] * n))
        interpolates = info.can_interpolate_inputs
        rows = []
        for k in range(N_STEPS + 1):
            t = k * H
            if n:
                vals = (ctypes.c_double * n)(*[a + b * math.sin(OMEGA * t) for a, b in st["inputs"].values()])
                assert s.set_real(s.component, in_vr, n, vals) == 0, s.log
                if interpolates:
                    ders = (ctypes.c_double * n)(*[b * OMEGA * math.cos(OMEGA * t) for _, b in st["inputs"].values()])
                    assert s.set_real_input_derivatives(s.component, der_vr, n, order, ders) == 0, s.log
            status, y = s.get_reals(reads)
            assert status == 0, s.log
            rows.append(y)
            if k == N_STEPS:
                break
            if st["tune"] and k == N_STEPS // 2:
                name, value = st["tune"]
                assert s.set_value(info.variables[name].value_reference, "Real", value) == 0, s.log
            assert s.do_step(s.component, t, H, 1) == 0, s.log
        return np.array(rows)
    finally:
        s.close()


@pytest.mark.parametrize("model", MODELS)
def test_fmi3_cs_equals_fmi2_cs(both, model):
    """Wiring check (one model code, two glues): the FMI 3.0 CS run equals the
    FMI 2.0 one bit for bit, with non-default parameters, time-varying inputs
    and their derivatives, and a tunable parameter change."""
    f2, f3 = both(model)
    y2 = _cs_run(fmi_adapter.Fmu2Slave, f2, model)
    y3 = _cs_run(Fmu3Slave, f3, model)
    assert y2.shape == y3.shape and y2.shape[1] > 0
    assert np.all(np.isfinite(y2))
    assert np.array_equal(y3, y2), f"largest difference {np.max(np.abs(y3 - y2)):.3g}"


# ------------------------------------------------------------ fmpy, fmusim


def _start_values(model):
    st = settings(model)
    return {**st["params"], **{k: a for k, (a, _) in st["inputs"].items()}}


STOP = 0.3
RTOL_SOLVER = 1e-10
ME_TOL = 1e-6  # ME (CVODE at RTOL_SOLVER) vs the exact CS step, relative to max(1, |y|)


def _compare(ref, other, names, tol, what):
    for n in names:
        scale = max(1.0, float(np.max(np.abs(ref[n]))))
        err = float(np.max(np.abs(np.asarray(other[n]) - ref[n]))) / scale
        assert err <= tol, f"{what}: {n} differs by {err:.3g} of its scale (tolerance {tol})"


@pytest.mark.parametrize("model", MODELS)
def test_fmpy_simulates_fmi3_cs_and_me(both, model):
    """fmpy runs the FMI 3.0 FMU as CS (equal to FMI 2.0 CS bit for bit) and, where
    the model provides it, as Model Exchange (CVODE, rtol 1e-10): within 1e-6
    of the exact CS step, constant inputs."""
    import fmpy

    f2, f3 = both(model)
    sv = _start_values(model)
    kw = dict(stop_time=STOP, step_size=H, output_interval=0.01, start_values=sv)
    r2 = fmpy.simulate_fmu(str(f2), fmi_type="CoSimulation", **kw)
    r3 = fmpy.simulate_fmu(str(f3), fmi_type="CoSimulation", **kw)
    names = [n for n in r2.dtype.names if n != "time"]
    assert names and len(r3) == len(r2)
    for n in names:
        assert np.array_equal(r3[n], r2[n]), f"FMI 3.0 CS vs FMI 2.0 CS: {n} is not bit-identical"
    if md_of(f3).modelExchange is None:
        assert md_of(f2).modelExchange is None
        return
    me = fmpy.simulate_fmu(
        str(f3),
        fmi_type="ModelExchange",
        solver="CVode",
        relative_tolerance=RTOL_SOLVER,
        stop_time=STOP,
        output_interval=0.01,
        start_values=sv,
    )
    idx = _at_points(me["time"], r2["time"])
    _compare(r2, {n: me[n][idx] for n in names}, names, ME_TOL, "FMI 3.0 ME vs FMI 2.0 CS")


def _fmusim(fmu, interface, out, model, tmp):
    cmd = [
        str(FMUSIM),
        "--interface-type",
        interface,
        "--solver",
        "cvode",
        "--stop-time",
        str(STOP),
        "--output-interval",
        "0.01",
        "--tolerance",
        str(RTOL_SOLVER),
        "--log-file",
        str(tmp / f"{interface}.log"),
        "--output-file",
        str(out),
    ]
    for k, v in _start_values(model).items():
        cmd += ["--start-value", k, repr(v)]
    r = subprocess.run(cmd + [str(fmu)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, (
        f"fmusim {interface} failed (rc {r.returncode}):\n{r.stdout}{r.stderr}"
        f"{(tmp / f'{interface}.log').read_text() if (tmp / f'{interface}.log').exists() else ''}"
    )
    import csv

    with open(out, newline="") as fh:
        rows = list(csv.reader(fh))
    data = np.array(rows[1:], dtype=float)
    return {name: data[:, j] for j, name in enumerate(rows[0])}


def _at_points(t_rows, t_points):
    """Row indices of the output points in a Model Exchange result: events are
    written twice (before and after); the last row at a point is the value after
    it (right-continuous, as the CS step's)."""
    idx = []
    for x in t_points:
        hits = np.nonzero(np.isclose(t_rows, x, rtol=0, atol=1e-9))[0]
        assert hits.size, f"the Model Exchange result has no row at t = {x}"
        idx.append(hits[-1])
    return idx


@needs_fmusim
@pytest.mark.parametrize("model", MODELS)
def test_fmusim_runs_fmi3_cs_and_me(both, model, tmp_path):
    """fmusim (Reference-FMUs, CVODE) runs the FMI 3.0 FMU: CS equal to fmpy's
    FMI 2.0 CS run to 1e-12 (its CSV has 16 digits), ME within 1e-6 of it."""
    import fmpy

    f2, f3 = both(model)
    ref = fmpy.simulate_fmu(
        str(f2),
        fmi_type="CoSimulation",
        stop_time=STOP,
        step_size=0.01,
        output_interval=0.01,
        start_values=_start_values(model),
    )
    names = [n for n in ref.dtype.names if n != "time"]
    cs = _fmusim(f3, "cs", tmp_path / "cs.csv", model, tmp_path)
    assert len(cs["time"]) == len(ref) and np.allclose(cs["time"], ref["time"], rtol=0, atol=1e-12)
    _compare(ref, cs, names, 1e-12, "fmusim FMI 3.0 CS vs fmpy FMI 2.0 CS")
    if md_of(f3).modelExchange is None:
        return
    me = _fmusim(f3, "me", tmp_path / "me.csv", model, tmp_path)
    idx = _at_points(me["time"], ref["time"])
    _compare(ref, {n: me[n][idx] for n in names}, names, ME_TOL, "fmusim FMI 3.0 ME vs FMI 2.0 CS")


# ------------------------------------------------------------- the master

LOOP = {
    "name": "fmi3_loop",
    "record": ["plant.h", "plant.alpha", "plant.beta", "plant.u", "plant.f_b", "ctrl.u"],
    "master": {"stop": 1.0, "step": 1e-3},
    "parameters": {"V": "0.98 V_F", "zeta_beta": 0.02},
    "fmu": {
        "plant": {"fmu": "WingFlap", "parameters": {"alpha_0": 0.01}},
        "ctrl": {"fmu": "VelocityFeedback", "parameters": {"g_h": 10.0, "g_alpha": 8.0}},
        "load": {"fmu": "Disturbance", "parameters": {"kind": 1, "P_m": 50.0, "t_p": 0.2, "r": 1.5}},
    },
    "connection": [
        {"from": "plant.h_dot", "to": "ctrl.h_dot"},
        {"from": "plant.alpha_dot", "to": "ctrl.alpha_dot"},
        {"from": "ctrl.u", "to": "plant.u"},
        {"from": "load.f_b", "to": "plant.f_b", "derivative": "load.f_b_dot"},
    ],
}


def _scenario(tmp_path, both, flavours: dict):
    """LOOP with the given flavour per instance, on a dist/ folder of both builds."""
    import shutil

    dist = tmp_path / "dist"
    if not dist.exists():
        (dist / "fmi3").mkdir(parents=True)
        for m in ("WingFlap", "VelocityFeedback", "Disturbance"):
            f2, f3 = both(m)
            shutil.copy2(f2, dist / f"{m}.fmu")
            shutil.copy2(f3, dist / "fmi3" / f"{m}.fmu")
    d = {**LOOP, "fmu": {k: {**v, "flavour": flavours.get(k, "native")} for k, v in LOOP["fmu"].items()}}
    return S.from_dict(d, dist=dist)


def test_master_runs_fmi3_fmus_and_equals_fmi2(both, tmp_path):
    """The closed loop plant + velocity feedback + blast load (with its
    derivative: der(f_b) on an FMI 3.0 plant) with the plant and the controller
    as FMI 3.0 FMUs, all three, or mixed, equals the all-FMI 2.0 run bit for bit,
    in the compiled loop (FMI 3.0 through the trampolines) and in the Python
    loop (wiring: one model code, the loops make the same calls)."""
    ref = master.run(_scenario(tmp_path, both, {}), plot=False)
    assert np.all(np.isfinite(ref.data)) and np.max(np.abs(ref.data[:, 1])) > 1e-3  # alpha moves
    for fl in (
        {"plant": "fmi3", "ctrl": "fmi3"},
        {"plant": "fmi3", "ctrl": "fmi3", "load": "fmi3"},
        {"ctrl": "fmi3"},
        {"load": "fmi3"},
    ):
        sc = _scenario(tmp_path, both, fl)
        assert {k: i.model.fmi_version for k, i in sc.fmus.items()} == {k: "3.0" if k in fl else "2.0" for k in sc.fmus}
        for loop in ("native", "python"):
            res = master.run(sc, plot=False, loop=loop)
            assert res.metrics["loop"] == loop and res.names == ref.names
            assert np.array_equal(res.data, ref.data), (fl, loop, float(np.max(np.abs(res.data - ref.data))))


@pytest.mark.parametrize("loop", ["native", "python"])
def test_master_names_the_fmi3_call_that_failed(both, tmp_path, loop):
    """An FMU error names the FMI 3.0 call and quotes the FMU's message: a refused
    parameter at initialisation; an output that overflows during the loop (the
    compiled loop's trampolines pass the fmi3Status on)."""
    d = {
        **LOOP,
        "parameters": {"V": 100.0},  # absolute: V_F of a refused plant is not computed
        "fmu": {**LOOP["fmu"], "plant": {"fmu": "WingFlap", "flavour": "fmi3", "parameters": {"I_alpha": -1.0}}},
    }
    _scenario(tmp_path, both, {})  # the dist/ folder
    with pytest.raises(master.RunError) as e:
        master.run(S.from_dict(d, dist=tmp_path / "dist"), plot=False, loop=loop)
    assert "plant: fmi3ExitInitializationMode returned Error" in str(e.value)
    assert "parameter I_alpha = -1.0 must be > 0" in str(e.value)
    d = {
        **LOOP,
        "fmu": {
            **LOOP["fmu"],
            "ctrl": {"fmu": "VelocityFeedback", "flavour": "fmi3", "parameters": {"g_h": 1e308, "g_alpha": 1e308}},
        },
    }
    with pytest.raises(master.RunError) as e:
        master.run(S.from_dict(d, dist=tmp_path / "dist"), plot=False, loop=loop)
    assert "ctrl: fmi3GetFloat64 returned Error at t = " in str(e.value)
    assert "fmi3GetFloat64: u = -inf is not finite" in str(e.value) or "fmi3GetFloat64: u = inf is not finite" in str(
        e.value
    )


# ----------------------------------------------------------- bad values


class _Raw3:
    """An FMI 3.0 instance through fmpy's raw entry points, its log as (status, message)."""

    def __init__(self, path, me: bool = False):
        from fmpy import extract, read_model_description
        from fmpy.fmi3 import FMU3Model, FMU3Slave

        md = read_model_description(str(path))
        self.md = md
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        cls = FMU3Model if me else FMU3Slave
        self.fmu = cls(
            guid=md.guid,
            unzipDirectory=extract(str(path)),
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName="raw3",
        )
        self.log = []
        self.fmu.instantiate(logMessage=lambda env, status, cat, msg: self.log.append((status, msg.decode())))
        self.f = self.fmu._functions
        self.c = self.fmu.component

    def set(self, name, value):
        from fmpy.fmi3 import fmi3Float64, fmi3ValueReference

        return self.f["fmi3SetFloat64"](self.c, (fmi3ValueReference * 1)(self.vr[name]), 1, (fmi3Float64 * 1)(value), 1)

    def close(self):
        self.f["fmi3FreeInstance"](self.c)
        self.fmu.freeLibrary()


@pytest.mark.parametrize("me", [False, True], ids=["cs", "me"])
def test_bad_parameter_is_fmi3_error_with_a_logged_message(both, me):
    """A refused parameter: fmi3ExitInitializationMode returns fmi3Error and logs
    the FMI 2.0 glue's message (the shared checks); a non-finite value is refused
    by the setter; an illegal call sequence is an error too, logged."""
    _, f3 = both("WingFlap")
    r = _Raw3(f3, me=me)
    try:
        assert r.set("b", -1.0) == 0
        assert r.f["fmi3EnterInitializationMode"](r.c, False, 0.0, 0.0, False, 0.0) == 0
        assert r.f["fmi3ExitInitializationMode"](r.c) == 3
        assert (3, "fmi3ExitInitializationMode: parameter b = -1.0 must be > 0") in r.log
        assert r.f["fmi3Reset"](r.c) == 0
        assert r.set("V", float("nan")) == 3
        assert r.log[-1] == (3, "fmi3SetFloat64: parameter V = nan is not finite")
        assert r.f["fmi3Reset"](r.c) == 0
        assert r.set("time", 1.0) == 3 and "independent variable" in r.log[-1][1]
        assert r.f["fmi3Reset"](r.c) == 0
        assert r.f["fmi3ExitInitializationMode"](r.c) == 3
        assert r.log[-1] == (3, "fmi3ExitInitializationMode: illegal call in state Instantiated")
    finally:
        r.close()


def test_tunable_parameter_refused_in_step_mode_keeps_nothing(both):
    """A tunable value the design refuses (V < 0) in Step Mode: fmi3Error, logged;
    fmi3GetFloat64 still reads the old V (nothing was committed)."""
    from fmpy.fmi3 import fmi3Float64, fmi3ValueReference

    _, f3 = both("WingFlap")
    r = _Raw3(f3)
    try:
        assert r.f["fmi3EnterInitializationMode"](r.c, False, 0.0, 0.0, False, 0.0) == 0
        assert r.f["fmi3ExitInitializationMode"](r.c) == 0
        assert r.set("V", -5.0) == 3
        assert r.log[-1] == (3, "fmi3SetFloat64: parameter V = -5.0 must be >= 0")
        v = (fmi3Float64 * 1)()
        assert r.f["fmi3GetFloat64"](r.c, (fmi3ValueReference * 1)(r.vr["V"]), 1, v, 1) == 0
        assert v[0] == decl.declaration("WingFlap").variable("V").start
    finally:
        r.close()


def test_fmu_state_round_trip_continues_bit_exactly(both):
    """fmi3GetFMUState / Serialize / Deserialize / SetFMUState: a run continued
    from the restored state repeats the original bit for bit."""
    from fmpy.fmi3 import fmi3Boolean, fmi3Float64, fmi3ValueReference

    _, f3 = both("WingFlap")
    r = _Raw3(f3)
    try:
        f, c = r.f, r.c
        out = [r.vr[n] for n in ("h", "alpha", "beta", "L")]
        vrs = (fmi3ValueReference * 4)(*out)
        flags = [fmi3Boolean() for _ in range(3)]
        last = fmi3Float64()

        def run(t0, n):
            ys = []
            for k in range(n):
                assert (
                    f["fmi3DoStep"](c, t0 + k * H, H, True, *[ctypes.byref(x) for x in flags], ctypes.byref(last)) == 0
                )
                y = (fmi3Float64 * 4)()
                assert f["fmi3GetFloat64"](c, vrs, 4, y, 4) == 0
                ys.append(list(y))
            return ys

        assert r.set("alpha_0", 0.03) == 0
        assert f["fmi3EnterInitializationMode"](c, False, 0.0, 0.0, False, 0.0) == 0
        assert f["fmi3ExitInitializationMode"](c) == 0
        assert r.set("u", 2.0) == 0 and r.set("der(u)", -1.0) == 0
        run(0.0, 50)
        state = r.fmu.getFMUState()
        blob = r.fmu.serializeFMUState(state)
        first = run(50 * H, 50)
        restored = r.fmu.deserializeFMUState(blob)
        r.fmu.setFMUState(restored)
        assert run(50 * H, 50) == first
        r.fmu.freeFMUState(state)
        r.fmu.freeFMUState(restored)
    finally:
        r.close()
