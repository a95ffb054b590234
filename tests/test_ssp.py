"""SSP export: the archive libcosim and ecos run reproduces `wingflap run` on the same system.

Why the tolerances: libcosim's fixed-step master is Jacobi (every FMU steps
from t_k with the others' outputs at t_k; a feedthrough controller's command
therefore lags one step). Run against the master's Jacobi mode (or against
Gauss-Seidel where no output feeds through, the open loop: there the two
orders coincide), the two runs make the same FMI calls with the same values;
they differ only in how the communication time is formed (libcosim: an integer
nanosecond clock, the master: a float grid), which can change the step size the
plant sees in its last bits and so its cached discretisation. That is round-off:
measured ~1e-14 of each signal's peak after 2000 steps; the tests allow 1e-10,
still far below the O(step) ~1e-3 relative change of a one-step shift of the
control, which the Gauss-Seidel comparison below shows and measures.

Multi-rate: a controller at 5 ms beside a plant at 1 ms is exported with the OSP
annotation osp:StepSizeHint; libcosim (an independent master) then steps and
exchanges exactly as the master's Jacobi mode does (same round-off bound).
A computational delay cannot be expressed in SSP: refused, or dropped on request
with a note.

ecos (ecospy, the Vico engine) is a second independent master, fixed-step Jacobi as
well: it applies the archive's one named parameter set (wingflap.ssp.parameters) and
then equals the master's Jacobi mode as libcosim does, states to round-off (measured
~4e-15 of each peak; tolerance 1e-12). It samples a variable that depends on an
input (an input itself, or an output with direct feedthrough) after setting the
inputs of t_k, where the master and libcosim give the value of the step that led to
t_k: an input or an output of inputs alone is its row k against the master's row
k + 1 (same tolerance); an output of states and inputs (the plant's L, M, T) mixes
x(t_k) with the new inputs and is not compared (see sampling()).
ecos ignores osp:StepSizeHint: a multi-rate archive is run in libcosim only.

Builds only the native FMUs it runs (WingFlap, VelocityFeedback, Disturbance, LQR).
"""

from __future__ import annotations

import textwrap
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest
from lxml import etree

from wingflap.cli import ssp as ssp_cli
from wingflap.cosim import master, scenario
from wingflap.fmus import native as build_native
from wingflap.physics import flutter, model
from wingflap.ssp import export as ssp

STEP = 1e-3
STOP = 2.0  # s: a blast of 0.05 s, then two seconds of response
ROUND_OFF = 1e-10  # relative to each signal's peak (see the module docstring)
STATE_TOL = 1e-12  # the states (h, alpha, beta, x[k]) in libcosim and ecos, same measure
STATES = {"plant.h", "plant.alpha", "plant.beta"} | {f"plant.x[{k}]" for k in range(1, 11)}
RECORD = ["plant.h", "plant.alpha", "plant.beta", "plant.u", "plant.f_b", "plant.L", "plant.M", "plant.T", "plant.x[7]"]

NS = {"ssd": ssp.SSD_NS, "ssc": ssp.SSC_NS, "ssv": ssp.SSV_NS, "osp": ssp.OSP_NS}


@pytest.fixture(scope="module")
def dist(native_dist):
    """The native FMUs these tests run, and nothing else (shadows the session's dist)."""
    folder = native_dist(["WingFlap", "VelocityFeedback", "Disturbance"])
    build_native.ensure_built(folder, models=["LQR"])
    return folder


BLAST = ('parameters = { kind = 1, P_m = "1 lbf/ft", t_p = 0.05, r = 1.0 }', "f_b")
GUST = ('parameters = { kind = 4, w_0 = "1 ft/s", L_g = "25 ft" }', "w_G")  # 1-cos gust


