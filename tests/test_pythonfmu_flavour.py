"""The pythonfmu flavour (dist/pythonfmu/) against the declarations, its calculated
parameters, and a user's own Python slave (controllers/template.py) built with
``build_fmu.py --python`` and run in a scenario with the native plant.

Only the pythonfmu flavour and the native plant are built here (fixtures
``pythonfmu_dist`` of conftest and ``plant_fmu`` of conftest).
"""

from __future__ import annotations

import math
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
from fmpy import read_model_description
from test_controllers import Fmu

from wingflap import declarations as decl
from wingflap.fmus import pythonfmu as build_controllers
from wingflap.paths import REPO
from wingflap.physics import model

NAMES = tuple(build_controllers.FMUS)
PAPER = [f"x[{k}]" for k in range(1, 11)]
GAINS = [f"K[{k}]" for k in range(1, 11)]
H = 1e-3


def _interface(md) -> dict:
    """A model description as plain values (fmpy's unit objects compare by identity)."""

    def start(v):
        if v.start is None:
            return None
        return int(v.start) if v.type == "Integer" else float(v.start)

    units = sorted(
        (
            u.name,
            tuple(getattr(u.baseUnit, k) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad", "factor", "offset")),
            tuple((d.name, d.factor, d.offset) for d in u.displayUnits),
        )
        for u in md.unitDefinitions
    )
    return {
        "variables": [
            (
                v.name,
                v.valueReference,
                v.causality,
                v.variability,
                v.initial,
                v.type,
                v.unit,
                v.displayUnit,
                start(v),
                v.description,
            )
            for v in md.modelVariables
        ],
        "outputs": [(o.variable.name, sorted(d.name for d in o.dependencies)) for o in md.outputs],
        "initial_unknowns": sorted(u.variable.name for u in md.initialUnknowns),
        "units": units,
        "experiment": (md.defaultExperiment.startTime, md.defaultExperiment.stopTime, md.defaultExperiment.stepSize),
    }


@pytest.mark.parametrize("name", NAMES)
def test_interface_is_the_native_one(pythonfmu_dist, name, tmp_path):
    """Wiring check: both flavours come from fmu_src/<name>/model.toml. The pythonfmu
    FMU's modelDescription (names, value references, causality, variability, initial,
    type, unit, display unit, exact start, description, output dependencies,
    InitialUnknowns, unit definitions, default experiment) equals the one
    build_native writes for the native FMU (generated, not compiled)."""
    from wingflap.fmus import native as build_native

    xml = tmp_path / "modelDescription.xml"
    xml.write_text(build_native.model_description_xml(name, sources=["model.c"]))
    native = _interface(read_model_description(str(xml)))
    ours = _interface(read_model_description(str(pythonfmu_dist / f"{name}.fmu")))
    for key in native:
        assert ours[key] == native[key], key
    # Exact starts: V = 400 ft/s is 121.92000000000002 m/s in the declaration, which
    # pythonfmu's 16 significant digits would write as 121.92.
    if name in ("LQR", "MBB", "Disturbance"):
        V = {v[0]: v[8] for v in ours["variables"]}["V"]
        assert V == decl.default_parameters()["V"] and float(f"{V:.16g}") != V


@pytest.mark.parametrize("name", NAMES)
def test_fmu_bundles_the_declarations_it_reads(pythonfmu_dist, name):
    with zipfile.ZipFile(pythonfmu_dist / f"{name}.fmu") as z:
        files = set(z.namelist())
    assert f"resources/wingflap/fmu_src/{name}/model.toml" in files
    assert {
        "resources/wingflap/fmu_src/common/units.toml",
        "resources/wingflap/fmu_src/WingFlap/model.toml",
        "resources/fmu_common.py",
        "resources/wingflap/declarations.py",
        "resources/wingflap/paths.py",
    } <= files


@pytest.mark.parametrize(
    "edit, message",
    [
        (('name="g_h" valueReference="0"', 'name="g_hh" valueReference="0"'), "name is 'g_hh'"),
        (('description="plunge velocity gain', 'description="a gain'), "description is 'a gain"),
        (('unit="N.m/m"', 'unit="m"'), "has unit 'm' in modelDescription.xml, 'N.m/m' in the declaration"),
        (('dependencies="3 4"', 'dependencies="3"'), "output 'u' depends on ['h_dot'] in modelDescription.xml"),
    ],
)
def test_repair_refuses_a_description_that_is_not_the_declared_one(pythonfmu_dist, edit, message):
    """The build's check of a slave's registration against its declaration fires (on
    the built VelocityFeedback's description, edited as a wrong registration would)."""
    from wingflap.fmus.description import repair

    with zipfile.ZipFile(pythonfmu_dist / "VelocityFeedback.fmu") as z:
        xml = z.read("modelDescription.xml").decode()
    assert repair(xml, model="VelocityFeedback")  # as built: accepted
    assert edit[0] in xml
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]")):
        repair(xml.replace(edit[0], edit[1], 1), model="VelocityFeedback")


