"""Bad input to the C plant FMU: every case returns fmi2Error (or NULL from
fmi2Instantiate), logs a message that names the problem, never crashes, and
the instance works again after fmi2Reset (or fmi2SetFMUstate).

Called through ctypes directly (not fmpy's wrappers) so that status codes,
NULL pointers and the raw logger text are visible.
"""

from __future__ import annotations

import ctypes
from ctypes import POINTER, byref, c_char_p, c_double, c_int, c_size_t, c_uint, c_void_p
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi2 import (
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2StepFinishedTYPE,
)

from wingflap import declarations as decl
from wingflap.fmi import host as harness
from wingflap.physics import model

OK, ERROR = 0, 3
CS, ME = 1, 0
FT = decl.us_units()["ft"]
VR = {v.name: v.value_reference for v in decl.variables()}
OUT_VRS = [VR[n] for n in decl.output_names()]
IN_VRS = [VR[n] for n in decl.input_names()]
libc = ctypes.CDLL(None)
libc.calloc.restype = c_void_p
libc.calloc.argtypes = [c_size_t, c_size_t]
libc.free.argtypes = [c_void_p]


class Raw:
    """The FMU's binary through ctypes, with a logger that records messages."""

    def __init__(self, unzipdir: Path):
        md = read_model_description(str(unzipdir))
        self.guid = md.guid.encode()
        self.lib = ctypes.CDLL(str(unzipdir / "binaries" / "linux64" / "WingFlap.so"))
        self.messages: list[tuple[int, str, str]] = []
        self.alloc_budget = None  # None: unlimited; n: the (n+1)-th allocation fails
        self._logger = fmi2CallbackLoggerTYPE(self._log)
        self._alloc = fmi2CallbackAllocateMemoryTYPE(self._calloc)
        self._free = fmi2CallbackFreeMemoryTYPE(lambda p: libc.free(p))
        self.callbacks = fmi2CallbackFunctions(self._logger, self._alloc, self._free, fmi2StepFinishedTYPE(), None)
        L = self.lib
        L.fmi2Instantiate.restype = c_void_p
        L.fmi2Instantiate.argtypes = [c_char_p, c_int, c_char_p, c_char_p, c_void_p, c_int, c_int]
        L.fmi2FreeInstance.argtypes = [c_void_p]
        L.fmi2FreeInstance.restype = None
        for name in (
            "fmi2EnterInitializationMode",
            "fmi2ExitInitializationMode",
            "fmi2Terminate",
            "fmi2Reset",
            "fmi2CancelStep",
        ):
            getattr(L, name).argtypes = [c_void_p]
        L.fmi2SetupExperiment.argtypes = [c_void_p, c_int, c_double, c_double, c_int, c_double]
        L.fmi2DoStep.argtypes = [c_void_p, c_double, c_double, c_int]
        for name in ("Real", "Integer", "Boolean"):
            getattr(L, f"fmi2Get{name}").argtypes = [c_void_p, c_void_p, c_size_t, c_void_p]
            getattr(L, f"fmi2Set{name}").argtypes = [c_void_p, c_void_p, c_size_t, c_void_p]
        L.fmi2SetRealInputDerivatives.argtypes = [c_void_p, c_void_p, c_size_t, c_void_p, c_void_p]
        L.fmi2GetRealOutputDerivatives.argtypes = [c_void_p, c_void_p, c_size_t, c_void_p, c_void_p]
        L.fmi2GetFMUstate.argtypes = [c_void_p, c_void_p]
        L.fmi2SetFMUstate.argtypes = [c_void_p, c_void_p]
        L.fmi2FreeFMUstate.argtypes = [c_void_p, c_void_p]
        L.fmi2SerializedFMUstateSize.argtypes = [c_void_p, c_void_p, POINTER(c_size_t)]
        L.fmi2SerializeFMUstate.argtypes = [c_void_p, c_void_p, c_void_p, c_size_t]
        L.fmi2DeSerializeFMUstate.argtypes = [c_void_p, c_void_p, c_size_t, c_void_p]
        L.fmi2SetDebugLogging.argtypes = [c_void_p, c_int, c_size_t, c_void_p]
        for name in (
            "fmi2GetStatus",
            "fmi2GetRealStatus",
            "fmi2GetIntegerStatus",
            "fmi2GetBooleanStatus",
            "fmi2GetStringStatus",
        ):
            getattr(L, name).argtypes = [c_void_p, c_int, c_void_p]

    def _log(self, env, name, status, category, message):
        self.messages.append((status, (category or b"").decode(), (message or b"").decode()))

    def _calloc(self, n, size):
        if self.alloc_budget is not None:
            if self.alloc_budget <= 0:
                return None
            self.alloc_budget -= 1
        return libc.calloc(n, size)

    # -------------------------------------------------------------- calls
    def instantiate(self, guid=None, kind=CS, callbacks=True, name=b"raw"):
        cb = byref(self.callbacks) if callbacks is True else callbacks
        return self.lib.fmi2Instantiate(name, kind, self.guid if guid is None else guid, b"file:///tmp/", cb, 0, 0)

    def start(self, params=None, stop=None):
        """Instantiate, set params (SI), set up, initialise; the component."""
        c = self.instantiate()
        assert c
        for k, v in (params or {}).items():
            assert self.set(c, k, v) == OK, self.last()
        assert self.setup(c, stop) == OK
        assert self.lib.fmi2EnterInitializationMode(c) == OK
        return c

    def init(self, c):
        assert self.lib.fmi2EnterInitializationMode(c) == OK, self.last()
        return self.lib.fmi2ExitInitializationMode(c)

    def setup(self, c, stop=None):
        return self.lib.fmi2SetupExperiment(c, 0, 0.0, 0.0, stop is not None, stop or 0.0)

    def set(self, c, name, value):
        vr = (c_uint * 1)(VR[name])
        if isinstance(value, int) and decl.variables()[VR[name]].type == "Integer":
            return self.lib.fmi2SetInteger(c, vr, 1, (c_int * 1)(value))
        return self.lib.fmi2SetReal(c, vr, 1, (c_double * 1)(value))

    def get(self, c, vrs):
        buf = (c_double * len(vrs))()
        st = self.lib.fmi2GetReal(c, (c_uint * len(vrs))(*vrs), len(vrs), buf)
        return st, np.array(buf[:])

    def outputs(self, c):
        st, y = self.get(c, OUT_VRS)
        assert st == OK, self.last()
        return y

    def step(self, c, t, h):
        return self.lib.fmi2DoStep(c, t, h, 1)

    def last(self) -> str:
        return self.messages[-1][2] if self.messages else ""

    def errors(self) -> list[str]:
        return [m for s, cat, m in self.messages if s == ERROR]


