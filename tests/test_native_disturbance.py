"""The native Disturbance FMU (fmu_src/Disturbance) against wingflap.physics.loads.

The FMU repeats loads.load_function's operations in the same order (C99, no FMA
contraction), so the outputs of kinds 0..3 (only +, -, *, /) are compared BIT FOR
BIT (sign of zeros included) with loads.load_function (itself bit-equal to the
vectorised loads.load); the graded gust (kind 4) evaluates cos/sin with the
project's wf_cos/wf_sin, not Python's libm, and is held to 1e-15 of its amplitude
(bit-equal at every time tested today, not guaranteed). At the FMU's own
communication times: fixed steps of 1 ms and of 0.1 s
(times accumulated t + h in floating point, 0.1 + 0.1 + ... as a master makes them)
and variable steps landing within TIME_TOL of every jump.  Independent checks
(formulas written here, not loads'): values at chosen points and the derivative
outputs against central differences of the values.  Bad parameters: refused with
fmi2Error and loads.check_load's message, and accepted where check_load accepts
them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from raw_fmi import RawSlave

from wingflap import declarations as decl
from wingflap.physics import loads

OUTS = ("f_b", "f_b_dot", "w_G", "w_G_dot")
PARAMS = ("P_m", "t_p", "r", "w_0", "L_g", "V", "t_0")

CASES = [
    dict(kind=0),
    dict(kind=1, P_m=150.0, t_p=0.02, r=1.0, t_0=0.005),
    dict(kind=1, P_m=1.7, t_p=0.013, r=1.37, t_0=0.0031),
    dict(kind=1, P_m=-80.0, t_p=0.02, r=2.0),
    dict(kind=1, P_m=100.0, t_p=0.1, r=1.0, t_0=0.3),  # jumps at 0.1 + 0.1 + 0.1 and ...
    dict(kind=1, P_m=100.0, t_p=0.1, r=2.0, t_0=0.2),  # ... at 0.2 + 2 * 0.1: accumulated times
    dict(kind=2, P_m=60.0, t_0=0.01),
    dict(kind=2, P_m=-60.0, t_0=0.3),  # -0.0 before the onset
    dict(kind=3, w_0=2.0, t_0=0.01),
    dict(kind=3, w_0=-1.5, t_0=0.7),
    dict(kind=4, w_0=3.0, L_g=3.0, V=100.0, t_0=0.005),
    dict(kind=4, w_0=1.0, L_g=25.0, V=125.0, t_0=0.1),
]


class Disturbance:
    """The native FMU through fmpy, with a logger recording (status, message)."""

    def __init__(self, path, params: dict, name: str = "d"):
        self.rs = RawSlave(str(path), name)
        self.s = self.rs.fmu
        self.vr = {v.name: v.valueReference for v in self.rs.md.modelVariables}
        self.s.instantiate(loggingOn=False, callbacks=self.rs.cb)
        self.s.setupExperiment(startTime=0.0)
        self.s.enterInitializationMode()
        for k, v in params.items():
            if k == "kind":
                self.s.setInteger([self.vr[k]], [int(v)])
            else:
                self.s.setReal([self.vr[k]], [float(v)])
        self.s.exitInitializationMode()
        self.t = 0.0

    def out(self) -> tuple:
        return tuple(self.s.getReal([self.vr[o] for o in OUTS]))

    def step(self, h: float) -> None:
        self.s.doStep(currentCommunicationPoint=self.t, communicationStepSize=h)
        self.t = self.t + h  # the glue's time: t + h, as here
        assert self.s.getRealStatus(2) == self.t  # fmi2LastSuccessfulTime

    def close(self):
        self.s.terminate()
        self.s.freeInstance()


# The FMU's start values (its declaration), which loads' defaults are not.
STARTS = {v.name: v.start for v in decl.declaration("Disturbance").by_causality("parameter")}


def split(params):
    """(kind, every other parameter as the FMU has it: given, else its start)."""
    full = {**STARTS, **params}
    return int(full["kind"]), {k: full[k] for k in PARAMS}


def jumps(params) -> list:
    kind, p = split(params)
    t0 = p.get("t_0", 0.0)
    if kind == 1:
        return [t0, t0 + p["r"] * p["t_p"]]
    if kind == 4:
        return [t0, t0 + p["L_g"] / p["V"]]
    return [t0] if kind in (2, 3) else []


def bits(a) -> np.ndarray:
    return np.asarray(a, dtype=float).view(np.int64)


def run(path, params, steps) -> tuple:
    """Outputs at t = 0 and after every step of `steps`; (times, outputs)."""
    d = Disturbance(path, params)
    ts, ys = [d.t], [d.out()]
    for h in steps:
        d.step(h)
        ts.append(d.t)
        ys.append(d.out())
    d.close()
    return np.array(ts), np.array(ys)


def assert_equals_loads(params, ts, ys):
    """Bit for bit for kinds 0..3 (only +, -, *, /: the same operations in the
    same order). Kind 4 takes cos/sin: the FMU's wf_cos/wf_sin (fmu_src/common/
    wf_math.c, below 0.6 ulp) against Python's libm, so the gust columns are held
    to 1e-15 of their amplitudes (w_0, pi w_0 / t_g) and the pulse columns bit for bit."""
    kind, p = split(params)
    f = loads.load_function(kind, **p)
    scalar = np.array([f(float(t)) for t in ts])
    vector = np.array(loads.load(kind, ts, **p)).T
    assert np.array_equal(bits(scalar), bits(vector))  # loads' own two forms (its test)
    if kind != 4:
        assert np.array_equal(bits(ys), bits(scalar)), "native != loads.load_function"
        return
    assert np.array_equal(bits(ys[:, :2]), bits(scalar[:, :2]))
    amp = np.array([abs(p["w_0"]), math.pi * abs(p["w_0"]) * p["V"] / p["L_g"]])
    assert np.all(np.abs(ys[:, 2:] - scalar[:, 2:]) <= 1e-15 * amp), np.abs(ys[:, 2:] - scalar[:, 2:]).max(0)


@pytest.mark.parametrize("params", CASES, ids=lambda p: "-".join(f"{k}{v}" for k, v in p.items()))
def test_every_kind_equals_loads_bit_for_bit_on_fixed_steps(native_fmu, params):
    """1 ms steps over 0.25 s and 0.1 s steps over 1.2 s (accumulated times
    0.1 + 0.1 + ..., which miss 0.3 by an ulp: TIME_TOL puts the jump there)."""
    path = native_fmu("Disturbance")
    for h, n in ((1e-3, 250), (0.1, 12)):
        ts, ys = run(path, params, [h] * n)
        assert_equals_loads(params, ts, ys)
    # the accumulated time really is off the decimal one (the case TIME_TOL is for)
    assert sum([0.1] * 3) != 0.3


@pytest.mark.parametrize(
    "params", [c for c in CASES if c["kind"] != 0], ids=lambda p: "-".join(f"{k}{v}" for k, v in p.items())
)
def test_every_kind_equals_loads_bit_for_bit_within_time_tol_of_the_jumps(native_fmu, params):
    """Variable steps that land at every jump and 2e-9, 1e-9, 5e-10 s either side
    of it (inside and outside TIME_TOL = 1e-9: within it a time counts as the
    jump), and at random times."""
    targets = sorted(
        {e + dt for e in jumps(params) for dt in (-2e-9, -1e-9, -5e-10, 0.0, 5e-10, 1e-9, 2e-9)}
        | set(np.random.default_rng(params["kind"]).uniform(1e-4, 1.0, 40))
    )
    targets = [t for t in targets if t > 0]
    steps = np.diff([0.0] + targets)
    ts, ys = run(native_fmu("Disturbance"), params, steps)
    assert_equals_loads(params, ts, ys)
    # right-continuity, seen from the FMU: within TIME_TOL of a jump the value is
    # the right limit, 2e-9 s before it the left limit (formulas written here)
    kind, p = split(params)
    col = 0 if kind in (1, 2) else 2
    amp = p.get("P_m", 0.0) if kind in (1, 2) else p.get("w_0", 0.0)
    r = p.get("r", 1.0)
    right = {1: [amp, 0.0], 2: [amp], 3: [amp], 4: [0.0, 0.0]}[kind]
    left = {1: [0.0, amp * (1 - r)], 2: [0.0], 3: [0.0], 4: [0.0, 0.0]}[kind]
    for e, r_lim, l_lim in zip(jumps(params), right, left):
        inside = np.abs(ts - e) <= 0.9e-9
        before = np.abs(ts - (e - 2e-9)) <= 1e-12
        assert inside.sum() >= 2 and before.sum() == (1 if e - 2e-9 > 0 else 0)
        tol = 1e-6 * max(1.0, abs(amp))
        assert np.all(np.abs(ys[inside, col] - r_lim) <= tol), (e, ys[inside, col], r_lim)
        assert np.all(np.abs(ys[before, col] - l_lim) <= tol), (e, ys[before, col], l_lim)


def test_values_at_chosen_points_from_the_formulas(native_fmu):
    """Independent of loads: the paper's formulas evaluated here by hand."""
    path = native_fmu("Disturbance")
    # blast P_m (1 - tau/t_p) on [0, t_p): P_m at onset, P_m/2 half way, 0 at t_p
    ts, ys = run(path, dict(kind=1, P_m=150.0, t_p=0.02, r=1.0, t_0=0.005), [0.005, 0.01, 0.01])
    assert ys[0, 0] == 0.0 and ys[1, 0] == 150.0 and ys[3, 0] == 0.0
    assert ys[2, 0] == pytest.approx(75.0, rel=1e-15)
    assert list(ys[:, 1]) == [0.0, -7500.0, -7500.0, 0.0]
    # N-wave r = 2: -P_m just before 2 t_p (left limit), 0 at 2 t_p
    ts, ys = run(path, dict(kind=1, P_m=80.0, t_p=0.02, r=2.0), [0.02, 0.019, 0.001])
    assert ys[1, 0] == 0.0 and ys[2, 0] == pytest.approx(-80.0 * 0.95, rel=1e-14) and ys[3, 0] == 0.0
    # 1-cos gust, t_g = L_g / V = 0.04 s: peak w_0 at t_g/2 with zero slope, slope
    # pi w_0 / t_g at t_g/4 where w = w_0/2
    ts, ys = run(path, dict(kind=4, w_0=3.0, L_g=4.0, V=100.0), [0.01, 0.01, 0.02])
    w0, tg = 3.0, 0.04
    assert ys[1, 2] == pytest.approx(w0 / 2, rel=1e-15) and ys[1, 3] == pytest.approx(math.pi * w0 / tg, rel=1e-15)
    assert ys[2, 2] == pytest.approx(w0, rel=1e-15) and abs(ys[2, 3]) < 1e-13
    assert ys[3, 2] == 0.0 and ys[3, 3] == 0.0  # after the gust (right-continuous)


