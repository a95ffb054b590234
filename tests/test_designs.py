"""Sweeps over several parameters: grid, random, lhs, sobol and a table of points.

Oracles: itertools.product of the written values, scipy.stats.qmc / numpy drawn here
directly with the same seed, and the values converted by hand (lbf/ft, V_F)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from sweep_text import BASE

from wingflap.cosim import scenario as S

LBF_FT = 4.4482216152605 / 0.3048  # N/m: the international pound-force and foot, exact by definition


@pytest.fixture(scope="module")
def dist(native_dist):
    return native_dist(["WingFlap", "VelocityFeedback", "Disturbance"])


def load(tmp_path, dist, sweep, name="d"):
    p = tmp_path / f"{name}.toml"
    p.write_text(BASE.format(name=name) + sweep)
    return S.load(p, dist=dist)


def test_grid_is_every_combination_times_the_cases(tmp_path, dist):
    sc = load(
        tmp_path,
        dist,
        """
[sweep]
[sweep.parameters]
V = { values = ["0.8 V_F", "0.9 V_F", "1.02 V_F"] }
"load.P_m" = { values = ["0.5 lbf/ft", "1 lbf/ft"], label = "P_m" }
zeta_beta = { from = 0.01, to = 0.03, num = 3 }
""",
    )
    vs = sc.variants()
    want = list(itertools.product(["open", "closed"], ["0.8", "0.9", "1.02"], [0.5, 1.0], [0.01, 0.02, 0.03]))
    assert len(vs) == len(want) == sc.n_runs() == 36
    for v, (case, k, pm, z) in zip(vs, want):
        p = v.fmus["plant"].parameters
        assert v.case_label == case
        assert p["V"] == pytest.approx(float(k) * v.V_F, rel=1e-12)
        assert v.fmus["load"].parameters["P_m"] == pytest.approx(pm * LBF_FT, rel=1e-12)
        assert p["zeta_beta"] == pytest.approx(z, rel=1e-12)
        # the label names every swept value
        assert v.label == f"{case}, V = {k} V_F, P_m = {pm:g} lbf/ft, zeta_beta = {z:g}"


@pytest.mark.parametrize("design", ["random", "lhs", "sobol"])
def test_sampling_designs_are_scipys_points_in_the_ranges(tmp_path, dist, design):
    from scipy.stats import qmc

    sweep = f"""
[sweep]
design = "{design}"
samples = 16
seed = 7
[sweep.parameters]
V = {{ from = "0.8 V_F", to = "1.1 V_F" }}
"load.P_m" = {{ from = "0.5 lbf/ft", to = "2 lbf/ft" }}
"""
    sc = load(tmp_path, dist, sweep)
    rng = np.random.default_rng(7)
    u = {
        "random": lambda: rng.random((16, 2)),
        "lhs": lambda: qmc.LatinHypercube(d=2, rng=rng).random(16),
        "sobol": lambda: qmc.Sobol(d=2, scramble=True, rng=rng).random(16),
    }[design]()
    closed = [v for v in sc.variants() if v.case_label == "closed"]
    assert len(closed) == 16
    for v, (a, b) in zip(closed, u):
        assert v.fmus["plant"].parameters["V"] / v.V_F == pytest.approx(0.8 + 0.3 * a, rel=1e-5)
        assert v.fmus["load"].parameters["P_m"] / LBF_FT == pytest.approx(0.5 + 1.5 * b, rel=1e-5)
    if design == "lhs":  # one sample in each of the 16 strata of each axis
        ks = np.array([v.fmus["plant"].parameters["V"] / v.V_F for v in closed])
        assert sorted(np.floor((ks - 0.8) / 0.3 * 16).astype(int)) == list(range(16))
    # same seed, same points
    again = load(tmp_path, dist, sweep, name="d2")
    assert [v.label for v in again.variants()] == [v.label for v in sc.variants()]


def test_a_table_of_points_runs_as_given(tmp_path, dist):
    sc = load(
        tmp_path,
        dist,
        """