@pytest.fixture(scope="module")
def unzipped(plant_fmu, tmp_path_factory) -> Path:
    return harness.unzip(plant_fmu, tmp_path_factory.mktemp("wingflap_raw") / "fmu")


@pytest.fixture
def raw(unzipped):
    return Raw(unzipped)


REF_PARAMS = {"alpha_0": 0.01, "V": 380 * FT}


def reference_run(raw) -> np.ndarray:
    """Outputs after 50 steps of 1 ms from REF_PARAMS in a fresh instance."""
    c = raw.start(REF_PARAMS)
    assert raw.lib.fmi2ExitInitializationMode(c) == OK
    for k in range(50):
        assert raw.step(c, k * 1e-3, 1e-3) == OK
    y = raw.outputs(c)
    raw.lib.fmi2FreeInstance(c)
    return y


def assert_recovers_after_reset(raw, c):
    """After the error, fmi2Reset gives a working instance with the same
    results as a fresh one."""
    assert raw.lib.fmi2Reset(c) == OK
    for k, v in REF_PARAMS.items():
        assert raw.set(c, k, v) == OK
    assert raw.setup(c) == OK
    assert raw.init(c) == OK, raw.last()
    for k in range(50):
        assert raw.step(c, k * 1e-3, 1e-3) == OK, raw.last()
    y = raw.outputs(c)
    raw.lib.fmi2FreeInstance(c)
    np.testing.assert_array_equal(y, reference_run(raw))


