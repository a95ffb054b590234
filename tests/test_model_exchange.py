"""FMI 2.0 Model Exchange of the native FMUs (docs/layer/model_exchange.md),
held against hosts and oracles that do not share the FMUs' code.

For every model whose declaration says ``model_exchange = true`` (each built
alone by the native_fmu fixture):

- the FMU Compliance Checker passes it as Model Exchange (``fmuCheck -k me``:
  exit 0, the log ends with "0 Error(s)"), the inputs driven by a -i file;
- fmusim (Reference-FMUs 0.0.39, CVODE 7.3.0 BDF: ``--solver cvode
  --tolerance 1e-12``, relative tolerance 1e-12, absolute 1e-12 x the nominal
  1) runs it as Model Exchange, and its outputs at every output point equal
  the co-simulation run's (exact there: matrix exponentials, closed forms):
  to RTOL_ME of each output's peak where there are continuous states (the
  plant, the actuator: CVODE's global error), to RTOL_FEED where there are
  none (the laws and the load source: the same functions of the same inputs
  and time, no integration; fmusim's interpolated inputs and output times may
  differ from ours by an ulp); fmpy's Model Exchange loop (its CVODE wrapper)
  likewise;
- the ME-CS difference of the plant falls with CVODE's tolerance (it is the
  integrator's error, not a model difference);
- the plant's derivatives equal A x + B w of wingflap.physics.model (numpy, an
  independent implementation of the state space) to 1e-12;
- events: the Disturbance's jumps are time events at exactly t_0 and
  t_0 + r t_p (t_0 + L_g / V), with the left limit before the event and the
  right limit after it (wingflap.physics.loads the oracle), and fmusim steps onto
  them; the MBB's dead zone, bang-bang sign and band kinks are located as
  state events (at every output point the ME output is exactly the law's);
  the Actuator's mode changes are those of wingflap/physics/actuator.py (the Python
  reference: scipy expm + brentq) in order and at the same times to
  EVENT_TOL_S;
- the Model Exchange state machine and FMU state: ME calls refused in a
  co-simulation instance and the other way round, calls in the wrong mode,
  vectors of the wrong length, non-finite states and times refused; a tunable
  parameter settable in Event Mode only (then redesigned); an FMU state
  taken in Continuous-Time Mode (the actuator rate-limited) restoring mode,
  time, states and inputs bit for bit, also serialised into another instance.

Inputs: fmusim's (and fmpy's) Model Exchange loops apply inputs at their
output points and root-function calls only, not in the right-hand side: a
time-varying input reaches the derivatives piecewise constant, and CVODE is
not restarted at its jumps.  So the runs with continuous states hold their
inputs constant (set off zero as start values); the memoryless laws get
time-varying inputs (rows every H: both sides evaluate the law at the same
input values at every output point).

Tolerances (measured on this machine, 2026-12-16): plant 2.8e-8 (fmusim) and
2.0e-8 (fmpy) of beta_dot's peak over 0.5 s near the flutter speed, the fast
flap mode (140 rad/s) setting the error; actuator 5.0e-11 (both);
laws and loads <= 1.4e-15; derivatives 3.9e-16; mode-change times
<= 3.3e-13 s.  RTOL_ME = 1e-6 is 35x the worst measured, EVENT_TOL_S 300x
(an event time's error is the state error over the crossing rate: ~1e-9
N.m/m over >= 1000 N.m/m/s).
"""

from __future__ import annotations

import ctypes
import math
import subprocess
from ctypes import byref, c_double, c_int, c_size_t, c_void_p
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Model, FMU2Slave, fmi2EventInfo

from wingflap import declarations as decl
from wingflap.check import checks as check
from wingflap.fmus import native as build_native
from wingflap.physics import actuator, model

ME_MODELS = [m for m in build_native.available_models() if decl.declaration(m).model_exchange]
TOOLS = Path(__file__).resolve().parents[2] / "shared" / "fmi-tools"  # the checkout's independent tools
needs_tools = pytest.mark.skipif(not TOOLS.is_dir(), reason=f"no {TOOLS} (the independent FMI hosts)")

TOL_CVODE = 1e-12  # fmusim --tolerance and fmpy relative_tolerance (absolute: x nominal 1)
RTOL_ME = 1e-6  # ME vs CS with continuous states, of each output's peak (see the docstring)
RTOL_FEED = 1e-12  # ME vs CS without states: the same function of (nearly) the same inputs
EVENT_TOL_S = 1e-10  # actuator mode-change times, ME (CVODE roots) vs the Python reference (s)
H = 1e-3  # output interval (s)


def built(native_fmu, model: str) -> Path:
    try:
        return native_fmu(model)
    except build_native.BuildError as e:
        pytest.fail(f"{model} does not build:\n{e}", pytrace=False)


# ------------------------------------------------------------ the hosts


def write_input(path: Path, t, columns: dict) -> Path:
    """A CSV of inputs for fmuCheck -i and fmusim --input-file (quoted names)."""
    names = list(columns)
    with open(path, "w") as f:
        f.write(",".join(['"time"'] + [f'"{n}"' for n in names]) + "\n")
        for k, tk in enumerate(t):
            f.write(",".join([repr(float(tk))] + [repr(float(columns[n][k])) for n in names]) + "\n")
    return path


