"""Bad values, crafted FMU states and memory checking of every native FMU.

For each model of wingflap.fmus.native.available_models() (built alone),
the oracle being the model's declaration (fmu_src/<Model>/model.toml, read
by wingflap.declarations: each parameter's ``check`` rule) and the FMI 2.0
standard:

- every parameter set to values its declared check refuses gives fmi2Error
  with a logged message naming the parameter, never fmi2Fatal, never a
  crash, and fmi2Reset recovers the instance.  The values come from the
  rule (Variable.rule): positive -> 0, -1; nonnegative -> -1, -5e-324;
  interval -> each bound when open, its nearest double outside when closed,
  and one far outside; choices -> an integer just above and below the
  choices; every Real parameter also NaN, +inf and -inf.  A "custom" rule
  (the model's own code, e.g. the plant's hinge position) is not predicted
  from the declaration: only NaN/+-inf are tried for it; a "finite" rule
  refuses only those.  A finite refused value must be refused at
  fmi2ExitInitializationMode (where the declared checks run); a non-finite
  one may be refused already by fmi2SetReal (the FMI layer refuses any
  non-finite value when set).  A tunable parameter set to a refused value
  between steps is refused by that fmi2SetReal;
- every Real input NaN/+-inf is refused (before initialisation and between
  steps), naming the input; so is a non-finite input derivative;
- outputs are never non-finite: huge inputs (+-1e300, 1e154) and huge values
  that a parameter's rule accepts (1e300) either run with finite outputs
  (and calculated parameters) or are refused with fmi2Error and a message;
- a serialized FMU state that is truncated, extended, damaged anywhere or
  another model's is refused by fmi2DeSerializeFMUstate with a message;
  one with a valid checksum (recomputed here from the layout documented in
  fmu_src/common/wf_core.c: FNV-1a seeded with the GUID) but a non-finite
  value, time or state, an invalid machine state or a refused parameter is
  refused too; one with extreme but finite state values either runs with
  finite outputs or is refused -- never a crash; a valid state restores
  bit-exactly in another instance;
- valgrind memcheck of the FMU Compliance Checker running each model
  (``fmuCheck -k cs``, a short run with the inputs held off their starts)
  reports no error and no leak.

The bad-value and FMU-state cases run per model in a child process (a
crash fails the tests instead of killing pytest).  The plant's own, more
detailed cases (its cross-parameter checks, messages, stepping) are in
tests/test_plant_robustness.py and tests/test_fuzz.py.
"""

from __future__ import annotations

import json
import math
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import pytest

from wingflap import declarations as decl
from wingflap.check import checks as check
from wingflap.fmus import native as build_native

MODELS = build_native.available_models()
fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal = range(5)
H = 1e-3
INF = math.inf


def built(native_fmu, model: str) -> Path:
    """The model's FMU, or a failed test carrying the compiler's message."""
    try:
        return native_fmu(model)
    except build_native.BuildError as e:
        pytest.fail(f"{model} does not build:\n{e}", pytrace=False)


# -------------------------------------------------- values from the rules


def refused_values(v) -> list:
    """[(label, value)] that parameter v's declared check refuses."""
    r = v.rule
    out = []
    if r.rule == "choices":
        out += [("above the choices", max(r.choices) + 1), ("below the choices", min(r.choices) - 1)]
    if v.type != "Real":
        return out
    out += [("nan", math.nan), ("+inf", INF), ("-inf", -INF)]
    if r.rule == "positive":
        out += [("zero", 0.0), ("negative", -1.0)]
    elif r.rule == "nonnegative":
        out += [("negative", -1.0), ("-5e-324", -5e-324)]
    elif r.rule == "interval":
        width = max(1.0, r.hi - r.lo) if math.isfinite(r.hi - r.lo) else 1.0
        if math.isfinite(r.lo):
            out += [
                (
                    "lower bound" if r.lo_open else "below the closed lower bound",
                    r.lo if r.lo_open else math.nextafter(r.lo, -INF),
                ),
                ("far below", r.lo - width),
            ]
        if math.isfinite(r.hi):
            out += [
                (
                    "upper bound" if r.hi_open else "above the closed upper bound",
                    r.hi if r.hi_open else math.nextafter(r.hi, INF),
                ),
                ("far above", r.hi + width),
            ]
    for label, x in out:  # the rule itself agrees (guards this table)
        assert not (isinstance(x, float) and math.isfinite(x) and r.holds(x)), (v.name, label, x)
    return out


