"""The native FLC FMU (fmu_src/FLC/model.c) against the Python law and independent oracles.

The C code evaluates the centroid in closed form (grid sums of clipped triangles
and their overlaps, docs/models/FLC.md); the references evaluate the aggregate
on all 601 points:

- control.FuzzyController / flc_inference (numpy, the law's definition):
  equal to 1e-12 sc3 on random inputs, on set boundaries (+-1 ulp) and clipping;
- scikit-fuzzy's control system built from the same sets, rules, min-max and
  centroid on the same universe (a separate implementation of Mamdani);
- closed-form properties of the surface (odd, symmetric, |u| <= sc3 reached,
  sign(u) = -sign(e1 + e2), monotone along axes and diagonal);
- tunable scalings between steps, refused values;
- a closed loop with the native plant at V_F, compared with the linearisation
  (eigenvalues of the plant under velocity feedback with the FLC's slope).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from raw_fmi import RawSlave

from wingflap.physics import control, model

H = 1e-3  # communication step (s)
DEFAULT = (0.2, 0.2, 20.0)  # the declared starts of sc1 (s/m), sc2 (s/rad), sc3 (N.m/m)


# ------------------------------------------------------------------ helpers


class Fmu:
    """An instantiated FMU in step mode with name-based access (fmpy)."""

    def __init__(self, path, name: str, params: dict | None = None, unzipped: str | None = None):
        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.slave = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=unzipped or extract(str(path)),
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.slave.instantiate()
        self.slave.setupExperiment(startTime=0.0)
        self.slave.enterInitializationMode()
        for k, v in (params or {}).items():
            self.set(k, v)
        self.slave.exitInitializationMode()
        self.time = 0.0

    def set(self, name: str, value: float):
        self.slave.setReal([self.vr[name]], [float(value)])

    def get(self, names) -> np.ndarray:
        return np.array(self.slave.getReal([self.vr[n] for n in names]))

    def step(self):
        self.slave.doStep(currentCommunicationPoint=self.time, communicationStepSize=H)
        self.time += H

    def close(self):
        self.slave.terminate()
        self.slave.freeInstance()


class Flc(Fmu):
    def u(self, h_dot, alpha_dot) -> np.ndarray:
        """u (N.m/m) for each pair of inputs (m/s, rad/s), one set + get per pair."""
        vin, vu = [self.vr["h_dot"], self.vr["alpha_dot"]], [self.vr["u"]]
        s = self.slave
        out = []
        for h, a in zip(np.ravel(h_dot), np.ravel(alpha_dot)):
            s.setReal(vin, [float(h), float(a)])
            out.append(s.getReal(vu)[0])
        return np.array(out).reshape(np.shape(h_dot))


def reference(sc, h_dot, alpha_dot) -> np.ndarray:
    """control.FuzzyController(sc1, sc2, sc3)(h_dot, alpha_dot), in chunks (the
    601-point numpy inference holds n x 5 x 601 arrays)."""
    f = control.FuzzyController(*sc)
    h, a = np.ravel(h_dot), np.ravel(alpha_dot)
    out = np.concatenate([np.atleast_1d(f(h[i : i + 1000], a[i : i + 1000])) for i in range(0, h.size, 1000)])
    return out.reshape(np.shape(h_dot))


@pytest.fixture(scope="module")
def flc_path(native_fmu):
    return native_fmu("FLC")


@pytest.fixture(scope="module")
def unzipped(flc_path):
    return extract(str(flc_path))


@pytest.fixture()
def unit(flc_path, unzipped):
    """An FLC with sc1 = sc2 = sc3 = 1: u = -z(h_dot, alpha_dot)."""
    f = Flc(flc_path, "unit", {"sc1": 1.0, "sc2": 1.0, "sc3": 1.0}, unzipped)
    yield f
    f.close()


def boundary_values() -> np.ndarray:
    """Scaled inputs on and around every breakpoint of the memberships and the
    clipping: multiples of 1/8 in [-1.25, 1.25] (set centres, crossings at +-1/4
    and +-3/4, clip at +-1), each also 1 ulp either side, and far outside."""
    e = np.arange(-10, 11) / 8.0
    e = np.concatenate([e, np.nextafter(e, -np.inf), np.nextafter(e, np.inf), [-1e300, 1e300, 1e-300, -1e-300]])
    return np.unique(e)  # sorted; the set is symmetric, so e[::-1] == -e


# ------------------------------------------------------------------ the law


@pytest.mark.parametrize("sc", [DEFAULT, (1.0, 1.0, 1.0), (-0.7, 3.0, 5.0), (1e-3, 50.0, 1e4), (4.0, -0.05, 0.0)])
def test_equals_the_python_law_on_random_inputs(flc_path, unzipped, sc):
    """u = control.FuzzyController(sc1, sc2, sc3)(h_dot, alpha_dot) to 1e-12 sc3
    (measured < 1e-15 sc3) on inputs from inside to outside the clip range;
    negative input scalings flip the sign of an input; sc3 = 0 gives u = 0."""
    rng = np.random.default_rng(2)
    n = 1500
    # scaled inputs e = sc h uniform over [-1.3, 1.3], plus a log-spread of sizes
    e = np.concatenate(
        [rng.uniform(-1.3, 1.3, (n, 2)), rng.choice([-1, 1], (n, 2)) * 10.0 ** rng.uniform(-8, 2, (n, 2))]
    )
    h, a = e[:, 0] / sc[0], e[:, 1] / sc[1]
    f = Flc(flc_path, "random", dict(zip(("sc1", "sc2", "sc3"), sc)), unzipped)
    u = f.u(h, a)
    f.close()
    ref = reference(sc, h, a)
    assert np.all(np.isfinite(u))
    assert np.max(np.abs(u - ref)) <= 1e-12 * sc[2]
    if sc[2] == 0:
        assert np.all(u == 0)


def test_equals_the_python_law_on_set_boundaries_and_clipping(unit):
    """Every pair of breakpoint values (and +-1 ulp, and clipped far-out inputs):
    the closed form and the 601-point trapezoid agree there too (the law is
    continuous; a breakpoint rounded across a grid point changes nothing).
    Measured max 3.3e-16."""
    e = boundary_values()
    E1, E2 = np.meshgrid(e, e, indexing="ij")
    u = unit.u(E1, E2)
    assert np.max(np.abs(u - reference((1.0, 1.0, 1.0), E1, E2))) <= 1e-12


@pytest.fixture(scope="module")
def skfuzzy_system():
    """The same FLC in scikit-fuzzy's control API: five trimf sets on inputs and
    output, the 25 rules of FLC_RULES (AND = min, aggregation max), centroid on
    control.FLC_UNIVERSE (built as in tests/test_controllers.py)."""
    skfuzzy = pytest.importorskip("skfuzzy")
    from skfuzzy import control as ctrl

    e = np.linspace(-1, 1, 401)
    e1 = ctrl.Antecedent(e, "e1")
    e2 = ctrl.Antecedent(e, "e2")
    z = ctrl.Consequent(control.FLC_UNIVERSE, "z", defuzzify_method="centroid")
    for var in (e1, e2, z):
        for name, c in zip(control.FLC_SETS, control.FLC_CENTRES):
            var[name] = skfuzzy.trimf(var.universe, [c - 0.5, c, c + 0.5])
    rules = [
        ctrl.Rule(e1[a] & e2[b], z[control.FLC_SETS[control.FLC_RULES[i, j]]])
        for i, a in enumerate(control.FLC_SETS)
        for j, b in enumerate(control.FLC_SETS)
    ]
    return ctrl.ControlSystemSimulation(ctrl.ControlSystem(rules))


def test_agrees_with_scikit_fuzzy(unit, skfuzzy_system):
    """z = -u (sc = 1) against skfuzzy's ControlSystemSimulation on a 5 x 5 grid
    and on breakpoints, within the pythonfmu test's 2e-3 (measured: 2.4e-6 off
    the breakpoints, 1e-15 on them).  skfuzzy costs ~10-100 ms a call: few points."""
    g = np.linspace(-0.95, 0.95, 5)
    pts = [(x, y) for x in g for y in g] + [(1.0, 1.0), (-1.0, 0.5), (0.25, -0.75), (0.5, 0.0), (-0.25, -0.25)]
    worst = 0.0
    for x, y in pts:
        skfuzzy_system.input["e1"], skfuzzy_system.input["e2"] = x, y
        skfuzzy_system.compute()
        worst = max(worst, abs(skfuzzy_system.output["z"] - (-unit.u(x, y))))
    assert worst < 2e-3


def test_control_surface_properties(unit):
    """Closed-form facts of the rule base, on an 81 x 81 grid of e in [-1, 1] and
    on the breakpoints: odd and symmetric exactly (the C code is odd and symmetric
    by construction), |u| <= sc3 with |u| = sc3 exactly at the corners (only PB
    or NB fires, at full strength: centroid +-1), u = 0 exactly on e2 = -e1,
    sign(u) = -sign(e1 + e2) (never the wrong sign; u = 0 where |e1 + e2| is below
    the memberships' rounding, ~1e-16), u decreasing along the axes, non-increasing
    along the diagonal."""
    for e in (np.arange(-40, 41) / 40, boundary_values()):  # e[::-1] == -e exactly
        assert np.array_equal(e[::-1], -e)
        E1, E2 = np.meshgrid(e, e, indexing="ij")
        u = unit.u(E1, E2)
        assert np.array_equal(u, -u[::-1, ::-1])  # odd: e is symmetric about 0
        assert np.array_equal(u, u.T)  # symmetric in (e1, e2)
        assert np.all(np.abs(u) <= 1.0)
        s = np.clip(E1, -1, 1) + np.clip(E2, -1, 1)
        assert np.all(u * s <= 0) and np.all(u[s == 0] == 0)
        big = np.abs(s) > 1e-12  # below ~1e-16 rounding of the memberships gives u = 0
        assert np.all(np.sign(u[big]) == -np.sign(s[big]))
    assert unit.u(1.0, 1.0) == -1.0 and unit.u(-1.0, -1.0) == 1.0 and unit.u(7.0, 3.0) == -1.0
    e = np.arange(-100, 101) / 100
    zero = np.zeros_like(e)
    for along in (unit.u(e, zero), unit.u(zero, e)):
        assert np.all(np.diff(along) < 0)
    diagonal = unit.u(e, e)  # saturated (only PB or NB fires) for |e| >= 1/2
    assert np.all(np.diff(diagonal) <= 0) and np.all(diagonal[np.abs(e) >= 0.5] == -np.sign(e[np.abs(e) >= 0.5]))


def test_sign_holds_for_small_sums(unit):
    """sign(u) = -sign(e1 + e2) for |e1 + e2| from 1e-12 up, near the anti-diagonal
    anywhere and near the origin; never the wrong sign for smaller sums (where
    the rounding of the memberships, ~1e-16, may give u = 0)."""
    rng = np.random.default_rng(5)
    e1 = rng.uniform(-1, 1, 400)
    d = rng.choice([-1, 1], 400) * 10.0 ** rng.uniform(-12, -1, 400)
    e2 = -e1 + d
    assert np.all(np.abs(e1 + e2) > 0.9e-12)
    u = unit.u(e1, e2)
    assert np.all(np.sign(u) == -np.sign(e1 + e2))
    small = rng.choice([-1, 1], (400, 2)) * 10.0 ** rng.uniform(-12, -1, (400, 2))
    u = unit.u(small[:, 0], small[:, 1])
    assert np.all(np.sign(u) == -np.sign(small[:, 0] + small[:, 1]))
    tiny = rng.choice([-1, 1], (200, 2)) * 10.0 ** rng.uniform(-320, -12, (200, 2))
    u = unit.u(tiny[:, 0], tiny[:, 1])
    assert np.all(u * (tiny[:, 0] + tiny[:, 1]) <= 0)


# ------------------------------------------------------------------ the FMU


def test_tunable_scalings_changed_between_steps_take_effect(flc_path, unzipped):
    """sc1, sc2, sc3 set in step mode: the next u is the law with the new values;
    setting the old values back gives the old u bit for bit (no hidden state)."""
    f = Flc(flc_path, "tune", {}, unzipped)
    h, a = 0.8, -1.7
    sc = list(DEFAULT)
    f.step()
    first = f.u(h, a)
    assert first == pytest.approx(reference(sc, h, a), abs=1e-12 * sc[2])
    for name, value in (("sc1", 1.1), ("sc2", 0.05), ("sc3", 7.5), ("sc1", -0.3)):
        f.set(name, value)
        sc[("sc1", "sc2", "sc3").index(name)] = value
        u = f.u(h, a)
        assert u == pytest.approx(reference(sc, h, a), abs=1e-12 * sc[2]), name
        f.step()
        assert f.u(h, a) == u
    for name, value in zip(("sc1", "sc2", "sc3"), DEFAULT):
        f.set(name, value)
    assert f.u(h, a) == first
    f.close()


@pytest.mark.parametrize(
    "name, value, match",
    [
        ("sc3", -1.0, "parameter sc3 = -1.0 must be >= 0"),
        ("sc1", math.inf, "parameter sc1 = inf is not finite"),
        ("h_dot", math.nan, "input h_dot = nan is not finite"),
    ],
)
def test_bad_value_in_step_mode_is_refused_and_named(flc_path, name, value, match):
    rs = RawSlave(str(flc_path), f"bad_{name}")
    s, vr = rs.fmu, {v.name: v.valueReference for v in rs.md.modelVariables}
    s.instantiate(loggingOn=True, callbacks=rs.cb)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    s.doStep(0.0, H)
    with pytest.raises(Exception, match="fmi2SetReal failed"):
        s.setReal([vr[name]], [value])
    s.freeInstance()
    assert any(status == 3 and match in m for status, m in rs.log), rs.log


def test_model_description(flc_path):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(flc_path)) == []
    md = read_model_description(str(flc_path))
    by = {v.name: v for v in md.modelVariables}
    assert [v.name for v in md.modelVariables] == ["sc1", "sc2", "sc3", "h_dot", "alpha_dot", "u"]
    assert all(by[n].variability == "tunable" for n in ("sc1", "sc2", "sc3"))
    assert [float(by[n].start) for n in ("sc1", "sc2", "sc3")] == list(DEFAULT)
    (out,) = md.outputs
    assert out.variable.name == "u" and {v.name for v in out.dependencies} == {"h_dot", "alpha_dot"}


# ------------------------------------------------------------------ closed loop


def decay_rate_of_peaks(t, y, t_from: float) -> float:
    """Decay rate (1/s, positive: decay) of a least-squares line through
    log|peaks| of y for t >= t_from (peaks refined by a parabola through the
    three samples around each)."""
    a = np.abs(y)
    i = np.where((a[1:-1] > a[:-2]) & (a[1:-1] >= a[2:]))[0] + 1
    i = i[t[i] >= t_from]
    assert len(i) >= 6, "too few peaks to fit an envelope"
    y0, y1, y2 = np.log(a[i - 1]), np.log(a[i]), np.log(a[i + 1])
    d = 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)
    return -np.polyfit(t[i] + d * (t[1] - t[0]), y1 - 0.25 * (y0 - y2) * d, 1)[0]


def closed_loop(plant_path, flc_path, plant_params: dict, n_steps: int):
    """Plant outputs at t -> FLC -> u held over [t, t + h]; returns t, alpha (rad),
    the FLC's inputs (h_dot, alpha_dot) and every u applied (N.m/m)."""
    plant = Fmu(plant_path, "plant", plant_params)
    flc = Flc(flc_path, "ctrl", {})
    t = np.arange(n_steps + 1) * H
    alpha = np.empty(n_steps + 1)
    y = np.empty((n_steps, 2))
    us = np.empty(n_steps)
    for k in range(n_steps):
        h_dot, alpha_dot, alpha[k] = plant.get(["h_dot", "alpha_dot", "alpha"])
        y[k] = h_dot, alpha_dot
        us[k] = flc.u(h_dot, alpha_dot)
        plant.set("u", us[k])
        plant.step()
        flc.step()
    alpha[-1] = plant.get(["alpha"])[0]
    plant.close()
    flc.close()
    return t, alpha, y, us


def test_closed_loop_with_the_native_plant_decays(native_fmu, flc_path):
    """At V_F with 2 % flap damping (open loop neutral) and alpha_0 = 0.05 rad the
    default FLC (sc1 = sc2 = 0.2, sc3 = 20) damps the motion; every u applied is
    the Python law of the plant's outputs.  Linearisation: along the axes of
    (e1, e2) the FLC is velocity feedback with gains k0 sc3 sc1 and k0 sc3 sc2
    (k0 = control.flc_slope() = 1.495), closed-loop decay rate 0.852 1/s from the
    eigenvalues.  At this amplitude (|e2| up to 0.5, |u| up to 16 N.m/m) the
    saturating surface gives less gain: measured 0.58 1/s from t = 1 s.  At small
    amplitude (alpha_0 = 1e-4 rad) the loop decays faster than the linearisation
    (measured 1.36 1/s over 3..5 s): near the origin z ~ k0 (e1 + e2) + k1 sgn
    min(|e1|, |e2|) where e1, e2 have the same sign (k1 ~ 1.0, docs/models/FLC.md),
    which the axis slope does not see."""
    from wingflap.physics.flutter import flutter_speed

    V = flutter_speed(model.default_parameters())
    extra = {"zeta_beta": 0.02}
    plant = model.state_space(V=V, **extra)
    assert abs(control.decay_rate(model.eigenvalues(V=V, **extra))) < 0.02  # neutral at V_F
    k0 = control.flc_slope()
    sc1, sc2, sc3 = DEFAULT
    K = control.velocity_feedback_gain(k0 * sc3 * sc1, k0 * sc3 * sc2)
    linear = control.decay_rate(np.linalg.eigvals(control.closed_loop_matrix(plant, K[:8])))
    assert linear == pytest.approx(0.852, abs=0.001)

    plant_path = native_fmu("WingFlap")
    t, a, y, u = closed_loop(plant_path, flc_path, {"V": V, "alpha_0": 0.05, **extra}, 4000)
    assert np.max(np.abs(u - reference(DEFAULT, y[:, 0], y[:, 1]))) <= 1e-12 * sc3
    assert np.max(np.abs(u)) <= sc3 and np.max(np.abs(u)) > 0.5 * sc3  # strongly non-linear
    measured = decay_rate_of_peaks(t, a, 1.0)
    assert 0.5 * linear < measured < 1.1 * linear
    assert np.max(np.abs(a[-300:])) < 0.4 * 0.05

    t, a, y, u = closed_loop(plant_path, flc_path, {"V": V, "alpha_0": 1e-4, **extra}, 5000)
    small = decay_rate_of_peaks(t[3000:], a[3000:], 3.0)
    assert linear < small < 2 * linear
