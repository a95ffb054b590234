"""Scenario files: units, values relative to V_F, variants, and every error path.

Each broken file must fail at load time (before any FMU runs) with a
ScenarioError that names the file, the key and what is wrong.
"""

from __future__ import annotations

import math
import textwrap

import pytest

from wingflap import units as U
from wingflap.cosim import scenario as S
from wingflap.declarations import us_units
from wingflap.physics.flutter import flutter_speed

FT = us_units()["ft"]
LBF = us_units()["lbf"]

GOOD = """
name = "good"
record = ["plant.h", "plant.alpha", "plant.u"]
[master]
stop = 0.1
step = 0.001
[parameters]
V = "0.9 V_F"
zeta_beta = 0.02
[fmu.plant]
fmu = "WingFlap"
[fmu.ctrl]
fmu = "VelocityFeedback"
parameters = { g_h = 1.0, g_alpha = "2 N*m*s/m/rad" }
[fmu.load]
fmu = "Disturbance"
parameters = { kind = 1, P_m = "1 lbf/ft", t_p = "10 s", r = 1.0 }
[[connection]]
from = "plant.h_dot"
to = "ctrl.h_dot"
[[connection]]
from = "plant.alpha_dot"
to = "ctrl.alpha_dot"
[[connection]]
from = "ctrl.u"
to = "plant.u"
[[connection]]
from = "load.f_b"
to = "plant.f_b"
derivative = "load.f_b_dot"
"""


def write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


# ------------------------------------------------------------------ units


def test_units_convert_exactly_to_si():
    assert U.to_si("457 ft/s", "m/s") == pytest.approx(457 * FT, rel=1e-15)
    assert U.to_si("1 lbf/ft", "N/m") == pytest.approx(LBF / FT, rel=1e-15)
    assert U.to_si("940.905 lbf/ft**2", "N/m2") == pytest.approx(940.905 * LBF / FT**2, rel=1e-15)
    assert U.to_si("3 deg", "rad") == pytest.approx(math.radians(3), rel=1e-15)
    assert U.to_si(2.5, "m") == 2.5  # plain numbers are SI already
    assert U.to_si("1.02 V_F", "m/s", V_F=100.0) == pytest.approx(102.0)
    assert U.to_si("V_F", "m/s", V_F=100.0) == 100.0


def test_fmi_unit_names_become_pint():
    assert U.fmi_to_pint("N.m/m/rad") == "N*m/m/rad"
    assert U.fmi_to_pint("kg/m3") == "kg/m**3"
    assert U.compatible("N.m/m", "N.m/m") and not U.compatible("m", "N.m/m")
    assert not U.compatible("m", "ft")  # same dimension, but the master never rescales


@pytest.mark.parametrize(
    "value, unit, fragment",
    [
        ("3 m", "m/s", "dimension"),
        ("3 flurb", "m/s", "cannot read"),
        ("1.02 V_F", "m", "is a speed"),
    ],
)
def test_unit_errors(value, unit, fragment):
    with pytest.raises(U.UnitError, match=fragment):
        U.to_si(value, unit, V_F=1.0)


# ------------------------------------------------------------- good files


def test_good_file_resolves_values(tmp_path, dist):
    sc = S.load(write(tmp_path, GOOD), dist=dist)
    V_F = flutter_speed({"zeta_beta": 0.02})
    assert sc.V_F == pytest.approx(V_F, rel=1e-12)
    # shared parameters reach every FMU with that name: plant and Disturbance
    assert sc.fmus["plant"].parameters["V"] == pytest.approx(0.9 * V_F)
    assert sc.fmus["load"].parameters["V"] == pytest.approx(0.9 * V_F)
    assert "V" not in sc.fmus["ctrl"].parameters
    assert sc.fmus["load"].parameters["P_m"] == pytest.approx(LBF / FT)
    assert sc.fmus["ctrl"].parameters["g_alpha"] == 2.0
    assert isinstance(sc.fmus["load"].parameters["kind"], int)
    assert sc.segments == [(0.1, 0.001)] and len(sc.time_grid()) == 101
    assert sc.metrics["control"] == "plant.u"  # the driven plant input, by default


def test_step_schedule_and_stop_override(tmp_path, dist):
    text = GOOD.replace("stop = 0.1\nstep = 0.001", "steps = [[0.05, 0.001], [0.25, 0.01]]")
    sc = S.load(write(tmp_path, text), dist=dist)
    t = sc.time_grid()
    assert sc.stop == 0.25 and len(t) == 51 + 20
    assert t[50] == 0.05 and t[-1] == 0.25
    short = S.load(write(tmp_path, text), dist=dist, stop=0.1)
    assert short.segments == [(0.05, 0.001), (0.1, 0.01)] and short.time_grid()[-1] == pytest.approx(0.1)


