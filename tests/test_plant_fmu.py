"""The C plant FMU against the numpy reference model and independent methods.

- every output (states, the paper's x[1..10], loads L, M, T) equals
  model.simulate to 1e-9 of the trajectory's max, for pulse, gust and control
  inputs at several speeds (below, near and above flutter) and random physical
  parameter sets set through the FMU's names in SI;
- the exact discretisation is independent of the communication step;
- it converges to a scipy solve_ivp solution of the continuous model with
  order ~2 under first-order hold (input derivatives) and ~1 under zero-order hold;
- the FMU validates, its C host run matches fmpy bit for bit, it rebuilds from
  its own sources (fmpy/CMake) with identical results; docs table is current.
"""

from __future__ import annotations

import ctypes
import math
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

from wingflap import declarations as decl
from wingflap.fmi import host as harness
from wingflap.fmus import native as build_native
from wingflap.physics import model

FT = decl.us_units()["ft"]
V_FLUTTER = 423.6 * FT  # bending-torsion flutter at Table 1 (physics notes)
OUTPUTS = decl.output_names()
INPUTS = decl.input_names()


# ------------------------------------------------------------------ driver


@pytest.fixture(scope="module")
def unzipped(plant_fmu, tmp_path_factory) -> Path:
    return harness.unzip(plant_fmu, tmp_path_factory.mktemp("wingflap_unzipped") / "fmu")


class Driver:
    """Steps the FMU through fmpy exactly as model.simulate documents."""

    def __init__(self, unzipdir: Path, name: str = "plant"):
        self.md = read_model_description(str(unzipdir))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=str(unzipdir),
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.out_vrs = [self.vr[n] for n in OUTPUTS]
        self.in_vrs = [self.vr[n] for n in INPUTS]

    def run(self, params: dict, dt, inputs, input_derivatives=None):
        """Outputs (N+1, ny) for inputs (N, 3) set before each step of size dt."""
        f = self.fmu
        w = np.atleast_2d(np.asarray(inputs, float))
        N = w.shape[0]
        steps = np.broadcast_to(np.asarray(dt, float), (N,))
        f.instantiate()
        try:
            for name, value in params.items():
                if self.types[name] == "Integer":
                    f.setInteger([self.vr[name]], [int(value)])
                else:
                    f.setReal([self.vr[name]], [float(value)])
            f.setupExperiment(startTime=0.0)
            f.enterInitializationMode()
            f.exitInitializationMode()
            Y = np.empty((N + 1, len(OUTPUTS)))
            t = 0.0
            for k in range(N):
                f.setReal(self.in_vrs, list(w[k]))
                if input_derivatives is not None:
                    f.setRealInputDerivatives(self.in_vrs, [1, 1, 1], list(input_derivatives[k]))
                if k == 0:
                    Y[0] = f.getReal(self.out_vrs)
                f.doStep(t, float(steps[k]))
                t += float(steps[k])
                Y[k + 1] = f.getReal(self.out_vrs)
            f.terminate()
        finally:
            self.free()
        return Y

    def free(self):
        # fmpy's freeInstance() also unloads the library; keep it loaded
        self.fmu.fmi2FreeInstance(self.fmu.component)


@pytest.fixture(scope="module")
def driver(unzipped):
    d = Driver(unzipped)
    yield d
    d.fmu.freeLibrary()


def rel_err(Y, Yref):
    """Per-output max error relative to the reference trajectory's max |value|."""
    scale = np.abs(Yref).max(axis=0)
    assert np.all(scale > 0), [OUTPUTS[i] for i in np.flatnonzero(scale == 0)]
    return np.abs(Y - Yref).max(axis=0) / scale


# ------------------------------------------------------------------ inputs

DT = 1e-3
N = 1500
TIME = np.arange(N) * DT


def blast(t, P_m=2000.0, t_p=0.02, r=1.0):
    """Pulse f(t) = P_m (1 - t/t_p) [H(t) - H(t - r t_p)] (N/m); r=1: explosive blast."""
    return np.where((t >= 0) & (t < r * t_p), P_m * (1 - t / t_p), 0.0)