def _care_gain(p: dict, r_u: float = 1e-6) -> tuple:
    """K8 = R^-1 B8' X of the CARE on the 8 aeroelastic states with Q8 = P8' Q10 P8,
    Q10 = diag(0, 0, 0, 1, 1, 1, 0, 0, 0, 0) (q_disp = 1 on the paper's x[4..6]),
    straight from scipy (not wingflap.physics.control); and P8, the paper map x10 = P8 x8."""
    plant = model.state_space(p)
    A8, B8 = plant.A[:8, :8], plant.B[:8, 0]
    P8 = model.paper_state_matrix(plant.params)[:, :8]
    Q8 = P8.T @ np.diag([0, 0, 0, 1, 1, 1, 0, 0, 0, 0.0]) @ P8
    X = scipy.linalg.solve_continuous_are(A8, B8[:, None], Q8, np.array([[r_u]]))
    return (B8 @ X) / r_u, P8


def test_lqr_gain_is_published_as_calculated_parameters(pythonfmu_dist):
    """K[1..10] of the pythonfmu LQR: on the plant state they are the CARE gain
    (scipy on the model's matrices), u = -K x for random x (K read back, summed
    exactly), and a new tunable V between steps gives the new design's K."""
    f = Fmu(pythonfmu_dist / "LQR.fmu", "lqr_k", {})
    K10 = f.get(GAINS)
    K8, P8 = _care_gain(model.default_parameters())
    assert np.allclose(K10 @ P8, K8, rtol=1e-8, atol=1e-9 * np.abs(K8).max())
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = rng.normal(size=10) * 0.01
        f.slave.setReal([f.vr[n] for n in PAPER], list(x))
        assert f.get(["u"])[0] == pytest.approx(-math.fsum(K10 * x), rel=1e-15, abs=1e-300)
    f.slave.doStep(0.0, H)
    V2 = 0.9 * decl.default_parameters()["V"]
    f.set("V", V2)
    K10b = f.get(GAINS)
    K8b, P8b = _care_gain({**model.default_parameters(), "V": V2})
    assert not np.allclose(K10b, K10)
    assert np.allclose(K10b @ P8b, K8b, rtol=1e-8, atol=1e-9 * np.abs(K8b).max())
    f.close()


