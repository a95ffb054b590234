"""Robustness of the C plant (bad values) and of every native FMU (memory
checking, fuzzing).

- Bad values: every parameter at zero, negative, NaN, +-inf and huge; inputs
  NaN/+-inf; steps of zero or negative size, off the expected communication
  point, past the declared stop time, absurdly long.  The oracle for the
  parameters is the reference model's own check (wingflap.physics.model.
  check_parameters, the declaration's `check` rules): what it refuses the
  FMU must refuse with fmi2Error and a log message naming the parameter;
  what it accepts at a moderate value (e.g. K_h = 0) must simulate with
  finite outputs.  Everything runs in a subprocess with a timeout, so a
  crash or a hang fails the test.
- valgrind memcheck, per native model (wingflap.fmus.native.
  available_models(), each built alone): the plain C host (instantiate/free
  cycles, state get/set/serialise, reset, two instances) and the fuzz
  target's seed corpus (bad values, illegal call orders, corrupted
  serialized states) must show no invalid access and no leak.
- libFuzzer, per native model: a few seconds of coverage-guided fuzzing of
  the FMI entry points (programs of calls on the model's own parameters,
  inputs and outputs, from its modelDescription.xml) and of
  fmi2DeSerializeFMUstate with arbitrary bytes.  The generic bad-value
  cases of every model are in tests/test_native_robustness.py.
"""

from __future__ import annotations

import importlib.util
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from raw_fmi import RawSlave

from wingflap import declarations as decl
from wingflap.fmus import native as build_native
from wingflap.physics import model

HERE = Path(__file__).resolve().parent
_spec = importlib.util.spec_from_file_location("fuzzbuild", HERE / "fuzz" / "fuzzbuild.py")
fuzzbuild = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fuzzbuild)

fmi2OK, fmi2Warning, fmi2Discard, fmi2Error = range(4)
H = 1e-3
MODELS = build_native.available_models()
FUZZ_SECONDS = 3  # libFuzzer's -max_total_time per model
BAD_REALS = {"zero": 0.0, "negative": -1.0, "nan": math.nan, "+inf": math.inf, "-inf": -math.inf, "huge": 1e300}
PARAMETERS = [v for v in decl.by_causality("parameter")]
PARAM_CASES = [(v.name, label) for v in PARAMETERS if v.type == "Real" for label in BAD_REALS]
PARAM_CASES += [(v.name, label) for v in PARAMETERS if v.type == "Integer" for label in ("2", "-1", "1")]
INPUT_CASES = [(v.name, label) for v in decl.by_causality("input") for label in ("nan", "+inf", "-inf")]
STEP_CASES = ["zero", "negative", "ahead", "behind", "past_stop", "to_stop", "huge_no_stop"]


def bad_value(name: str, label: str):
    v = next(x for x in PARAMETERS if x.name == name)
    if v.type == "Integer":
        return int(label)
    if label == "negative":  # twice the default, sign flipped: never the default itself
        return -2 * abs(v.start) if v.start else -1.0
    return BAD_REALS[label]


# --------------------------------------------------------------- the child


