"""The wheel carries everything a user needs: a plain install (not editable)
builds working FMUs and runs a scenario from a folder outside the checkout.

The wheel is built from this checkout with pip, installed into a fresh venv
(its dependencies taken from this interpreter's site-packages, so nothing is
downloaded but the build backend), and driven from a temporary folder.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import venv
from pathlib import Path

import pytest

from wingflap.paths import REPO


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    if not (REPO / "pyproject.toml").is_file():
        pytest.skip("not a checkout")
    root = tmp_path_factory.mktemp("wheel")
    src = root / "src"
    # a copy, so that pip's build/ folder does not land in the checkout
    shutil.copytree(REPO, src, ignore=shutil.ignore_patterns(".git", "dist", "results", "build", "*.egg-info",
                                                              "__pycache__", ".pytest_cache"))
    p = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(root / "w"), str(src)],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    wheel = next((root / "w").glob("wingflap-*.whl"))
    env_dir = root / "venv"
    venv.create(env_dir, system_site_packages=True, with_pip=True)
    py = env_dir / "bin" / "python"
    p = subprocess.run([str(py), "-m", "pip", "install", "--no-deps", "-q", str(wheel)],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    return py, root


def run(py, *args, cwd):
    return subprocess.run([str(py), *args], capture_output=True, text=True, cwd=cwd, timeout=900)


def test_the_installed_package_is_the_wheel_not_the_checkout(installed):
    py, root = installed
    p = run(py, "-c", "import wingflap, wingflap.paths as P; print(wingflap.__file__); print(P.FMU_SRC)",
            cwd=root)
    where, fmu_src = p.stdout.split()
    assert str(root / "venv") in where and str(REPO) not in where
    assert fmu_src.startswith(str(root / "venv")) and fmu_src.endswith("wingflap/fmu_src")


def test_a_plain_install_builds_fmus_and_runs_a_scenario_elsewhere(installed):
    py, root = installed
    work = root / "elsewhere"
    work.mkdir()
    p = run(py, "-m", "wingflap.cli.main", "build", "--dist", str(work / "dist"), "--flavour", "native", cwd=work)
    assert p.returncode == 0, p.stderr[-3000:]
    fmus = sorted(x.name for x in (work / "dist").glob("*.fmu"))
    assert {"WingFlap.fmu", "VelocityFeedback.fmu", "Disturbance.fmu"} <= set(fmus)
    # the plant's sources and exported functions are really in it
    import zipfile
    with zipfile.ZipFile(work / "dist" / "WingFlap.fmu") as z:
        assert "sources/section.c" in z.namelist()
        assert b"<File name=" in z.read("modelDescription.xml")
    nm = subprocess.run(["nm", "-D", "--defined-only", "-"], input=zipfile.ZipFile(work / "dist" / "WingFlap.fmu")
                        .read("binaries/linux64/WingFlap.so"), capture_output=True)
    if nm.returncode == 0:
        assert b"fmi2DoStep" in nm.stdout
    shipped = run(py, "-c", "from wingflap.paths import SCENARIOS; print(SCENARIOS)", cwd=work).stdout.strip()
    scenario = work / "fig02.toml"
    shutil.copy(Path(shipped) / "fig02_blast_velocity_feedback.toml", scenario)
    p = run(py, "-m", "wingflap.cli.main", "run", str(scenario), "--dist", str(work / "dist"), "--stop", "0.05",
            "--workers", "1", "--out", str(work / "out"), cwd=work)
    assert p.returncode == 0, p.stderr[-3000:]
    summary = json.loads((work / "out" / "summary.json").read_text())
    assert len(summary["runs"]) == 3


def test_a_missing_fmu_names_the_command_that_builds_it(installed):
    py, root = installed
    work = root / "nothing_built"
    work.mkdir()
    shipped = run(py, "-c", "from wingflap.paths import SCENARIOS; print(SCENARIOS)", cwd=work).stdout.strip()
    p = run(py, "-m", "wingflap.cli.main", "run", str(Path(shipped) / "fig03_step_pulse_open_loop.toml"),
            "--dist", str(work / "dist"), cwd=work)
    assert p.returncode == 2 and "build it with" in p.stderr and "Traceback" not in p.stderr, p.stderr