def fmusim_me(
    fmu: Path,
    work: Path,
    stop: float,
    start_values: dict | None = None,
    input_csv: Path | None = None,
    tol: float = TOL_CVODE,
) -> dict:
    """fmusim --interface-type me; {name: values at the output points}: the
    last row at each output time (after the event where one happened), and
    "rows": every row (events give two rows at their time)."""
    out = work / f"{fmu.stem}.me.csv"
    out.unlink(missing_ok=True)
    cmd = [
        str(TOOLS / "fmusim"),
        "--interface-type",
        "me",
        "--solver",
        "cvode",
        "--tolerance",
        repr(tol),
        "--stop-time",
        repr(stop),
        "--output-interval",
        repr(H),
        "--output-file",
        str(out),
    ]
    for name, value in (start_values or {}).items():
        cmd += ["--start-value", name, repr(value) if isinstance(value, float) else str(value)]
    if input_csv is not None:
        cmd += ["--input-file", str(input_csv)]
    p = subprocess.run([*cmd, str(fmu)], capture_output=True, text=True, timeout=120, env=check.portable_env())
    assert p.returncode == 0, f"fmusim failed ({p.returncode}): {p.stdout}{p.stderr}"
    names, table = check.read_tool_csv(out)
    k = np.round(table[:, 0] / H)
    on = np.abs(table[:, 0] - k * H) < 1e-12
    grid, kg = table[on], k[on]
    last = np.r_[kg[1:] != kg[:-1], True]
    res = {n: grid[last][:, i] for i, n in enumerate(names)}
    res["rows"] = {n: table[:, i] for i, n in enumerate(names)}
    assert len(res["time"]) == round(stop / H) + 1, "fmusim: not a row at every output point"
    return res


def fmucheck_me(fmu: Path, work: Path, stop: float, input_csv: Path | None = None) -> tuple[bool, str]:
    """fmuCheck -k me (its explicit Euler at step H); check.fmucheck_verdict's verdict."""
    log, out, tmp = work / f"{fmu.stem}.me.log", work / f"{fmu.stem}.me.fmucheck.csv", work / "fmucheck.tmp"
    tmp.mkdir(exist_ok=True)
    cmd = [
        str(TOOLS / "fmuCheck"),
        "-k",
        "me",
        "-l",
        "4",
        "-e",
        str(log),
        "-o",
        str(out),
        "-h",
        repr(H),
        "-s",
        repr(stop),
        "-t",
        str(tmp),
    ]
    if input_csv is not None:
        cmd += ["-i", str(input_csv)]
    p = subprocess.run([*cmd, str(fmu)], capture_output=True, text=True, timeout=120, env=check.portable_env())
    r = dict(
        returncode=p.returncode,
        log=log.read_text(errors="replace") if log.is_file() else "",
        csv=out,
        start=0.0,
        stop=stop,
        step=H,
    )
    return check.fmucheck_verdict(r)


class Slave:
    """Co-simulation through fmpy's FMU2Slave, inputs with first-order hold
    (the exact solution of a piecewise-linear input) where the model
    interpolates, else the values at each communication point."""

    def __init__(self, fmu: Path, work: Path, name: str = "cs"):
        self.md = read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.var = {v.name: v for v in self.md.modelVariables}
        self.fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=extract(str(fmu), str(work / name)),
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.fmu.instantiate()

    def set(self, values: dict):
        for n, x in values.items():
            if self.var[n].type == "Integer":
                self.fmu.setInteger([self.vr[n]], [int(x)])
            else:
                self.fmu.setReal([self.vr[n]], [float(x)])

    def run(self, params: dict, t, inputs: dict, outputs: list) -> dict:
        """Outputs at every t[k]: with the inputs at t[k] set first (outputs
        that feed through see them), then the step to t[k + 1]."""
        f = self.fmu
        f.setupExperiment(startTime=float(t[0]))
        self.set(params)
        f.enterInitializationMode()
        f.exitInitializationMode()
        foh = bool(self.md.coSimulation.canInterpolateInputs)
        out = {n: np.empty(len(t)) for n in outputs}
        for k, tk in enumerate(t):
            self.set({n: w[k] for n, w in inputs.items()})
            y = f.getReal([self.vr[n] for n in outputs])
            for n, yk in zip(outputs, y):
                out[n][k] = yk
            if k + 1 == len(t):
                break
            h = t[k + 1] - tk
            if foh and inputs:
                f.setRealInputDerivatives(
                    [self.vr[n] for n in inputs], [1] * len(inputs), [(w[k + 1] - w[k]) / h for w in inputs.values()]
                )
            f.doStep(currentCommunicationPoint=float(tk), communicationStepSize=float(h))
        f.terminate()
        f.freeInstance()
        return out


def assert_close(me: dict, cs: dict, names, rtol: float, what: str) -> dict:
    """max |ME - CS| / peak |CS| per output, asserted below rtol; returned."""
    worst = {}
    for n in names:
        peak = max(np.abs(cs[n]).max(), 1e-300)
        worst[n] = float(np.abs(np.asarray(me[n]) - cs[n]).max() / peak)
    bad = {n: e for n, e in worst.items() if not e <= rtol}
    assert not bad, f"{what}: ME differs from CS by more than {rtol} of the peak: {bad}"
    return worst


# --------------------------------------------------- the runs per model

T = np.round(np.arange(0, 0.5 + H / 2, H), 12)  # output points of the runs (s)
TS = T[:201]  # 0.2 s runs


