"""The native Actuator FMU (fmu_src/Actuator: flap servo with position and rate
limits) against three oracles that share none of its code:

(a) no limits: the textbook closed-form step and ramp responses of a second-order
    system (underdamped, critically damped, overdamped), to 1e-12 of the scale;
(b) with limits: the Python reference wingflap.physics.actuator (expm + brentq, its own
    implementation of the same semantics) to 1e-12, and both against an
    independent hybrid simulation here: scipy.integrate.solve_ivp (DOP853,
    rtol = 1e-12, atol = 1e-12 of the scale) with terminal event functions for
    every mode change, restarted at every kink of the command, to 1e-9 of the
    scale (measured: about 2e-11);
(c) step-size independence: 1 ms and 0.1 ms communication steps (and random
    steps) give the same states at common times, to 1e-12 of the scale;
(d) bad parameters refused with fmi2Error and a message naming them.
Scales: u_max (else the command's peak) for u, u_dot_max (else the peak rate) for
u_dot.  Commands are piecewise linear with their kinks on the communication grid,
i.e. exactly what first-order hold (fmi2SetRealInputDerivatives) passes.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from raw_fmi import RawSlave
from scipy.integrate import solve_ivp

from wingflap.physics import actuator

H = 1e-3
WN = actuator.DEFAULTS["omega_n"]  # 2 pi 25 Hz
REAL = actuator.REALISTIC  # u_max 20 N.m/m, u_dot_max 1000 N.m/m/s


# ------------------------------------------------------------------ drivers


class Servo:
    """The native FMU through fmpy, with a logger recording (status, message)."""

    def __init__(self, path, params: dict, name: str = "act"):
        from fmpy.fmi1 import FMICallException

        self.rs = RawSlave(str(path), name)
        self.s = self.rs.fmu
        self.vr = {v.name: v.valueReference for v in self.rs.md.modelVariables}
        self.s.instantiate(loggingOn=False, callbacks=self.rs.cb)
        self.s.setupExperiment(startTime=0.0)
        self.s.enterInitializationMode()
        self.status = 0
        try:
            for k, v in params.items():
                self.s.setReal([self.vr[k]], [float(v)])
            self.s.exitInitializationMode()
        except FMICallException as e:
            self.status = int(e.status)
        self.t = 0.0

    def out(self):
        return tuple(self.s.getReal([self.vr["u"], self.vr["u_dot"]]))

    def step(self, c0, c1, h):
        self.s.setReal([self.vr["u_c"]], [float(c0)])
        self.s.setRealInputDerivatives([self.vr["u_c"]], [1], [float(c1)])
        self.s.doStep(currentCommunicationPoint=self.t, communicationStepSize=float(h))
        self.t = self.t + h
        return self.out()

    def close(self):
        self.s.freeInstance()


class Command:
    """Piecewise-linear command: c0[j] + c1[j] (t - knots[j]) on [knots[j], knots[j+1])."""

    def __init__(self, knots, c0, c1):
        self.knots, self.c0, self.c1 = list(map(float, knots)), list(map(float, c0)), list(map(float, c1))

    def piece(self, t):
        """Index of the piece holding t (a time within 1e-12 s of a knot: the later piece)."""
        return max(int(np.searchsorted(self.knots, t + 1e-12, side="right")) - 1, 0)

    def at(self, t):
        """(value, slope) of the piece that starts at or before t (right-continuous)."""
        j = self.piece(t)
        return self.c0[j] + self.c1[j] * (t - self.knots[j]), self.c1[j]

    @staticmethod
    def steps(times, values, end):
        return Command(list(times) + [end], values, [0.0] * len(values))

    @staticmethod
    def linear_samples(t, values):
        """First-order hold of samples at the grid t (a kink at every sample)."""
        c1 = np.diff(values) / np.diff(t)
        return Command(t, values[:-1], c1)


def grid(end, h):
    """Communication times t_k = t_{k-1} + h (accumulated, as a master makes them)."""
    t = [0.0]
    while t[-1] < end - h / 2:
        t.append(t[-1] + h)
    return np.array(t)


def refine(t, n):
    """n points per interval of t, with t itself kept exactly (t[k] + j (t[k+1] - t[k]) / n)."""
    sub = [t[k] + j * (t[k + 1] - t[k]) / n for k in range(len(t) - 1) for j in range(n)]
    return np.array(sub + [t[-1]])


def run_native(path, params, cmd: Command, t):
    a = Servo(path, params)
    assert a.status == 0
    y = [a.out()]
    for k in range(len(t) - 1):
        c0, c1 = cmd.at(t[k])
        y.append(a.step(c0, c1, t[k + 1] - t[k]))
    a.close()
    y = np.array(y)
    return y[:, 0], y[:, 1]


def run_reference(params, cmd: Command, t):
    act = actuator.Actuator(**params)
    y = [(0.0, 0.0)]
    for k in range(len(t) - 1):
        c0, c1 = cmd.at(t[k])
        y.append(act.step(c0, c1, t[k + 1] - t[k]))
    y = np.array(y)
    return y[:, 0], y[:, 1], act.events


# ----------------------------------------------- (a) closed-form responses


def step_response(wn, z, t):
    """Unit step from rest: (y, y') of y'' + 2 z wn y' + wn^2 y = wn^2."""
    if z < 1:
        wd, e = wn * math.sqrt(1 - z * z), np.exp(-z * wn * t)
        return (
            1 - e * (np.cos(wd * t) + z / math.sqrt(1 - z * z) * np.sin(wd * t)),
            wn / math.sqrt(1 - z * z) * e * np.sin(wd * t),
        )
    if z == 1:
        e = np.exp(-wn * t)
        return 1 - e * (1 + wn * t), wn * wn * t * e
    r = math.sqrt(z * z - 1)
    p1, p2 = wn * (z - r), wn * (z + r)
    return (
        1 - (p2 * np.exp(-p1 * t) - p1 * np.exp(-p2 * t)) / (p2 - p1),
        p1 * p2 * (np.exp(-p1 * t) - np.exp(-p2 * t)) / (p2 - p1),
    )


def ramp_response(wn, z, t):
    """Unit ramp u_c = t from rest: (y, y'); y' is the step response."""
    if z < 1:
        wd, e = wn * math.sqrt(1 - z * z), np.exp(-z * wn * t)
        y = t - 2 * z / wn + e * (2 * z / wn * np.cos(wd * t) + (2 * z * z - 1) / wd * np.sin(wd * t))
    elif z == 1:
        y = t - 2 / wn + (2 / wn + t) * np.exp(-wn * t)
    else:
        r = math.sqrt(z * z - 1)
        p1, p2 = wn * (z - r), wn * (z + r)
        y = t - 2 * z / wn + (p2 * p2 * np.exp(-p1 * t) - p1 * p1 * np.exp(-p2 * t)) / (p1 * p2 * (p2 - p1))
    return y, step_response(wn, z, t)[0]


@pytest.mark.parametrize("zeta", [0.3, 0.7, 1.0, 2.0])
def test_no_limits_step_and_ramp_equal_the_closed_form(native_fmu, zeta):
    """Step of 10 N.m/m and ramp of 500 N.m/m/s, 0.2 s at 1 ms: native FMU and
    Python reference against the textbook solutions, |error| <= 1e-12 of the
    scale (peak |u|, peak |u_dot|)."""
    path, t = native_fmu("Actuator"), grid(0.2, H)
    p = dict(omega_n=WN, zeta=zeta)
    worst = 0.0
    for amp, slope, form in ((10.0, 0.0, step_response), (0.0, 500.0, ramp_response)):
        cmd = Command([0.0, 1.0], [amp], [slope])
        y, yd = form(WN, zeta, t)
        k = amp if amp else slope
        y, yd = k * y, k * yd
        su, sv = np.abs(y).max(), np.abs(yd).max()
        for u, v in (run_native(path, p, cmd, t), run_reference(p, cmd, t)[:2]):
            err = max(np.abs(u - y).max() / su, np.abs(v - yd).max() / sv)
            worst = max(worst, err)
    assert worst <= 1e-12, worst


# ------------------------------------------------ (b) the hybrid oracle


def oracle(params, cmd: Command, t_out, rtol=1e-12, scale=(1.0, 1.0)):
    """The servo's hybrid semantics, integrated by solve_ivp (DOP853) with a
    terminal event for every mode change, restarted at every kink of the command.
    Returns (u, u_dot) at t_out and the events [(t, new mode)]."""
    wn, z = params["omega_n"], params["zeta"]
    U = params.get("u_max", 0.0) or math.inf
    R = params.get("u_dot_max", 0.0) or math.inf
    atol = [rtol * scale[0], rtol * scale[1]]
    y, mode, out, events = np.zeros(2), 0, {}, []
    t_out = np.asarray(t_out)

    def terminal(f, direction):
        f.terminal, f.direction = True, direction
        return f

    for j in range(len(cmd.knots) - 1):
        ta, tb = cmd.knots[j], cmd.knots[j + 1]
        if ta >= t_out[-1]:
            break
        c0, c1 = cmd.c0[j], cmd.c1[j]

        def uc(t):
            return c0 + c1 * (t - ta)

        def a_free(t, u, v):
            return wn * wn * (uc(t) - u) - 2 * z * wn * v

        t, knot = ta, True
        while True:
            u, v = y
            # Mode decisions at a kink (the command may have jumped there) and on
            # reaching the position limit (the command may already be inside);
            # every other change is an event of the integration.
            if knot and mode == 0:
                for s in (1, -1):
                    if s * u >= U and s * v > 0:
                        mode, y = 2 * s, np.array([s * U, 0.0])
                        events.append((t, mode))
                        break
                    if s * v >= R and s * a_free(t, u, v) > 0:
                        mode, y = s, np.array([u, s * R])
                        events.append((t, mode))
                        break
            elif knot and abs(mode) == 1 and mode * a_free(t, u, mode * R) < 0:
                mode = 0
                events.append((t, 0))
            if abs(mode) == 2 and (mode // 2) * uc(t) < U:
                mode = 0
                events.append((t, 0))
            knot = False
            if mode == 0:
                evs, names = [], []
                for s in (1, -1):
                    if U < math.inf:
                        evs.append(terminal(lambda t, y, s=s: s * y[0] - U, 1))
                        names.append(2 * s)
                    if R < math.inf:
                        evs.append(terminal(lambda t, y, s=s: s * y[1] - R, 1))
                        names.append(s)

                def f(t, y):
                    return [y[1], a_free(t, y[0], y[1])]
            elif abs(mode) == 1:
                s = mode
                evs = [terminal(lambda t, y, s=s: s * a_free(t, y[0], s * R), -1)]
                names = [0]
                if U < math.inf:
                    evs.append(terminal(lambda t, y, s=s: s * y[0] - U, 1))
                    names.append(2 * s)

                def f(t, y, s=s):
                    return [s * R, 0.0]
            else:
                s = mode // 2
                evs, names = [terminal(lambda t, y, s=s: s * uc(t) - U, -1)], [0]

                def f(t, y):
                    return [0.0, 0.0]

            sol = solve_ivp(f, (t, tb), y, method="DOP853", rtol=rtol, atol=atol, events=evs, dense_output=True)
            t_end = sol.t[-1]
            for tt in t_out[(t_out >= t) & (t_out <= t_end)]:
                out[float(tt)] = sol.sol(tt)
            y = sol.y[:, -1].copy()
            if sol.status != 1:
                break
            mode = names[next(i for i, te in enumerate(sol.t_events) if len(te))]
            if abs(mode) == 2:
                y = np.array([math.copysign(U, mode), 0.0])
            elif abs(mode) == 1:
                y[1] = mode * R
            t = t_end
            events.append((t, mode))
    res = np.array([out[float(tt)] for tt in t_out])
    return res[:, 0], res[:, 1], events


def scales(params, cmd, v_peak):
    su = params.get("u_max") or max(abs(c) for c in cmd.c0)
    return su, params.get("u_dot_max") or v_peak


def step_cmd(a, b, t_switch=0.1, end=1.0):
    return Command.steps([0.0, t_switch], [a, b], end)


def trapezoid():
    """Ramps steeper than REAL's rate limit and plateaus beyond its position limit."""
    knots = [0.0, 0.02, 0.08, 0.10, 0.16, 0.18, 1.0]
    values = [0.0, 40.0, 40.0, -40.0, -40.0, 0.0, 0.0]
    c1 = [(values[i + 1] - values[i]) / (knots[i + 1] - knots[i]) for i in range(len(knots) - 1)]
    return Command(knots, values[:-1], c1)


def sine(t):
    """30 N.m/m at the flutter frequency (33 rad/s), sampled at t, first-order hold."""
    return Command.linear_samples(t, 30.0 * np.sin(33.0 * t))


LIMITED = {
    "rate": (dict(omega_n=WN, zeta=0.7, u_dot_max=500.0), step_cmd(30.0, -25.0), {1, -1}),
    "position": (dict(omega_n=WN, zeta=0.7, u_max=20.0), step_cmd(30.0, -25.0), {2, -2}),
    "position-overshoot": (dict(omega_n=100.0, zeta=0.3, u_max=20.0), step_cmd(18.0, -18.0), {2, -2}),
    "both-step": (
        dict(omega_n=WN, zeta=0.7, u_max=REAL["u_max"], u_dot_max=REAL["u_dot_max"]),
        step_cmd(30.0, -25.0),
        {1, -1, 2, -2},
    ),
    "both-overdamped": (dict(omega_n=WN, zeta=2.0, u_max=15.0, u_dot_max=800.0), step_cmd(30.0, -25.0), {1, -1, 2, -2}),
    "both-critical": (dict(omega_n=WN, zeta=1.0, u_max=15.0, u_dot_max=800.0), step_cmd(30.0, -25.0), {1, -1, 2, -2}),
    "both-trapezoid": (dict(REAL), trapezoid(), {1, -1, 2, -2}),
}


@pytest.mark.parametrize("case", list(LIMITED) + ["both-sine"])
def test_limits_native_equals_reference_and_both_equal_the_ode_oracle(native_fmu, case):
    """Native vs Python reference <= 1e-12 of the scale; both vs solve_ivp with
    events <= 1e-9 of the scale; the case visits the limits it is named after."""
    t = grid(0.3, H)
    if case == "both-sine":
        params, cmd, visits = dict(REAL), sine(t), {1, -1, 2, -2}
    else:
        params, cmd, visits = LIMITED[case]
    un, vn = run_native(native_fmu("Actuator"), params, cmd, t)
    ur, vr, events = run_reference(params, cmd, t)
    su, sv = scales(params, cmd, np.abs(vr).max())
    uo, vo, oevents = oracle(params, cmd, t, scale=(su, sv))
    assert visits <= {new for _, _, new in events}, events
    assert visits <= {new for _, new in oevents}, oevents
    e_ref = max(np.abs(un - ur).max() / su, np.abs(vn - vr).max() / sv)
    e_ora = max(
        np.abs(un - uo).max() / su, np.abs(vn - vo).max() / sv, np.abs(ur - uo).max() / su, np.abs(vr - vo).max() / sv
    )
    assert e_ref <= 1e-12, e_ref
    assert e_ora <= 1e-9, e_ora
    # the limits hold at every communication point
    if params.get("u_max"):
        assert np.abs(un).max() <= params["u_max"]
    if params.get("u_dot_max"):
        assert np.abs(vn).max() <= params["u_dot_max"]


def test_reference_event_times_equal_the_oracle_s():
    """Every mode change of the Python reference (brentq on the exact solution)
    against the oracle's (solve_ivp's event location), within 1e-11 s
    (measured 3e-15 s)."""
    params, cmd, _ = LIMITED["both-step"]
    t = grid(0.3, H)
    _, _, events = run_reference(params, cmd, t)
    _, _, oevents = oracle(params, cmd, t, scale=(20.0, 1000.0))
    ours = [(te, new) for te, _, new in events]
    assert [m for _, m in ours] == [m for _, m in oevents]
    assert max(abs(a - b) for (a, _), (b, _) in zip(ours, oevents)) < 1e-11


# ---------------------------------------------- (c) step-size independence


@pytest.mark.parametrize("case", ["both-trapezoid", "both-sine", "rate", "position-overshoot"])
def test_states_do_not_depend_on_the_communication_step(native_fmu, case):
    """1 ms and 0.1 ms steps (the same piecewise-linear command): the same states
    at the common times (every 10th fine point) to 1e-12 of the scale."""
    path = native_fmu("Actuator")
    coarse = grid(0.3, H)
    fine = refine(coarse, 10)
    if case == "both-sine":
        params, cmd = dict(REAL), sine(coarse)
    else:
        params, cmd, _ = LIMITED[case]
    uc, vc = run_native(path, params, cmd, coarse)
    uf, vf = run_native(path, params, cmd, fine)
    su, sv = scales(params, cmd, np.abs(vc).max())
    assert np.array_equal(fine[::10], coarse)
    err = max(np.abs(uf[::10] - uc).max() / su, np.abs(vf[::10] - vc).max() / sv)
    assert err <= 1e-12, err


@pytest.mark.parametrize("case", ["position-overshoot", "both-step", "sine-real", "sine-overdamped"])
def test_long_steps_span_several_limit_events(native_fmu, case):
    """50 ms steps (longer than half a servo period pi/omega: the search cuts them
    into pieces; mode changes inside the steps) against 1 ms steps at the
    common times, 1e-12 of the scale. Commands: the step cases' (jump at 0.1 s),
    or a 30 N.m/m sine at 33 rad/s sampled every 50 ms (first-order hold): kinks
    on both grids."""
    path = native_fmu("Actuator")
    coarse = grid(0.3, 0.05)
    fine = refine(coarse, 50)
    if case.startswith("sine"):
        params = dict(REAL) if case == "sine-real" else dict(omega_n=WN, zeta=2.0, u_max=15.0, u_dot_max=800.0)
        cmd = Command.linear_samples(coarse, 30.0 * np.sin(33.0 * coarse))
    else:
        params, cmd, _ = LIMITED[case]
    uf, vf = run_native(path, params, cmd, fine)
    uc, vc = run_native(path, params, cmd, coarse)
    _, _, events = run_reference(params, cmd, coarse)
    inside = [te for te, _, _ in events if np.min(np.abs(coarse - te)) > 1e-9]
    assert len(inside) >= 3  # mode changes inside the long steps
    su, sv = scales(params, cmd, np.abs(vf).max())
    err = max(np.abs(uf[::50] - uc).max() / su, np.abs(vf[::50] - vc).max() / sv)
    assert err <= 1e-12, err


def test_random_steps_equal_the_reference_and_the_oracle(native_fmu):
    """Steps of 0.05 to 3 ms (limit events anywhere inside them): native vs
    reference <= 1e-12, vs the oracle <= 1e-9 of the scale."""
    rng = np.random.default_rng(3)
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(5e-5, 3e-3, 150))])
    params, cmd, _ = LIMITED["both-step"]
    cmd = Command.steps([0.0, t[60]], [30.0, -25.0], 1.0)  # the jump on a communication point
    un, vn = run_native(native_fmu("Actuator"), params, cmd, t)
    ur, vr, _ = run_reference(params, cmd, t)
    uo, vo, _ = oracle(params, cmd, t, scale=(20.0, 1000.0))
    assert max(np.abs(un - ur).max() / 20.0, np.abs(vn - vr).max() / 1000.0) <= 1e-12
    assert max(np.abs(un - uo).max() / 20.0, np.abs(vn - vo).max() / 1000.0) <= 1e-9