def test_cases_times_sweep(tmp_path, dist):
    text = (
        GOOD
        + """
[[case]]
label = "open"
remove = ["ctrl"]
[[case]]
label = "closed"
parameters = { "ctrl.g_h" = 7.0 }
[sweep]
parameter = "V"
from = "0.8 V_F"
to = "0.9 V_F"
num = 3
"""
    )
    sc = S.load(write(tmp_path, text), dist=dist)
    runs = sc.variants()
    assert len(runs) == 6 and all(r.is_concrete for r in runs)
    V = [r.fmus["plant"].parameters["V"] / r.V_F for r in runs]
    assert V == pytest.approx([0.8, 0.85, 0.9] * 2)
    open_, closed = runs[0], runs[3]
    assert "ctrl" not in open_.fmus and all("ctrl" not in (c.source + c.target) for c in open_.connections)
    assert closed.fmus["ctrl"].parameters["g_h"] == 7.0
    assert closed.label == "closed, V = 0.8 V_F"


def test_set_overrides(tmp_path, dist):
    sc = S.load(write(tmp_path, GOOD), dist=dist, overrides={"V": "400 ft/s", "ctrl.g_h": 3.0, "master.step": 0.002})
    assert sc.fmus["plant"].parameters["V"] == pytest.approx(400 * FT)
    assert sc.fmus["ctrl"].parameters["g_h"] == 3.0
    assert sc.segments == [(0.1, 0.002)]


# ------------------------------------------------------------- broken files


def _edit(old, new):
    assert old in GOOD, old
    return GOOD.replace(old, new, 1)


BROKEN = [
    # (id, text, key in the message, words in the message)
    ("bad TOML", GOOD + "\n[master\n", "", "bad TOML"),
    ("negative step", _edit("step = 0.001", "step = -0.001"), "master.step", "must be > 0"),
    ("zero step", _edit("step = 0.001", "step = 0"), "master.step", "must be > 0"),
    ("stop before start", _edit("stop = 0.1", "stop = 0.1\nstart = 0.5"), "master.stop", "not after start"),
    ("step does not divide", _edit("step = 0.001", "step = 0.03"), "master.stop", "does not divide"),
    ("unknown algorithm", _edit("stop = 0.1", 'stop = 0.1\nalgorithm = "newton"'), "master.algorithm", "not one of"),
    ("unknown FMU", _edit('fmu = "VelocityFeedback"', 'fmu = "VelocityFeedbak"'), "fmu.ctrl.fmu", "unknown FMU"),
    ("missing FMU file", _edit('fmu = "VelocityFeedback"', 'fmu = "nowhere/X.fmu"'), "fmu.ctrl.fmu", "no FMU file"),
    (
        "unknown variable",
        _edit('from = "plant.h_dot"', 'from = "plant.h_dott"'),
        "connection[0].from",
        "closest: h_dot",
    ),
    (
        "unknown instance",
        _edit('from = "plant.h_dot"', 'from = "plantt.h_dot"'),
        "connection[0].from",
        "no instance 'plantt'",
    ),
    ("input -> input", _edit('from = "plant.h_dot"', 'from = "plant.u"'), "connection[0].from", "not an output"),
    ("output -> output", _edit('to = "ctrl.h_dot"', 'to = "plant.h"'), "connection[0].to", "not an input"),
    ("to a parameter", _edit('to = "ctrl.h_dot"', 'to = "ctrl.g_h"'), "connection[0].to", "parameter, not an input"),
    ("units differ", _edit('from = "plant.h_dot"', 'from = "plant.h"'), "connection[0]", "units differ"),
    ("two sources", GOOD + '[[connection]]\nfrom = "plant.h_dot"\nto = "ctrl.h_dot"\n', "connection", "driven by both"),
    (
        "derivative of another instance",
        _edit('derivative = "load.f_b_dot"', 'derivative = "plant.h_dot"'),
        "connection[3].derivative",
        "must be an output of load",
    ),
    (
        "receiver cannot interpolate",
        GOOD + '[[connection]]\nfrom = "load.w_G"\nto = "ctrl.h_dot"\nderivative = "load.w_G_dot"\n',
        "connection[4].derivative",
        "canInterpolateInputs",
    ),
    (
        "unknown shared parameter",
        _edit("zeta_beta = 0.02", "zeta_betta = 0.02"),
        "parameters.zeta_betta",
        "closest: zeta_beta",
    ),
    ("set an output", _edit("g_h = 1.0,", "u = 1.0,"), "fmu.ctrl.parameters.u", "is an output"),
    ("wrong dimension", _edit('P_m = "1 lbf/ft"', 'P_m = "1 lbf"'), "fmu.load.parameters.P_m", "dimension"),
    ("integer parameter", _edit("kind = 1", "kind = 1.5"), "fmu.load.parameters.kind", "Integer"),
    (
        "sweep unknown name",
        GOOD + '[sweep]\nparameter = "Vee"\nvalues = [1.0]\n',
        "sweep.parameter",
        "no FMU instance has a parameter 'Vee'",
    ),
    ("sweep empty", GOOD + '[sweep]\nparameter = "V"\nvalues = []\n', "sweep.values", "non-empty"),
    ("case removes unknown", GOOD + '[[case]]\nlabel = "x"\nremove = ["ctl"]\n', "case[0].remove[0]", "closest: ctrl"),
    ("unknown top key", "recrd = [1]\n" + GOOD, "recrd", "unknown key"),
    ("record unknown", _edit('"plant.alpha"', '"plant.alfa"'), "record[1]", "closest: alpha"),
    ("no FMUs", "[master]\nstop = 1.0\n", "fmu", "no FMU instances"),
]