def plant_case():
    """Near the flutter speed, from an initial plunge, pitch and flap rate,
    under a constant hinge moment, gust and pulse load (all three inputs off
    zero).  Constant: fmusim's Model Exchange applies inputs at its output
    points only (not in the right-hand side), so a time-varying input would be
    held piecewise constant there, and CVODE not restarted at the jumps."""
    params = {
        "V": 420 * decl.us_units()["ft"],
        "h_0": 0.01,
        "alpha_0": 0.01,
        "beta_dot_0": 0.5,
        "zeta_beta": 0.01,
        "f_b_distribution": 1,
        "u": 2.0,
        "w_G": 0.3,
        "f_b": 20.0,
    }
    return params, T, {}


def actuator_case():
    """The realistic servo (position and rate limits) with zeta = 0.3
    (overshoot) and a command step of 17 N.m/m held (constant, as for the
    plant): free -> rate limit -> free -> position limit, left at once (the
    command is inside), then free oscillation."""
    return dict(actuator.REALISTIC, zeta=0.3, u_c=17.0), TS, {}


def feedthrough_case(model: str, gains: dict | None = None):
    """A slow sine through the law's inputs, crossing its switches (MBB: the
    dead zone; LQR: the clip) several times; phase 0.3 so that no output
    point lies exactly on a switch."""
    t = TS
    ph = 2 * np.pi * 5.0 * t + 0.3
    if model in ("VelocityFeedback", "FLC"):
        return {}, t, {"h_dot": 3.0 * np.sin(ph), "alpha_dot": 4.0 * np.cos(1.3 * ph)}
    if model == "FuzzyPD":  # y over +-2/sc1: through the rule base's sets and its clip
        return {}, t, {"y": 0.02 * np.sin(ph), "y_dot": 0.3 * np.cos(1.3 * ph)}
    k5 = gains["K[5]"]
    x5 = 30.0 * np.sin(ph) / k5  # s = K x swings over +-30 N.m/m
    x2 = 0.1 * np.cos(1.7 * ph)
    params = {"u_max": 10.0} if model == "LQR" else {"mode": 1, "delta": 10.0, "u_max": 10.0}
    return params, t, {"x[5]": x5, "x[2]": x2}


def design_gains(fmu: Path, work: Path, params: dict) -> dict:
    s = Slave(fmu, work, "gains")
    s.fmu.setupExperiment(startTime=0.0)
    s.set(params)
    s.fmu.enterInitializationMode()
    s.fmu.exitInitializationMode()
    g = dict(zip([f"K[{i}]" for i in range(1, 11)], s.fmu.getReal([s.vr[f"K[{i}]"] for i in range(1, 11)])))
    s.fmu.freeInstance()
    return g


def case_of(model: str, fmu: Path, work: Path):
    if model == "WingFlap":
        return plant_case()
    if model == "Actuator":
        return actuator_case()
    if model == "Disturbance":
        return {"kind": 1, "P_m": 100.0, "t_p": 0.0617, "r": 1.5, "t_0": 0.0123}, TS, {}
    gains = design_gains(fmu, work, {"u_max": 10.0}) if model in ("LQR", "MBB") else None
    return feedthrough_case(model, gains)


# ---------------------------------------------------------------- tests


def test_every_native_model_provides_model_exchange():
    """The issue: ME for the plant and every native model where it makes sense:
    all of them (a CS-only model would say why in its docs)."""
    assert set(ME_MODELS) == set(build_native.available_models())
    assert {"WingFlap", "VelocityFeedback", "LQR", "MBB", "FLC", "FuzzyPD", "Disturbance", "Actuator"} <= set(ME_MODELS)


@pytest.mark.parametrize("model", ME_MODELS)
def test_model_description_declares_model_exchange(native_fmu, model):
    """One binary, both interfaces; states and derivatives as FMI 2.0 wants
    them (Derivatives in state order, each with its derivative attribute,
    listed in InitialUnknowns); numberOfEventIndicators = the declaration's;
    fmpy's validation finds nothing."""
    from fmpy.validation import validate_fmu

    fmu = built(native_fmu, model)
    md = read_model_description(str(fmu))
    d = decl.declaration(model)
    assert md.modelExchange.modelIdentifier == md.coSimulation.modelIdentifier == model
    assert md.numberOfEventIndicators == d.event_indicators
    assert [u.variable.derivative.name for u in md.derivatives] == [v.name for v in d.states]
    assert [u.variable.name for u in md.derivatives] == [v.name for v in d.derivatives]
    initial = {u.variable.name for u in md.initialUnknowns}
    assert {v.name for v in d.states} | {v.name for v in d.derivatives} <= initial
    assert validate_fmu(str(fmu)) == []


@needs_tools
@pytest.mark.parametrize("model", ME_MODELS)
def test_fmucheck_passes_model_exchange(native_fmu, model, tmp_path):
    fmu = built(native_fmu, model)
    _, t, inputs = case_of(model, fmu, tmp_path)
    csv_in = write_input(tmp_path / "in.csv", t, inputs) if inputs else None
    ok, summary = fmucheck_me(fmu, tmp_path, float(t[-1]), csv_in)
    assert ok, f"{model}: fmuCheck -k me: {summary}"