def assert_error(raw, status, *fragments):
    assert status == ERROR, (status, raw.messages[-3:])
    text = raw.errors()[-1] if raw.errors() else ""
    for f in fragments:
        assert f in text, (f, text)


# ------------------------------------------------------------ parameters

BAD_PARAMETERS = [
    {"b": -1.0},
    {"b": 0.0},
    {"m": 0.0},
    {"x_EA": 1.5},
    {"x_EA": -1.0},
    {"c": 2.0},
    {"c": -1.0},
    {"I_alpha": -0.5},
    {"I_beta": 0.0},
    {"K_h": -1.0},
    {"rho": -1e-3},
    {"V": -10.0},
    {"zeta_beta": -0.01},
    {"wagner_beta_1": 0.0},
    {"kussner_beta_2": -1.0},
    {"f_b_distribution": 2},
    {"S_alpha": 30.0},  # S_alpha^2 > m I_alpha: indefinite mass
    {"S_beta": 1.0, "I_beta": 0.01},
]


@pytest.mark.parametrize("bad", BAD_PARAMETERS, ids=lambda d: ",".join(f"{k}={v}" for k, v in d.items()))
def test_non_physical_parameters_fail_initialization_with_the_models_message(raw, bad):
    with pytest.raises(model.ParameterError) as exc:
        model.check_parameters(model.parameters(bad))
    c = raw.start(bad)
    st = raw.lib.fmi2ExitInitializationMode(c)
    assert_error(raw, st, str(exc.value))
    assert_recovers_after_reset(raw, c)


@pytest.mark.parametrize(
    "name,value",
    [
        ("b", float("nan")),
        ("K_alpha", float("inf")),
        ("V", float("-inf")),
        ("u", float("nan")),
        ("w_G", float("inf")),
        ("f_b", float("nan")),
    ],
)
def test_non_finite_values_are_refused_when_set(raw, name, value):
    c = raw.instantiate()
    assert_error(raw, raw.set(c, name, value), name, "is not finite")
    assert_recovers_after_reset(raw, c)


def test_non_finite_input_in_step_mode(raw):
    c = raw.start()
    assert raw.lib.fmi2ExitInitializationMode(c) == OK
    assert_error(raw, raw.set(c, "w_G", float("nan")), "input w_G", "not finite")
    assert_recovers_after_reset(raw, c)


def test_fixed_parameter_cannot_be_set_after_initialization(raw):
    c = raw.start()
    assert raw.lib.fmi2ExitInitializationMode(c) == OK
    assert_error(raw, raw.set(c, "b", 0.5), "fixed parameter b", "after initialization")
    assert_recovers_after_reset(raw, c)


def test_tunable_speed_checked_when_set_during_stepping(raw):
    c = raw.start()
    assert raw.lib.fmi2ExitInitializationMode(c) == OK
    with pytest.raises(model.ParameterError) as exc:
        model.check_parameters(model.parameters(V=-1.0))
    assert_error(raw, raw.set(c, "V", -1.0), str(exc.value))
    assert_recovers_after_reset(raw, c)