@pytest.mark.parametrize("text, key, words", [b[1:] for b in BROKEN], ids=[b[0] for b in BROKEN])
def test_broken_files(tmp_path, dist, text, key, words):
    path = write(tmp_path, text)
    with pytest.raises(S.ScenarioError) as err:
        S.load(path, dist=dist)
    e = err.value
    assert e.file == str(path) and str(path) in str(e)
    assert e.key == key, str(e)
    assert words in e.message, str(e)


def test_missing_file(tmp_path):
    with pytest.raises(S.ScenarioError, match="no such scenario file"):
        S.load(tmp_path / "absent.toml")


def test_algebraic_loop_is_refused(tmp_path, dist):
    """A cycle through outputs that feed through (controller u -> plant u -> plant L, which
    depends on the inputs -> controller) cannot be ordered: refused before running."""
    from dataclasses import replace

    from wingflap.cosim import master

    sc = S.load(write(tmp_path, GOOD), dist=dist)
    assert master.step_order(sc) == ["ctrl", "plant", "load"]
    loop = replace(sc, connections=[S.Connection("ctrl.u", "plant.u"), S.Connection("plant.L", "ctrl.h_dot")])
    with pytest.raises(S.ScenarioError, match="algebraic loop"):
        master.step_order(loop)


# ------------------------------------------------- the format and the Python API

CASES = (
    GOOD
    + """
[[case]]
label = "slow"
parameters = { V = "0.8 V_F" }
[[case]]
label = "fast"
parameters = { V = "0.95 V_F", "ctrl.g_h" = 2.0 }
"""
)


def test_set_wins_over_cases_and_the_labels_say_so(tmp_path, dist):
    """--set V replaces the cases' own V (fig11 used to ignore it silently)."""
    sc = S.load(write(tmp_path, CASES), dist=dist, overrides={"V": "1.05 V_F"})
    runs = sc.variants()
    V_F = runs[0].V_F
    assert [r.fmus["plant"].parameters["V"] for r in runs] == pytest.approx([1.05 * V_F] * 2)
    assert runs[1].fmus["ctrl"].parameters["g_h"] == 2.0  # the case's other values stay
    assert [r.label for r in runs] == ["slow [--set V = 1.05 V_F]", "fast [--set V = 1.05 V_F]"]
    assert "--set V = 1.05 V_F" in sc.title()
    plain = S.load(write(tmp_path, CASES), dist=dist).variants()
    assert [r.label for r in plain] == ["slow", "fast"]
    assert [r.fmus["plant"].parameters["V"] for r in plain] == pytest.approx([0.8 * V_F, 0.95 * V_F])


def test_set_of_the_swept_parameter_is_refused(tmp_path, dist):
    text = GOOD + '[sweep]\nparameter = "V"\nvalues = ["0.8 V_F", "0.9 V_F"]\n'
    with pytest.raises(S.ScenarioError) as err:
        S.load(write(tmp_path, text), dist=dist, overrides={"V": "1.0 V_F"})
    assert err.value.key == "--set V" and "swept parameter" in err.value.message


def test_set_of_an_unknown_name_is_refused(tmp_path, dist):
    with pytest.raises(S.ScenarioError) as err:
        S.load(write(tmp_path, GOOD), dist=dist, overrides={"zeta_betta": 0.1})
    assert err.value.key == "--set zeta_betta" and "closest: zeta_beta" in err.value.message