@needs_tools
@pytest.mark.parametrize("model", ME_MODELS)
def test_fmusim_model_exchange_equals_co_simulation(native_fmu, model, tmp_path):
    fmu = built(native_fmu, model)
    params, t, inputs = case_of(model, fmu, tmp_path)
    outputs = [v.name for v in decl.declaration(model).by_causality("output")]
    cs = Slave(fmu, tmp_path).run(params, t, inputs, outputs)
    csv_in = write_input(tmp_path / "in.csv", t, inputs) if inputs else None
    me = fmusim_me(fmu, tmp_path, float(t[-1]), params, csv_in)
    rtol = RTOL_ME if decl.declaration(model).states else RTOL_FEED
    worst = assert_close(me, cs, outputs, rtol, f"{model}: fmusim --interface-type me")
    print(model, "fmusim", max(worst.values()), max(worst, key=worst.get))


@pytest.mark.parametrize("model", ["WingFlap", "Actuator", "Disturbance"])
def test_fmpy_model_exchange_equals_co_simulation(native_fmu, model, tmp_path):
    """fmpy's own ME loop (CVODE through its ctypes wrapper).  It applies the
    inputs at its steps only, not in the right-hand side, so the inputs here
    are constant (their start values set off zero): the plant from an initial
    plunge and pitch under a constant gust and hinge moment, the actuator
    under a command step beyond its limits, the pulse."""
    fmu = built(native_fmu, model)
    params = {
        "WingFlap": {"V": 420 * decl.us_units()["ft"], "h_0": 0.01, "alpha_0": 0.01, "u": 2.0, "w_G": 0.3},
        "Actuator": dict(actuator.REALISTIC, zeta=0.3, u_c=17.0),
        "Disturbance": {"kind": 1, "P_m": 100.0, "t_p": 0.0617, "r": 1.5, "t_0": 0.0123},
    }[model]
    outputs = [v.name for v in decl.declaration(model).by_causality("output")]
    stop = 0.2
    cs = simulate_fmu(
        str(fmu), fmi_type="CoSimulation", stop_time=stop, output_interval=H, start_values=params, output=outputs
    )
    me = simulate_fmu(
        str(fmu),
        fmi_type="ModelExchange",
        stop_time=stop,
        output_interval=H,
        start_values=params,
        output=outputs,
        relative_tolerance=TOL_CVODE,
        record_events=False,
    )
    np.testing.assert_allclose(me["time"], cs["time"], rtol=0, atol=1e-12)
    rtol = RTOL_ME if decl.declaration(model).states else RTOL_FEED
    worst = assert_close({n: me[n] for n in outputs}, {n: cs[n] for n in outputs}, outputs, rtol, f"{model}: fmpy ME")
    print(model, "fmpy", max(worst.values()), max(worst, key=worst.get))


@needs_tools
def test_plant_model_exchange_converges_to_co_simulation(native_fmu, tmp_path):
    """The ME-CS difference is CVODE's error, not a model difference: it falls
    with the tolerance (measured 1e-8: 4e-5, 1e-10: 9e-7, 1e-12: 2.8e-8 of
    beta_dot's peak, about tol^0.85), towards the exact co-simulation."""
    fmu = built(native_fmu, "WingFlap")
    params, t, _ = plant_case()
    outputs = [v.name for v in decl.declaration("WingFlap").by_causality("output")]
    cs = Slave(fmu, tmp_path).run(params, t, {}, outputs)
    errs = []
    for tol in (1e-8, 1e-10, 1e-12):
        me = fmusim_me(fmu, tmp_path, float(t[-1]), params, tol=tol)
        errs.append(max(np.abs(me[n] - cs[n]).max() / np.abs(cs[n]).max() for n in outputs))
    assert errs[0] > 10 * errs[1] > 100 * errs[2], errs
    assert errs[2] < RTOL_ME


# ------------------------------------------------------- the derivatives


class MEInstance:
    """One Model Exchange instance through fmpy's FMU2Model, its log kept
    (status, message); calls raise fmpy's FMICallException on fmi2Error."""

    def __init__(self, fmu: Path, work: Path, name: str = "me", kind: str = "me"):
        from fmpy.fmi2 import (
            calloc,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
            free,
        )

        self.md = read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.var = {v.name: v for v in self.md.modelVariables}
        self.nx, self.nz = self.md.numberOfContinuousStates, self.md.numberOfEventIndicators
        cls = FMU2Model if kind == "me" else FMU2Slave
        self.fmu = cls(
            guid=self.md.guid,
            unzipDirectory=extract(str(fmu), str(work / name)),
            modelIdentifier=self.md.modelExchange.modelIdentifier,
            instanceName=name,
        )
        self.log = []

        def logger(env, inst, status, category, message):
            self.log.append((int(status), message.decode("utf-8", "replace")))

        self.cb = fmi2CallbackFunctions()
        self.cb.logger = fmi2CallbackLoggerTYPE(logger)
        self.cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.fmu.instantiate(callbacks=self.cb, loggingOn=True)

    def set(self, values: dict):
        for n, x in values.items():
            if self.var[n].type == "Integer":
                self.fmu.setInteger([self.vr[n]], [int(x)])
            else:
                self.fmu.setReal([self.vr[n]], [float(x)])

    def start(self, params: dict | None = None, t0: float = 0.0):
        """Set up, initialise, initial event iteration, Continuous-Time Mode."""
        f = self.fmu
        f.setupExperiment(startTime=t0)
        self.set(params or {})
        f.enterInitializationMode()
        f.exitInitializationMode()
        info = self.event_iteration()
        f.enterContinuousTimeMode()
        return info

    def event_iteration(self) -> tuple:
        while True:
            info = self.fmu.newDiscreteStates()
            if not info[0]:
                return info

    def vec(self, fn, n: int) -> np.ndarray:
        buf = (c_double * max(n, 1))()
        fn(buf, n)
        return np.array(buf[:n])

    def x(self):
        return self.vec(self.fmu.getContinuousStates, self.nx)

    def dx(self):
        return self.vec(self.fmu.getDerivatives, self.nx)

    def z(self):
        return self.vec(self.fmu.getEventIndicators, self.nz)

    def set_x(self, x):
        buf = (c_double * len(x))(*x)
        self.fmu.setContinuousStates(buf, len(x))

    def get(self, names) -> np.ndarray:
        return np.array(self.fmu.getReal([self.vr[n] for n in names]))

    def refused(self, thunk, *fragments) -> str:
        """thunk must fail with fmi2Error (fmpy raises; a raw ctypes call
        returns the status) and log a message with the fragments."""
        from fmpy.fmi1 import FMICallException

        del self.log[:]
        try:
            status = thunk()
        except FMICallException as e:
            status = e.status
        assert status == 3, f"status {status}, want fmi2Error"
        errors = [m for st, m in self.log if st >= 3]
        assert errors and all(f in errors[-1] for f in fragments), (fragments, self.log)
        return errors[-1]