def huge_accepted(v):
    """1e300 if parameter v's rule accepts it (custom: tried anyway), else None."""
    if v.type != "Real":
        return None
    return 1e300 if (v.rule.rule == "custom" or v.rule.holds(1e300)) else None


def parameters(model: str) -> list:
    return decl.declaration(model).by_causality("parameter")


def real_inputs(model: str) -> list:
    return [v for v in decl.declaration(model).by_causality("input") if v.type == "Real"]


PARAM_CASES = [(m, v.name) for m in MODELS for v in parameters(m)]
INPUT_CASES = [(m, v.name) for m in MODELS for v in real_inputs(m)]
HUGE_INPUTS = (1e300, -1e300, 1e154)


# --------------------------------------------------------------- the child


def child(fmu_path: str, model: str, mode: str) -> None:
    """Run every case of one mode ("values" or "state") on one FMU; one JSON document."""
    from ctypes import byref, c_double, c_int, c_size_t, c_uint, c_void_p, create_string_buffer

    from raw_fmi import RawSlave, status_of

    rs = RawSlave(fmu_path, "robust", logger_proxy=True)
    md, fmu, log = rs.md, rs.fmu, rs.log
    vr = {v.name: v.valueReference for v in md.modelVariables}
    readable = [
        v.valueReference
        for v in md.modelVariables
        if v.type == "Real" and v.causality in ("output", "calculatedParameter")
    ]
    d = decl.declaration(model)
    can_interpolate = bool(md.coSimulation.canInterpolateInputs)

    def st(thunk) -> int:
        return status_of(thunk)

    def set_value(c, name, x) -> int:
        v = d.variable(name)
        if v.type == "Real":
            return st(lambda: fmu.fmi2SetReal(c, (c_uint * 1)(vr[name]), 1, (c_double * 1)(x)))
        return st(lambda: fmu.fmi2SetInteger(c, (c_uint * 1)(vr[name]), 1, (c_int * 1)(int(x))))

    def setup(c) -> int:
        return st(lambda: fmu.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0))

    def enter(c) -> int:
        return st(lambda: fmu.fmi2EnterInitializationMode(c))

    def exit_(c) -> int:
        return st(lambda: fmu.fmi2ExitInitializationMode(c))

    def step(c, t) -> int:
        return st(lambda: fmu.fmi2DoStep(c, t, H, 1))

    def outputs(c):
        buf = (c_double * max(1, len(readable)))()
        s = st(lambda: fmu.fmi2GetReal(c, (c_uint * len(readable))(*readable), len(readable), buf))
        return s, list(buf[: len(readable)])

    def errors() -> list:
        return [m for s, m in log if s >= fmi2Error]

    def statuses() -> list:
        return [s for s, _ in log]

    def recovered(c) -> bool:
        """fmi2Reset, then a plain run of 3 steps works."""
        if st(lambda: fmu.fmi2Reset(c)) != fmi2OK:
            return False
        if setup(c) or enter(c) or exit_(c):
            return False
        return all(step(c, k * H) == fmi2OK for k in range(3)) and outputs(c)[0] == fmi2OK

    def started(c) -> int:
        """Setup, enter, exit: the first non-OK status (0 if none)."""
        return setup(c) or enter(c) or exit_(c)

    results: dict = {}
    if mode == "values":
        # parameters at refused values, at initialisation; tunable ones also between steps
        for v in d.by_causality("parameter"):
            for label, x in refused_values(v):
                c = rs.instantiate()
                del log[:]
                at_set = set_value(c, v.name, x)
                at_exit = None
                if at_set == fmi2OK:
                    setup(c)
                    enter(c)
                    at_exit = exit_(c)
                row = dict(
                    at_set=at_set, at_exit=at_exit, messages=errors(), statuses=statuses(), recovered=recovered(c)
                )
                fmu.fmi2FreeInstance(c)
                if v.variability == "tunable":
                    c = rs.instantiate()
                    ok = started(c) == fmi2OK and step(c, 0.0) == fmi2OK
                    del log[:]
                    row["between_steps"] = set_value(c, v.name, x) if ok else "could not start"
                    row["between_steps_messages"] = errors()
                    row["between_steps_recovered"] = recovered(c)
                    row["statuses"] += statuses()
                    fmu.fmi2FreeInstance(c)
                results[f"param {v.name} {label}"] = row
        # non-finite inputs and input derivatives
        for v in real_inputs(model):
            for label, x in (("nan", math.nan), ("+inf", INF), ("-inf", -INF)):
                for when in ("instantiated", "step"):
                    c = rs.instantiate()
                    ok = True
                    if when == "step":
                        ok = started(c) == fmi2OK and step(c, 0.0) == fmi2OK
                    del log[:]
                    s = set_value(c, v.name, x) if ok else "could not start"
                    results[f"input {v.name} {label} {when}"] = dict(
                        status=s, messages=errors(), statuses=statuses(), recovered=recovered(c)
                    )
                    fmu.fmi2FreeInstance(c)
                if can_interpolate:
                    c = rs.instantiate()
                    del log[:]
                    s = st(
                        lambda: fmu.fmi2SetRealInputDerivatives(
                            c, (c_uint * 1)(vr[v.name]), 1, (c_int * 1)(1), (c_double * 1)(x)
                        )
                    )
                    results[f"input derivative {v.name} {label}"] = dict(
                        status=s, messages=errors(), statuses=statuses(), recovered=recovered(c)
                    )
                    fmu.fmi2FreeInstance(c)
        # huge inputs and huge accepted parameters: finite outputs or a refusal
        cases = [(f"input {v.name}={x!r}", "input", v.name, x) for v in real_inputs(model) for x in HUGE_INPUTS]
        cases += [
            (f"parameter {v.name}=1e300", "parameter", v.name, huge_accepted(v))
            for v in d.by_causality("parameter")
            if huge_accepted(v) is not None
        ]
        for key, kind, name, x in cases:
            c = rs.instantiate()
            del log[:]
            if kind == "parameter":
                s = set_value(c, name, x) or started(c)
            else:
                s = started(c) or set_value(c, name, x)
            for k in range(5):
                if s:
                    break
                s = step(c, k * H)
            finite = None
            if not s:
                s, y = outputs(c)
                finite = all(math.isfinite(t) for t in y)
            results[f"huge {key}"] = dict(
                status=s, finite=finite, messages=errors(), statuses=statuses(), recovered=recovered(c)
            )
            fmu.fmi2FreeInstance(c)

    elif mode == "state":

        def stepped(n=5):
            c = rs.instantiate()
            assert started(c) == fmi2OK, errors()
            ins = [vr[v.name] for v in real_inputs(model)]
            for k in range(n):
                if ins:
                    fmu.fmi2SetReal(c, (c_uint * len(ins))(*ins), len(ins), (c_double * len(ins))(*[0.01] * len(ins)))
                assert step(c, k * H) == fmi2OK, errors()
            return c

        def serialized(c) -> bytes:
            s = c_void_p()
            fmu.fmi2GetFMUstate(c, byref(s))
            size = c_size_t()
            fmu.fmi2SerializedFMUstateSize(c, s, byref(size))
            buf = create_string_buffer(size.value)
            fmu.fmi2SerializeFMUstate(c, s, buf, size)
            fmu.fmi2FreeFMUstate(c, byref(s))
            return buf.raw

        def deserialize(c, data: bytes):
            s = c_void_p()
            buf = create_string_buffer(data, size=len(data))
            status = st(lambda: fmu.fmi2DeSerializeFMUstate(c, buf, len(data), byref(s)))
            return status, s

        c = stepped()
        blob = serialized(c)
        results["blob"] = blob.hex()
        for n in range(5, 8):
            step(c, n * H)
        results["expected"] = outputs(c)[1]
        fmu.fmi2FreeInstance(c)
        # a valid state in a fresh instance: the same outputs after the same steps
        c = rs.instantiate()
        status, s = deserialize(c, blob)
        row = dict(status=status)
        if status == fmi2OK:
            row["set"] = st(lambda: fmu.fmi2SetFMUstate(c, s))
            for n in range(5, 8):
                step(c, n * H)
            row["outputs"] = outputs(c)[1]
            fmu.fmi2FreeFMUstate(c, byref(s))
        results["valid"] = row
        fmu.fmi2FreeInstance(c)
        # blobs the parent made (damaged, crafted): {key: hex} on stdin
        text = sys.stdin.read().strip()
        for key, hexdata in (json.loads(text) if text else {}).items():
            data = bytes.fromhex(hexdata)
            c = stepped(2)
            del log[:]
            status, s = deserialize(c, data)
            row = dict(status=status, handle=bool(s.value), messages=errors(), statuses=statuses())
            if status == fmi2OK and s.value:  # accepted: it must run or be refused, finitely
                row["set"] = st(lambda: fmu.fmi2SetFMUstate(c, s))
                t = c_double()
                if row["set"] == fmi2OK and st(lambda: fmu.fmi2GetRealStatus(c, 2, byref(t))) == fmi2OK:
                    row["step"] = step(c, t.value)
                    so, y = outputs(c)
                    row["outputs_status"] = so
                    row["finite"] = all(math.isfinite(x) for x in y) if so == fmi2OK else None
                row["messages"] = errors()
                row["statuses"] = statuses()
                fmu.fmi2FreeFMUstate(c, byref(s))
            row["recovered"] = recovered(c)
            results[key] = row
            fmu.fmi2FreeInstance(c)
    print(json.dumps(results))