@pytest.mark.parametrize(
    "params, col",
    [(dict(kind=1, P_m=150.0, t_p=0.02, r=1.6, t_0=0.005), 0), (dict(kind=4, w_0=3.0, L_g=3.0, V=100.0, t_0=0.005), 2)],
)
def test_derivative_outputs_are_the_right_derivatives(native_fmu, params, col):
    """f_b_dot, w_G_dot against central differences of the FMU's own values
    (steps of 1e-6 s around points away from the jumps): independent of the
    derivative formulas."""
    d = Disturbance(native_fmu("Disturbance"), params)
    e = jumps(params)
    eps, worst = 1e-6, 0.0
    for t in np.linspace(e[0] + 1e-4, e[1] - 1e-4, 15):
        d.step(t - eps - d.t)
        y0 = d.out()
        d.step(2 * eps)  # t + eps, from t - eps (the FMU's times)
        y2 = d.out()
        dt = 2 * eps
        fd = (y2[col] - y0[col]) / dt
        slope = max(abs(y0[col + 1]), abs(y2[col + 1]))
        worst = max(worst, abs(fd - 0.5 * (y0[col + 1] + y2[col + 1])) / slope)
    d.close()
    assert worst < 1e-6, worst


# Parameters refused by loads.check_load (kind, bad values) ...
BAD = [
    dict(kind=1, t_p=0.0),
    dict(kind=1, t_p=-1.0),
    dict(kind=1, r=2.5),
    dict(kind=1, r=0.999),
    dict(kind=4, L_g=-1.0),
    dict(kind=4, L_g=0.0),
    dict(kind=4, V=0.0),
    dict(kind=4, V=-5.0),
    dict(kind=4, L_g=1e-300, V=1e300),  # t_g underflows to 0
    dict(kind=4, L_g=1e300, V=1e-300),  # t_g overflows to inf
]
# ... and the same values where the chosen kind does not use them (accepted).
UNUSED = [
    dict(kind=0, t_p=0.0, r=2.5, L_g=-1.0, V=0.0),
    dict(kind=2, t_p=-1.0, r=9.0, L_g=0.0, V=-1.0),
    dict(kind=3, t_p=0.0, r=0.5, L_g=-1.0, V=0.0),
    dict(kind=4, t_p=-1.0, r=3.0, L_g=25.0, V=125.0),
    dict(kind=1, t_p=0.1, r=1.5, L_g=-1.0, V=0.0),
]


