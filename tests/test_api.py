"""The README's Python example runs as written (a documentation test: the
digital loop it builds is held to the exact sampled-data solution in
tests/test_multirate.py), and returns what it says: named numpy arrays in SI."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from wingflap.paths import REPO


@pytest.fixture(scope="module")
def example() -> str:
    readme = (REPO / "README.md").read_text()
    m = re.search(r"<!-- api-example[^>]*-->\s*```python\n(.*?)```", readme, re.S)
    assert m, "README.md has no api-example block"
    return m.group(1)


def test_the_readme_example_runs(example, native_dist, tmp_path):
    dist = native_dist(["WingFlap", "LQR"])
    p = subprocess.run(
        [sys.executable, "-c", example],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
        env={**__import__("os").environ, "WINGFLAP_DIST": str(dist)},
    )
    assert p.returncode == 0, p.stderr
    peak, unit = p.stdout.split()
    assert unit == "rad" and 0 < float(peak) < 0.02  # started at 0.5 deg = 0.0087 rad, controlled


def test_results_as_arrays_and_records(native_dist):
    import os

    import numpy as np

    import wingflap

    os.environ["WINGFLAP_DIST"] = str(native_dist(["WingFlap", "VelocityFeedback"]))
    try:
        sc = wingflap.scenario_from_dict(
            {
                "master": {"stop": 0.01, "step": 1e-3},
                "fmu": {
                    "plant": {"fmu": "WingFlap", "parameters": {"alpha_0": 0.01}},
                    "ctrl": {"fmu": "VelocityFeedback"},
                },
                "connection": [
                    {"from": "plant.h_dot", "to": "ctrl.h_dot"},
                    {"from": "plant.alpha_dot", "to": "ctrl.alpha_dot"},
                    {"from": "ctrl.u", "to": "plant.u"},
                ],
                "record": ["plant.alpha", "ctrl.u"],
            }
        )
        res = wingflap.run(sc)
    finally:
        del os.environ["WINGFLAP_DIST"]
    arrays = res.arrays()
    assert list(arrays) == ["time", "plant.alpha", "ctrl.u"]
    assert np.array_equal(arrays["ctrl.u"], res["ctrl.u"]) and res["time"][-1] == pytest.approx(0.01)
    rec = res.to_records()
    assert rec.dtype.names == ("time", "plant.alpha", "ctrl.u") and np.array_equal(
        rec["plant.alpha"], res["plant.alpha"]
    )
    assert res.units == {"plant.alpha": "rad", "ctrl.u": "N.m/m"}
    try:
        import pandas  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match="needs pandas"):
            res.to_dataframe()
    else:
        df = res.to_dataframe()
        assert list(df.columns) == ["plant.alpha", "ctrl.u"] and df.attrs["units"]["ctrl.u"] == "N.m/m"


# ------------------------------------------------------------------ the one command line


def _wingflap(*args, **kw):
    return subprocess.run([sys.executable, "-m", "wingflap", *args], capture_output=True, text=True, timeout=120, **kw)


def test_version_is_the_distributions_one_source():
    import tomllib
    from importlib.metadata import version

    import wingflap

    declared = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["version"]
    assert version("wingflap") == declared == wingflap.__version__
    p = _wingflap("--version")
    assert (p.returncode, p.stdout, p.stderr) == (0, f"wingflap {declared}\n", "")


def test_bare_wingflap_is_a_usage_error_and_help_is_not():
    p = _wingflap()
    assert p.returncode == 2 and p.stdout == "" and p.stderr.startswith("usage: wingflap COMMAND")
    p = _wingflap("--help")
    assert p.returncode == 0 and p.stdout.startswith("usage: wingflap COMMAND") and p.stderr == ""
    for command in ("run", "flutter", "build", "check", "report", "export-ssp"):
        assert f"  {command} " in p.stdout, command
    p = _wingflap("fluter")
    assert p.returncode == 2 and "unknown command 'fluter'" in p.stderr


def test_every_command_answers_help_from_its_cli_module():
    from wingflap.cli import main as cli

    for name in cli.COMMANDS:
        module = cli._module(name)
        if module is None:
            continue
        p = _wingflap(name, "--help")
        assert p.returncode == 0 and f"wingflap {name}" in p.stdout.replace("python build_fmu.py", "wingflap build"), (
            name,
            module,
            p.stdout[:200],
            p.stderr[-500:],
        )


def test_a_missing_extra_is_one_line_naming_it(monkeypatch, capsys):
    """jinja2 made unimportable: `wingflap report` names the report extra and exits 2."""
    from wingflap.cli import main as cli

    monkeypatch.setitem(sys.modules, "jinja2", None)  # import jinja2 -> ImportError
    assert cli.main(["report", "--out", "unused"]) == 2
    err = capsys.readouterr().err
    assert err == "wingflap report needs the report extra: pip install 'wingflap[report]'\n"