def run_child(fmu: Path, model: str, mode: str, stdin: str = "") -> dict:
    p = subprocess.run(
        [sys.executable, __file__, str(fmu), model, mode],
        input=stdin,
        capture_output=True,
        text=True,
        timeout=300,
        cwd=Path(__file__).parent,
    )
    assert p.returncode == 0, f"{model}: the {mode} child died (exit {p.returncode}):\n{p.stderr[-3000:]}"
    return json.loads(p.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def values_results(native_fmu):
    cache = {}

    def get(model):
        if model not in cache:
            cache[model] = run_child(built(native_fmu, model), model, "values")
        return cache[model]

    return get


# --------------------------------------------------------- parameters


def no_fatal(row) -> None:
    assert fmi2Fatal not in row.get("statuses", []), f"fmi2Fatal logged: {row}"
    for key in ("at_set", "at_exit", "status", "between_steps"):
        assert row.get(key) != fmi2Fatal, f"{key} returned fmi2Fatal: {row}"


@pytest.mark.parametrize("model,name", PARAM_CASES)
def test_refused_parameter_values_give_error_naming_it(values_results, model, name):
    res = values_results(model)
    v = decl.declaration(model).variable(name)
    cases = refused_values(v)
    if not cases:
        pytest.skip(f"{model}.{name}: rule {v.rule.rule!r} on a {v.type} refuses no value we can predict")
    problems = []
    for label, x in cases:
        row = res[f"param {name} {label}"]
        no_fatal(row)
        named = any(name in m for m in row["messages"])
        if isinstance(x, float) and not math.isfinite(x):
            # refused when set (the layer's finiteness check) or at the declared checks
            refused = row["at_set"] == fmi2Error or row["at_exit"] == fmi2Error
        else:
            refused = row["at_set"] == fmi2OK and row["at_exit"] == fmi2Error
        if not (refused and named):
            problems.append(
                f"{name} = {x!r} ({label}): set -> {row['at_set']}, "
                f"fmi2ExitInitializationMode -> {row['at_exit']}, messages {row['messages']}"
            )
        if not row["recovered"]:
            problems.append(f"{name} = {x!r}: fmi2Reset and a plain run did not work afterwards")
        if "between_steps" in row:
            if row["between_steps"] != fmi2Error or not any(name in m for m in row["between_steps_messages"]):
                problems.append(
                    f"tunable {name} = {x!r} between steps: {row['between_steps']}, "
                    f"messages {row['between_steps_messages']}"
                )
            if not row["between_steps_recovered"]:
                problems.append(f"tunable {name} = {x!r} between steps: no recovery by fmi2Reset")
    assert not problems, f"{model}:\n" + "\n".join(problems)


# ---------------------------------------------------------------- inputs


@pytest.mark.parametrize("model,name", INPUT_CASES)
def test_non_finite_inputs_are_refused_naming_them(values_results, model, name):
    res = values_results(model)
    problems = []
    for key, row in res.items():
        if not key.startswith((f"input {name} ", f"input derivative {name} ")):
            continue
        no_fatal(row)
        if row["status"] != fmi2Error or not any(name in m for m in row["messages"]):
            problems.append(f"{key}: {row['status']}, messages {row['messages']}")
        if not row["recovered"]:
            problems.append(f"{key}: no recovery by fmi2Reset")
    assert any(k.startswith(f"input {name} ") for k in res), f"no cases ran for input {name}"
    assert not problems, f"{model}:\n" + "\n".join(problems)


@pytest.mark.parametrize("model", MODELS)
def test_outputs_are_never_non_finite(values_results, model):
    """Huge inputs and huge accepted parameters: finite outputs and
    calculated parameters, or fmi2Error with a message (the FMI layer refuses
    to return a non-finite value)."""
    res = values_results(model)
    rows = {k: r for k, r in res.items() if k.startswith("huge ")}
    if not rows:
        pytest.skip(f"{model}: no input and no parameter that accepts 1e300")
    problems = []
    for key, row in rows.items():
        no_fatal(row)
        if row["status"] == fmi2OK:
            if row["finite"] is not True:
                problems.append(f"{key}: fmi2OK with non-finite outputs")
        elif row["status"] != fmi2Error or not row["messages"]:
            problems.append(f"{key}: status {row['status']} with messages {row['messages']}")
        if not row["recovered"]:
            problems.append(f"{key}: no recovery by fmi2Reset")
    assert not problems, f"{model}:\n" + "\n".join(problems)


# ------------------------------------------------------------- FMU state

HEADER = 40  # magic 8, version/n_values/nx/nu 4 x 4, total size 8, checksum 8
PAYLOAD_DOUBLES = 12 + 24  # after the three int32 and start/stop/time: values start here


def fnv1a(h: int, data: bytes) -> int:
    for b in data:
        h ^= b
        h = (h * 1099511628211) & 0xFFFFFFFFFFFFFFFF
    return h


def layout(blob: bytes) -> dict:
    """Offsets in a serialized state (wf_core.c's layout)."""
    nvals, nx, nu = struct.unpack_from("<III", blob, 12)
    values = HEADER + PAYLOAD_DOUBLES
    return dict(
        nvals=nvals,
        nx=nx,
        nu=nu,
        state=HEADER,
        time=HEADER + 12 + 16,
        values=values,
        wd=values + 8 * nvals,
        x=values + 8 * (nvals + nu),
    )


def resealed(blob: bytes, guid: str) -> bytes:
    """blob with its checksum recomputed: FNV-1a over the GUID, then the payload."""
    payload = blob[HEADER:]
    h = fnv1a(fnv1a(14695981039346656037, guid.encode()), payload)
    return blob[:32] + struct.pack("<Q", h) + payload


def flip(data: bytes, at: int) -> bytes:
    b = bytearray(data)
    b[at] ^= 0x40
    return bytes(b)


def put_double(blob: bytes, at: int, x: float) -> bytes:
    return blob[:at] + struct.pack("<d", x) + blob[at + 8 :]


def damaged_blobs(blob: bytes) -> dict:
    """{key: bytes} of states that must be refused for their bytes alone."""
    return {
        "truncated by one byte": blob[:-1],
        "cut to 10 bytes": blob[:10],
        "one byte longer": blob + b"\0",
        "empty": b"",
        "bad magic": flip(blob, 0),
        "other version": flip(blob, 8),
        "other counts": flip(blob, 12),
        "other size field": flip(blob, 24),
        "checksum flipped": flip(blob, 32),
        "machine state flipped": flip(blob, HEADER),
        "payload middle flipped": flip(blob, (HEADER + len(blob)) // 2),
        "last byte flipped": flip(blob, len(blob) - 3),
    }


def crafted_blobs(blob: bytes, guid: str, model: str) -> tuple[dict, dict]:
    """({key: bytes} refused despite a valid checksum, {key: bytes} with
    extreme finite states that must run finitely or be refused)."""
    lay = layout(blob)
    refused = {
        "machine state 99 (valid checksum)": resealed(blob[:HEADER] + struct.pack("<i", 99) + blob[HEADER + 4 :], guid),
        "time nan (valid checksum)": resealed(put_double(blob, lay["time"], math.nan), guid),
    }
    d = decl.declaration(model)
    for v in d.by_causality("parameter")[:1] + real_inputs(model)[:1]:
        refused[f"{v.name} inf (valid checksum)"] = resealed(
            put_double(blob, lay["values"] + 8 * v.value_reference, INF), guid
        )
    for v in d.by_causality("parameter"):
        bad = [x for _, x in refused_values(v) if isinstance(x, float) and math.isfinite(x)]
        if bad:  # the state is in step mode: its parameters are checked again
            refused[f"{v.name} = {bad[0]!r} (valid checksum)"] = resealed(
                put_double(blob, lay["values"] + 8 * v.value_reference, bad[0]), guid
            )
            break
    extreme = {}
    for i in range(lay["nx"]):
        # nx = 1 may be the padding of a model without state (MODEL_NX = 0, allocated 1),
        # which nothing reads: a NaN there may be accepted, then it must run finitely
        (extreme if lay["nx"] == 1 else refused)[f"x[{i}] nan (valid checksum)"] = resealed(
            put_double(blob, lay["x"] + 8 * i, math.nan), guid
        )
        for x in (1e300, -1e300, 0.5, -1.0, 7.0):
            extreme[f"x[{i}] = {x!r} (valid checksum)"] = resealed(put_double(blob, lay["x"] + 8 * i, x), guid)
    return refused, extreme


@pytest.fixture(scope="module")
def state_results(native_fmu):
    """{model: (results, damaged, refused, extreme, foreign)} of the state child."""
    cache = {}

    def get(model):
        if model in cache:
            return cache[model]
        fmu = built(native_fmu, model)
        first = run_child(fmu, model, "state")
        blob = bytes.fromhex(first["blob"])
        guid = check.model_description(fmu).guid
        damaged = damaged_blobs(blob)
        refused, extreme = crafted_blobs(blob, guid, model)
        foreign = {}
        others = [m for m in MODELS if m != model]
        if others:  # another model's valid state (its layout may even match)
            other = run_child(built(native_fmu, others[0]), others[0], "state")
            foreign[f"{others[0]}'s state"] = bytes.fromhex(other["blob"])
        cases = {**damaged, **refused, **extreme, **foreign}
        res = run_child(fmu, model, "state", json.dumps({k: v.hex() for k, v in cases.items()}))
        rows = {k: res[k] for k in cases}
        cache[model] = (res, list(damaged), list(refused), list(extreme), list(foreign), rows)
        return cache[model]

    return get


@pytest.mark.parametrize("model", MODELS)
def test_valid_state_restores_bit_exactly_in_another_instance(state_results, model):
    res = state_results(model)[0]
    row = res["valid"]
    assert row["status"] == fmi2OK and row.get("set") == fmi2OK, row
    assert row["outputs"] == res["expected"], "restored run differs from the original"


@pytest.mark.parametrize("kind", ["damaged", "crafted", "foreign"])
@pytest.mark.parametrize("model", MODELS)
def test_bad_serialized_state_is_refused(state_results, model, kind):
    _, damaged, refused, _, foreign, rows = state_results(model)
    keys = {"damaged": damaged, "crafted": refused, "foreign": foreign}[kind]
    if not keys:
        pytest.skip("only one native model: no foreign state")
    problems = []
    for key in keys:
        row = rows[key]
        no_fatal(row)
        if (
            row["status"] != fmi2Error
            or row["handle"]
            or not any("fmi2DeSerializeFMUstate" in m for m in row["messages"])
        ):
            problems.append(f"{key}: status {row['status']}, handle {row['handle']}, messages {row['messages']}")
        if not row["recovered"]:
            problems.append(f"{key}: no recovery by fmi2Reset")
    assert not problems, f"{model}:\n" + "\n".join(problems)


@pytest.mark.parametrize("model", MODELS)
def test_extreme_finite_state_runs_finitely_or_is_refused(state_results, model):
    _, _, _, extreme, _, rows = state_results(model)
    if not extreme:
        pytest.skip(f"{model} keeps no state")
    problems = []
    for key in extreme:
        row = rows[key]
        no_fatal(row)
        if row["status"] != fmi2OK:
            if row["status"] != fmi2Error or not row["messages"]:
                problems.append(f"{key}: {row}")
            continue
        ok = (
            row.get("set") == fmi2OK
            and row.get("step") == fmi2OK
            and row.get("outputs_status") == fmi2OK
            and row.get("finite") is True
        )
        refused = any(row.get(k) == fmi2Error for k in ("set", "step", "outputs_status")) and row["messages"]
        if not (ok or refused):
            problems.append(f"{key}: {row}")
        if not row["recovered"]:
            problems.append(f"{key}: no recovery by fmi2Reset")
    assert not problems, f"{model}:\n" + "\n".join(problems)


# ------------------------------------------------------------------ valgrind

VALGRIND = ["valgrind", "--error-exitcode=99", "--leak-check=full", "-q"]


@pytest.mark.skipif(not shutil.which("valgrind"), reason="valgrind not installed")
@pytest.mark.parametrize("model", MODELS)
def test_valgrind_fmucheck_clean(native_fmu, model, tmp_path):
    """fmuCheck -k cs under memcheck, 0.2 s at 1 ms, inputs held at
    start + 0.01 (i + 1) max(1, |start|) (its -i file) so that the model works."""
    try:
        tool = check.find_tool("fmucheck")
    except FileNotFoundError as e:
        pytest.skip(str(e))
    fmu = built(native_fmu, model)
    ins = real_inputs(model)
    cmd = [
        *VALGRIND,
        str(tool),
        "-k",
        "cs",
        "-l",
        "3",
        "-e",
        str(tmp_path / "log"),
        "-o",
        str(tmp_path / "out.csv"),
        "-h",
        "0.001",
        "-s",
        "0.2",
        "-n",
        "0",
        "-t",
        str(tmp_path),
    ]
    if ins:
        values = [v.start + 0.01 * (i + 1) * max(1.0, abs(v.start)) for i, v in enumerate(ins)]
        (tmp_path / "in.csv").write_text(
            ",".join(['"time"'] + [f'"{v.name}"' for v in ins])
            + "\n"
            + "".join(",".join([t] + [repr(x) for x in values]) + "\n" for t in ("0", "0.2"))
        )
        cmd += ["-i", str(tmp_path / "in.csv")]
    p = subprocess.run([*cmd, str(fmu)], capture_output=True, text=True, timeout=300, env=check.portable_env())
    log = (tmp_path / "log").read_text() if (tmp_path / "log").is_file() else ""
    assert p.returncode == 0, f"{model}: valgrind exit {p.returncode}\n{p.stderr[-4000:]}\n{log[-1500:]}"
    assert log.strip().splitlines()[-1].strip() == "0 Error(s)", log
    rows = (tmp_path / "out.csv").read_text().strip().splitlines()
    assert len(rows) == 202, f"{len(rows)} lines in fmuCheck's output: the run did not reach 0.2 s"


@pytest.mark.skipif(not shutil.which("valgrind") or not shutil.which("cc"), reason="valgrind or cc not installed")
def test_valgrind_fmucheck_catches_a_memory_error(native_fmu, tmp_path):
    """The check above can fail: the plant's binary rebuilt from its own
    sources plus one file that writes a byte past a heap block when the
    library is loaded; memcheck under fmuCheck must report it (exit 99)."""
    try:
        tool = check.find_tool("fmucheck")
    except FileNotFoundError as e:
        pytest.skip(str(e))
    import zipfile

    from wingflap.fmi import host

    folder = host.unzip(built(native_fmu, "WingFlap"), tmp_path / "fmu")
    src = folder / "sources"
    (src / "zz_defect.c").write_text(
        "#include <stdlib.h>\n"
        "__attribute__((constructor)) static void defect(void)\n"
        "{ volatile char *p = malloc(16); p[16] = 1; free((void *)p); }\n"
    )
    so = folder / "binaries" / build_native.PLATFORM / "WingFlap.so"
    flags = [f for f in build_native.CFLAGS if f != "-Werror"]  # cc rightly warns about the defect
    cc = subprocess.run(
        [
            "cc",
            *flags,
            f"-I{src}",
            f"-I{build_native.fmi_headers_dir()}",
            *sorted(str(p) for p in src.glob("*.c")),
            "-o",
            str(so),
            *build_native.LDLIBS,
        ],
        capture_output=True,
        text=True,
    )
    assert cc.returncode == 0, cc.stderr
    bad = tmp_path / "WingFlap.fmu"
    with zipfile.ZipFile(bad, "w") as z:
        for p in sorted(folder.rglob("*")):
            if p.is_file():
                z.write(p, p.relative_to(folder).as_posix())
    p = subprocess.run(
        [
            *VALGRIND,
            str(tool),
            "-k",
            "cs",
            "-l",
            "3",
            "-e",
            str(tmp_path / "log"),
            "-o",
            str(tmp_path / "out.csv"),
            "-h",
            "0.001",
            "-s",
            "0.01",
            "-t",
            str(tmp_path),
            str(bad),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        env=check.portable_env(),
    )
    assert p.returncode == 99 and "Invalid write of size 1" in p.stderr, (p.returncode, p.stderr[-3000:])


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).parent))
    child(sys.argv[1], sys.argv[2], sys.argv[3])