def random_plant_parameters(rng) -> dict:
    """Parameters away from the defaults, as tests/test_plant_fmu.py draws them."""
    ft = decl.us_units()["ft"]
    return {
        "V": float(rng.uniform(100, 500)) * ft,
        "x_EA": float(rng.uniform(-0.5, 0.0)),
        "zeta_h": float(rng.uniform(0, 0.05)),
        "zeta_alpha": float(rng.uniform(0, 0.05)),
        "zeta_beta": float(rng.uniform(0, 0.05)),
        "f_b_distribution": int(rng.integers(0, 2)),
        "h_0": float(rng.normal(0, 0.01)),
        "alpha_0": float(rng.normal(0, 0.01)),
    }


def test_plant_derivatives_are_A_x_plus_B_w(native_fmu, tmp_path):
    """fmi2GetDerivatives at random states and inputs against wingflap.physics.model's
    A x + B w (numpy; section.c and model.py build A, B independently), to
    1e-12 of |A| |x| + |B| |w| per row; der(state.*) read with fmi2GetReal are
    the same numbers, state.* the states (wiring checks); the initial states
    are model.initial_state."""
    fmu = built(native_fmu, "WingFlap")
    rng = np.random.default_rng(20261216)
    inputs = decl.input_names()
    ders = [v.name for v in decl.declaration().derivatives]
    states = [v.name for v in decl.declaration().states]
    worst = 0.0
    for k in range(6):
        params = random_plant_parameters(rng)
        plant = model.state_space(params)
        m = MEInstance(fmu, tmp_path, f"d{k}")
        m.start(params)
        np.testing.assert_allclose(m.x(), plant.x0, rtol=1e-12, atol=1e-15)
        for _ in range(5):
            x = rng.normal(0, 1, 10) * np.array([0.01, 0.01, 0.01, 0.3, 0.3, 0.3, 0.01, 0.01, 0.01, 0.01])
            w = rng.normal(0, 1, 3) * np.array([10.0, 1.0, 100.0])
            m.set(dict(zip(inputs, w)))
            m.fmu.setTime(float(rng.uniform(0, 1)))
            m.set_x(x)
            dx = m.dx()
            ref = plant.A @ x + plant.B @ w
            scale = np.abs(plant.A) @ np.abs(x) + np.abs(plant.B) @ np.abs(w)
            err = np.abs(dx - ref) / scale
            worst = max(worst, float(err.max()))
            assert np.all(err <= 1e-12), (params, err)
            assert np.array_equal(m.get(ders), dx)
            assert np.array_equal(m.get(states), x)
        m.fmu.terminate()
        m.fmu.freeInstance()
    print(f"derivatives vs numpy: {worst:.2e}")


# ------------------------------------------------------------------ events


def disturbance_cases():
    return [  # (params, jump times, left and right f_b or w_G at the end)
        ({"kind": 1, "P_m": 100.0, "t_p": 0.0617, "r": 1.5, "t_0": 0.0123}, "f_b"),
        ({"kind": 2, "P_m": -40.0, "t_0": 0.0371}, "f_b"),
        ({"kind": 3, "w_0": 2.0, "t_0": 0.0371}, "w_G"),
        ({"kind": 4, "w_0": 2.0, "L_g": 10.0, "V": 121.92, "t_0": 0.0371}, "w_G"),
    ]


def jumps(p: dict) -> list:
    """The load's jump times: t_0, and its end (pulse t_0 + r t_p, graded gust t_0 + L_g / V)."""
    if p["kind"] == 1:
        return [p["t_0"], p["t_0"] + p["r"] * p["t_p"]]
    if p["kind"] == 4:
        return [p["t_0"], p["t_0"] + p["L_g"] / p["V"]]
    return [p["t_0"]]