# ------------------------------------------------------- FMI behaviour


def test_outputs_are_states_and_survive_an_fmu_state_restore(native_fmu):
    """No feedthrough: setting u_c changes nothing until a step. A state saved
    in the rate-limited mode continues bit for bit after a restore."""
    params, cmd, _ = LIMITED["both-step"]
    a = Servo(native_fmu("Actuator"), params)
    assert a.out() == (0.0, 0.0)
    a.s.setReal([a.vr["u_c"]], [30.0])
    assert a.out() == (0.0, 0.0)
    for _ in range(5):
        a.step(30.0, 0.0, H)
    assert a.out()[1] == 1000.0  # on the rate limit
    state = a.s.getFMUstate()
    t_saved = a.t
    first = [a.step(30.0, 0.0, H) for _ in range(40)]
    a.s.setFMUstate(state)
    a.t = t_saved
    again = [a.step(30.0, 0.0, H) for _ in range(40)]
    assert first == again
    assert first[-1][0] == 20.0 and first[-1][1] == 0.0  # then on the position limit
    a.s.freeFMUstate(state)
    a.close()


def test_zero_limits_mean_none(native_fmu):
    """u_max = u_dot_max = 0 is the unlimited servo (bit for bit the same run as
    the defaults, whose limits are 0) and overshoots any value a limit would cap."""
    path, t = native_fmu("Actuator"), grid(0.1, H)
    cmd = step_cmd(30.0, 30.0)
    u0, v0 = run_native(path, {}, cmd, t)
    u1, v1 = run_native(path, dict(u_max=0.0, u_dot_max=0.0), cmd, t)
    assert np.array_equal(u0, u1) and np.array_equal(v0, v1)
    assert u0.max() > 30.0 and v0.max() > 1000.0