def refused(path, params):
    """Set params in initialization mode and exit it; (status of the first call
    that failed, or 0, and the messages logged).  A non-finite value is refused
    by fmi2SetReal already, the other checks by fmi2ExitInitializationMode."""
    from fmpy.fmi1 import FMICallException

    rs = RawSlave(str(path), "bad")
    s = rs.fmu
    vr = {v.name: v.valueReference for v in rs.md.modelVariables}
    s.instantiate(loggingOn=False, callbacks=rs.cb)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    status = 0
    try:
        for k, v in params.items():
            if k == "kind":
                s.setInteger([vr[k]], [int(v)])
            else:
                s.setReal([vr[k]], [float(v)])
        s.exitInitializationMode()
    except FMICallException as e:
        status = int(e.status)
    s.freeInstance()
    return status, [m for st, m in rs.log]


@pytest.mark.parametrize("bad", BAD, ids=str)
def test_bad_parameters_are_refused_with_loads_message(native_fmu, bad):
    kind, p = split(bad)
    with pytest.raises(ValueError) as e:
        loads.check_load(kind, **p)
    status, log = refused(native_fmu("Disturbance"), bad)
    assert status == 3  # fmi2Error
    assert any(str(e.value) in m and "fmi2ExitInitializationMode" in m for m in log), (str(e.value), log)
    given = [k for k in bad if k != "kind"]
    name = given[0] if len(given) == 1 else "t_g"
    assert any(f"{name} = " in m for m in log)


@pytest.mark.parametrize("params", UNUSED, ids=str)
def test_parameters_the_kind_does_not_use_are_not_checked(native_fmu, params):
    kind, p = split(params)
    loads.check_load(kind, **p)  # loads accepts them ...
    ts, ys = run(native_fmu("Disturbance"), params, [0.05] * 10)
    assert_equals_loads(params, ts, ys)  # ... and so does the FMU


@pytest.mark.parametrize(
    "bad, needle",
    [
        (dict(kind=9), "kind = 9"),
        (dict(kind=-1), "kind = -1"),
        (dict(kind=1, P_m=math.nan), "P_m = nan"),
        (dict(kind=4, w_0=math.inf), "w_0 = inf"),
        (dict(kind=2, t_0=-math.inf), "t_0 = -inf"),
        # the declaration's finiteness covers parameters the kind does not use too
        # (loads would accept these: the one intended difference)
        (dict(kind=3, P_m=math.nan), "P_m = nan"),
        (dict(kind=2, L_g=math.inf), "L_g = inf"),
    ],
)
def test_declared_checks_kind_choices_and_finiteness(native_fmu, bad, needle):
    status, log = refused(native_fmu("Disturbance"), bad)
    assert status == 3
    assert any(needle in m for m in log), log