def one_minus_cos(t, w0=1.0, T_g=0.1):
    """1-cos gust (m/s) over T_g seconds, and its time derivative."""
    inside = (t >= 0) & (t <= T_g)
    w = np.where(inside, 0.5 * w0 * (1 - np.cos(2 * np.pi * t / T_g)), 0.0)
    wd = np.where(inside, 0.5 * w0 * (2 * np.pi / T_g) * np.sin(2 * np.pi * t / T_g), 0.0)
    return w, wd


def inputs_for(kind: str):
    w = np.zeros((N, 3))
    if kind == "blast":
        w[:, 2] = blast(TIME)
    elif kind == "gust":
        w[:, 1] = one_minus_cos(TIME)[0]
    elif kind == "control":
        w[:, 0] = np.where(TIME < 0.3, 20.0 * np.sin(2 * np.pi * 15 * TIME), 0.0)
    return w


# ------------------------------------------------------- FMU == model.simulate


@pytest.mark.parametrize("kind", ["blast", "gust", "control"])
@pytest.mark.parametrize("V_ft_s", [150.0, 400.0, 423.6, 460.0])
def test_every_output_matches_model(driver, kind, V_ft_s):
    """Near and above flutter the error is relative to the growing trajectory's max."""
    V = V_ft_s * FT
    # a small initial pitch as well, so the free response is exercised too
    params = {"V": V, "alpha_0": 1e-3}
    w = inputs_for(kind)
    Y = driver.run(params, DT, w)
    _, _, Yref = model.simulate(model.state_space(params), DT, w)
    err = rel_err(Y, Yref)
    assert err.max() <= 1e-9, dict(zip(OUTPUTS, err))


def random_physical_parameters(rng) -> dict:
    """Table 1 with every value scaled by U(0.8, 1.2), damping, initial conditions,
    a random speed and load distribution; redrawn until model.check_parameters passes."""
    base = decl.default_parameters()
    while True:
        p = {}
        for name in ("b", "m", "S_alpha", "S_beta", "I_alpha", "I_beta", "K_h", "K_alpha", "K_beta", "rho"):
            p[name] = base[name] * rng.uniform(0.8, 1.2)
        p["x_EA"] = rng.uniform(-0.5, 0.0)
        p["c"] = rng.uniform(0.5, 1.0 - p["x_EA"] - 0.05)
        p["V"] = rng.uniform(100, 500) * FT
        for z in ("zeta_h", "zeta_alpha", "zeta_beta"):
            p[z] = rng.uniform(0, 0.03)
        p["f_b_distribution"] = int(rng.integers(0, 2))
        for ic, scale in (
            ("h_0", 0.01),
            ("alpha_0", 0.01),
            ("beta_0", 0.01),
            ("h_dot_0", 0.1),
            ("alpha_dot_0", 0.1),
            ("beta_dot_0", 0.1),
        ):
            p[ic] = rng.normal() * scale
        try:
            model.check_parameters(model.parameters(p))
            return p
        except model.ParameterError:
            continue


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_random_parameter_sets_match_model(driver, seed):
    rng = np.random.default_rng(seed)
    p = random_physical_parameters(rng)
    w = inputs_for("blast") + inputs_for("gust") + inputs_for("control")
    Y = driver.run(p, DT, w)
    _, _, Yref = model.simulate(model.state_space(p), DT, w)
    err = rel_err(Y, Yref)
    assert err.max() <= 1e-9, (p, dict(zip(OUTPUTS, err)))


