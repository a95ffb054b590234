"""Every native FMU in independent FMI hosts, with nothing set in the environment.

Per model (wingflap.fmus.native.available_models(), each built alone):

- it passes the FMU Compliance Checker (``fmuCheck -k cs``: exit 0, the -e
  log ends with "0 Error(s)"), fmusim, the FMI4j host, VDMCheck2, fmpy's
  validation, libcosimpy and the project's C host (wingflap/fmi/host/), each run
  with LD_PRELOAD, PYTHONPATH and PYTHONHOME removed from the environment;
- the hosts agree: one fixed run (N steps of H from t = 0, one parameter off
  its start value and every Real input held at a non-start constant, so
  that the outputs are not all zero) read from each host's output (fmuCheck
  and fmusim: their CSV; FMI4j: a row printer of our own on FMI4j,
  tests/harness/Fmi4jRows.java; libcosimpy: its last-value observer after
  each step; the C host: its rows) equals fmpy's run of the same FMU **bit
  for bit, on every row of every output** (``==``).  The same binary called
  with the same arguments must give the same numbers in any correct host, so
  this is a test of the hosts' calling sequences and of the FMU's
  independence from them (a wiring check of the FMU against itself, not of
  its physics).  Same arguments: the hosts do not all call doStep(k H, H).
  fmuCheck accumulates t += H and shortens its last step to end on the stop
  time; fmusim passes h = (k + 1) H - k H; libcosim counts integer
  nanoseconds, t_k = k 10^6 ns / 10^9, h = t_(k+1) - t_k.  Each is an ulp off
  at some k, and an FMU given another t or h computes with it (the plant
  re-discretises): up to 2.4e-15 of an output's peak against fmpy's k H,
  which is what "agree to 2e-15" was.  So fmpy's reference for each host
  makes that host's calls (``*_steps``), and fmuCheck's input file has a row
  at each of its communication points (its linear interpolation between two
  equal values is an ulp off between rows).
  fmuCheck's CSV prints %.16E (17 digits, exact); fmusim's %.16g (16 digits:
  the reference is compared as printed, ``printed_16g``).  fmuCheck cannot set
  parameters: its run holds the inputs (its -i file) with every parameter at
  its start, against fmpy's run of the same.  libcosimpy's observer has no
  row before the first step: its rows 1..N are compared.

fmuCheck, fmusim and FMI4j are those of ../shared/fmi-tools (README there);
the tests that need them skip where that folder is absent.  FMI4j runs twice
per model (the shared runner, and Fmi4jRows compiled against the jars it
fetched: a JVM start, ~3 s each; the first use fetches FMI4j with mvn).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from wingflap.check import checks as check
from wingflap.fmi import host
from wingflap.fmus import native as build_native

MODELS = build_native.available_models()
TOOLS = Path(__file__).resolve().parents[2] / "shared" / "fmi-tools"  # the checkout's independent tools
FMI4J = TOOLS / "fmi4j" / "run"
needs_tools = pytest.mark.skipif(not TOOLS.is_dir(), reason=f"no {TOOLS} (the independent FMI hosts)")

H = 1e-3  # s, the communication step of the fixed run (every model's default step)
N = 50  # steps of the fixed run
STOP = N * H
RTOL = 0.0  # of an output's largest |value| over the run: bit for bit (the README's claim)
LIBCOSIM_NS = 1_000_000  # H in libcosim's integer nanoseconds
# FMI4j steps at t = (i + 1) h and refuses a step whose end passes the stop
# time n h by one ulp (it does for n = 10): the fixed run must not.
assert (N - 1) * H + H <= STOP
FMI4J_FIRST_USE_S = 900  # the first call fetches FMI4j with mvn


def built(native_fmu, model: str) -> Path:
    """The model's FMU, or a failed test carrying the compiler's message (a
    model another helper is still writing may not compile yet)."""
    try:
        return native_fmu(model)
    except build_native.BuildError as e:
        pytest.fail(f"{model} does not build:\n{e}", pytrace=False)


def tool(name: str) -> Path:
    try:
        return check.find_tool(name)
    except FileNotFoundError as e:
        pytest.skip(str(e))


# ------------------------------------------------------------ the fixed run


def run_values(md) -> tuple[dict, dict]:
    """(parameters, inputs) of the fixed run, {name: value} in SI.

    Real input i (0-based, declaration order) at start + 0.01 (i + 1)
    max(1, |start|): small (linear range), distinct per input (a swap shows).
    One parameter: the first Real one with a non-zero start that its check
    accepts at 1.1 times the start (custom checks are not predicted: skipped).
    """
    from wingflap import declarations as decl

    d = decl.declaration(md.modelName)
    inputs = {}
    for i, v in enumerate(w for w in d.by_causality("input") if w.type == "Real"):
        inputs[v.name] = v.start + 0.01 * (i + 1) * max(1.0, abs(v.start))
    params = {}
    for v in d.by_causality("parameter"):
        if v.type == "Real" and v.start and v.rule.rule != "custom" and v.rule.holds(1.1 * v.start):
            params[v.name] = 1.1 * v.start
            break
    return params, inputs


def real_outputs(md) -> list[str]:
    return [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]


def libcosim_time(k: int) -> float:
    """libcosim's k-th communication point (s): integer nanoseconds over 10^9, as
    its std::chrono conversion to double seconds computes it."""
    return (k * LIBCOSIM_NS) / 1e9


def libcosim_steps() -> list:
    """libcosim's (t, h) of each doStep: t_k = k 10^6 ns / 10^9 and h = t_(k+1) - t_k
    in doubles (an ulp off H at some k; found by matching its outputs bit for bit
    against the candidates, there being no call log)."""
    return [(libcosim_time(k), libcosim_time(k + 1) - libcosim_time(k)) for k in range(N)]


def fmucheck_steps() -> list:
    """fmuCheck's (t, h) of each doStep: it accumulates t += H and makes its last
    step end on the stop time, H - 3.5e-17 here (an ulp-level change of the
    plant's discretisation: 1.8e-15 of beta_dot's peak if not called the same)."""
    out, t = [], 0.0
    while t < STOP and len(out) < N:
        h = H if t + H <= STOP and len(out) < N - 1 else STOP - t
        out.append((t, h))
        t += h
    return out


def fmusim_steps() -> list:
    """fmusim's (t, h) of each doStep: t_k = k H, h = (k + 1) H - k H (an ulp off H
    at some k), read from its --log-fmi-calls log."""
    return [(k * H, (k + 1) * H - k * H) for k in range(N)]


def printed_16g(rows: np.ndarray) -> np.ndarray:
    """The values as a CSV written with %.16g reads them back (fmusim's CSV: 16
    significant digits, one fewer than a double needs)."""
    return np.vectorize(lambda x: float(f"{x:.16g}"))(rows)


def fmpy_run(fmu: Path, sets: dict, steps=None) -> tuple[list, np.ndarray]:
    """fmpy's FMU2Slave through the fixed run: (output names, rows [t, y...]),
    stepping doStep(k H, H), or doStep(t, h) for each (t, h) of steps (a host's
    own communication points and step sizes)."""
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave

    md = check.model_description(fmu)
    names = real_outputs(md)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipdir = extract(str(fmu))
    s = FMU2Slave(
        guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="reference"
    )
    outs = [vr[n] for n in names]
    try:
        s.instantiate()
        s.setupExperiment(startTime=0.0, stopTime=STOP)
        if sets:
            s.setReal([vr[k] for k in sets], [float(x) for x in sets.values()])
        s.enterInitializationMode()
        s.exitInitializationMode()
        rows = [[0.0, *s.getReal(outs)]]
        for k, (t, h) in enumerate(steps or [(k * H, H) for k in range(N)]):
            s.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            rows.append([(k + 1) * H, *s.getReal(outs)])
        s.terminate()
        s.freeInstance()
    finally:
        import shutil

        shutil.rmtree(unzipdir, ignore_errors=True)
    return names, np.array(rows)


def disagreement(names: list, ref: np.ndarray, got_names: list, got: np.ndarray, skip_first: bool = False) -> dict:
    """{output: max |got - ref| / max |ref|} over every row (with skip_first,
    ref's rows 1..N against got's N rows: a host with no row at t = 0); the
    scale is the output's largest |value| over the whole reference run.
    AssertionError when the rows or names do not match."""
    scale = np.max(np.abs(ref[:, 1:]), axis=0)
    if skip_first:
        ref = ref[1:]
    assert len(got) == len(ref), f"{len(got)} rows, fmpy has {len(ref)}"
    assert np.allclose(got[:, 0], ref[:, 0], rtol=0, atol=1e-9), "the rows are not at the same times"
    out = {}
    for j, name in enumerate(names):
        assert name in got_names, f"no column {name!r} (has {got_names})"
        k = got_names.index(name)
        diff = np.max(np.abs(got[:, k] - ref[:, j + 1]))
        out[name] = float(diff / scale[j]) if scale[j] > 0 else (0.0 if diff == 0 else math.inf)
    return out


def assert_agree(model: str, host_name: str, errors: dict) -> None:
    worst = max(errors, key=errors.get)
    print(f"AGREE {model} {host_name}: max {errors[worst]:.3g} ({worst})")  # shown with pytest -s
    assert errors[worst] <= RTOL, (
        f"{model} in {host_name}: output {worst} differs from fmpy's run by "
        f"{errors[worst]:.3g} of its largest |value|, on some row (all: {errors})"
    )


# ---------------------------------------------------------------- fixtures


@pytest.fixture(scope="module", params=MODELS)
def model(request) -> str:
    return request.param


@pytest.fixture(scope="module")
def fmu(native_fmu, model) -> Path:
    return built(native_fmu, model)


@pytest.fixture(scope="module")
def work(tmp_path_factory, model) -> Path:
    return tmp_path_factory.mktemp(f"hosts_{model}")


@pytest.fixture(scope="module")
def md(fmu):
    return check.model_description(fmu)


@pytest.fixture(scope="module")
def values(md) -> tuple[dict, dict]:
    return run_values(md)


@pytest.fixture(scope="module")
def reference(fmu, values) -> tuple[list, np.ndarray]:
    """fmpy's fixed run: the non-default parameter and the inputs."""
    params, inputs = values
    names, rows = fmpy_run(fmu, {**params, **inputs})
    assert np.any(rows[1:, 1:] != 0), "the fixed run is all zeros: it would test nothing"
    return names, rows