def scenario_text(
    controlled: bool,
    algorithm: str = "gauss-seidel",
    speed: str = "1.02 V_F",
    stop: float = STOP,
    step: float = STEP,
    load=BLAST,
    plant: str = "",
) -> str:
    """Plant + a load (+ LQR), no input derivatives (SSP cannot carry them)."""
    record = RECORD + ["plant.w_G"] + (["ctrl.u"] if controlled else [])
    load_parameters, load_output = load
    lines = [
        'name = "ssp_check"',
        f"record = {record!r}".replace("'", '"'),
        "[master]",
        f"stop = {stop!r}",
        f"step = {step!r}",
        f'algorithm = "{algorithm}"',
        "[parameters]",
        f'V = "{speed}"',
        "zeta_beta = 0.02",
        "[fmu.plant]",
        'fmu = "WingFlap"',
        plant,
        "[fmu.load]",
        'fmu = "Disturbance"',
        load_parameters,
        "[[connection]]",
        f'from = "load.{load_output}"',
        f'to = "plant.{load_output}"',
    ]
    if controlled:
        lines += ["[fmu.ctrl]", 'fmu = "LQR"', "parameters = { q_disp = 1.0, r_u = 1e-6 }"]
        for k in range(1, 11):
            lines += ["[[connection]]", f'from = "plant.x[{k}]"', f'to = "ctrl.x[{k}]"']
        lines += ["[[connection]]", 'from = "ctrl.u"', 'to = "plant.u"']
    return "\n".join(lines) + "\n"


def load(tmp_path: Path, dist: Path, name: str, **kw) -> scenario.Scenario:
    path = tmp_path / f"{name}.toml"
    path.write_text(scenario_text(**kw))
    return scenario.load(path, dist=dist)  # the module's `dist` fixture built them


def ecospy_or_skip():
    """Skip (saying why) where ecos cannot load: ecospy missing, or its library without libtbb12."""
    try:
        import ecospy  # noqa: F401
    except (ImportError, OSError) as e:
        pytest.skip(f"ecos not usable (pip install ecospy; Debian libtbb12): {e}")


def export(sc: scenario.Scenario, tmp_path: Path, name: str) -> Path:
    with warnings.catch_warnings():  # the notes (Gauss-Seidel, ...) are tested below
        warnings.simplefilter("ignore", ssp.SspNote)
        return ssp.export_ssp(sc, tmp_path / f"{name}.ssp")


def both(sc: scenario.Scenario, tmp_path: Path, name: str):
    """(master result, libcosim array) of the same scenario and step."""
    res = master.run(sc)
    archive = export(sc, tmp_path, name)
    step = sc.segments[0][1]
    got = ssp.run_ssp_libcosim(archive, step, sc.stop, res.names)
    return res, got


def in_ecos(sc: scenario.Scenario, res, tmp_path: Path, name: str, **kw):
    """The ecos array of the scenario's archive (the master's recorded names)."""
    ecospy_or_skip()
    archive = tmp_path / f"{name}.ssp"
    if not archive.exists():
        export(sc, tmp_path, name)
    return ssp.run_ssp_ecos(archive, sc.segments[0][1], sc.stop, res.names, **kw)


def sampling(sc: scenario.Scenario, names) -> dict:
    """How ecos's sample of each recorded variable relates to the master's, from each
    FMU's modelDescription.xml read by fmpy (ModelStructure/Outputs dependencies):
    "same" (depends on no input: a state or a function of states), "shifted" (an input,
    or an output of inputs alone: ecos's row k is the master's row k + 1), "mixed" (an
    output of states and inputs, e.g. the plant's L, M, T with their apparent-mass
    terms: ecos combines x(t_k) with the inputs of t_k, the master with those of
    t_k-1; no row of one equals a row of the other, so it is not compared)."""
    from fmpy import read_model_description

    out = {}
    for name in names:
        inst, _, var = name.partition(".")
        md = read_model_description(str(sc.fmus[inst].path))
        v = {x.name: x for x in md.modelVariables}[var]
        deps = {o.variable.name: list(o.dependencies or ()) for o in md.outputs}.get(var, [])
        on_inputs = any(d.causality == "input" for d in deps)
        if v.causality == "input" or (on_inputs and all(d.causality == "input" for d in deps)):
            out[name] = "shifted"
        else:
            out[name] = "mixed" if on_inputs else "same"
    return out