def test_first_order_hold_and_variable_steps_match_model(driver):
    """FOH (input derivatives) with a step size that changes every step:
    cache hits and misses both agree with model.simulate."""
    rng = np.random.default_rng(7)
    n = 600
    steps = rng.choice([5e-4, 1e-3, 2e-3, 3e-3, 7e-4, 1.5e-3], size=n)  # more sizes than cache slots
    t = np.concatenate([[0.0], np.cumsum(steps)])[:-1]
    w = np.zeros((n, 3))
    wd = np.zeros((n, 3))
    w[:, 1], wd[:, 1] = one_minus_cos(t, T_g=0.2)
    w[:, 0], wd[:, 0] = 5 * np.sin(40 * t), 200 * np.cos(40 * t)
    w[:, 2], wd[:, 2] = blast(t), np.where(t < 0.02, -2000.0 / 0.02, 0.0)
    params = {"V": 410 * FT}
    Y = driver.run(params, steps, w, wd)
    _, _, Yref = model.simulate(model.state_space(params), steps, w, wd)
    err = rel_err(Y, Yref)
    assert err.max() <= 1e-9, dict(zip(OUTPUTS, err))


# ----------------------------------------------------------- step independence


def test_states_independent_of_communication_step(driver):
    """Inputs held over each 10 ms: 1 ms and 10 ms steps give the same states
    at the common times (exact discretisation, no integration error)."""
    rng = np.random.default_rng(11)
    n_coarse = 100
    held = rng.normal(size=(n_coarse, 3)) * [10.0, 0.5, 300.0]
    params = {"V": 400 * FT, "h_dot_0": 0.05}
    Yc = driver.run(params, 1e-2, held)
    Yf = driver.run(params, 1e-3, np.repeat(held, 10, axis=0))
    Yf = Yf[::10]
    err = rel_err(Yf, Yc)
    assert err.max() <= 1e-12, dict(zip(OUTPUTS, err))


# ------------------------------------------------------ convergence to solve_ivp

T_END = 0.3
T_GUST = 0.1
CONV_STEPS = (4e-3, 2e-3, 1e-3)


def reference_solution(plant, t_eval):
    """The continuous model under the 1-cos gust, solved by DOP853 (rtol 1e-12)
    in two pieces so the integrator never steps across the gust's end."""

    def rhs(t, x):
        return plant.A @ x + plant.B @ np.array([0.0, one_minus_cos(np.array(t), T_g=T_GUST)[0], 0.0])

    X = np.empty((len(t_eval), plant.A.shape[0]))
    x = plant.x0.copy()
    for lo, hi in ((0.0, T_GUST), (T_GUST, T_END)):
        sel = (t_eval >= lo) & (t_eval <= hi)
        sol = scipy.integrate.solve_ivp(
            rhs, (lo, hi), x, method="DOP853", rtol=1e-12, atol=1e-16, t_eval=t_eval[sel], dense_output=True
        )
        assert sol.success
        X[sel] = sol.y.T
        x = sol.sol(hi)
    return X


@pytest.fixture(scope="module")
def convergence(driver):
    params = {"V": 380 * FT}
    plant = model.state_space(params)
    state_rows = [OUTPUTS.index(n) for n in model.STATE_NAMES[:6]]
    errors = {"foh": [], "zoh": []}
    for h in CONV_STEPS:
        n = int(round(T_END / h))
        t = np.arange(n + 1) * h
        Xref = reference_solution(plant, t)[:, :6]
        w = np.zeros((n, 3))
        wd = np.zeros((n, 3))
        w[:, 1], wd[:, 1] = one_minus_cos(t[:-1], T_g=T_GUST)
        for mode, deriv in (("foh", wd), ("zoh", None)):
            Y = driver.run(params, h, w, deriv)[:, state_rows]
            errors[mode].append((np.abs(Y - Xref).max(axis=0) / np.abs(Xref).max(axis=0)).max())
    return errors


def observed_orders(errs):
    return [math.log(errs[i] / errs[i + 1]) / math.log(CONV_STEPS[i] / CONV_STEPS[i + 1]) for i in range(len(errs) - 1)]


def test_first_order_hold_converges_with_order_two(convergence):
    orders = observed_orders(convergence["foh"])
    assert all(1.8 <= q <= 2.2 for q in orders), (convergence["foh"], orders)


def test_zero_order_hold_converges_with_order_one(convergence):
    orders = observed_orders(convergence["zoh"])
    assert all(0.85 <= q <= 1.15 for q in orders), (convergence["zoh"], orders)
    # and the hold is the only error: FOH is far better at the same step
    assert convergence["foh"][-1] < 0.1 * convergence["zoh"][-1]