@pytest.fixture(scope="module")
def reference_inputs_only(fmu, values) -> tuple[list, np.ndarray]:
    """fmpy's fixed run with every parameter at its start, called as fmuCheck calls it."""
    return fmpy_run(fmu, values[1], steps=fmucheck_steps())


class Job:
    """A host started in the background (the JVMs: VDMCheck2, FMI4j, ~3-7 s
    of CPU each), so that it runs beside the other tests of its model."""

    def __init__(self, cmd: list, cwd: Path, env: dict | None = None):
        self.cmd = cmd
        self.proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.done = None

    def result(self, timeout: float) -> subprocess.CompletedProcess:
        if self.done is None:
            try:
                out, err = self.proc.communicate(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.stop()
                pytest.fail(f"{self.cmd[0]} did not finish in {timeout} s")
            self.done = subprocess.CompletedProcess(self.cmd, self.proc.returncode, out, err)
        return self.done

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate()


@pytest.fixture(scope="module")
def jvm(fmu, values, work):
    """{"vdmcheck": Job | FileNotFoundError, "fmi4j": Job | None}: started at
    the model's first test, collected by its last ones."""
    jobs = {}
    try:
        jobs["vdmcheck"] = Job(check.vdmcheck_command(fmu), work)
    except FileNotFoundError as e:
        jobs["vdmcheck"] = e
    jobs["fmi4j"] = None
    if FMI4J.is_file():
        params, inputs = values
        sets = [f"{k}={v!r}" for k, v in {**params, **inputs}.items()]
        jobs["fmi4j"] = Job([str(FMI4J), str(fmu), str(N), repr(H), *sets], work, check.portable_env())
    yield jobs
    for job in jobs.values():
        if isinstance(job, Job):
            job.stop()


@pytest.fixture(scope="module")
def fmi4j(jvm) -> subprocess.CompletedProcess:
    """FMI4j's fixed run of the model and its printout."""
    if jvm["fmi4j"] is None:
        pytest.skip(f"no {FMI4J}")
    return jvm["fmi4j"].result(FMI4J_FIRST_USE_S)


# ---------------------------------------------------------- each host passes


def test_fmpy_validate_passes(fmu, jvm):
    # first test of a model: jvm starts VDMCheck2 and FMI4j beside the others
    r = check.check_validate(fmu)
    assert r.status == "pass", r.detail


@needs_tools
def test_fmucheck_passes(fmu, work):
    """fmuCheck -k cs over the default experiment at the default step."""
    r = check.check_fmucheck(fmu, work, tool("fmucheck"))
    assert r.status == "pass", r.detail
    log = (work / f"{fmu.stem}.fmucheck.log").read_text()
    assert log.strip().splitlines()[-1].strip() == "0 Error(s)", log


@needs_tools
def test_fmusim_passes(fmu, work):
    r = check.check_fmusim(fmu, work, tool("fmusim"))
    assert r.status == "pass", r.detail


def test_libcosimpy_passes(fmu):
    r = check.check_cosim(fmu)
    assert r.status == "pass", f"{r.status}: {r.detail}"


def test_c_host_passes(fmu, work):
    """The C host's whole sequence (two lifecycles, FMU-state round trips,
    reset, two instances at once) over the default experiment."""
    r = check.check_host(fmu, work)
    assert r.status == "pass", f"{r.status}: {r.detail}"


# ------------------------------------------------------------ the hosts agree


@needs_tools
def test_fmucheck_agrees(fmu, work, md, values, reference_inputs_only):
    names, ref = reference_inputs_only
    inputs = values[1]
    csv_in = None
    if inputs:
        csv_in = work / "fmucheck_in.csv"
        cols = list(inputs)
        # a row at each of fmuCheck's own communication points, the same values: it interpolates
        # linearly between rows, which between two equal values is off by an ulp (measured: up to
        # 7e-16 of a peak with rows at 0 and STOP only), and exact on a row
        times = [t for t, _ in fmucheck_steps()] + [STOP]
        csv_in.write_text(
            ",".join(['"time"'] + [f'"{c}"' for c in cols])
            + "\n"
            + "\n".join(",".join([repr(t)] + [repr(inputs[c]) for c in cols]) for t in times)
            + "\n"
        )
    r = check.run_fmucheck(fmu, work, tool("fmucheck"), stop_time=STOP, step=H, input_csv=csv_in, every_step=True)
    ok, summary = check.fmucheck_verdict(r)
    assert ok, f"{summary}\n{r['log'][-2000:]}"
    got_names, got = check.read_tool_csv(r["csv"])
    assert_agree(md.modelName, "fmuCheck", disagreement(names, ref, got_names, got))


@needs_tools
def test_fmusim_agrees(fmu, work, md, values):
    """Against fmpy called as fmusim calls it, each value as fmusim's %.16g CSV prints it."""
    params, inputs = values
    names, ref = fmpy_run(fmu, {**params, **inputs}, steps=fmusim_steps())
    ref = np.column_stack([ref[:, 0], printed_16g(ref[:, 1:])])
    r = check.run_fmusim(fmu, work, tool("fmusim"), stop_time=STOP, step=H, start_values={**params, **inputs})
    ok, summary = check.fmusim_verdict(r)
    assert ok, summary
    got_names, got = check.read_tool_csv(r["csv"])
    assert_agree(md.modelName, "fmusim", disagreement(names, ref, got_names, got))


COSIM_RUN = r"""
import json, sys
from libcosimpy.CosimLogging import log_output_level, CosimLogLevel
log_output_level(CosimLogLevel.WARNING)
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimSlave import CosimLocalSlave
from libcosimpy.CosimObserver import CosimObserver
fmu, step, n, sets = sys.argv[1], float(sys.argv[2]), int(sys.argv[3]), json.loads(sys.argv[4])
ex = CosimExecution.from_step_size(step_size=int(round(step * 1e9)))
index = ex.add_local_slave(CosimLocalSlave(fmu_path=fmu, instance_name="agree"))
assert index >= 0, "libcosim could not load the FMU"
obs = CosimObserver.create_last_value()
ex.add_observer(obs)
vars = {v.name.decode() if isinstance(v.name, bytes) else v.name: v for v in ex.slave_variables(index)}
for name, value in sets.items():
    assert ex.real_initial_value(index, vars[name].reference, value), name
outputs = [name for name, v in vars.items() if v.causality == 2 and v.type == 0]  # output, Real
refs = [vars[o].reference for o in outputs]
rows = []
for _ in range(n):                      # one step at a time: the observer's values after each
    assert ex.step(1), "cosim_execution_step failed"
    rows.append([ex.status().current_time / 1e9, *obs.last_real_values(index, refs)])
print(json.dumps({"outputs": outputs, "rows": rows}))
"""


def test_libcosimpy_agrees(fmu, md, values):
    """Every step's outputs, against fmpy called at libcosim's time points (module docstring)."""
    params, inputs = values
    p = subprocess.run(
        [sys.executable, "-c", COSIM_RUN, str(fmu), repr(H), str(N), json.dumps({**params, **inputs})],
        capture_output=True,
        text=True,
        timeout=120,
        env=check.portable_env(),
    )
    assert p.returncode == 0, p.stderr[-3000:]
    doc = json.loads(p.stdout.strip().splitlines()[-1])
    got = np.array(doc["rows"])
    assert got.shape[0] == N and abs(got[-1, 0] - STOP) < 1e-9, got[:, 0]
    names, ref = fmpy_run(fmu, {**params, **inputs}, steps=libcosim_steps())
    assert_agree(md.modelName, "libcosimpy", disagreement(names, ref, ["time", *doc["outputs"]], got, skip_first=True))


def test_c_host_agrees(fmu, work, md, values, reference):
    params, inputs = values
    unpacked = host.unzip(fmu, work / "c_host_fmu")
    binary = check.build_host(work)  # compiled once per session
    spec = work / "agree.spec"
    spec.write_text(
        host.spec_text(
            unpacked, md, start=0.0, stop=STOP, step=H, sets={**params, **inputs}, state=False, wiggle=False, every=1
        )
    )
    r = host.run_spec(binary, spec, env=check.portable_env(), output_names=real_outputs(md))
    assert r.ok, r.stdout[-2000:] + r.stderr[-2000:]
    names, ref = reference
    got = r.rows[(0, 0, 0)]
    assert_agree(md.modelName, "the C host", disagreement(names, ref, ["time", *r.output_names], got))


# ----------------------------------------------- the JVM hosts (run meanwhile)


@needs_tools
def test_fmi4j_passes(fmi4j):
    last = fmi4j.stdout.strip().splitlines()[-1:] or [""]
    assert fmi4j.returncode == 0 and last[0].startswith("FMI4J OK"), (
        f"exit {fmi4j.returncode}\n{fmi4j.stdout[-2000:]}\n{fmi4j.stderr[-2000:]}"
    )
    assert f"FMI4J OK: {N} steps" in last[0]


def test_vdmcheck_passes(jvm):
    job = jvm["vdmcheck"]
    if isinstance(job, FileNotFoundError):
        pytest.fail(f"VDMCheck2 cannot run: {job}")
    p = job.result(check.TIMEOUT_S)
    r = check.vdmcheck_result(p.returncode, p.stdout + p.stderr)
    assert r.status == "pass", r.detail


@pytest.fixture(scope="session")
def fmi4j_rows_runner(tmp_path_factory) -> list:
    """The command prefix of tests/harness/Fmi4jRows.java, compiled against the FMI4j jars
    that ../shared/fmi-tools/fmi4j/run fetched (its cache; the fmi4j fixture ran it first)."""
    import os
    import shutil

    cache = Path(
        os.environ.get("FMI4J_CACHE")
        or Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "fmi4j-runner"
    )
    if not (cache / "lib").is_dir() or shutil.which("javac") is None:
        pytest.skip(f"no FMI4j jars in {cache / 'lib'} or no javac")
    out = tmp_path_factory.mktemp("fmi4j_rows")
    src = Path(__file__).parent / "harness" / "Fmi4jRows.java"
    p = subprocess.run(
        ["javac", "-cp", f"{cache / 'lib'}/*", "-d", str(out), str(src)], capture_output=True, text=True, timeout=300
    )
    assert p.returncode == 0, p.stderr[-3000:]
    return [
        "java",
        f"-Dlog4j.configuration=file:{FMI4J.parent / 'log4j.properties'}",
        "-cp",
        f"{out}:{cache / 'lib'}/*",
        "Fmi4jRows",
    ]


@needs_tools
def test_fmi4j_agrees(fmi4j, fmi4j_rows_runner, fmu, work, md, values, reference):
    """FMI4j's every row (Fmi4jRows.java prints each output at %.17g: exact) against fmpy's."""
    assert fmi4j.returncode == 0, fmi4j.stdout[-2000:]  # FMI4j is fetched and runs
    params, inputs = values
    sets = [f"{k}={v!r}" for k, v in {**params, **inputs}.items()]
    p = subprocess.run(
        [*fmi4j_rows_runner, str(fmu), str(N), repr(H), *sets],
        cwd=work,
        capture_output=True,
        text=True,
        timeout=300,
        env=check.portable_env(),
    )
    assert p.returncode == 0 and "FMI4J ROWS OK" in p.stdout, p.stdout[-2000:] + p.stderr[-2000:]
    lines = p.stdout.splitlines()
    got_names = ["time", *next(x for x in lines if x.startswith("names ")).split()[1:]]
    got = np.array([[float(v) for v in x.split()[1:]] for x in lines if x.startswith("row ")])
    names, ref = reference
    assert_agree(md.modelName, "FMI4j", disagreement(names, ref, got_names, got))