@pytest.mark.parametrize("mode", [0, 1])
def test_mbb_switching_signal_output_and_gain(pythonfmu_dist, mode):
    """MBB's s = K x with K its calculated parameters (the CARE gain, design = 0), and
    u from s by the stated law: mode 0 u = -u_max clip(s/delta), mode 1 -u_max sgn(s)
    outside |s| <= delta, else 0."""
    u_max, delta = 3.0, 2.0
    f = Fmu(pythonfmu_dist / "MBB.fmu", f"mbb_s{mode}", {"u_max": u_max, "delta": delta, "mode": mode})
    K10 = f.get(GAINS)
    K8, P8 = _care_gain(model.default_parameters())
    assert np.allclose(K10 @ P8, K8, rtol=1e-8, atol=1e-9 * np.abs(K8).max())
    rng = np.random.default_rng(5)
    seen = set()
    for _ in range(30):
        x = rng.normal(size=10) * 10.0 ** rng.uniform(-4, -1)
        f.slave.setReal([f.vr[n] for n in PAPER], list(x))
        u, s = f.get(["u", "s"])
        assert s == pytest.approx(math.fsum(K10 * x), rel=1e-15, abs=1e-300)
        want = (
            -u_max * min(1.0, max(-1.0, s / delta))
            if mode == 0
            else (0.0 if abs(s) <= delta else -u_max * math.copysign(1.0, s))
        )
        assert u == pytest.approx(want, rel=1e-15, abs=0)
        seen.add("in" if abs(s) <= delta else "out")
    assert seen == {"in", "out"}  # both branches of the law were exercised
    f.close()


def test_calculated_parameter_is_refused_when_set_or_read_too_early(pythonfmu_dist):
    """FMI 2.0: a calculated parameter is never set, and read only from initialisation
    on; both refusals are logged naming the variable (pythonfmu: fmi2Fatal)."""
    from raw_fmi import RawSlave

    rs = RawSlave(str(pythonfmu_dist / "LQR.fmu"), "k_guard")
    vr = {v.name: v.valueReference for v in rs.md.modelVariables}
    s = rs.fmu
    s.instantiate(loggingOn=True, callbacks=rs.cb)
    with pytest.raises(Exception, match="fmi2GetReal failed"):
        s.getReal([vr["K[1]"]])
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    k1 = s.getReal([vr["K[1]"]])[0]  # readable in initializationMode: the design at the starts
    with pytest.raises(Exception, match="fmi2SetReal failed"):
        s.setReal([vr["K[1]"]], [1.0])
    s.exitInitializationMode()
    assert s.getReal([vr["K[1]"]])[0] == k1
    s.terminate()
    s.freeInstance()
    errors = [m for st, m in rs.log if st >= 3]
    assert any("fmi2GetReal is not allowed in state instantiated" in m for m in errors), errors
    assert any("fmi2SetReal(K[1]): a calculated parameter cannot be set" in m for m in errors), errors


# ------------------------------------------------------------ a user's slave


