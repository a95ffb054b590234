"""A plain ``pip install .`` with no extras is enough for the core: it builds the FMUs,
runs Fig. 2 and checks an FMU from a folder outside the checkout, and a command that
needs an extra says which one in one line.

The checkout is copied and installed with pip into a fresh venv (no system site
packages: every dependency comes from the registry, as for a user), then driven
from temporary folders with the venv's ``wingflap`` script. Slow (a few minutes:
the dependencies are downloaded once per session) but run: CI runs it.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import tomllib
import venv
import zipfile
from pathlib import Path

import pytest

from wingflap.paths import REPO

pytestmark = pytest.mark.slow

# modules only an extra brings (pyproject.toml [project.optional-dependencies]); the test
# extra's oracle scikit-fuzzy too
NOT_IN_THE_CORE = ("dask", "distributed", "libcosimpy", "pythonfmu", "threadpoolctl", "skfuzzy")


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    if not (REPO / "pyproject.toml").is_file():
        pytest.skip("not a checkout")
    root = tmp_path_factory.mktemp("install")
    src = root / "src"
    # a copy, so that pip's build/ folder does not land in the checkout; outputs left out at
    # the top only (wingflap/results/ and wingflap/report/ are subpackages)
    top = {".git", "dist", "results", "build", "report", ".pytest_cache"}

    def ignore(folder, names):
        here = Path(folder).resolve() == REPO.resolve()
        return [n for n in names if (here and n in top) or n == "__pycache__" or n.endswith(".egg-info")]

    shutil.copytree(REPO, src, ignore=ignore)
    env_dir = root / "venv"
    venv.create(env_dir, system_site_packages=False, with_pip=True)
    py = env_dir / "bin" / "python"
    p = subprocess.run(
        [str(py), "-m", "pip", "install", "-q", "--disable-pip-version-check", str(src)],
        capture_output=True,
        text=True,
        timeout=900,
    )
    # only an unreachable registry skips (an impossible pin also says "No matching distribution": a failure)
    if p.returncode and ("NewConnectionError" in p.stderr or "Network is unreachable" in p.stderr):
        pytest.skip(f"the package registry is unreachable: {p.stderr.strip().splitlines()[-1]}")
    assert p.returncode == 0, p.stderr[-3000:]
    return py, env_dir / "bin" / "wingflap", root


def run(*args, cwd, timeout=900):
    return subprocess.run([str(a) for a in args], capture_output=True, text=True, cwd=cwd, timeout=timeout)


@pytest.fixture(scope="module")
def built(installed):
    """`wingflap build --dist DIR` in a folder outside the checkout, as `make demo` builds:
    every flavour a core install can build (native and FMI 3.0), the pythonfmu one left
    out in one line naming its extra."""
    py, wingflap, root = installed
    work = root / "elsewhere"
    work.mkdir()
    p = run(wingflap, "build", "--dist", work / "dist", cwd=work)
    assert p.returncode == 0, p.stderr[-3000:]
    assert "the pythonfmu flavour left out: it needs the pythonfmu extra" in p.stderr, p.stderr[-3000:]
    assert (work / "dist" / "WingFlap.fmu").is_file() and (work / "dist" / "fmi3" / "WingFlap.fmu").is_file()
    assert not (work / "dist" / "pythonfmu").exists()
    return work


def test_the_installed_package_is_the_copy_not_the_checkout(installed):
    py, _, root = installed
    p = run(py, "-c", "import wingflap, wingflap.paths as P; print(wingflap.__file__); print(P.FMU_SRC)", cwd=root)
    where, fmu_src = p.stdout.split()
    assert str(root / "venv") in where and str(REPO) not in where
    assert fmu_src.startswith(str(root / "venv")) and fmu_src.endswith("wingflap/fmu_src")


def test_the_core_install_brings_no_extra_and_every_subpackage(installed):
    py, wingflap, root = installed
    code = (
        "import importlib.util as u, sys; names = sys.argv[1:]; "
        "print(' '.join(n for n in names if u.find_spec(n) is not None))"
    )
    p = run(py, "-c", code, *NOT_IN_THE_CORE, cwd=root)
    assert p.returncode == 0 and p.stdout.split() == [], f"the core install pulled in {p.stdout.split()}"
    # every subpackage of the checkout is in the installed package (pyproject.toml lists them)
    subpackages = sorted(
        "wingflap." + ".".join(f.parent.relative_to(REPO / "wingflap").parts)
        for f in (REPO / "wingflap").rglob("__init__.py")
        if f.parent != REPO / "wingflap"
    )
    p = run(
        py,
        "-c",
        "import importlib, sys; [importlib.import_module(m) for m in sys.argv[1:]]",
        *[m for m in subpackages if m != "wingflap.report"],
        cwd=root,
    )  # report needs its extra
    assert p.returncode == 0, p.stderr[-2000:]
    declared = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["version"]
    p = run(wingflap, "--version", cwd=root)
    assert (p.returncode, p.stdout) == (0, f"wingflap {declared}\n")


def test_a_plain_install_builds_fmus_that_export_only_fmi_functions(built):
    fmus = sorted(x.name for x in (built / "dist").glob("*.fmu"))
    assert {"WingFlap.fmu", "VelocityFeedback.fmu", "Disturbance.fmu"} <= set(fmus)
    with zipfile.ZipFile(built / "dist" / "WingFlap.fmu") as z:
        assert "sources/section.c" in z.namelist()
        assert b"<File name=" in z.read("modelDescription.xml")
        so = built / "WingFlap.so"
        so.write_bytes(z.read("binaries/linux64/WingFlap.so"))
    if shutil.which("nm") is None:
        pytest.skip("nm (binutils) is not installed: cannot list the exported symbols")
    nm = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True)
    assert nm.returncode == 0, nm.stderr
    # "address type name": the dynamic symbols the library defines
    exported = [line.split()[-1] for line in nm.stdout.splitlines() if line.strip()]
    assert "fmi2DoStep" in exported and "fmi2Instantiate" in exported
    assert [s for s in exported if not s.startswith("fmi2")] == [], "exported beyond the FMI 2.0 API"


def test_a_plain_install_runs_fig02_elsewhere(installed, built):
    py, wingflap, root = installed
    shipped = run(py, "-c", "from wingflap.paths import SCENARIOS; print(SCENARIOS)", cwd=built).stdout.strip()
    scenario = built / "fig02.toml"
    shutil.copy(Path(shipped) / "fig02_blast_velocity_feedback.toml", scenario)
    p = run(wingflap, "run", scenario, "--dist", built / "dist", "--workers", "1", "--out", built / "out", cwd=built)
    assert p.returncode == 0, p.stderr[-3000:]
    summary = json.loads((built / "out" / "summary.json").read_text())
    assert len(summary["runs"]) == 3
    assert (built / "out" / "fig02_blast_velocity_feedback.png").stat().st_size > 10_000


def test_a_plain_install_checks_an_fmu(installed, built):
    """`wingflap check` on one native FMU passes with nothing but the core installed. The
    libcosim check needs the ssp extra (not installed here), so it is skipped by name, as is
    VDMCheck2 without Java; fmuCheck and fmusim are reported "not installed"."""
    py, wingflap, root = installed
    skips = ["--skip", "cosim"]
    if shutil.which("java") is None:
        skips += ["--skip", "vdmcheck"]
    p = run(wingflap, "check", built / "dist" / "VelocityFeedback.fmu", "--json", *skips, cwd=built)
    try:
        report = json.loads(p.stdout)
        failed = [
            (r.get("check"), r.get("detail", "")[:300])
            for f in report["fmus"]
            for r in f["checks"]
            if r.get("status") not in ("pass", "skipped", "n/a", "not installed")
        ]
    except (ValueError, KeyError, TypeError):
        failed = p.stdout[-3000:]
    assert p.returncode == 0, (failed, p.stderr[-3000:])


def test_a_command_that_needs_an_extra_names_it(installed, tmp_path):
    py, wingflap, root = installed
    p = run(wingflap, "report", "--out", tmp_path / "r", cwd=tmp_path)
    assert (p.returncode, p.stderr) == (2, "wingflap report needs the report extra: pip install 'wingflap[report]'\n")
    p = run(wingflap, "build", "--flavour", "pythonfmu", "--dist", tmp_path / "d", cwd=tmp_path)
    assert p.returncode == 2 and "needs the pythonfmu extra: pip install 'wingflap[pythonfmu]'" in p.stderr, p.stderr[
        -2000:
    ]
    assert "Traceback" not in p.stderr


def test_a_missing_fmu_names_the_command_that_builds_it(installed):
    py, wingflap, root = installed
    work = root / "nothing_built"
    work.mkdir()
    shipped = run(py, "-c", "from wingflap.paths import SCENARIOS; print(SCENARIOS)", cwd=work).stdout.strip()
    p = run(wingflap, "run", Path(shipped) / "fig03_step_pulse_open_loop.toml", "--dist", work / "dist", cwd=work)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    assert "build it with `wingflap build --dist" in p.stderr and "build_fmu.py" not in p.stderr, p.stderr


def test_bare_wingflap_is_a_usage_error(installed):
    py, wingflap, root = installed
    p = run(wingflap, cwd=root)
    assert p.returncode == 2 and p.stderr.startswith("usage: wingflap COMMAND") and p.stdout == ""