# --------------------------------------------------- (d) bad parameters

BAD = [
    (dict(omega_n=0.0), "omega_n"),
    (dict(omega_n=-1.0), "omega_n"),
    (dict(zeta=0.0), "zeta"),
    (dict(zeta=-0.5), "zeta"),
    (dict(u_max=-1.0), "u_max"),
    (dict(u_dot_max=-2.0), "u_dot_max"),
    (dict(omega_n=1e200), "omega_n"),
    (dict(zeta=1e300), "zeta"),
]


@pytest.mark.parametrize("bad, name", BAD, ids=str)
def test_bad_parameters_are_refused_naming_them(native_fmu, bad, name):
    a = Servo(native_fmu("Actuator"), bad, name="bad")
    assert a.status == 3  # fmi2Error
    msgs = [m for _, m in a.rs.log]
    assert any(f"{name} = " in m and "fmi2ExitInitializationMode" in m for m in msgs), msgs
    a.close()
    with pytest.raises(ValueError, match=name):
        actuator.check_parameters(**{**actuator.DEFAULTS, **bad})


@pytest.mark.parametrize("name", ["omega_n", "zeta", "u_max", "u_dot_max"])
def test_non_finite_parameters_are_refused(native_fmu, name):
    a = Servo(native_fmu("Actuator"), {name: math.nan}, name="nan")
    assert a.status == 3
    assert any(f"{name} = nan" in m for _, m in a.rs.log)
    a.close()
    with pytest.raises(ValueError, match=name):
        actuator.check_parameters(**{**actuator.DEFAULTS, name: math.nan})


def test_simulate_is_the_stepping_loop():
    """actuator.simulate against Actuator.step in a loop (a wiring check: the same code)."""
    params, cmd, _ = LIMITED["both-step"]
    t = grid(0.15, H)
    c = np.array([cmd.at(x) for x in t])
    u, v, mode = actuator.simulate(t, c[:, 0], c[:, 1], **params)
    ur, vr, _ = run_reference(params, cmd, t)
    assert np.array_equal(u, ur) and np.array_equal(v, vr)
    assert set(mode) >= {1, 2}