@pytest.mark.parametrize(
    "content, words",
    [
        (b"", "is empty"),
        (b"\x89PNG\r\n\x1a\n\x00\x00binary", "not UTF-8"),
        ("name = 'x'\n# \u00e9\n".encode("latin-1"), "not UTF-8"),
    ],
)
def test_files_that_are_not_scenarios_give_one_line(tmp_path, content, words):
    p = tmp_path / "s.toml"
    p.write_bytes(content)
    with pytest.raises(S.ScenarioError) as err:
        S.load(p)
    assert words in str(err.value) and "\n" not in str(err.value)


def test_a_folder_is_not_a_scenario(tmp_path):
    with pytest.raises(S.ScenarioError, match="is a folder"):
        S.load(tmp_path)


def test_from_dict_equals_the_file(tmp_path, dist):
    """The Python API and the TOML reader are one front end: same Scenario."""
    import tomllib

    path = write(tmp_path, GOOD)
    a = S.load(path, dist=dist)
    b = S.from_dict(tomllib.loads(textwrap.dedent(GOOD)), dist=dist)
    assert {k: i.parameters for k, i in a.fmus.items()} == {k: i.parameters for k, i in b.fmus.items()}
    assert a.connections == b.connections and a.segments == b.segments and a.record == b.record
    assert b.file.name == S.DICT_FILE


def test_from_dict_errors_name_the_key(dist):
    with pytest.raises(S.ScenarioError) as err:
        S.from_dict({"master": {"stop": 1.0, "stepp": 0.1}, "fmu": {"plant": {"fmu": "WingFlap"}}}, dist=dist)
    assert err.value.file == S.DICT_FILE and err.value.key == "master.stepp"
    assert "closest: step" in err.value.message


@pytest.mark.parametrize(
    "edit, key, words",
    [
        (
            ('fmu = "VelocityFeedback"', 'fmu = "VelocityFeedback"\nstep = 0.0025'),
            "fmu.ctrl.step",
            "not a whole multiple",
        ),
        (('fmu = "VelocityFeedback"', 'fmu = "VelocityFeedback"\nstep = 0.03'), "fmu.ctrl.step", "does not divide"),
        (('to = "plant.u"', 'to = "plant.u"\ndelay = -1'), "connection[2].delay", ">= 0"),
        (('to = "plant.u"', 'to = "plant.u"\ndelay = 1.5'), "connection[2].delay", "integer"),
        (
            ('derivative = "load.f_b_dot"', 'derivative = "load.f_b_dot"\ndelay = 1'),
            "connection[3].delay",
            "cannot also pass a derivative",
        ),
        (
            ('fmu = "VelocityFeedback"', 'fmu = "VelocityFeedback"\nflavour = "fortran"'),
            "fmu.ctrl.flavour",
            "not one of",
        ),
    ],
)
def test_multirate_and_flavour_keys_are_checked(tmp_path, dist, edit, key, words):
    with pytest.raises(S.ScenarioError) as err:
        S.load(write(tmp_path, _edit(*edit)), dist=dist)
    assert err.value.key == key and words in err.value.message, str(err.value)


def test_multirate_keys_reach_the_scenario(tmp_path, dist):
    text = _edit('fmu = "VelocityFeedback"', 'fmu = "VelocityFeedback"\nstep = "5 ms"')
    text = text.replace('to = "plant.u"', 'to = "plant.u"\ndelay = 1', 1)
    sc = S.load(write(tmp_path, text), dist=dist)
    assert sc.fmus["ctrl"].step == pytest.approx(0.005) and sc.fmus["ctrl"].ratio(0.001) == 5
    assert [c.delay for c in sc.connections] == [0, 0, 1, 0]


def _with_binary(src, dst, change):
    import zipfile

    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename.endswith(".so"):
                data = change(data)
            zout.writestr(item, data)
    return dst


@pytest.mark.parametrize(
    "change, words",
    [
        (lambda d: d[: len(d) // 2], "is truncated"),
        (lambda d: d[:4096], "is truncated"),
        (lambda d: b"MZ" + d[2:], "not an ELF"),
        (lambda d: d[:18] + (183).to_bytes(2, "little") + d[20:], "another machine"),  # aarch64
    ],
)
def test_a_truncated_or_foreign_binary_is_refused_before_loading(tmp_path, dist, change, words):
    """A valid zip with a broken library used to kill the master with SIGBUS."""
    fmu = _with_binary(dist / "VelocityFeedback.fmu", tmp_path / "VF.fmu", change)
    text = _edit('fmu = "VelocityFeedback"', f'fmu = "{fmu}"')
    with pytest.raises(S.ScenarioError) as err:
        S.load(write(tmp_path, text), dist=dist)
    assert err.value.key == "fmu.ctrl.fmu" and words in err.value.message, str(err.value)