@pytest.mark.parametrize("case", range(4))
def test_disturbance_jumps_are_time_events_at_the_exact_time(native_fmu, tmp_path, case):
    """fmi2NewDiscreteStates announces each jump as nextEventTime, exactly
    t_0 and t_0 + r t_p (t_0 + L_g/V) as Python computes them; at the event
    time the outputs before the event are the left limit (the phase held),
    after it the right limit, which is what co-simulation gives at that time
    (right-continuous); wingflap.physics.loads is the oracle for both limits."""
    from wingflap.physics import loads

    fmu = built(native_fmu, "Disturbance")
    p, _ = disturbance_cases()[case]
    outs = ["f_b", "f_b_dot", "w_G", "w_G_dot"]
    full = {"P_m": 0.0, "t_p": 1.0, "r": 1.0, "w_0": 0.0, "L_g": 1.0, "V": 1.0, **p}
    m = MEInstance(fmu, tmp_path)
    info = m.start(p)
    announced = []
    t = 0.0
    while info[4]:  # nextEventTimeDefined
        t = info[5]
        announced.append(t)
        m.fmu.setTime(t)
        before = m.get(outs)
        m.fmu.enterEventMode()
        info = m.event_iteration()
        after = m.get(outs)
        m.fmu.enterContinuousTimeMode()

        def at(tt):
            return np.array(
                [
                    float(np.asarray(y))
                    for y in loads.load(
                        full["kind"], tt, **{k: full[k] for k in ("P_m", "t_p", "r", "w_0", "L_g", "V", "t_0")}
                    )
                ]
            )

        eps = 2e-9 * max(1.0, t)  # beyond loads.TIME_TOL = 1 ns: before the jump
        right = at(t)
        left = 2 * at(t - eps) - at(t - 2 * eps)  # the left limit, extrapolated linearly
        np.testing.assert_array_equal(after, right)
        np.testing.assert_allclose(before, left, rtol=1e-9, atol=1e-9)
        if p["kind"] != 4:  # the 1-cos gust is smooth to first order at its ends (a kink of w_G_dot)
            assert not np.array_equal(before, after)
    assert announced == jumps(p)


@needs_tools
def test_disturbance_pulse_end_in_fmusim(native_fmu, tmp_path):
    """fmusim's ME run steps onto the end of the pulse exactly (a row at
    t_0 + r t_p, off the output grid, twice: before and after the event:
    P_m (1 - r), then 0) and onto the onset."""
    fmu = built(native_fmu, "Disturbance")
    p, _ = disturbance_cases()[0]
    me = fmusim_me(fmu, tmp_path, 0.2, p)
    rows = me["rows"]
    t_end = p["t_0"] + p["r"] * p["t_p"]
    at = np.where(rows["time"] == t_end)[0]
    assert len(at) == 2, rows["time"][np.abs(rows["time"] - t_end) < 1e-3]
    assert rows["f_b"][at[0]] == pytest.approx(p["P_m"] * (1 - p["r"]), rel=1e-12)
    assert rows["f_b"][at[1]] == 0.0 and rows["f_b_dot"][at[1]] == 0.0
    on = np.where(rows["time"] == p["t_0"])[0]
    assert len(on) == 2 and rows["f_b"][on[0]] == 0.0 and rows["f_b"][on[1]] == p["P_m"]


MODE = {
    "free": actuator.FREE,
    "rate limit +u_dot_max": actuator.RATE_UP,
    "rate limit -u_dot_max": actuator.RATE_DOWN,
    "position limit +u_max": actuator.POS_UP,
    "position limit -u_max": actuator.POS_DOWN,
}


@pytest.mark.parametrize("u_c", [17.0, 20.0, 50.0, -25.0])
def test_actuator_mode_changes_match_the_python_reference(native_fmu, tmp_path, u_c):
    """A command step held (free, rate limit, position limit; 17 N.m/m: the
    overshoot touches the position limit and leaves it at once; 20 N.m/m: on
    the limit, which it must not leave): the mode changes of fmpy's ME run
    (CVODE roots of the event indicators, the FMU's event log) are those of
    wingflap/physics/actuator.py, in order, at the same times to EVENT_TOL_S, and the
    states match it at every output point to RTOL_ME."""
    import re

    fmu = built(native_fmu, "Actuator")
    P = dict(actuator.REALISTIC, zeta=0.3)
    ref = actuator.Actuator(**P)
    u_ref = [0.0]
    for _ in TS[1:]:
        u_ref.append(ref.step(u_c, 0.0, H)[0])
    log = []
    me = simulate_fmu(
        str(fmu),
        fmi_type="ModelExchange",
        stop_time=float(TS[-1]),
        output_interval=H,
        start_values=dict(P, u_c=u_c),
        output=["u", "u_dot"],
        relative_tolerance=TOL_CVODE,
        record_events=False,
        debug_logging=True,
        logger=lambda *a: log.append(a[-1].decode()),
    )
    pat = re.compile(r"t = (\S+) s: (.+?) -> (.+?) \(u = ")
    events = [(float(g[0]), MODE[g[1]], MODE[g[2]]) for g in (pat.search(s).groups() for s in log if pat.search(s))]
    assert [(a, b) for _, a, b in events] == [(a, b) for _, a, b in ref.events], (events, ref.events)
    dt = [abs(e[0] - r[0]) for e, r in zip(events, ref.events)]
    assert max(dt, default=0.0) <= EVENT_TOL_S, dt
    assert np.abs(me["u"] - np.array(u_ref)).max() <= RTOL_ME * max(abs(u_c), P["u_max"])
    print(u_c, "event times", max(dt, default=0.0))