def test_tunable_speed_change_mid_run_matches_model(raw):
    """V set in step mode: the plant is rebuilt, the step cache cleared, the
    state kept; the same as model.simulate with the plant switched."""
    V1, V2, n = 300 * FT, 430 * FT, 200
    c = raw.start({"alpha_0": 0.01, "V": V1})
    assert raw.lib.fmi2ExitInitializationMode(c) == OK
    for k in range(n):
        assert raw.step(c, k * 1e-3, 1e-3) == OK
    assert raw.set(c, "V", V2) == OK
    for k in range(n, 2 * n):
        assert raw.step(c, k * 1e-3, 1e-3) == OK
    y = raw.outputs(c)
    raw.lib.fmi2FreeInstance(c)
    p1 = model.state_space(alpha_0=0.01, V=V1)
    _, X1, _ = model.simulate(p1, 1e-3, np.zeros((n, 3)))
    p2 = model.state_space(alpha_0=0.01, V=V2)
    _, _, Y2 = model.simulate(p2, 1e-3, np.zeros((n, 3)), x0=X1[-1])
    assert np.abs(y - Y2[-1]).max() <= 1e-9 * np.abs(Y2).max()


# ------------------------------------------------------------ state machine


def test_calls_out_of_order_are_refused(raw):
    L = raw.lib
    cases = [
        ("fmi2DoStep", lambda c: raw.step(c, 0.0, 1e-3)),
        ("fmi2ExitInitializationMode", L.fmi2ExitInitializationMode),
        ("fmi2Terminate", L.fmi2Terminate),
        ("fmi2GetReal", lambda c: raw.get(c, [VR["h"]])[0]),
    ]
    for fname, call in cases:  # in Instantiated
        c = raw.instantiate()
        assert_error(raw, call(c), fname, "illegal call in state Instantiated")
        assert_recovers_after_reset(raw, c)
    c = raw.start()  # in InitializationMode
    assert_error(raw, L.fmi2EnterInitializationMode(c), "fmi2EnterInitializationMode", "InitializationMode")
    assert_recovers_after_reset(raw, c)
    c = raw.start()
    assert L.fmi2ExitInitializationMode(c) == OK  # in StepMode
    assert_error(raw, raw.setup(c), "fmi2SetupExperiment", "StepMode")
    assert_recovers_after_reset(raw, c)
    c = raw.start()
    assert L.fmi2ExitInitializationMode(c) == OK
    assert L.fmi2Terminate(c) == OK  # in Terminated
    assert_error(raw, raw.step(c, 0.0, 1e-3), "fmi2DoStep", "Terminated")
    assert_recovers_after_reset(raw, c)


def test_error_state_refuses_stepping_until_reset(raw):
    c = raw.start({"b": -1.0})
    assert raw.lib.fmi2ExitInitializationMode(c) == ERROR
    assert_error(raw, raw.step(c, 0.0, 1e-3), "illegal call in state Error")
    assert_recovers_after_reset(raw, c)


# ------------------------------------------------------------ stepping


@pytest.mark.parametrize(
    "t,h,fragments",
    [
        (0.0, 0.0, ("communicationStepSize", "> 0")),
        (0.0, -1e-3, ("communicationStepSize", "> 0")),
        (0.0, float("nan"), ("communicationStepSize",)),
        (0.5, 1e-3, ("currentCommunicationPoint = 0.5", "does not match", "time 0")),
        (0.0, 2.0, ("past stopTime",)),
    ],
)
def test_bad_steps_are_refused(raw, t, h, fragments):
    c = raw.start(stop=1.0)
    assert raw.lib.fmi2ExitInitializationMode(c) == OK
    assert_error(raw, raw.step(c, t, h), "fmi2DoStep", *fragments)
    assert_recovers_after_reset(raw, c)


def test_communication_point_tolerance_is_relative_1e9(raw):
    c = raw.start()
    assert raw.lib.fmi2ExitInitializationMode(c) == OK
    t = 0.0
    for _ in range(1000):  # drifting sum of 1e-3 on the master's side
        assert raw.step(c, t, 1e-3) == OK
        t += 1e-3
    assert raw.step(c, t * (1 + 5e-10), 1e-3) == OK  # within 1e-9 relative
    t += 1e-3
    assert_error(raw, raw.step(c, t * (1 + 1e-8), 1e-3), "does not match")
    raw.lib.fmi2FreeInstance(c)


