"""The native FuzzyPD FMU (fmu_src/FuzzyPD/model.c + the FLC's fmu_src/FLC/fuzzy.c)
against its Python law and an independent closed loop.

- control.fuzzy_pd_command (numpy, the 601-point trapezoid inference): equal to
  1e-12 sc3 on random inputs, on the breakpoints (+-1 ulp) and when clipped;
- the FLC FMU fed the same scaled inputs gives the same bits (a wiring check: the
  two models share fuzzy.c; the FLC's own oracles, scikit-fuzzy included, are in
  tests/test_native_flc.py);
- the declared interface (units that let the plant's alpha or h/b in, not h);
- a closed loop with the native plant against a loop written here in numpy
  (wingflap.physics.model's exact discretisation + the Python law): same sample-and-hold
  loop, independent code for plant and law.
"""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from wingflap.physics import control, model

H = 1e-3


class Fmu:
    """An instantiated FMU in step mode with name-based access (fmpy)."""

    def __init__(self, path, name: str, params: dict | None = None):
        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.slave = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=extract(str(path)),
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.slave.instantiate()
        self.slave.setupExperiment(startTime=0.0)
        self.slave.enterInitializationMode()
        for k, v in (params or {}).items():
            self.slave.setReal([self.vr[k]], [float(v)])
        self.slave.exitInitializationMode()
        self.time = 0.0

    def set(self, name, value):
        self.slave.setReal([self.vr[name]], [float(value)])

    def get(self, names):
        return np.array(self.slave.getReal([self.vr[n] for n in names]))

    def step(self):
        self.slave.doStep(currentCommunicationPoint=self.time, communicationStepSize=H)
        self.time += H

    def outputs(self, a_name, b_name, a, b) -> np.ndarray:
        vin, vu = [self.vr[a_name], self.vr[b_name]], [self.vr["u"]]
        out = np.empty(np.size(a))
        for k, (x, y) in enumerate(zip(np.ravel(a), np.ravel(b))):
            self.slave.setReal(vin, [float(x), float(y)])
            out[k] = self.slave.getReal(vu)[0]
        return out.reshape(np.shape(a))

    def close(self):
        self.slave.terminate()
        self.slave.freeInstance()


def reference(sc, y, y_dot) -> np.ndarray:
    """control.fuzzy_pd_command in chunks (n x 5 x 601 arrays)."""
    shape = np.shape(y)
    y, yd = np.ravel(y), np.ravel(y_dot)
    return np.concatenate(
        [
            np.atleast_1d(control.fuzzy_pd_command(y[i : i + 1000], yd[i : i + 1000], *sc))
            for i in range(0, y.size, 1000)
        ]
    ).reshape(shape)


def breakpoints() -> np.ndarray:
    """Multiples of 1/8 in [-1.25, 1.25] (set centres, crossings, clip), +-1 ulp."""
    e = np.arange(-10, 11) / 8.0
    return np.unique(np.concatenate([e, np.nextafter(e, -np.inf), np.nextafter(e, np.inf)]))


@pytest.fixture(scope="module")
def fpd_path(native_fmu):
    return native_fmu("FuzzyPD")


@pytest.mark.parametrize("sc", [(150.0, 16.7, 1.0), (1.0, 1.0, 1.0), (-3.0, 0.5, 7.0), (1e4, 1e-2, 0.0)])
def test_equals_the_python_law(fpd_path, sc):
    """u = -sc3 z(sc1 y, sc2 y_dot) to 1e-12 sc3 on scaled inputs inside and outside
    [-1, 1] and spread over ten decades (measured < 1e-15 sc3); sc3 = 0 gives 0."""
    rng = np.random.default_rng(5)
    n = 1500
    e = np.concatenate(
        [rng.uniform(-1.3, 1.3, (n, 2)), rng.choice([-1, 1], (n, 2)) * 10.0 ** rng.uniform(-8, 2, (n, 2))]
    )
    y, yd = e[:, 0] / sc[0], e[:, 1] / sc[1]
    f = Fmu(fpd_path, "random", dict(zip(("sc1", "sc2", "sc3"), sc)))
    u = f.outputs("y", "y_dot", y, yd)
    f.close()
    assert np.all(np.isfinite(u)) and np.all(np.abs(u) <= abs(sc[2]))
    assert np.max(np.abs(u - reference(sc, y, yd))) <= 1e-12 * max(sc[2], 1e-300)
    if sc[2] == 0:
        assert np.all(u == 0)


