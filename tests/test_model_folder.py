"""A model is one folder: a copy of fmu_src/VelocityFeedback renamed MyLaw, with
the model name changed in its declaration and no other edit, is built (FMI 2.0
and 3.0, every platform with a compiler), documented and tested.

Done in a temporary copy of fmu_src/ that WINGFLAP_FMU_SRC points at, in child
processes (paths.FMU_SRC is read once per process).  Oracles: the law's closed
form u = -(g_h h_dot + g_alpha alpha_dot) (paper Eq. 22) in fmpy and in the
package's C host (an importer that is not Python), and pytest's own collection
(the per-model tests list MyLaw).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from wingflap.fmi import host
from wingflap.paths import FMU_SRC, REPO

NEW = "MyLaw"
G_H, G_ALPHA = 3.0, 7.0  # the gains set in the runs below (N.s/m, N.m.s/m/rad)


def _child(args, env, timeout=900):
    r = subprocess.run([sys.executable, *args], capture_output=True, text=True, env=env, timeout=timeout, cwd=REPO)
    assert r.returncode == 0, f"{' '.join(args)} failed (rc {r.returncode}):\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return r


@pytest.fixture(scope="module")
def new_model(tmp_path_factory):
    """(env, dist, docs folder) after copying the folder and building MyLaw."""
    tmp = tmp_path_factory.mktemp("model_folder")
    src = tmp / "fmu_src"
    shutil.copytree(FMU_SRC, src, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(src / "VelocityFeedback", src / NEW)
    toml = src / NEW / "model.toml"
    text = toml.read_text()
    assert text.count('name = "VelocityFeedback"') == 1
    toml.write_text(text.replace('name = "VelocityFeedback"', f'name = "{NEW}"'))
    env = {**os.environ, "WINGFLAP_FMU_SRC": str(src)}
    dist = tmp / "dist"
    out = _child(["build_fmu.py", "--dist", str(dist), "--flavour", "native", "--flavour", "fmi3", "--model", NEW], env)
    assert f"{NEW}.fmu" in out.stdout
    docs = tmp / "docs"
    docs.mkdir()
    shutil.copy2(REPO / "docs" / "controllers.md", docs / "controllers.md")
    _child(["-m", "wingflap.cli.build", "--update-docs", "--model", NEW, "--docs-dir", str(docs)], env)
    return env, dist, docs


def test_it_is_discovered_and_built_for_both_fmi_versions(new_model):
    env, dist, _ = new_model
    r = _child(["-c", "import json; from wingflap.fmus import build; print(json.dumps(build.models()))"], env)
    assert NEW in json.loads(r.stdout.strip().splitlines()[-1])
    for fmu in (dist / f"{NEW}.fmu", dist / "fmi3" / f"{NEW}.fmu"):
        md = host.model_description(fmu)
        assert md.modelName == NEW and md.coSimulation.modelIdentifier == NEW


def test_it_is_documented(new_model):
    _, _, docs = new_model
    text = (docs / "controllers.md").read_text()
    assert f"BEGIN GENERATED VARIABLES TABLE {NEW} " in text and f"END GENERATED VARIABLES TABLE {NEW}" in text
    table = text.split(f"BEGIN GENERATED VARIABLES TABLE {NEW} ", 1)[1].split("END GENERATED", 1)[0]
    assert "`g_h`" in table and "`alpha_dot`" in table and "`u`" in table


def _closed_form(h_dot, alpha_dot):
    return -(G_H * h_dot + G_ALPHA * alpha_dot)


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_fmpy_runs_it_as_the_law_says(new_model, version):
    import fmpy

    _, dist, _ = new_model
    fmu = dist / f"{NEW}.fmu" if version == "2.0" else dist / "fmi3" / f"{NEW}.fmu"
    res = fmpy.simulate_fmu(
        str(fmu),
        fmi_type="CoSimulation",
        stop_time=0.1,
        step_size=1e-3,
        start_values={"g_h": G_H, "g_alpha": G_ALPHA, "h_dot": 0.4, "alpha_dot": -0.2},
    )
    assert np.allclose(res["u"], _closed_form(0.4, -0.2), rtol=1e-15, atol=0)


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_the_c_host_runs_it_through_the_check_sequence(new_model, version, tmp_path):
    import zipfile

    _, dist, _ = new_model
    fmu = dist / f"{NEW}.fmu" if version == "2.0" else dist / "fmi3" / f"{NEW}.fmu"
    folder = tmp_path / "fmu"
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(folder)
    exe = (host.compile_host3 if version == "3.0" else host.compile_host)(tmp_path)
    md = host.model_description(folder)
    spec = host.spec_text(
        folder,
        md,
        stop=0.2,
        sets={"g_h": G_H, "g_alpha": G_ALPHA, "h_dot": 0.4, "alpha_dot": -0.2},
        wiggle=False,
        rounds=2,
        together=2,
        every=1,
    )
    (tmp_path / "spec").write_text(spec)
    r = host.run_spec(exe, tmp_path / "spec")
    assert r.ok, r.stdout[-2000:] + r.stderr[-2000:]
    for rows in r.rows.values():
        assert np.allclose(rows[:, 1], _closed_form(0.4, -0.2), rtol=1e-15, atol=0)


def test_the_per_model_tests_list_it(new_model):
    """The tests that parametrise over the models collect MyLaw with no edit."""
    env, _, _ = new_model
    files = [
        "tests/test_fmi3.py",
        "tests/test_platforms.py",
        "tests/test_state_machine.py",
        "tests/test_native_robustness.py",
        "tests/test_source_builds.py",
    ]
    r = _child(["-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider", *files], env, timeout=300)
    for f in files:
        ids = [line for line in r.stdout.splitlines() if line.startswith(f) and NEW in line]
        assert ids, f"{f} collects no test of {NEW}"