def child(fmu_path: str) -> None:
    from fmpy.fmi1 import FMICallException

    rs = RawSlave(fmu_path, "bad", logger_proxy=True)
    md, slave, log, cb = rs.md, rs.fmu, rs.log, rs.cb
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    outputs = [v.valueReference for v in md.modelVariables if v.causality == "output"]

    def attempt(calls):
        """Run (label, thunk) pairs until one fails; what happened."""
        del log[:]
        for label, thunk in calls:
            try:
                thunk()
            except FMICallException as e:
                return dict(failed_at=label, status=int(e.status), messages=[m for s, m in log if s >= 2])
        y = slave.getReal(outputs)
        return dict(
            failed_at=None, status=0, finite=all(math.isfinite(x) for x in y), messages=[m for s, m in log if s >= 2]
        )

    def fresh(stop=None):
        slave.instantiate(callbacks=cb)
        return [
            ("setupExperiment", lambda: slave.setupExperiment(startTime=0.0, stopTime=stop)),
            ("enterInitializationMode", slave.enterInitializationMode),
            ("exitInitializationMode", slave.exitInitializationMode),
        ]

    def step(t, h):
        return ("doStep", lambda: slave.doStep(t, h))

    results = {"parameters": {}, "inputs": {}, "steps": {}}
    for name, label in PARAM_CASES:
        value = bad_value(name, label)
        is_int = isinstance(value, int)
        setter = (
            (lambda: slave.setInteger([vrs[name]], [value]))
            if is_int
            else (lambda: slave.setReal([vrs[name]], [value]))
        )
        init = fresh()
        results["parameters"][f"{name}={label}"] = attempt([("set", setter), *init, step(0.0, H), step(H, H)])
        slave.fmi2FreeInstance(slave.component)
    for name, label in INPUT_CASES:
        init = fresh()
        value = BAD_REALS[label]
        results["inputs"][f"{name}={label}"] = attempt(
            [*init, step(0.0, H), ("set", lambda: slave.setReal([vrs[name]], [value])), step(H, H)]
        )
        slave.fmi2FreeInstance(slave.component)
    step_calls = {
        "zero": [step(0.0, H), step(H, 0.0)],
        "negative": [step(0.0, H), step(H, -H)],
        "ahead": [step(0.0, H), step(2.5 * H, H)],
        "behind": [step(0.0, H), step(0.0, H)],
        "past_stop": [step(0.0, H), step(H, H), step(2 * H, 5 * H)],
        "to_stop": [step(0.0, H), step(H, H), step(2 * H, H)],
        "huge_no_stop": [step(0.0, 1e300)],
    }
    for label in STEP_CASES:
        init = fresh(stop=None if label == "huge_no_stop" else 3 * H)
        results["steps"][label] = attempt([*init, *step_calls[label]])
        slave.fmi2FreeInstance(slave.component)
    print(json.dumps(results))