# --------------------------------------------------------------- the expm itself


@pytest.fixture(scope="module")
def linalg_lib(tmp_path_factory):
    """fmu_src/common/linalg.c (with the wf_math it calls) alone, as a shared library for
    ctypes (WF_EXPORT_INTERNALS: exported, as an FMU's binary does not)."""
    out = tmp_path_factory.mktemp("linalg") / "liblinalg.so"
    common = build_native.FMU_SRC / "common"
    subprocess.run(
        [
            "cc",
            "-std=c99",
            "-O2",
            "-fPIC",
            "-shared",
            "-DWF_EXPORT_INTERNALS",
            str(common / "linalg.c"),
            str(common / "wf_math.c"),
            "-o",
            str(out),
        ],
        check=True,
    )
    lib = ctypes.CDLL(str(out))
    lib.linalg_expm.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p]
    return lib


def c_expm(lib, a):
    a = np.ascontiguousarray(a, float)
    e = np.empty_like(a)
    assert lib.linalg_expm(a.shape[0], a.ctypes.data, e.ctypes.data) == 0
    return e


def test_expm_of_the_augmented_plant_matrix(linalg_lib):
    """Pade 13 with scaling and squaring against scipy (Al-Mohy & Higham 2009)
    and, independently, against the eigendecomposition."""
    plant = model.state_space(V=400 * FT)
    n, m = plant.B.shape
    for dt in (1e-4, 1e-3, 1e-2, 0.1):
        E = np.zeros((n + 2 * m, n + 2 * m))
        E[:n, :n], E[:n, n : n + m], E[n : n + m, n + m :] = plant.A, plant.B, np.eye(m)
        F = c_expm(linalg_lib, E * dt)
        Fs = scipy.linalg.expm(E * dt)
        assert np.abs(F - Fs).max() / np.abs(Fs).max() < 1e-13, dt
        lam, Vec = np.linalg.eig(plant.A * dt)
        Phi_eig = (Vec @ np.diag(np.exp(lam)) @ np.linalg.inv(Vec)).real
        assert np.abs(F[:n, :n] - Phi_eig).max() / np.abs(Phi_eig).max() < 1e-11, dt


def test_expm_pade_degrees_on_known_exponentials(linalg_lib):
    """Each Pade degree (3..13 chosen by the norm) on matrices with a closed-form
    exponential: a rotation generator and a nilpotent block."""
    for theta in (1e-3, 0.1, 0.5, 1.5, 4.0, 30.0, 500.0):
        R = np.array([[0.0, -theta], [theta, 0.0]])
        exact = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
        assert np.abs(c_expm(linalg_lib, R) - exact).max() < 1e-15 * max(1.0, theta) * 50, theta
    Nil = np.diag([2.0, 3.0, 5.0], k=1)  # exp = I + N + N^2/2 + N^3/6
    exact = np.eye(4) + Nil + Nil @ Nil / 2 + Nil @ Nil @ Nil / 6
    assert np.abs(c_expm(linalg_lib, Nil) - exact).max() <= 1e-15 * np.abs(exact).max() * 4


# -------------------------------------------------------------------- the FMU


def test_fmpy_validate_reports_no_problems(plant_fmu):
    assert validate_fmu(str(plant_fmu)) == []