def ecos_errors(sc, res, got) -> dict:
    """Relative errors of ecos against the master (see sampling)."""
    how = sampling(sc, res.names)
    out = {}
    for j, name in enumerate(res.names):
        ours, theirs = res.data[:, j], got[:, 1 + j]
        if how[name] == "mixed":
            continue
        if how[name] == "shifted":
            ours, theirs = ours[1:], theirs[:-1]
        peak = np.max(np.abs(ours))
        out[name] = np.max(np.abs(ours - theirs)) / (peak if peak else 1.0)
    return out


def relative_errors(res, got) -> dict:
    out = {}
    for j, name in enumerate(res.names):
        peak = np.max(np.abs(res.data[:, j]))
        out[name] = np.max(np.abs(res.data[:, j] - got[:, 1 + j])) / peak if peak else np.max(np.abs(got[:, 1 + j]))
    return out


@pytest.fixture(scope="module")
def closed_loop(tmp_path_factory, dist):
    tmp = tmp_path_factory.mktemp("ssp_closed")
    sc = load(tmp, dist, "closed_jacobi", controlled=True, algorithm="jacobi")
    return sc, *both(sc, tmp, "closed_jacobi")


@pytest.mark.parametrize(
    "load_, plant_, default_load, default_plant",
    [
        # an Integer plant parameter away from its default (0: f_b on the plunge equation only)
        (BLAST, "parameters = { f_b_distribution = 1 }", BLAST, ""),
        # an Integer load parameter away from its default (kind = 1, a pulse)
        (GUST, "", ('parameters = { w_0 = "1 ft/s", L_g = "25 ft" }', "w_G"), ""),
    ],
    ids=["blast-uniform-pressure", "graded-gust"],
)
def test_open_loop_matches_master(tmp_path, dist, load_, plant_, default_load, default_plant):
    """Plant + Disturbance: no output feeds through, so the master's Gauss-Seidel
    order and libcosim's Jacobi exchange the same values; only round-off differs.
    The Integer parameters in the SSD reach the FMUs: with them at their defaults
    the same system runs visibly differently."""
    sc = load(tmp_path, dist, "open", controlled=False, speed="0.95 V_F", load=load_, plant=plant_)
    res, got = both(sc, tmp_path, "open")
    np.testing.assert_allclose(got[:, 0], res.time, rtol=0, atol=1e-12)
    assert np.max(np.abs(res.data[:, res.names.index("plant.h")])) > 1e-6  # it moved
    errors = relative_errors(res, got)
    assert max(errors.values()) < ROUND_OFF, errors
    ecos = in_ecos(sc, res, tmp_path, "open")  # the same archive in ecos
    errors = ecos_errors(sc, res, ecos)
    assert max(errors.values()) < STATE_TOL, errors
    other = master.run(
        load(
            tmp_path, dist, "open_defaults", controlled=False, speed="0.95 V_F", load=default_load, plant=default_plant
        )
    )
    j = other.names.index("plant.beta")
    beta = got[:, 1 + res.names.index("plant.beta")]
    assert np.max(np.abs(other.data[:, j] - beta)) > 1e-3 * np.max(np.abs(beta))


def test_closed_loop_lqr_matches_master_jacobi(closed_loop):
    sc, res, got = closed_loop
    assert got.shape == (len(res.time), 1 + len(res.names))
    np.testing.assert_allclose(got[:, 0], res.time, rtol=0, atol=1e-12)
    u = res.data[:, res.names.index("ctrl.u")]
    assert np.max(np.abs(u)) > 0.1  # the controller acts (N.m/m)
    errors = relative_errors(res, got)
    assert max(errors.values()) < ROUND_OFF, errors
    assert max(e for n, e in errors.items() if n in STATES) < STATE_TOL, errors