def build_user(script: Path, dist: Path) -> subprocess.CompletedProcess:
    """``python build_fmu.py --python SCRIPT --dist DIST`` from the repository root."""
    return subprocess.run(
        [sys.executable, "build_fmu.py", "--python", str(script), "--dist", str(dist)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.fixture(scope="module")
def template_fmu(tmp_path_factory) -> Path:
    dist = tmp_path_factory.mktemp("user_dist")
    p = build_user(REPO / "controllers" / "template.py", dist)
    assert p.returncode == 0, p.stderr
    fmu = dist / "PitchRateDamper.fmu"
    assert str(fmu) in p.stdout and fmu.is_file()
    return fmu


def test_template_builds_a_valid_fmu_with_units_and_dependencies(template_fmu):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(template_fmu)) == []
    md = read_model_description(str(template_fmu))
    by = {v.name: v for v in md.modelVariables}
    assert [v.name for v in md.modelVariables] == ["k", "alpha_dot", "u"]
    assert (by["k"].unit, by["alpha_dot"].unit, by["u"].unit) == ("N.m.s/m/rad", "rad/s", "N.m/m")
    assert by["alpha_dot"].displayUnit == "deg/s" and by["k"].variability == "tunable"
    assert [(o.variable.name, [d.name for d in o.dependencies]) for o in md.outputs] == [("u", ["alpha_dot"])]
    assert [u.variable.name for u in md.initialUnknowns] == ["u"]
    with zipfile.ZipFile(template_fmu) as z:
        assert {"resources/template.py", "resources/fmu_common.py"} <= set(z.namelist())


SCENARIO = """
name = "user_template"
record = ["plant.alpha", "plant.alpha_dot", "ctrl.alpha_dot", "ctrl.u", "plant.u"]
[master]
stop = {stop}
step = {step}
[parameters]
zeta_beta = 0.02
V = {V!r}
alpha_0 = 0.01
[fmu.plant]
fmu = "WingFlap"
[fmu.ctrl]
fmu = "{fmu}"
parameters = {{ k = {k!r} }}
[[connection]]
from = "plant.alpha_dot"
to = "ctrl.alpha_dot"
[[connection]]
from = "ctrl.u"
to = "plant.u"
"""


def test_template_in_a_scenario_with_the_native_plant_is_the_sampled_data_loop(template_fmu, plant_fmu, tmp_path):
    """The template (u = -k alpha_dot, k = 5 N.m.s/(m.rad)) referenced by path in a
    scenario file, with the native plant at the flutter speed (2 % flap damping:
    the open loop is neutral), run by wingflap.cosim.master. Oracle: the exact
    sampled-data loop of the Python model, x+ = (Phi - Gamma0 k c') x with c' the
    plant's alpha_dot output row and Phi, Gamma0 the exact zero-order-hold
    discretisation (scipy expm), started from the plant's initial state."""
    from wingflap.cosim import master, scenario
    from wingflap.physics.flutter import flutter_speed

    k, stop = 5.0, 6.0
    V = flutter_speed(model.parameters(zeta_beta=0.02))
    user = tmp_path / "user"
    user.mkdir()
    (user / template_fmu.name).write_bytes(template_fmu.read_bytes())
    sc_file = tmp_path / "scenarios" / "user.toml"
    sc_file.parent.mkdir()
    sc_file.write_text(SCENARIO.format(stop=stop, step=H, V=V, k=k, fmu=f"../user/{template_fmu.name}"))
    sc = scenario.load(sc_file, dist=plant_fmu.parent)
    assert Path(sc.fmus["ctrl"].path).resolve() == user / template_fmu.name
    assert master.step_order(sc) == ["ctrl", "plant"]  # u feeds through: the controller first
    r = master.run(sc, plot=False)
    d = {n: r.data[:, i] for i, n in enumerate(r.names)}

    # The law, bit for bit, on the input it was given, which is the plant's output at t_k.
    assert np.array_equal(d["ctrl.u"], -k * d["ctrl.alpha_dot"])
    assert np.array_equal(d["ctrl.alpha_dot"][1:], d["plant.alpha_dot"][:-1])

    plant = model.state_space(sc.fmus["plant"].parameters)
    Phi, G0, _ = model.discretize(plant.A, plant.B[:, :1], H)
    M = Phi - G0 @ (k * plant.C[plant.output_index("alpha_dot")])[None, :]
    x = model.initial_state(plant.params)
    c_alpha = plant.C[plant.output_index("alpha")]
    alpha = np.empty(len(r.time))
    for i in range(len(alpha)):
        alpha[i] = c_alpha @ x
        x = M @ x
    peak = np.abs(alpha).max()
    assert np.abs(d["plant.alpha"] - alpha).max() < 1e-9 * peak

    # What the law is for: damping added to a neutral loop.
    open_rate = -np.log(np.abs(np.linalg.eigvals(Phi))).max() / H
    closed_rate = -np.log(np.abs(np.linalg.eigvals(M))).max() / H
    assert abs(open_rate) < 1e-3 and closed_rate > 0.3
    # Over 5 s the slowest closed-loop mode shrinks by e^(-5 closed_rate) < 0.22.
    late = np.abs(d["plant.alpha"][r.time > stop - 1.0]).max()
    assert late < 0.3 * np.abs(d["plant.alpha"][r.time < 1.0]).max()


def test_template_refuses_a_non_finite_gain_and_input_by_name(template_fmu):
    from raw_fmi import RawSlave

    rs = RawSlave(str(template_fmu), "user_bad")
    vr = {v.name: v.valueReference for v in rs.md.modelVariables}
    s = rs.fmu
    s.instantiate(loggingOn=True, callbacks=rs.cb)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setReal([vr["k"]], [math.inf])
    with pytest.raises(Exception, match="fmi2ExitInitializationMode failed"):
        s.exitInitializationMode()
    s.setReal([vr["k"]], [2.0])  # corrected: initialisation can finish
    s.exitInitializationMode()
    s.setReal([vr["alpha_dot"]], [0.5])
    assert s.getReal([vr["u"]])[0] == -1.0
    s.setReal([vr["alpha_dot"]], [math.nan])
    with pytest.raises(Exception, match="fmi2GetReal failed"):
        s.getReal([vr["u"]])
    s.freeInstance()
    errors = [m for st, m in rs.log if st >= 3]
    assert any("k = inf is not finite" in m for m in errors), errors
    assert any("alpha_dot = nan is not finite" in m for m in errors), errors


PLAIN = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class PlainGain(Fmi2Slave):
    """pythonfmu's own style: no units, no dependencies stated."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.y = 0.0
        self.w = 0.0
        self.register_variable(Real("w", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, t, h):
        self.y = 2.0 * self.w
        return True
'''


def test_a_plain_pythonfmu_slave_gets_the_safe_dependencies_and_no_units(tmp_path):
    script = tmp_path / "plain_gain.py"
    script.write_text(PLAIN)
    fmu = build_controllers.build_user_fmu(script, tmp_path / "out")
    assert fmu == tmp_path / "out" / "PlainGain.fmu"
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    assert [(o.variable.name, [d.name for d in o.dependencies]) for o in md.outputs] == [("y", ["w"])]
    assert all(v.unit is None for v in md.modelVariables) and not md.unitDefinitions


USER_SLAVE = """
from fmu_common import WingflapSlave


class {cls}(WingflapSlave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.input("x", "an input", unit={unit!r})
        self.output("u", "an output", depends_on={deps!r})

    def outputs(self):
        return (0.0,)
"""
# case -> (class name, unit of x, dependencies of u, the message expected)
BAD = {
    "unknown unit": ("Mine", "furlong", ["x"], "variable 'x': unit 'furlong' is not in"),
    "dependency on a non-input": ("Mine", "m", ["k"], "output 'u' is said to depend on 'k', which is not an input"),
    "built-in class name": ("LQR", "m", ["x"], "rename the class LQR"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_a_user_slave_that_cannot_become_an_fmu_is_refused_with_one_message(tmp_path, case):
    cls, unit, deps, message = BAD[case]
    script = tmp_path / "my_slave.py"
    script.write_text(USER_SLAVE.format(cls=cls, unit=unit, deps=deps))
    p = build_user(script, tmp_path / "out")
    assert p.returncode == 1, (p.stdout, p.stderr)
    assert message in p.stderr and p.stderr.startswith("build_fmu.py: ") and "Traceback" not in p.stderr
    assert not list((tmp_path / "out").glob("*.fmu"))
    # the same slave, correct, builds
    script.write_text(USER_SLAVE.format(cls="Mine", unit="m", deps=["x"]))
    assert build_user(script, tmp_path / "out").returncode == 0


@pytest.mark.parametrize(
    "stem, message", [("lqr", "a module of the built-in FMUs"), ("nothere", "no such Python slave script")]
)
def test_reserved_or_missing_script_is_refused(tmp_path, stem, message):
    script = tmp_path / f"{stem}.py"
    if stem == "lqr":
        script.write_text((REPO / "controllers" / "template.py").read_text())
    with pytest.raises(build_controllers.UserFmuError, match=message):
        build_controllers.build_user_fmu(script, tmp_path / "out")
