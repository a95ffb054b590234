"""The pythonfmu flavour's FMUs (dist/pythonfmu/: VelocityFeedback, LQR, MBB, FLC, Disturbance) obey the FMI 2.0
state machine and refuse bad values, as the C plant does (test_state_machine.py,
test_fuzz.py).

- State machine (FMI 2.0.4 section 4.2.4): every (state, call) pair the standard
  forbids that pythonfmu 0.7.0 hands to Python, plus fmi2CancelStep/fmi2GetStatus
  (refused by pythonfmu's C layer), returns a non-OK status and logs an error naming
  the call. pythonfmu maps a Python exception to fmi2Fatal (measured), so the
  guard's refusals are fmi2Fatal. Afterwards fmi2Reset returns fmi2OK and a normal
  run gives exactly the outputs of a clean instance: pythonfmu 0.7.0's reset makes a
  new slave object, so the same instance recovers (no new instantiation needed).
- Bad parameter values (zero, negative, NaN, +-inf, huge): refused at
  fmi2ExitInitializationMode with a log naming the parameter exactly when the
  library's own rule refuses them (wingflap.physics.model.check_parameters through the
  LQR/MBB design, control.limit/check_mbb/FuzzyController, loads.load_function;
  VelocityFeedback: finite gains), accepted otherwise; NaN is refused everywhere.
- Non-finite inputs: the first fmi2GetReal of u fails naming the input.

Each FMU's table runs in its own subprocess, so a crash fails a test instead of
killing pytest (and the child's exit status is checked).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest
from raw_fmi import STATES, H, RawSlave, fmi2Error, fmi2Fatal, fmi2OK, fmi2Warning, status_of

NAMES = ("VelocityFeedback", "LQR", "MBB", "FLC", "Disturbance")
READABLE = {"initializationMode", "stepComplete", "terminated"}
# call -> states where FMI 2.0 allows it (of STATES); the others must fail.
ALLOWED = {
    "fmi2SetupExperiment": {"instantiated"},
    "fmi2EnterInitializationMode": {"instantiated"},
    "fmi2ExitInitializationMode": {"initializationMode"},
    "fmi2Terminate": {"stepComplete"},
    "fmi2DoStep": {"stepComplete"},
    "fmi2CancelStep": set(),  # only in stepInProgress (asynchronous steps)
    "fmi2GetStatus": {"stepComplete", "terminated"},
    "fmi2GetReal(output)": READABLE,
    "fmi2GetReal(parameter)": READABLE,
    "fmi2GetInteger(parameter)": READABLE,
    "fmi2SetReal(input)": {"instantiated", "initializationMode", "stepComplete"},
    # FMI 2.0 2.2.7: fixed parameters until initialisation ends, tunable ones also between steps
    "fmi2SetReal(fixed parameter)": {"instantiated", "initializationMode"},
    "fmi2SetReal(tunable parameter)": {"instantiated", "initializationMode", "stepComplete"},
    "fmi2SetInteger(fixed parameter)": {"instantiated", "initializationMode"},
    "fmi2SetReal(output)": set(),  # initial = calculated: never settable
}
# Allowed calls that change nothing and must return fmi2OK.
MUST_SUCCEED = {
    "fmi2GetReal(output)",
    "fmi2GetReal(parameter)",
    "fmi2GetInteger(parameter)",
    "fmi2SetReal(input)",
    "fmi2SetReal(fixed parameter)",
    "fmi2SetReal(tunable parameter)",
    "fmi2SetInteger(fixed parameter)",
}
FORBIDDEN = [(s, f) for f, ok in ALLOWED.items() for s in STATES if s not in ok]
SUCCEED = [(s, f) for f, ok in ALLOWED.items() if f in MUST_SUCCEED for s in STATES if s in ok]
BAD_LABELS = ("zero", "negative", "nan", "+inf", "-inf", "huge")
BAD_INPUTS = {"nan": math.nan, "+inf": math.inf, "-inf": -math.inf}


def bad_value(label: str, default: float) -> float:
    """The bad value of a parameter whose default is ``default`` (as tests/test_fuzz.py)."""
    if label == "negative":  # twice the default, sign flipped: never the default itself
        return -2.0 * default if default > 0 else -1.0
    return {"zero": 0.0, "nan": math.nan, "+inf": math.inf, "-inf": -math.inf, "huge": 1e300}[label]


# --------------------------------------------------------------- the child


def child(fmu_path: str) -> None:
    """Run the state table, the bad parameters and the bad inputs; print one JSON document."""
    from ctypes import byref, c_double, c_int  # noqa: F401

    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import fmi2ValueReference

    rs = RawSlave(fmu_path, "rb")
    md, fmu, log = rs.md, rs.fmu, rs.log
    mv = md.modelVariables
    pick = lambda pred: next((v for v in mv if pred(v)), None)  # noqa: E731
    var = {
        "output": pick(lambda v: v.causality == "output" and v.type == "Real"),
        "input": pick(lambda v: v.causality == "input" and v.type == "Real"),
        "parameter": pick(lambda v: v.causality == "parameter" and v.type == "Real"),
        "fixed parameter": pick(lambda v: v.causality == "parameter" and v.variability == "fixed" and v.type == "Real"),
        "tunable parameter": pick(
            lambda v: v.causality == "parameter" and v.variability == "tunable" and v.type == "Real"
        ),
        "integer parameter": pick(lambda v: v.causality == "parameter" and v.type == "Integer"),
    }
    inputs = [v for v in mv if v.causality == "input"]
    outputs = [v.valueReference for v in mv if v.causality == "output"]

    def vrs(*vs):
        return (fmi2ValueReference * len(vs))(*[v.valueReference for v in vs])

    def reals(*xs):
        return (c_double * len(xs))(*xs)

    def start(v):
        return float(v.start) if v.start is not None else 0.0

    def calls(c, t):
        """call -> (variable kind it needs or None, zero-argument thunk) on instance c at time t."""
        o, i, p = var["output"], var["input"], var["parameter"]
        fx, tu, ip = var["fixed parameter"], var["tunable parameter"], var["integer parameter"]
        return {
            "fmi2SetupExperiment": (None, lambda: fmu.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0)),
            "fmi2EnterInitializationMode": (None, lambda: fmu.fmi2EnterInitializationMode(c)),
            "fmi2ExitInitializationMode": (None, lambda: fmu.fmi2ExitInitializationMode(c)),
            "fmi2Terminate": (None, lambda: fmu.fmi2Terminate(c)),
            "fmi2DoStep": (None, lambda: fmu.fmi2DoStep(c, t, H, 1)),
            "fmi2CancelStep": (None, lambda: fmu.fmi2CancelStep(c)),
            "fmi2GetStatus": (None, lambda: fmu.fmi2GetStatus(c, 0, byref(c_int()))),
            "fmi2GetReal(output)": ("output", lambda: fmu.fmi2GetReal(c, vrs(o), 1, reals(0.0))),
            "fmi2GetReal(parameter)": ("parameter", lambda: fmu.fmi2GetReal(c, vrs(p), 1, reals(0.0))),
            "fmi2GetInteger(parameter)": (
                "integer parameter",
                lambda: fmu.fmi2GetInteger(c, vrs(ip), 1, (c_int * 1)()),
            ),
            "fmi2SetReal(input)": ("input", lambda: fmu.fmi2SetReal(c, vrs(i), 1, reals(0.0))),
            "fmi2SetReal(fixed parameter)": (
                "fixed parameter",
                lambda: fmu.fmi2SetReal(c, vrs(fx), 1, reals(start(fx))),
            ),
            "fmi2SetReal(tunable parameter)": (
                "tunable parameter",
                lambda: fmu.fmi2SetReal(c, vrs(tu), 1, reals(start(tu))),
            ),
            "fmi2SetInteger(fixed parameter)": (
                "integer parameter",
                lambda: fmu.fmi2SetInteger(c, vrs(ip), 1, (c_int * 1)(int(start(ip)))),
            ),
            "fmi2SetReal(output)": ("output", lambda: fmu.fmi2SetReal(c, vrs(o), 1, reals(0.0))),
        }

    def instantiate():
        return rs.instantiate(logging_on=True)

    drive = rs.drive

    def normal_run(c):
        """Setup, initialise, 5 steps with small inputs; every output."""
        drive(c, "initializationMode")
        fmu.fmi2ExitInitializationMode(c)
        for k in range(5):
            if inputs:
                fmu.fmi2SetReal(c, vrs(*inputs), len(inputs), reals(*[0.01 * (j + 1) for j in range(len(inputs))]))
            fmu.fmi2DoStep(c, k * H, H, 1)
        y = (c_double * len(outputs))()
        fmu.fmi2GetReal(c, (fmi2ValueReference * len(outputs))(*outputs), len(outputs), y)
        return list(y)

    def errors():
        return [m for s, m in log if s >= fmi2Error]

    c = instantiate()
    reference = normal_run(c)
    fmu.fmi2FreeInstance(c)

    machine = []
    for state, function in FORBIDDEN + SUCCEED:
        c = instantiate()
        needs, thunk = calls(c, 0.0)[function]
        if needs is not None and var[needs] is None:
            fmu.fmi2FreeInstance(c)
            continue  # the FMU has no such variable
        print(f"calling {function} in {state}", file=sys.stderr, flush=True)  # names a crash
        t = drive(c, state)
        del log[:]
        st = status_of(calls(c, t)[function][1])
        messages = errors()
        reset = status_of(lambda: fmu.fmi2Reset(c))
        try:
            rerun, rerun_error = normal_run(c), None
        except FMICallException as e:
            rerun, rerun_error = None, str(e)
        fmu.fmi2FreeInstance(c)
        machine.append(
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

    params = []
    for v in mv:
        if v.causality != "parameter" or v.type != "Real":
            continue
        for label in BAD_LABELS:
            x = bad_value(label, start(v))
            print(f"{v.name} = {x} ({label})", file=sys.stderr, flush=True)
            c = instantiate()
            drive(c, "initializationMode")
            del log[:]
            set_status = status_of(lambda: fmu.fmi2SetReal(c, vrs(v), 1, reals(x)))
            exit_status = status_of(lambda: fmu.fmi2ExitInitializationMode(c))
            params.append(
                dict(name=v.name, label=label, value=repr(x), set=set_status, exit=exit_status, messages=errors())
            )
            fmu.fmi2FreeInstance(c)

    bad_inputs = []
    for v in inputs:
        for label, x in BAD_INPUTS.items():
            print(f"input {v.name} = {x}", file=sys.stderr, flush=True)
            c = instantiate()
            drive(c, "initializationMode")
            fmu.fmi2ExitInitializationMode(c)
            del log[:]
            set_status = status_of(lambda: fmu.fmi2SetReal(c, vrs(v), 1, reals(x)))
            get_status = status_of(lambda: fmu.fmi2GetReal(c, vrs(var["output"]), 1, reals(0.0)))
            bad_inputs.append(dict(name=v.name, label=label, set=set_status, get=get_status, messages=errors()))
            fmu.fmi2FreeInstance(c)
    defaults = {v.name: start(v) for v in mv if v.causality == "parameter"}
    print(json.dumps(dict(machine=machine, params=params, inputs=bad_inputs, defaults=defaults)))


# ------------------------------------------------------------ the oracle


def library_refuses(name: str, p: dict) -> bool:
    """Does the library (the laws the FMUs call) refuse parameters p of FMU ``name``?"""
    from wingflap import declarations as decl
    from wingflap.physics import control, loads, model

    plant = {v.name: p[v.name] for v in decl.by_causality("parameter") if v.name in p}
    weights = {k: p[k] for k in ("q_disp", "q_vel", "q_lag", "r_u") if k in p}
    if any(v != v for v in p.values()):  # the FMUs' common rule (fmu_common), used or not
        return True
    try:
        if name == "VelocityFeedback":  # the gains: any finite value (negative ones destabilise)
            if not (math.isfinite(p["g_h"]) and math.isfinite(p["g_alpha"])):
                raise ValueError("gain not finite")
        elif name == "FLC":
            control.FuzzyController(p["sc1"], p["sc2"], p["sc3"])
        elif name == "LQR":
            control.limit(p["u_max"])
            control.lqr_design(plant, **weights)
        elif name == "MBB":
            control.check_mbb(p["u_max"], p["delta"], int(p["mode"]))
            (control.lqr_design, control.lyapunov_design)[int(p["design"])](plant, **weights)
        elif name == "Disturbance":
            loads.load_function(
                int(p["kind"]), P_m=p["P_m"], t_p=p["t_p"], r=p["r"], w_0=p["w_0"], L_g=p["L_g"], V=p["V"], t_0=p["t_0"]
            )
    except (ValueError, model.ParameterError):
        return True
    return False


# ---------------------------------------------------------------- the tests


@pytest.fixture(scope="module")
def tables(pythonfmu_dist):
    cache = {}

    def get(name):
        if name not in cache:
            p = subprocess.run(
                [sys.executable, __file__, str(pythonfmu_dist / f"{name}.fmu")],
                capture_output=True,
                text=True,
                timeout=300,
            )
            assert p.returncode == 0, f"the {name} child died (exit {p.returncode}):\n{p.stderr[-3000:]}"
            cache[name] = json.loads(p.stdout.strip().splitlines()[-1])
        return cache[name]

    return get


@pytest.mark.parametrize("name", NAMES)
def test_forbidden_calls_are_refused_named_and_reset_recovers(tables, name):
    rows = [r for r in tables(name)["machine"] if (r["state"], r["function"]) in FORBIDDEN]
    assert len(rows) >= 20, f"{name}: only {len(rows)} forbidden pairs ran"
    wrong = []
    for r in rows:
        call = r["function"].split("(")[0]
        if r["status"] == fmi2OK or r["status"] == fmi2Warning:
            wrong.append(f"{r['function']} in {r['state']} returned {r['status']}")
        elif not any(call in m for m in r["messages"]):
            wrong.append(f"{r['function']} in {r['state']}: no error naming {call}: {r['messages']}")
        elif r["reset"] != fmi2OK or not r["rerun_same"]:
            wrong.append(f"{r['function']} in {r['state']}: reset {r['reset']}, rerun {r['rerun_error']}")
    assert not wrong, "\n".join(wrong)


@pytest.mark.parametrize("name", NAMES)
def test_guard_refusals_are_fatal_and_name_the_state(tables, name):
    """pythonfmu 0.7.0 turns the guard's exception into fmi2Fatal (measured; docs/models/pythonfmu.md)."""
    for r in tables(name)["machine"]:
        if (r["state"], r["function"]) in FORBIDDEN and r["function"] not in ("fmi2CancelStep", "fmi2GetStatus"):
            assert r["status"] == fmi2Fatal, r
            assert any(f"state {r['state']}" in m for m in r["messages"]) or "output" in r["function"], r