def test_closed_loop_lqr_in_ecos_matches_master_jacobi(closed_loop, tmp_path):
    """ecos runs the same archive: the states equal the master's Jacobi run (and so
    libcosim's); the inputs and feedthrough outputs one row earlier (ecos samples after
    setting the inputs); L, M, T (states and inputs) are sampled at a mixed point (sampling)."""
    sc, res, _ = closed_loop
    got = in_ecos(sc, res, tmp_path, "closed_ecos")
    np.testing.assert_allclose(got[:, 0], res.time, rtol=0, atol=1e-12)
    errors = ecos_errors(sc, res, got)
    how = sampling(sc, res.names)
    assert {n for n, h in how.items() if h == "shifted"} == {"plant.u", "ctrl.u", "plant.f_b", "plant.w_G"}
    assert {n for n, h in how.items() if h == "mixed"} == {"plant.L", "plant.M", "plant.T"}
    assert STATES & set(res.names) <= set(errors)
    assert max(errors.values()) < STATE_TOL, errors


def test_ecos_without_the_named_set_runs_defaults(closed_loop, tmp_path):
    """What the one shared set fixes: ecos applies only the set named at start-up; with
    another name it silently runs the FMUs' defaults (P_m = 100 N/m, ...), far off."""
    sc, res, _ = closed_loop
    ecospy_or_skip()
    import ecospy

    archive = export(sc, tmp_path, "closed_ecos_unnamed")
    with pytest.raises(ssp.SspError, match="has no parameter set 'no_such_set' \\(has: 'initialValues'\\)"):
        ssp.run_ssp_ecos(archive, STEP, sc.stop, res.names, parameter_set="no_such_set")
    sim = ecospy.EcosSimulation(ssp_path=str(archive), step_size=STEP)  # ecos by itself
    try:
        sim.init(0.0, "no_such_set")
        ia = res.names.index("plant.alpha")
        alpha = [sim.get_real("plant::alpha")]
        for _ in range(len(res.time) - 1):
            sim.step(1)
            alpha.append(sim.get_real("plant::alpha"))
        assert sim.get_real("load::P_m") == 100.0  # the FMU's default, not 14.59
    finally:
        sim.free()
    ours = res.data[:, ia]
    assert np.max(np.abs(np.array(alpha) - ours)) > 1e-2 * np.max(np.abs(ours))


def test_every_component_has_one_binding_of_the_one_set(closed_loop, tmp_path):
    """libcosim applies each component's first binding, ecos the named set across
    components, SSP 1.0 all bindings: one binding per component, one name, the same."""
    sc, _, _ = closed_loop
    archive = export(sc, tmp_path, "sets")
    with zipfile.ZipFile(archive) as z:
        root = etree.fromstring(z.read("SystemStructure.ssd"))
    for comp in root.iterfind(".//ssd:Component", NS):
        bindings = comp.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS)
        assert len(bindings) == 1, comp.get("name")
        assert bindings[0].find("ssd:ParameterValues/ssv:ParameterSet", NS).get("name") == "initialValues"
    sets = ssp.parameter_sets(archive)
    assert list(sets) == ["initialValues"] and set(sets["initialValues"]) == set(sc.fmus)


def test_gauss_seidel_differs_by_order_of_the_step(tmp_path, dist):
    """libcosim (Jacobi: u lags one step) vs the master's Gauss-Seidel (u(t_k) = f(y(t_k))):
    the difference is a one-step delay of the control, first order in the step."""
    diffs = []
    for step in (2e-3, 1e-3):
        sc = load(tmp_path, dist, f"gs{step:g}", controlled=True, step=step, stop=1.0)
        res, got = both(sc, tmp_path, f"gs{step:g}")
        diffs.append(relative_errors(res, got)["plant.alpha"])
    assert diffs[1] > 1e3 * ROUND_OFF  # far above round-off
    assert 1.6 < diffs[0] / diffs[1] < 2.4, diffs  # O(step)