@needs_tools
@pytest.mark.parametrize("mode,delta", [(1, 10.0), (0, 0.0), (0, 10.0)])
def test_mbb_switches_in_model_exchange(native_fmu, tmp_path, mode, delta):
    """The MBB's dead zone (jumps at s = +-delta), bang-bang sign (delta = 0)
    and linear band (kinks): with the inputs swinging s over +-30 N.m/m,
    fmusim's and fmpy's ME runs give, at every output point, exactly the law
    co-simulation gives at the same inputs (the branch held between events is
    the one of the inputs: no crossing missed, none early).  fmpy's CS run
    records an output after the step that held its input, so its row k + 1 is
    the law at the inputs of row k."""
    fmu = built(native_fmu, "MBB")
    params = {"mode": mode, "delta": delta, "u_max": 10.0}
    gains = design_gains(fmu, tmp_path, params)
    _, t, inputs = feedthrough_case("MBB", gains)
    cs = Slave(fmu, tmp_path).run(params, t, inputs, ["u", "s"])
    me = fmusim_me(fmu, tmp_path, float(t[-1]), params, write_input(tmp_path / "in.csv", t, inputs))
    assert_close(me, cs, ["u", "s"], RTOL_FEED, "MBB: fmusim ME")
    if delta > 0:
        assert ((np.abs(cs["s"]) > delta) & (np.abs(cs["s"]) < 30)).any() and (np.abs(cs["s"]) < delta).any()
    sig = np.array(list(zip(t, *inputs.values())), dtype=[("time", float)] + [(n, float) for n in inputs])
    fme = simulate_fmu(
        str(fmu),
        fmi_type="ModelExchange",
        stop_time=float(t[-1]),
        output_interval=H,
        start_values=params,
        input=sig,
        output=["u", "s"],
        record_events=False,
    )
    fcs = simulate_fmu(
        str(fmu),
        fmi_type="CoSimulation",
        stop_time=float(t[-1]),
        output_interval=H,
        start_values=params,
        input=sig,
        output=["u", "s"],
    )
    assert np.array_equal(fme["u"][:-1], fcs["u"][1:]) and np.array_equal(fme["s"][:-1], fcs["s"][1:])


# ------------------------------------------------- state machine, FMU state


def test_interface_specific_calls_are_refused(native_fmu, tmp_path):
    """ME calls in a co-simulation instance, co-simulation calls in an ME
    instance, ME calls in the wrong mode, vectors of the wrong length,
    non-finite states and times: fmi2Error with a message naming the call;
    the instance recovers with fmi2Reset (and stays ME)."""
    fmu = built(native_fmu, "WingFlap")
    cs = MEInstance(fmu, tmp_path, "cs", kind="cs")
    cs.fmu.setupExperiment(startTime=0.0)
    cs.fmu.enterInitializationMode()
    buf = (c_double * 10)()
    lib, comp = cs.fmu.dll, cs.fmu.component  # FMU2Slave wraps no ME function: raw calls
    lib.fmi2SetTime.argtypes = [c_void_p, c_double]
    for fn in ("fmi2GetContinuousStates", "fmi2GetNominalsOfContinuousStates", "fmi2GetDerivatives"):
        getattr(lib, fn).argtypes = [c_void_p, c_void_p, c_size_t]
    cs.refused(
        lambda: lib.fmi2GetContinuousStates(comp, buf, 10),
        "fmi2GetContinuousStates",
        "not available in a co-simulation instance",
    )
    cs.fmu.reset()
    cs.fmu.setupExperiment(startTime=0.0)
    cs.fmu.enterInitializationMode()
    cs.refused(lambda: lib.fmi2GetNominalsOfContinuousStates(comp, buf, 10), "fmi2GetNominalsOfContinuousStates")
    cs.fmu.reset()
    cs.fmu.setupExperiment(startTime=0.0)
    cs.fmu.enterInitializationMode()
    cs.fmu.exitInitializationMode()
    cs.refused(lambda: lib.fmi2SetTime(comp, 0.1), "fmi2SetTime", "illegal call in state StepMode")
    cs.fmu.reset()
    cs.fmu.setupExperiment(startTime=0.0)
    cs.fmu.enterInitializationMode()
    cs.fmu.exitInitializationMode()
    cs.refused(lambda: lib.fmi2GetDerivatives(comp, buf, 10), "fmi2GetDerivatives", "co-simulation instance")
    cs.fmu.freeInstance()

    m = MEInstance(fmu, tmp_path)
    m.fmu.setupExperiment(startTime=0.0)
    m.fmu.enterInitializationMode()
    m.fmu.exitInitializationMode()  # Event Mode
    ml = m.fmu.dll  # FMU2Model wraps no CS function: raw calls
    ml.fmi2DoStep.argtypes = [c_void_p, c_double, c_double, c_int]
    ml.fmi2SetRealInputDerivatives.argtypes = [c_void_p, c_void_p, c_size_t, c_void_p, c_void_p]
    m.refused(lambda: ml.fmi2DoStep(m.fmu.component, 0.0, 1e-3, 1), "fmi2DoStep", "EventMode")
    m.fmu.reset()
    m.fmu.setupExperiment(startTime=0.0)
    m.fmu.enterInitializationMode()
    m.refused(
        lambda: ml.fmi2SetRealInputDerivatives(
            m.fmu.component, (ctypes.c_uint * 1)(m.vr["u"]), 1, (c_int * 1)(1), (c_double * 1)(1.0)
        ),
        "fmi2SetRealInputDerivatives",
        "not available in a Model Exchange instance",
    )
    m.fmu.reset()
    m.fmu.setupExperiment(startTime=0.0)
    m.fmu.enterInitializationMode()
    m.fmu.exitInitializationMode()
    m.refused(lambda: m.set_x(np.zeros(10)), "fmi2SetContinuousStates", "EventMode")
    m.fmu.reset()
    m.start()
    m.refused(lambda: m.set_x(np.zeros(9)), "fmi2SetContinuousStates", "9 entries", "10")
    m.fmu.reset()
    m.start()
    m.refused(lambda: m.set_x([0.0] * 4 + [math.nan] + [0.0] * 5), "fmi2SetContinuousStates", "x[4] = nan")
    m.fmu.reset()
    m.start()
    m.refused(lambda: m.fmu.setTime(math.inf), "fmi2SetTime", "not finite")
    m.fmu.reset()
    m.start()
    m.refused(
        lambda: m.fmu.fmi2NewDiscreteStates(m.fmu.component, byref(fmi2EventInfo())),
        "fmi2NewDiscreteStates",
        "ContinuousTimeMode",
    )
    m.fmu.reset()
    m.start()
    m.refused(lambda: m.set({"state.h": 1.0}), "fmi2SetReal", "state.h", "fmi2SetContinuousStates")
    m.fmu.reset()
    m.start()  # still Model Exchange after the resets
    assert len(m.dx()) == 10
    m.fmu.terminate()
    m.fmu.freeInstance()


