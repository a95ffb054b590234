"""Every native FMU obeys the FMI 2.0 co-simulation state machine.

FMI 2.0.4, section 4.2.4 (state machine of calling sequence from master to
slave) lists in which states each function may be called.  For every native
model (wingflap.fmus.native.available_models(), each built alone) and every
(state, function) pair the table forbids, the FMU must return fmi2Error
and log a message naming the function; afterwards fmi2Reset (allowed in
every state, including the error state) must bring the instance back, and a
normal run must then give the same outputs as a clean instance.  Allowed
calls that change nothing must return fmi2OK.  Calls with a NULL instance
must return fmi2Error, never crash.  A pair that needs a kind of variable
the model does not have (Disturbance has no input, FLC no fixed parameter,
...) is skipped for that model.

All calls go through ctypes (fmpy's FMU2Slave function wrappers) in one
subprocess per model, so that a crash fails the tests instead of killing
pytest.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from raw_fmi import STATES, H, RawSlave, fmi2Error, fmi2OK, status_of

from wingflap.fmus import native as build_native

MODELS = build_native.available_models()

# function -> states where FMI 2.0 allows it (of STATES); the others must fail.
ALLOWED = {
    "fmi2SetupExperiment": {"instantiated"},
    "fmi2EnterInitializationMode": {"instantiated"},
    "fmi2ExitInitializationMode": {"initializationMode"},
    "fmi2Terminate": {"stepComplete"},
    "fmi2DoStep": {"stepComplete"},
    "fmi2CancelStep": set(),  # only in stepInProgress (asynchronous steps)
    "fmi2GetReal(output)": {"initializationMode", "stepComplete", "terminated"},
    "fmi2GetInteger(parameter)": {"initializationMode", "stepComplete", "terminated"},
    "fmi2SetReal(input)": {"instantiated", "initializationMode", "stepComplete"},
    # fixed parameters: only before initialisation ends; tunable ones also
    # between steps (FMI 2.0 2.2.7, variability)
    "fmi2SetReal(fixed parameter)": {"instantiated", "initializationMode"},
    "fmi2SetReal(tunable parameter)": {"instantiated", "initializationMode", "stepComplete"},
    "fmi2SetInteger(fixed parameter)": {"instantiated", "initializationMode"},
    # outputs have initial="calculated": never settable (FMI 2.0 2.2.7)
    "fmi2SetReal(output)": set(),
    "fmi2GetStatus": {"stepComplete", "terminated"},
    "fmi2GetRealStatus": {"stepComplete", "terminated"},
    "fmi2GetFMUstate": set(STATES),
    "fmi2SetDebugLogging": set(STATES),
}
# Allowed calls that are safe to make in any allowed state and must succeed
# (fmi2GetStatus & co. may legitimately return fmi2Discard outside async
# steps, so they are only tested where forbidden).
MUST_SUCCEED = {
    "fmi2GetReal(output)",
    "fmi2SetReal(input)",
    "fmi2SetReal(tunable parameter)",
    "fmi2GetFMUstate",
    "fmi2SetDebugLogging",
    "fmi2GetInteger(parameter)",
}

FORBIDDEN = [(s, f) for f, ok in ALLOWED.items() for s in STATES if s not in ok]
SUCCEED = [(s, f) for f, ok in ALLOWED.items() if f in MUST_SUCCEED for s in STATES if s in ok]
NULL_FUNCTIONS = (
    "fmi2SetupExperiment",
    "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode",
    "fmi2Terminate",
    "fmi2Reset",
    "fmi2DoStep",
    "fmi2GetReal(output)",
    "fmi2SetReal(input)",
    "fmi2GetFMUstate",
    "fmi2SetDebugLogging",
)


# --------------------------------------------------------------- the child


def child(fmu_path: str) -> None:
    """Run every pair; print one JSON document."""
    from ctypes import byref, c_double, c_int, c_void_p

    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import fmi2ValueReference

    rs = RawSlave(fmu_path, "sm", logger_proxy=True)
    md, fmu, log = rs.md, rs.fmu, rs.log
    pick = lambda pred: next((v for v in md.modelVariables if pred(v)), None)  # noqa: E731
    out = pick(lambda v: v.causality == "output" and v.type == "Real")
    inp = pick(lambda v: v.causality == "input" and v.type == "Real")
    fixed = pick(lambda v: v.causality == "parameter" and v.variability == "fixed" and v.type == "Real")
    tunable = pick(lambda v: v.causality == "parameter" and v.variability == "tunable" and v.type == "Real")
    fixed_int = pick(lambda v: v.causality == "parameter" and v.type in ("Integer", "Enumeration"))
    outputs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]

    # (a missing kind of variable: reference 0, only for the NULL-instance calls)
    vr = lambda v: (fmi2ValueReference * 1)(v.valueReference if v is not None else 0)  # noqa: E731

    def real_buf(x=0.0):
        return (c_double * 1)(x)

    def calls(c, t):
        """function -> zero-argument thunk calling it on instance c at time t."""
        state = c_void_p()
        return {
            "fmi2SetupExperiment": lambda: fmu.fmi2SetupExperiment(c, 0, 0.0, 0.0, 1, 1.0),
            "fmi2EnterInitializationMode": lambda: fmu.fmi2EnterInitializationMode(c),
            "fmi2ExitInitializationMode": lambda: fmu.fmi2ExitInitializationMode(c),
            "fmi2Terminate": lambda: fmu.fmi2Terminate(c),
            "fmi2Reset": lambda: fmu.fmi2Reset(c),
            "fmi2DoStep": lambda: fmu.fmi2DoStep(c, t, H, 1),
            "fmi2CancelStep": lambda: fmu.fmi2CancelStep(c),
            "fmi2GetReal(output)": lambda: fmu.fmi2GetReal(c, vr(out), 1, real_buf()),
            "fmi2GetInteger(parameter)": lambda: fmu.fmi2GetInteger(c, vr(fixed_int), 1, (c_int * 1)()),
            "fmi2SetReal(input)": lambda: fmu.fmi2SetReal(c, vr(inp), 1, real_buf(0.0)),
            "fmi2SetReal(fixed parameter)": lambda: fmu.fmi2SetReal(c, vr(fixed), 1, real_buf(float(fixed.start))),
            "fmi2SetReal(tunable parameter)": lambda: fmu.fmi2SetReal(
                c, vr(tunable), 1, real_buf(float(tunable.start))
            ),
            "fmi2SetInteger(fixed parameter)": lambda: fmu.fmi2SetInteger(
                c, vr(fixed_int), 1, (c_int * 1)(int(fixed_int.start))
            ),
            "fmi2SetReal(output)": lambda: fmu.fmi2SetReal(c, vr(out), 1, real_buf(0.0)),
            "fmi2GetStatus": lambda: fmu.fmi2GetStatus(c, 0, byref(c_int())),
            "fmi2GetRealStatus": lambda: fmu.fmi2GetRealStatus(c, 2, byref(c_double())),
            "fmi2GetFMUstate": lambda: _get_free_state(c, state),
            "fmi2SetDebugLogging": lambda: fmu.fmi2SetDebugLogging(c, 0, 0, None),
        }

    def _get_free_state(c, state):
        st = fmu.fmi2GetFMUstate(c, byref(state))
        if state.value:
            fmu.fmi2FreeFMUstate(c, byref(state))
        return st

    instantiate, drive = rs.instantiate, rs.drive

    def normal_run(c):
        """Setup, initialise, 5 steps with a unit input (if any); the outputs."""
        fmu.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0)
        fmu.fmi2EnterInitializationMode(c)
        fmu.fmi2ExitInitializationMode(c)
        for k in range(5):
            if inp is not None:
                fmu.fmi2SetReal(c, vr(inp), 1, real_buf(1.0))
            fmu.fmi2DoStep(c, k * H, H, 1)
        y = (c_double * len(outputs))()
        fmu.fmi2GetReal(c, (fmi2ValueReference * len(outputs))(*outputs), len(outputs), y)
        return list(y)

    c = instantiate()
    reference = normal_run(c)
    fmu.fmi2FreeInstance(c)

    needs = {
        "fmi2GetReal(output)": out,
        "fmi2SetReal(output)": out,
        "fmi2SetReal(input)": inp,
        "fmi2SetReal(fixed parameter)": fixed,
        "fmi2SetReal(tunable parameter)": tunable,
        "fmi2GetInteger(parameter)": fixed_int,
        "fmi2SetInteger(fixed parameter)": fixed_int,
    }
    rows = []
    for state, function in FORBIDDEN + SUCCEED:
        if function in needs and needs[function] is None:
            continue  # the FMU has no such variable
        print(f"calling {function} in {state}", file=sys.stderr, flush=True)  # names a crash
        c = instantiate()
        t = drive(c, state)
        del log[:]
        st = status_of(calls(c, t)[function])
        messages = [m for s, m in log if s >= fmi2Error]
        reset = status_of(lambda: fmu.fmi2Reset(c))
        try:
            rerun = normal_run(c)
            rerun_error = None
        except FMICallException as e:
            rerun, rerun_error = None, str(e)
        fmu.fmi2FreeInstance(c)
        rows.append(
            dict(
                state=state,
                function=function,
                status=st,
                messages=messages,
                reset=reset,
                rerun_same=rerun == reference,
                rerun_error=rerun_error,
            )
        )

    null_rows = []
    for function in NULL_FUNCTIONS:
        print(f"calling {function} on NULL", file=sys.stderr, flush=True)
        st = status_of(calls(None, 0.0)[function])
        null_rows.append(dict(function=function, status=st))
    fmu.fmi2FreeInstance(None)  # must be a no-op
    print(json.dumps(dict(rows=rows, null=null_rows)))


# ---------------------------------------------------------------- the tests


@pytest.fixture(scope="module", params=MODELS)
def table(request, native_fmu):
    model = request.param
    try:
        fmu = native_fmu(model)
    except build_native.BuildError as e:
        pytest.fail(f"{model} does not build:\n{e}", pytrace=False)
    p = subprocess.run([sys.executable, __file__, str(fmu)], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, f"{model}: the state-machine child died (exit {p.returncode}):\n{p.stderr[-3000:]}"
    doc = json.loads(p.stdout.strip().splitlines()[-1])
    return ({(r["state"], r["function"]): r for r in doc["rows"]}, {r["function"]: r for r in doc["null"]}, model)


def row_of(table, state, function) -> dict:
    row = table[0].get((state, function))
    if row is None:
        if table[2] == "WingFlap":  # the plant has every kind of variable: never skipped
            pytest.fail(f"the plant has no variable for {function}")
        pytest.skip(f"{table[2]} has no variable for {function}")
    return row


@pytest.mark.parametrize("state,function", FORBIDDEN)
def test_forbidden_call_is_refused_and_instance_recovers(table, state, function):
    row = row_of(table, state, function)
    assert row["status"] == fmi2Error, f"{function} in {state} returned {row['status']}, want fmi2Error"
    name = function.split("(")[0]
    assert any(name in m for m in row["messages"]), (
        f"{function} in {state}: no error message naming {name}; logged {row['messages']}"
    )
    assert row["reset"] == fmi2OK, f"fmi2Reset after the refused call returned {row['reset']}"
    assert row["rerun_same"], f"after fmi2Reset a normal run differs or fails: {row['rerun_error']}"


@pytest.mark.parametrize("state,function", SUCCEED)
def test_allowed_call_succeeds(table, state, function):
    row = row_of(table, state, function)
    assert row["status"] == fmi2OK, f"{function} in {state} returned {row['status']}; {row['messages']}"
    assert row["rerun_same"]


@pytest.mark.parametrize("function", NULL_FUNCTIONS)
def test_null_instance_is_refused(table, function):
    assert table[1][function]["status"] >= fmi2Error


def test_table_covers_every_state_and_is_not_trivial():
    # Guard against an edit that empties the table: each state has forbidden calls.
    for s in STATES:
        assert any(st == s for st, _ in FORBIDDEN)
    assert len(FORBIDDEN) >= 30


if __name__ == "__main__":
    child(sys.argv[1])