def test_archive_holds_the_resolved_parameters(closed_loop, tmp_path):
    """The SSD holds what the master sets: SI values, "1.02 V_F" resolved with an
    independent flutter computation, units in ft converted; FMUs in resources/."""
    sc, res, _ = closed_loop
    archive = ssp.export_ssp(sc, tmp_path / "params.ssp")
    with zipfile.ZipFile(archive) as z:
        names = set(z.namelist())
        root = etree.fromstring(z.read("SystemStructure.ssd"))
    assert names == {"SystemStructure.ssd", "resources/WingFlap.fmu", "resources/Disturbance.fmu", "resources/LQR.fmu"}
    assert root.tag == f"{{{ssp.SSD_NS}}}SystemStructureDescription" and root.get("version") == "1.0"

    def param(component, name):
        el = root.find(f".//ssd:Component[@name='{component}']//ssv:Parameter[@name='{name}']", NS)
        assert el is not None, f"{component}.{name} missing"
        (value,) = list(el)
        return etree.QName(value).localname, value.get("value")

    V_F = flutter.flutter_speed(dict(model.default_parameters(), zeta_beta=0.02))
    for comp in ("plant", "ctrl"):  # [parameters] V applies to both
        kind, text = param(comp, "V")
        assert kind == "Real" and float(text) == pytest.approx(1.02 * V_F, rel=1e-12)
    kind, text = param("load", "P_m")  # "1 lbf/ft"
    assert kind == "Real" and float(text) == pytest.approx(4.4482216152605 / 0.3048, rel=1e-15)
    for comp, inst in sc.fmus.items():  # exactly what the master sets: repr round-trips
        for name, value in inst.parameters.items():
            assert param(comp, name)[1] == (repr(float(value)) if isinstance(value, float) else str(value))
    assert param("load", "kind") == ("Integer", "1")
    assert param("ctrl", "r_u") == ("Real", "1e-06")

    # valid against the SSP 1.0 XML schema (the copy fmpy ships: fmpy/ssp/schema)
    from fmpy.ssp.ssd import read_ssd

    parsed = read_ssd(str(archive), validate=True)  # raises on a schema violation
    assert parsed.version == "1.0" and len(parsed.system.elements) == 3

    conns = root.findall(".//ssd:Connections/ssd:Connection", NS)
    assert len(conns) == len(sc.connections) == 12
    fixed = root.find("ssd:DefaultExperiment//osp:FixedStepAlgorithm", NS)
    assert float(fixed.get("baseStepSize")) == STEP
    assert float(root.find("ssd:DefaultExperiment", NS).get("stopTime")) == STOP
    # every connector carries its type and, where the FMU declares one, its unit
    h = root.find(".//ssd:Component[@name='plant']/ssd:Connectors/ssd:Connector[@name='h']", NS)
    assert h.get("kind") == "output" and h.find("ssc:Real", NS).get("unit") == "m"
    assert root.find("ssd:Units/ssc:Unit[@name='m']/ssc:BaseUnit", NS).get("m") == "1"


def test_failed_export_leaves_no_file(tmp_path, dist):
    sc = load(tmp_path, dist, "atomic", controlled=False)
    target = tmp_path / "out.ssp"
    target.write_bytes(b"previous")
    system, _ = ssp.system_from_scenario(sc)
    bad = ssp.System(
        system.name,
        system.components + (ssp.Component("ghost", tmp_path / "nope.fmu"),),
        system.connections,
        system.start,
        system.stop,
        system.step,
    )
    with pytest.raises(ssp.SspError, match="nope.fmu does not exist"):
        ssp.write_ssp(bad, target)
    assert target.read_bytes() == b"previous"
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".out.ssp")) == []
    wrong = ssp.System(
        system.name,
        (ssp.Component("plant", system.components[0].fmu, {"no_such_parameter": 1.0}),),
        (),
        system.start,
        system.stop,
        system.step,
    )
    with pytest.raises(ssp.SspError, match="no_such_parameter"):
        ssp.write_ssp(wrong, target)
    assert target.read_bytes() == b"previous"