def test_breakpoints_and_the_flc_give_the_same_bits(fpd_path, native_fmu):
    """On every pair of breakpoints (and 1 ulp either side) the FuzzyPD equals the
    Python law to 1e-12, and equals the FLC FMU fed the same numbers bit for bit
    (wiring check: one inference, fuzzy.c, behind both)."""
    e = breakpoints()
    E1, E2 = np.meshgrid(e, e, indexing="ij")
    unit = {"sc1": 1.0, "sc2": 1.0, "sc3": 1.0}
    f = Fmu(fpd_path, "unit", unit)
    u = f.outputs("y", "y_dot", E1, E2)
    f.close()
    flc = Fmu(native_fmu("FLC"), "flc", unit)
    u_flc = flc.outputs("h_dot", "alpha_dot", E1, E2)
    flc.close()
    assert np.max(np.abs(u - reference((1.0, 1.0, 1.0), E1, E2))) <= 1e-12
    assert np.array_equal(u.view(np.int64), u_flc.view(np.int64))


def test_declared_interface(fpd_path):
    """Inputs y (rad) and y_dot (rad/s): the plant's alpha / alpha_dot connect, and so
    do its dimensionless x[4] = h/b and x[1] = h_dot/b (1/s) (rad is dimensionless:
    wingflap.units.compatible), but not h in m; u depends on both inputs."""
    from wingflap import units

    md = read_model_description(str(fpd_path))
    v = {x.name: x for x in md.modelVariables}
    assert (v["y"].causality, v["y"].unit) == ("input", "rad")
    assert (v["y_dot"].causality, v["y_dot"].unit) == ("input", "rad/s")
    assert (v["u"].causality, v["u"].unit) == ("output", "N.m/m")
    assert units.compatible("rad", "rad") and units.compatible(None, "rad") and units.compatible("1/s", "rad/s")
    assert not units.compatible("m", "rad")
    out = md.outputs[0]
    assert out.variable.name == "u" and {d.name for d in out.dependencies} == {"y", "y_dot"}


def numpy_loop(params: dict, sc, n_steps: int):
    """The same sample-and-hold loop in numpy: u_k = fuzzy_pd_command(alpha(t_k),
    alpha_dot(t_k)) held over the step, x_k+1 = Phi x_k + Gamma0 u_k (wingflap.physics.model)."""
    plant = model.state_space(params)
    Phi, G0, _ = model.discretize(plant.A, plant.B, H)
    x = plant.x0.copy()
    ia, iad = model.STATE_NAMES.index("alpha"), model.STATE_NAMES.index("alpha_dot")
    alpha = np.empty(n_steps + 1)
    for k in range(n_steps):
        alpha[k] = x[ia]
        u = float(control.fuzzy_pd_command(x[ia], x[iad], *sc))
        x = Phi @ x + G0[:, 0] * u
    alpha[-1] = x[ia]
    return alpha


def test_closed_loop_with_the_native_plant_equals_a_numpy_loop(native_fmu, fpd_path):
    """Plant FMU + FuzzyPD on (alpha, alpha_dot) at 0.9 V_F from alpha_0 = 2e-3 rad
    (inputs up to |sc1 alpha| = 0.3: the non-linear part of the surface), 1.5 s:
    the co-simulated alpha equals the numpy loop to 1e-9 of its peak, and the
    motion decays."""
    from wingflap.physics.flutter import flutter_speed

    p = {"zeta_beta": 0.02}
    V = 0.9 * flutter_speed(model.parameters(p))
    params = {**p, "V": V, "alpha_0": 2e-3}
    sc = (150.0, 16.7, 1.0)
    n = 1500
    plant = Fmu(native_fmu("WingFlap"), "plant", params)
    ctrl = Fmu(fpd_path, "ctrl", dict(zip(("sc1", "sc2", "sc3"), sc)))
    alpha = np.empty(n + 1)
    for k in range(n):
        a, ad = plant.get(["alpha", "alpha_dot"])
        alpha[k] = a
        ctrl.set("y", a)
        ctrl.set("y_dot", ad)
        plant.set("u", ctrl.get(["u"])[0])
        plant.step()
        ctrl.step()
    alpha[-1] = plant.get(["alpha"])[0]
    plant.close()
    ctrl.close()
    ref = numpy_loop(params, sc, n)
    assert np.max(np.abs(alpha - ref)) <= 1e-9 * np.max(np.abs(ref))
    assert np.max(np.abs(alpha[-200:])) < 0.2 * 2e-3