def test_stepping_exactly_to_stop_time_is_allowed(raw):
    c = raw.start(stop=0.01)
    assert raw.lib.fmi2ExitInitializationMode(c) == OK
    t = 0.0
    for _ in range(10):
        assert raw.step(c, t, 1e-3) == OK, raw.last()
        t += 1e-3
    assert_error(raw, raw.step(c, t, 1e-3), "past stopTime")
    raw.lib.fmi2FreeInstance(c)


def test_input_derivative_order_and_target_checked(raw):
    L = raw.lib
    c = raw.start()
    st = L.fmi2SetRealInputDerivatives(c, (c_uint * 1)(VR["u"]), 1, (c_int * 1)(2), (c_double * 1)(1.0))
    assert_error(raw, st, "order 2", "input u", "not supported")
    assert_recovers_after_reset(raw, c)
    c = raw.start()
    st = L.fmi2SetRealInputDerivatives(c, (c_uint * 1)(VR["V"]), 1, (c_int * 1)(1), (c_double * 1)(1.0))
    assert_error(raw, st, "V is not an input")
    assert_recovers_after_reset(raw, c)
    c = raw.start()
    assert L.fmi2ExitInitializationMode(c) == OK
    st = L.fmi2GetRealOutputDerivatives(c, (c_uint * 1)(VR["h"]), 1, (c_int * 1)(1), (c_double * 1)())
    assert_error(raw, st, "maxOutputDerivativeOrder=0")
    assert_recovers_after_reset(raw, c)


def test_cancel_step_not_supported_and_status_queries(raw):
    L = raw.lib
    c = raw.start()
    assert L.fmi2ExitInitializationMode(c) == OK
    for k in range(3):
        assert raw.step(c, k * 1e-3, 1e-3) == OK
    t = c_double()
    assert L.fmi2GetRealStatus(c, 2, byref(t)) == OK and abs(t.value - 3e-3) < 1e-18  # fmi2LastSuccessfulTime
    b = c_int(7)
    assert L.fmi2GetBooleanStatus(c, 3, byref(b)) == OK and b.value == 0  # fmi2Terminated
    s = c_int(7)
    assert L.fmi2GetStatus(c, 0, byref(s)) == OK and s.value == OK  # fmi2DoStepStatus
    assert_error(raw, L.fmi2GetStringStatus(c, 1, byref(c_char_p())), "no asynchronous step")
    assert_recovers_after_reset(raw, c)
    c = raw.start()
    assert L.fmi2ExitInitializationMode(c) == OK
    assert_error(raw, L.fmi2CancelStep(c), "fmi2CancelStep", "not supported")
    assert_recovers_after_reset(raw, c)


# ------------------------------------------------------------ references, pointers


def test_wrong_value_references_and_types(raw):
    L = raw.lib
    cases = [
        (lambda c: raw.get(c, [999])[0], ("unknown value reference 999",)),
        (lambda c: L.fmi2GetInteger(c, (c_uint * 1)(VR["b"]), 1, (c_int * 1)()), ("b", "not of type Integer")),
        (lambda c: raw.get(c, [VR["f_b_distribution"]])[0], ("f_b_distribution", "not of type Real")),
        (lambda c: L.fmi2GetBoolean(c, (c_uint * 1)(0), 1, (c_int * 1)()), ("not a Boolean variable",)),
        (lambda c: raw.set(c, "h", 1.0), ("h is an output",)),
        (lambda c: L.fmi2SetReal(c, (c_uint * 1)(10**6), 1, (c_double * 1)(1.0)), ("unknown value reference 1000000",)),
    ]
    for call, fragments in cases:
        c = raw.start()
        assert raw.lib.fmi2ExitInitializationMode(c) == OK
        assert_error(raw, call(c), *fragments)
        assert_recovers_after_reset(raw, c)