def test_cli_exports_one_variant_and_names_the_choices(tmp_path, dist, capsys, monkeypatch):
    """Cases x sweep -> the command asks for --variant, listing the runs; what SSP cannot
    carry (input derivatives) is said, not silently lost."""
    from wingflap.cli import main as cli

    monkeypatch.setenv("WINGFLAP_DIST", str(dist))
    text = scenario_text(controlled=True).replace('to = "plant.f_b"', 'to = "plant.f_b"\nderivative = "load.f_b_dot"')
    text += (
        '[[case]]\nlabel = "open loop"\nremove = ["ctrl"]\n'
        '[[case]]\nlabel = "LQR"\n'
        '[sweep]\nparameter = "V"\nvalues = ["0.9 V_F", "1.02 V_F"]\n'
    )
    path = tmp_path / "cases.toml"
    path.write_text(text)
    out = tmp_path / "cases.ssp"
    assert cli.main(["export-ssp", str(path), "-o", str(out)]) == 2  # a usage error
    err = capsys.readouterr().err
    assert "4 runs" in err and "--variant" in err and "'LQR, V = 1.02 V_F'" in err
    assert not out.exists()
    assert cli.main(["export-ssp", str(path), "-o", str(out), "--variant", "LQR, V = 1.02 V_F"]) == 0
    assert "derivative connections dropped" in capsys.readouterr().err
    with zipfile.ZipFile(out) as z:
        assert "resources/LQR.fmu" in z.namelist()
        root = etree.fromstring(z.read("SystemStructure.ssd"))
    assert root.find(".//ssd:Component[@name='ctrl']", NS) is not None
    assert cli.main(["export-ssp", str(path), "-o", str(out), "--variant", "0"]) == 0  # by index
    with zipfile.ZipFile(out) as z:
        assert "resources/LQR.fmu" not in z.namelist()  # case "open loop" removes ctrl
    assert ssp.default_experiment(out) == (0.0, STOP, STEP)


def test_runner_names_a_bad_output(closed_loop, tmp_path):
    sc, _, _ = closed_loop
    archive = ssp.export_ssp(sc, tmp_path / "bad_output.ssp")
    with pytest.raises(ssp.SspError, match="ctrl.*no variable 'nope'"):
        ssp.run_ssp_libcosim(archive, STEP, 0.01, ["ctrl.nope"])
    with pytest.raises(ssp.SspError, match="no component 'pilot'"):
        ssp.run_ssp_libcosim(archive, STEP, 0.01, ["pilot.u"])
    with pytest.raises(ssp.SspError, match="whole number of steps"):
        ssp.run_ssp_libcosim(archive, STEP, 0.0105, ["ctrl.u"])


# ---------------------------------------------------------------- multi-rate


def digital_loop(
    tmp_path: Path, dist: Path, name: str, ctrl_step: str = "5 ms", delay: int = 0, plant_step: str | None = None
) -> scenario.Scenario:
    """Plant + VelocityFeedback (own step), Jacobi, released from alpha_0 = 0.01 rad."""
    path = tmp_path / f"{name}.toml"
    path.write_text(
        textwrap.dedent(f"""
        name = "{name}"
        record = ["plant.h", "plant.alpha", "plant.beta", "plant.x[7]", "plant.u"]
        [master]
        stop = 0.6
        step = {STEP!r}
        algorithm = "jacobi"
        [parameters]
        V = "0.9989 V_F"
        zeta_beta = 0.02
        [fmu.plant]
        fmu = "WingFlap"
        {f'step = "{plant_step}"' if plant_step else ""}
        parameters = {{ alpha_0 = 0.01 }}
        [fmu.ctrl]
        fmu = "VelocityFeedback"
        step = "{ctrl_step}"
        parameters = {{ g_h = 15.0, g_alpha = 15.0 }}
        [[connection]]
        from = "plant.h_dot"
        to = "ctrl.h_dot"
        [[connection]]
        from = "plant.alpha_dot"
        to = "ctrl.alpha_dot"
        [[connection]]
        from = "ctrl.u"
        to = "plant.u"
        delay = {delay}
    """)
    )
    return scenario.load(path, dist=dist)