def test_tunable_parameter_in_event_mode_only(native_fmu, tmp_path):
    """FMI 2.0 ME: a tunable parameter (the plant's V) can be set in Event
    Mode, where the design is redone (the derivatives are then those of
    model.state_space at the new V), not in Continuous-Time Mode."""
    fmu = built(native_fmu, "WingFlap")
    m = MEInstance(fmu, tmp_path)
    m.start({"alpha_0": 0.01})
    m.refused(lambda: m.set({"V": 100.0}), "fmi2SetReal", "tunable parameter V", "Event Mode only")
    m.fmu.reset()
    m.start({"alpha_0": 0.01})
    x = m.x()
    m.fmu.enterEventMode()
    m.set({"V": 100.0})
    m.event_iteration()
    m.fmu.enterContinuousTimeMode()
    plant = model.state_space({"alpha_0": 0.01, "V": 100.0})
    assert np.all(np.abs(m.dx() - plant.A @ x) <= 1e-12 * (np.abs(plant.A) @ np.abs(x)))
    assert not np.allclose(model.state_space({"alpha_0": 0.01}).A @ x, plant.A @ x)  # V matters
    m.fmu.freeInstance()


def test_fmu_state_in_continuous_time_mode_restores_mode_time_and_states(native_fmu, tmp_path):
    """The actuator rate-limited in Continuous-Time Mode: its FMU state (also
    serialised, into another instance) brings back the machine state, time,
    states and mode: the same derivatives, indicators and outputs bit for bit,
    and the same next mode change.  A co-simulation instance's state is
    refused by an ME instance."""
    fmu = built(native_fmu, "Actuator")
    P = dict(actuator.REALISTIC, zeta=0.3, u_c=50.0)
    a = MEInstance(fmu, tmp_path, "a")
    a.start(P)
    # into the rate limit: integrate by hand (explicit Euler, 1 us) to the event
    t, h = 0.0, 1e-6
    while a.z()[2] > 0:
        x = a.x() + h * a.dx()
        t += h
        a.fmu.setTime(t)
        a.set_x(x)
    a.fmu.enterEventMode()
    a.event_iteration()
    a.fmu.enterContinuousTimeMode()
    assert a.dx().tolist() == [P["u_dot_max"], 0.0]  # rate limited
    a.fmu.setTime(t + 1e-4)
    a.set_x(a.x() + 1e-4 * a.dx())
    snap = (a.x(), a.dx(), a.z(), a.get(["u", "u_dot"]))
    state = a.fmu.getFMUstate()
    blob = a.fmu.serializeFMUstate(state)
    a.fmu.setTime(t + 1e-2)
    a.set_x([1.0, P["u_dot_max"]])
    a.fmu.enterEventMode()
    a.set({"u_c": -50.0})
    a.event_iteration()  # the command reversed: free again
    assert a.dx()[1] < 0.0
    a.fmu.setFMUstate(state)
    for got, want in zip((a.x(), a.dx(), a.z(), a.get(["u", "u_dot"])), snap):
        assert np.array_equal(got, want)
    a.set_x(a.x())  # allowed: still in Continuous-Time Mode
    b = MEInstance(fmu, tmp_path, "b")
    b.fmu.setFMUstate(b.fmu.deSerializeFMUstate(blob))
    for got, want in zip((b.x(), b.dx(), b.z(), b.get(["u", "u_dot"])), snap):
        assert np.array_equal(got, want)
    c = MEInstance(fmu, tmp_path, "c", kind="cs")
    c.fmu.setupExperiment(startTime=0.0)
    c.fmu.enterInitializationMode()
    c.fmu.exitInitializationMode()
    cs_blob = c.fmu.serializeFMUstate(c.fmu.getFMUstate())
    b.refused(lambda: b.fmu.deSerializeFMUstate(cs_blob), "fmi2DeSerializeFMUstate", "co-simulation instance")
    for i in (a, b, c):
        i.fmu.freeInstance()