def test_null_pointers_are_refused_not_dereferenced(raw):
    L = raw.lib
    for fn in ("fmi2DoStep", "fmi2Reset", "fmi2Terminate", "fmi2ExitInitializationMode"):
        args = (None, 0.0, 1e-3, 1) if fn == "fmi2DoStep" else (None,)
        assert getattr(L, fn)(*args) == ERROR
    L.fmi2FreeInstance(None)
    cases = [
        (lambda c: L.fmi2GetReal(c, None, 1, (c_double * 1)()), ("fmi2GetReal", "vr is NULL")),
        (lambda c: L.fmi2GetReal(c, (c_uint * 1)(0), 1, None), ("fmi2GetReal", "value is NULL")),
        (lambda c: L.fmi2SetReal(c, (c_uint * 1)(VR["u"]), 1, None), ("fmi2SetReal", "value is NULL")),
        (lambda c: L.fmi2GetFMUstate(c, None), ("fmi2GetFMUstate", "NULL")),
        (lambda c: L.fmi2SetFMUstate(c, None), ("fmi2SetFMUstate", "NULL")),
        (lambda c: L.fmi2DeSerializeFMUstate(c, None, 10, byref(c_void_p())), ("serializedState is NULL",)),
        (lambda c: L.fmi2SetDebugLogging(c, 1, 1, None), ("categories is NULL",)),
    ]
    for call, fragments in cases:
        c = raw.start()
        assert raw.lib.fmi2ExitInitializationMode(c) == OK
        assert_error(raw, call(c), *fragments)
        assert_recovers_after_reset(raw, c)


def test_instantiate_refuses_bad_arguments(raw):
    assert raw.instantiate(guid=b"{not-the-guid}") is None
    assert "wrong GUID '{not-the-guid}'" in raw.last()
    # The plant provides Model Exchange too (tests/test_model_exchange.py): an
    # fmuType that is neither fmi2ModelExchange nor fmi2CoSimulation is refused.
    assert raw.instantiate(kind=2) is None
    assert "unknown fmuType=2" in raw.last()
    me = raw.instantiate(kind=ME)
    assert me
    raw.lib.fmi2FreeInstance(me)
    assert raw.instantiate(name=b"") is None
    assert "instanceName" in raw.last()
    assert raw.instantiate(callbacks=None) is None  # no callbacks: nothing to log to, no crash
    no_alloc = fmi2CallbackFunctions(
        raw._logger, fmi2CallbackAllocateMemoryTYPE(), raw._free, fmi2StepFinishedTYPE(), None
    )
    assert raw.instantiate(callbacks=byref(no_alloc)) is None
    assert "allocateMemory" in raw.last()


def test_allocation_failures_are_reported(raw):
    raw.alloc_budget = 0
    assert raw.instantiate() is None
    assert "out of memory" in raw.last()
    raw.alloc_budget = 1  # the instance, not its name
    assert raw.instantiate() is None
    assert "out of memory" in raw.last()
    raw.alloc_budget = 2  # instance and name, then the FMU state fails
    c = raw.start()
    st = raw.lib.fmi2GetFMUstate(c, byref(c_void_p()))
    assert_error(raw, st, "fmi2GetFMUstate", "out of memory")
    raw.alloc_budget = None
    assert_recovers_after_reset(raw, c)


def test_debug_logging_categories(raw):
    L = raw.lib
    c = raw.instantiate()
    cats = (c_char_p * 1)(b"logCalls")
    assert L.fmi2SetDebugLogging(c, 1, 1, cats) == OK
    raw.messages.clear()
    assert raw.setup(c) == OK
    assert "logCalls" in {cat for _, cat, _ in raw.messages} and any(
        "fmi2SetupExperiment" in m for _, _, m in raw.messages
    )
    bad = (c_char_p * 1)(b"logNonsense")
    assert_error(raw, L.fmi2SetDebugLogging(c, 1, 1, bad), "unknown log category 'logNonsense'")
    assert_recovers_after_reset(raw, c)