def test_multi_rate_system_runs_in_libcosim_as_in_the_master(tmp_path, dist):
    """Controller at 5 ms, plant at 1 ms: the archive carries osp:StepSizeHint and libcosim
    steps and exchanges as the master's Jacobi mode (only round-off differs); at one
    rate the same loop is visibly different (the hint is honoured)."""
    sc = digital_loop(tmp_path, dist, "digital")
    res, got = both(sc, tmp_path, "digital")
    errors = relative_errors(res, got)
    assert max(errors.values()) < ROUND_OFF, errors
    with zipfile.ZipFile(tmp_path / "digital.ssp") as z:
        root = etree.fromstring(z.read("SystemStructure.ssd"))
    hint = root.find(".//ssd:Component[@name='ctrl']/ssd:Annotations/ssc:Annotation/osp:StepSizeHint", NS)
    assert hint is not None and float(hint.get("value")) == 5e-3
    assert root.find(".//ssd:Component[@name='plant']/ssd:Annotations", NS) is None
    from fmpy.ssp.ssd import read_ssd

    read_ssd(str(tmp_path / "digital.ssp"), validate=True)  # still valid SSP 1.0
    fast = master.run(digital_loop(tmp_path, dist, "fast", ctrl_step="1 ms"))
    assert relative_errors(fast, got)["plant.alpha"] > 1e-4


def test_ecos_runs_a_multi_rate_archive_at_one_rate(tmp_path, dist):
    """ecos 0.7 ignores osp:StepSizeHint (what the export's note says): the 5 ms / 1 ms
    archive runs there as the loop with both at 1 ms, to round-off."""
    ecospy_or_skip()
    sc = digital_loop(tmp_path, dist, "digital_ecos")
    archive = export(sc, tmp_path, "digital_ecos")
    fast = master.run(digital_loop(tmp_path, dist, "fast_ecos", ctrl_step="1 ms"))
    got = ssp.run_ssp_ecos(archive, STEP, sc.stop, fast.names)
    assert max(ecos_errors(sc, fast, got).values()) < STATE_TOL
    _, notes = ssp.system_from_scenario(sc)
    assert any("ecos 0.7 ignore" in n for n in notes), notes


def test_a_delay_is_refused_or_dropped_with_a_note(tmp_path, dist, capsys):
    sc = digital_loop(tmp_path, dist, "delayed", delay=1)
    with pytest.raises(ssp.SspError, match=r"ctrl.u -> plant.u has delay = 1.*cannot express.*--drop-delays"):
        ssp.export_ssp(sc, tmp_path / "delayed.ssp")
    assert not (tmp_path / "delayed.ssp").exists()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ssp.export_ssp(sc, tmp_path / "delayed.ssp", drop_delays=True)
    notes = [str(w.message) for w in caught if issubclass(w.category, ssp.SspNote)]
    assert any("computational delays dropped (SSP has none): ctrl.u -> plant.u (delay 1)" in n for n in notes), notes
    assert any("osp:StepSizeHint (ctrl: 0.005 s)" in n for n in notes), notes
    assert ssp_cli.main([str(sc.file), "-o", str(tmp_path / "cli.ssp"), "--dist", str(dist)]) == 1
    assert "delay = 1" in capsys.readouterr().err
    assert ssp_cli.main([str(sc.file), "-o", str(tmp_path / "cli.ssp"), "--dist", str(dist), "--drop-delays"]) == 0
    assert "note: computational delays dropped" in capsys.readouterr().err


def test_ratios_that_do_not_divide_get_a_note(tmp_path, dist):
    """Plant every 2 ms, controller every 3 ms: libcosim would exchange every 6 ms."""
    sc = digital_loop(tmp_path, dist, "odd", ctrl_step="3 ms", plant_step="2 ms")
    _, notes = ssp.system_from_scenario(sc)
    assert any("lcm" in n and "ctrl.u -> plant.u (ratios 3, 2)" in n for n in notes), notes