@pytest.mark.parametrize("name", NAMES)
def test_allowed_calls_succeed(tables, name):
    rows = [r for r in tables(name)["machine"] if (r["state"], r["function"]) in SUCCEED]
    assert rows
    bad = [r for r in rows if r["status"] != fmi2OK or not r["rerun_same"]]
    assert not bad, bad


@pytest.mark.parametrize("name", NAMES)
def test_bad_parameters_refused_exactly_where_the_rule_says_and_named(tables, name):
    doc = tables(name)
    wrong, refused = [], 0
    for r in doc["params"]:
        p = dict(doc["defaults"])
        p[r["name"]] = float(r["value"])
        expect = library_refuses(name, p)
        case = f"{r['name']} = {r['value']} ({r['label']})"
        assert r["set"] == fmi2OK, f"{case}: fmi2SetReal in initializationMode returned {r['set']}"
        if expect:
            refused += 1
            if r["exit"] == fmi2OK:
                wrong.append(f"{case}: accepted, the library refuses it")
            elif not any(r["name"] in m for m in r["messages"]):
                wrong.append(f"{case}: refused with {r['exit']} but the log does not name it: {r['messages']}")
        elif r["exit"] != fmi2OK:
            wrong.append(f"{case}: refused ({r['exit']}: {r['messages']}), the library accepts it")
        if r["label"] == "nan" and r["exit"] == fmi2OK:
            wrong.append(f"{case}: NaN accepted")
    assert not wrong, "\n".join(wrong)
    assert refused >= 3, f"{name}: only {refused} bad values are refused: the table is trivial"


@pytest.mark.parametrize("name", [n for n in NAMES if n != "Disturbance"])
def test_non_finite_inputs_refused_at_the_output_read_and_named(tables, name):
    rows = tables(name)["inputs"]
    assert rows
    wrong = [
        r
        for r in rows
        if r["set"] != fmi2OK
        or r["get"] == fmi2OK
        or not any(f"{r['name']} = " in m and "not finite" in m for m in r["messages"])
    ]
    assert not wrong, wrong


def test_tables_are_not_trivial():
    for s in STATES:
        assert any(st == s for st, _ in FORBIDDEN)
    assert len(FORBIDDEN) >= 25


if __name__ == "__main__":
    child(sys.argv[1])