def test_model_description_declares_interface(plant_fmu):
    md = read_model_description(str(plant_fmu))
    cs = md.coSimulation
    assert md.fmiVersion == "2.0" and cs.modelIdentifier == "WingFlap"
    assert cs.canHandleVariableCommunicationStepSize and cs.canInterpolateInputs
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate and not cs.needsExecutionTool
    assert cs.maxOutputDerivativeOrder == 0
    assert md.variableNamingConvention == "structured"
    assert [v.name for v in md.modelVariables] == [v.name for v in decl.variables()]
    for v, d in zip(md.modelVariables, decl.variables()):
        assert (v.valueReference, v.causality, v.variability, v.type) == (
            d.value_reference,
            d.causality,
            d.variability,
            d.type,
        )
        if d.start is not None:
            assert float(v.start) == d.start  # exact round trip of the SI start
        if d.unit:
            assert v.unit == d.unit
    units = {u.name: u for u in md.unitDefinitions}
    ft = units["m"].displayUnits[0]
    assert ft.name == "ft" and abs(ft.factor * FT - 1) < 1e-15  # display = factor * SI
    deps = {u.variable.name: u.dependencies for u in md.outputs}
    assert set(deps) == set(OUTPUTS)
    states = {v.name for v in decl.declaration().states}
    derivatives = {v.name for v in decl.declaration().derivatives}
    for name, dep in deps.items():
        expected = set(INPUTS) if name in ("L", "M", "T") else set()
        assert {d.name for d in dep if d.causality == "input"} == expected, name
        # the other knowns: the continuous states (declared for Model Exchange)
        assert {d.name for d in dep if d.causality != "input"} <= states, name
    assert {u.variable.name for u in md.initialUnknowns} == set(OUTPUTS) | states | derivatives
    de = md.defaultExperiment
    model_decl = decl.declaration().model
    assert tuple(float(x) for x in (de.startTime, de.stopTime, de.stepSize)) == (
        model_decl["default_start"],
        model_decl["default_stop"],
        model_decl["default_step"],
    )


def test_fmu_archive_carries_sources_and_binaries(plant_fmu):
    """Sources, the generated files and one binary per FMI 2.0 platform whose
    compiler is here (linux64 always; win64 with mingw: wingflap.fmi.platforms)."""
    from wingflap.fmi import platforms as plat

    names = set(zipfile.ZipFile(plant_fmu).namelist())
    binaries = {
        f"binaries/{p.fmi2}/WingFlap{p.suffix}"
        for p in plat.for_fmi("2.0")
        if p is plat.NATIVE or not p.compiler_missing()
    }
    expected = (
        {"modelDescription.xml", "sources/buildDescription.xml", "sources/variables.h"}
        | binaries
        | {f"sources/{p.name}" for p in build_native.source_files("WingFlap")}
    )
    assert expected <= names
    assert {n for n in names if n.startswith("binaries/") and not n.endswith("/")} == binaries
    assert not any("\\" in n for n in names)


def test_loads_feed_through_from_inputs_only(driver):
    """The declaration says only L, M, T depend on the inputs: an input change
    without a step moves exactly those outputs."""
    f = driver.fmu
    f.instantiate()
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.exitInitializationMode()
    y0 = np.array(f.getReal(driver.out_vrs))
    for vr in driver.in_vrs:
        f.setReal([vr], [1.0])
    y1 = np.array(f.getReal(driver.out_vrs))
    driver.free()
    moved = {OUTPUTS[i] for i in np.flatnonzero(y1 != y0)}
    assert moved == {v.name for v in decl.by_causality("output") if v.depends_on_inputs}


# -------------------------------------------------------------- the C host


@pytest.fixture(scope="module")
def host_exe(tmp_path_factory):
    return harness.compile_host(tmp_path_factory.mktemp("host"))


HOST_SETS = {"alpha_0": 0.01, "h_dot_0": 0.1, "V": 410 * FT, "f_b": 50.0, "u": 0.5}


def test_c_host_full_sequence_matches_fmpy(host_exe, unzipped, driver):
    """Instantiate, set every parameter, run to the default stop time, FMU state
    and serialization round trips, reset and re-run, twice in one process with
    two instances at once: all checks pass and the outputs equal fmpy's bit for bit."""
    de = decl.declaration().model
    stop, step = de["default_stop"], de["default_step"]
    res = harness.run_host(
        host_exe, unzipped, stop=stop, step=step, every=250, sets=HOST_SETS, state=True, instances=2, repeat=2
    )
    assert res.ok, res.stdout[-2000:] + res.stderr[-2000:]
    assert len(res.checks) == 2 * (1 + 2 * 2 + 2) and all(res.checks.values()), res.checks
    assert res.output_names == OUTPUTS
    n = int(round(stop / step))
    w = np.tile([HOST_SETS["u"], 0.0, HOST_SETS["f_b"]], (n, 1))
    params = {k: v for k, v in HOST_SETS.items() if k not in INPUTS}
    Y = driver.run(params, step, w)
    for key in ((0, 0, 0), (0, 1, 0), (1, 0, 0), (1, 1, 0)):
        rows = res.rows[key]
        k = np.round(rows[:, 0] / step).astype(int)
        assert k[-1] == n and len(k) == n // 250 + 1
        np.testing.assert_array_equal(rows[:, 1:], Y[k])