@pytest.fixture(scope="module")
def bad(plant_fmu):
    p = subprocess.run([sys.executable, __file__, str(plant_fmu)], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, f"bad-value child died (exit {p.returncode}):\n{p.stderr[-3000:]}"
    return json.loads(p.stdout.strip().splitlines()[-1])


def reference_refuses(name, value) -> bool:
    p = model.default_parameters()
    p[name] = value
    try:
        model.check_parameters(p)
    except model.ParameterError:
        return True
    return False


@pytest.mark.parametrize("name,label", PARAM_CASES)
def test_bad_parameter(bad, name, label):
    r = bad["parameters"][f"{name}={label}"]
    value = bad_value(name, label)
    if reference_refuses(name, value):
        assert r["status"] == fmi2Error, f"{name}={value}: the reference model refuses it, the FMU gave {r}"
        assert any(name in m for m in r["messages"]), f"no error message names {name}: {r['messages']}"
    elif label == "huge":
        # allowed by the rules but overflows the physics: refusing with a
        # message is as good as simulating with finite outputs
        assert (r["status"] == fmi2OK and r["finite"]) or (r["status"] >= fmi2Error and r["messages"]), r
    else:
        assert r["status"] == fmi2OK, f"{name}={value} is physical (the reference accepts it); FMU: {r}"
        assert r["finite"], f"{name}={value}: outputs not finite"


@pytest.mark.parametrize("name,label", INPUT_CASES)
def test_bad_input(bad, name, label):
    r = bad["inputs"][f"{name}={label}"]
    assert r["status"] == fmi2Error, f"input {name}={label}: {r}"
    assert any(name in m for m in r["messages"]), f"no error message names {name}: {r['messages']}"


@pytest.mark.parametrize("label", STEP_CASES)
def test_bad_step(bad, label):
    r = bad["steps"][label]
    if label == "to_stop":
        assert r["status"] == fmi2OK and r["finite"], f"stepping exactly to the stop time must work: {r}"
        return
    if label == "huge_no_stop":
        assert (r["status"] == fmi2OK and r["finite"]) or (r["status"] >= fmi2Error and r["messages"]), r
        return
    assert r["status"] == fmi2Error and r["failed_at"] == "doStep", f"{label} step: {r}"
    assert r["messages"], f"{label} step refused without a log message"


# ----------------------------------------------------------------- valgrind

VALGRIND = [
    "valgrind",
    "--error-exitcode=99",
    "--leak-check=full",
    "--errors-for-leak-kinds=definite,indirect,possible",
    "--show-leak-kinds=definite,indirect,possible",
    "-q",
]
needs_valgrind = pytest.mark.skipif(not shutil.which("valgrind"), reason="valgrind not installed")


def built(native_fmu, name: str) -> Path:
    """The model's FMU, or a failed test carrying the compiler's message."""
    try:
        return native_fmu(name)
    except build_native.BuildError as e:
        pytest.fail(f"{name} does not build:\n{e}", pytrace=False)


@needs_valgrind
@pytest.mark.parametrize("name", MODELS)
def test_valgrind_host_lifecycle(native_fmu, name, tmp_path):
    """The C host's sequence under memcheck, once (wingflap check runs it
    twice): initialise, run, FMU-state get/set and (de)serialise, reset, run
    again, then two instances at once; 0.2 s of the plant, 0.05 s of the
    others (every call path of a run, in a few seconds)."""
    from wingflap.check import checks as check
    from wingflap.fmi import host

    fmu = built(native_fmu, name)
    unpacked = fuzzbuild.unpack(fmu, tmp_path / "fmu")
    spec = tmp_path / f"{name}.spec"
    spec.write_text(
        host.spec_text(
            unpacked,
            check.model_description(fmu),
            stop=0.2 if name == decl.PLANT else 0.05,
            state=None,
            wiggle=True,
            rounds=1,
            instances=1,
            together=2,
        )
    )
    host = check.build_host(tmp_path)
    p = subprocess.run(
        [*VALGRIND, str(host), str(spec)], capture_output=True, text=True, timeout=300, env=check.portable_env()
    )
    assert p.returncode == 0, f"exit {p.returncode}\n{p.stdout[-2000:]}\n{p.stderr[-4000:]}"
    assert p.stdout.strip().splitlines()[-1].startswith("PASS")


@needs_valgrind
@pytest.mark.parametrize("name", MODELS)
def test_valgrind_fuzz_corpus(native_fmu, name, tmp_path):
    fmu = built(native_fmu, name)
    target = fuzzbuild.build(fmu, tmp_path, kind="standalone")
    corpus = fuzzbuild.seed_corpus(fmu, tmp_path / "corpus")
    files = sorted(str(f) for f in corpus.iterdir())
    assert len(files) >= 8
    p = subprocess.run([*VALGRIND, str(target), *files], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, f"exit {p.returncode}\n{p.stderr[-4000:]}"
    assert f"ran {len(files)} input(s)" in p.stdout


# ----------------------------------------------------------------- libFuzzer


@pytest.mark.skipif(
    fuzzbuild.find_clang() is None, reason="clang not installed (Debian: apt-get install clang, brings libFuzzer)"
)
@pytest.mark.parametrize("name", MODELS)
def test_libfuzzer_few_seconds(native_fmu, name, tmp_path):
    fmu = built(native_fmu, name)
    # -O0: a third of -O1's compile time, which dominates a few seconds of fuzzing
    target = fuzzbuild.build(fmu, tmp_path, kind="libfuzzer", opt="-O0")
    corpus = fuzzbuild.seed_corpus(fmu, tmp_path / "corpus")
    p = subprocess.run(
        [
            str(target),
            f"-max_total_time={FUZZ_SECONDS}",
            "-timeout=5",
            "-rss_limit_mb=2048",
            f"-artifact_prefix={tmp_path}/",
            str(corpus),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    crashes = list(tmp_path.glob("crash-*")) + list(tmp_path.glob("leak-*")) + list(tmp_path.glob("timeout-*"))
    assert p.returncode == 0 and not crashes, f"libFuzzer found {crashes}:\n{p.stderr[-4000:]}"
    assert "Done" in p.stderr  # libFuzzer's closing line: it ran to the time limit


if __name__ == "__main__":
    child(sys.argv[1])