[sweep]
points = [{ V = "0.9 V_F", zeta_beta = 0.01 }, { V = "1.02 V_F", zeta_beta = 0.05 }]
""",
    )
    vs = [v for v in sc.variants() if v.case_label == "open"]
    assert [
        (round(v.fmus["plant"].parameters["V"] / v.V_F, 12), v.fmus["plant"].parameters["zeta_beta"]) for v in vs
    ] == [(0.9, 0.01), (1.02, 0.05)]


def test_the_one_parameter_form_still_works(tmp_path, dist):
    sc = load(
        tmp_path,
        dist,
        """
[sweep]
parameter = "V"
values = ["0.8 V_F", "1.02 V_F"]
""",
    )
    assert [v.label for v in sc.variants()] == [
        "open, V = 0.8 V_F",
        "open, V = 1.02 V_F",
        "closed, V = 0.8 V_F",
        "closed, V = 1.02 V_F",
    ]
    assert sc.variants()[1].sweep_text == "1.02 V_F"


@pytest.mark.parametrize(
    "sweep, key, words",
    [
        (
            '[sweep]\n[sweep.parameters]\nV = { values = [1.0] }\n"plant.V" = { values = [2.0] }\n',
            "sweep.parameters.plant.V",
            "swept twice",
        ),
        (
            "[sweep]\n[sweep.parameters]\nzeta_beta = { from = 0.03, to = 0.01, num = 3 }\n",
            "sweep.parameters.zeta_beta.to",
            "below from",
        ),
        (
            '[sweep]\n[sweep.parameters]\nV = { from = "1.1 V_F", to = "0.9 V_F", num = 3 }\n',
            "sweep.parameters.V.to",
            "below from",
        ),
        (
            '[sweep]\ndesign = "lhz"\nsamples = 4\n[sweep.parameters]\nV = { from = 1.0, to = 2.0 }\n',
            "sweep.design",
            "not one of grid, random, lhs or sobol",
        ),
        (
            "[sweep]\n[sweep.parameters]\nV = { from = 1.0, to = 2.0, num = 1000 }\n"
            "zeta_beta = { from = 0.0, to = 0.1, num = 1000 }\n",
            "sweep",
            "2000000 runs (2 case(s) x 1000000 points) is more than max_runs = 100000",
        ),
        (
            "[sweep]\n[sweep.parameters]\nV = { from = 1.0, to = 2.0, nmu = 3 }\n",
            "sweep.parameters.V.nmu",
            "closest: num",
        ),
        ('[sweep]\ndesign = "lhs"\n[sweep.parameters]\nV = { from = 1.0, to = 2.0 }\n', "sweep.samples", "missing"),
        (
            '[sweep]\ndesign = "sobol"\nsamples = 8\n[sweep.parameters]\nV = { values = [1.0, 2.0] }\n',
            "sweep.parameters.V.values",
            "grid",
        ),
        ("[sweep]\n[sweep.parameters]\nVV = { values = [1.0] }\n", "sweep.parameters.VV", "closest: V"),
    ],
)
def test_bad_sweeps_name_the_key(tmp_path, dist, sweep, key, words):
    with pytest.raises(S.ScenarioError) as e:
        load(tmp_path, dist, sweep)
    assert e.value.key == key and words in e.value.message, str(e.value)
    assert str(tmp_path) in str(e.value)


def test_max_runs_can_be_raised(tmp_path, dist):
    sc = load(tmp_path, dist, '[sweep]\nmax_runs = 3\nparameter = "V"\nvalues = [1.0]\n')
    assert sc.n_runs() == 2
    with pytest.raises(S.ScenarioError, match="4 runs .* more than max_runs = 3"):
        load(tmp_path, dist, '[sweep]\nmax_runs = 3\nparameter = "V"\nvalues = [1.0, 2.0]\n')


def test_the_python_api_takes_the_same_sweep(dist):
    import tomllib

    data = tomllib.loads(BASE.format(name="api"))
    data["sweep"] = {"design": "grid", "parameters": {"V": {"from": "0.8 V_F", "to": "1.0 V_F", "num": 3}}}
    sc = S.from_dict(data, dist=dist)
    assert sc.n_runs() == 6
    data["sweep"]["parameters"]["V"]["to"] = "0.7 V_F"
    with pytest.raises(S.ScenarioError, match=r"<dict>: sweep.parameters.V.to: .*below from"):
        S.from_dict(data, dist=dist)