def test_c_host_under_valgrind_is_clean(host_exe, unzipped):
    valgrind = shutil.which("valgrind")
    if not valgrind:
        pytest.skip("valgrind not installed")
    res = harness.run_host(
        host_exe,
        unzipped,
        stop=0.05,
        step=1e-3,
        every=10,
        sets=HOST_SETS,
        state=True,
        instances=2,
        repeat=2,
        wrapper=[valgrind, "--quiet", "--error-exitcode=99", "--leak-check=full", "--errors-for-leak-kinds=definite"],
    )
    assert res.ok, res.stderr[-3000:]


# ------------------------------------------------------- rebuild from sources


def test_fmpy_compile_from_the_fmus_sources_gives_identical_results(plant_fmu, tmp_path, driver):
    """Remove the binary, rebuild it the way `fmpy compile` does (CMake, from
    sources/ and the SourceFiles list), run both: identical outputs."""
    if not shutil.which("cmake"):
        pytest.skip("cmake not installed")
    from fmpy.build import build_platform_binary

    rebuilt = harness.unzip(plant_fmu, tmp_path / "rebuilt")
    (rebuilt / "binaries" / "linux64" / "WingFlap.so").unlink()
    build_platform_binary(rebuilt, build_dir=_mkdir(tmp_path / "cmake"))
    assert (rebuilt / "binaries" / "linux64" / "WingFlap.so").is_file()
    other = Driver(rebuilt, name="rebuilt")
    w = inputs_for("blast") + inputs_for("gust")
    params = {"V": 423.6 * FT, "beta_0": 0.01}
    try:
        np.testing.assert_array_equal(other.run(params, DT, w), driver.run(params, DT, w))
    finally:
        other.fmu.freeLibrary()


def _mkdir(p: Path) -> Path:
    p.mkdir(parents=True, exist_ok=True)
    return p


# ----------------------------------------------------------------- docs


def test_docs_contain_the_generated_variables_table():
    text = build_native.docs_file("WingFlap").read_text()
    assert build_native.variables_markdown("WingFlap") in text, "docs/fmu.md is stale: run wingflap build --update-docs"


# ----------------------------------------------------------------- build


def test_ensure_built_rebuilds_only_when_stale(tmp_path):
    """Built once; not rebuilt while newer than its inputs; rebuilt when any
    input (here: made to look newer by ageing the FMU) is newer."""
    import os

    fmu = build_native.ensure_built(tmp_path, models=["WingFlap"])["WingFlap"]
    first = fmu.stat().st_mtime_ns
    assert not build_native.is_stale(fmu, "WingFlap")
    assert build_native.ensure_built(tmp_path, models=["WingFlap"])["WingFlap"].stat().st_mtime_ns == first
    newest = max(p.stat().st_mtime for p in build_native.generator_inputs("WingFlap"))
    os.utime(fmu, (newest - 10, newest - 10))
    assert build_native.is_stale(fmu, "WingFlap")
    build_native.ensure_built(tmp_path, models=["WingFlap"])
    assert not build_native.is_stale(fmu, "WingFlap")
    assert {decl.DECLARATION, decl.UNITS_FILE} <= set(build_native.generator_inputs("WingFlap"))


def test_generated_header_matches_declaration():
    h = build_native.variables_header("WingFlap")
    for v in decl.variables():
        assert f"#define VR_{build_native.c_identifier(v.name)} {v.value_reference}\n" in h
    assert f'#define WF_GUID "{decl.declaration().model["guid"]}"' in h