# ------------------------------------------------------------ FMU state


def serialized(raw, c):
    s = c_void_p()
    assert raw.lib.fmi2GetFMUstate(c, byref(s)) == OK
    size = c_size_t()
    assert raw.lib.fmi2SerializedFMUstateSize(c, s, byref(size)) == OK
    buf = (ctypes.c_char * size.value)()
    assert raw.lib.fmi2SerializeFMUstate(c, s, buf, size.value) == OK
    assert raw.lib.fmi2FreeFMUstate(c, byref(s)) == OK and not s.value
    return bytes(buf)


def stepped(raw, n=20):
    c = raw.start({"alpha_0": 0.01})
    assert raw.lib.fmi2ExitInitializationMode(c) == OK
    for k in range(n):
        assert raw.step(c, k * 1e-3, 1e-3) == OK
    return c


def corrupt(data: bytes, offset: int) -> bytes:
    b = bytearray(data)
    b[offset] ^= 0x40
    return bytes(b)


@pytest.mark.parametrize(
    "damage,fragments",
    [
        (lambda d: d[:-1], ("wrong size",)),
        (lambda d: d[:10], ("truncated",)),
        (lambda d: d + b"\0", ("wrong size",)),
        (lambda d: b"", ("truncated",)),
        (lambda d: corrupt(d, 0), ("bad magic",)),
        (lambda d: corrupt(d, 8), ("unsupported state version",)),
        (lambda d: corrupt(d, 12), ("state of another model",)),
        (lambda d: corrupt(d, 40), ("checksum mismatch",)),  # payload: machine state
        (lambda d: corrupt(d, len(d) - 3), ("checksum mismatch",)),  # payload: last state variable
    ],
)
def test_corrupted_or_truncated_serialized_state_is_rejected(raw, damage, fragments):
    c = stepped(raw)
    data = damage(serialized(raw, c))
    s = c_void_p()
    st = raw.lib.fmi2DeSerializeFMUstate(c, data, len(data), byref(s))
    assert_error(raw, st, "fmi2DeSerializeFMUstate", *fragments)
    assert not s.value
    assert_recovers_after_reset(raw, c)


def test_serialized_state_restores_bit_exactly_in_another_instance(raw):
    a = stepped(raw, 30)
    data = serialized(raw, a)
    for k in range(30, 60):
        assert raw.step(a, k * 1e-3, 1e-3) == OK
    ya = raw.outputs(a)
    b = raw.instantiate(name=b"other")
    s = c_void_p()
    assert raw.lib.fmi2DeSerializeFMUstate(b, data, len(data), byref(s)) == OK
    assert raw.lib.fmi2SetFMUstate(b, s) == OK
    for k in range(30, 60):
        assert raw.step(b, k * 1e-3, 1e-3) == OK
    np.testing.assert_array_equal(raw.outputs(b), ya)
    assert raw.lib.fmi2FreeFMUstate(b, byref(s)) == OK
    for c in (a, b):
        raw.lib.fmi2FreeInstance(c)


def test_set_fmu_state_recovers_from_the_error_state(raw):
    c = stepped(raw, 10)
    s = c_void_p()
    assert raw.lib.fmi2GetFMUstate(c, byref(s)) == OK
    y = raw.outputs(c)
    assert raw.step(c, 99.0, 1e-3) == ERROR  # wrong time: error state
    assert raw.lib.fmi2SetFMUstate(c, s) == OK
    np.testing.assert_array_equal(raw.outputs(c), y)
    assert raw.step(c, 10e-3, 1e-3) == OK
    raw.lib.fmi2FreeFMUstate(c, byref(s))
    raw.lib.fmi2FreeInstance(c)
