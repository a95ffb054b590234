"""`wingflap check` standalone: the wheel installed into a fresh venv, run in
an empty folder outside any checkout with a PATH that holds no fmuCheck or
fmusim, passes a good FMU (exit 0) and fails a broken one (exit 1).

The venv sees the system's site-packages and the wheel goes in with
--no-deps: what is under test is the package's own files and defaults (its C
hosts and probe from package data, no path into a checkout), not pip's
resolution of numpy, scipy and fmpy from PyPI, which would make the test
minutes long and dependent on the network.  The editable install of the
checkout is shadowed (the venv's site-packages come first): the test asserts
that the wingflap it runs is the venv's.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent / "harness"))
import defect_fmus  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not shutil.which("cc"), reason="no C compiler (the C hosts and test FMUs need one)"),
]


@pytest.fixture(scope="module")
def venv(tmp_path_factory) -> Path:
    work = tmp_path_factory.mktemp("wheel")
    wheel_dir = work / "wheel"
    p = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(REPO), "--no-deps", "-q", "-w", str(wheel_dir)],
        capture_output=True,
        text=True,
        timeout=540,
    )
    if p.returncode:
        pytest.fail(f"pip wheel failed:\n{p.stderr[-2000:]}", pytrace=False)
    wheel = next(wheel_dir.glob("wingflap-*.whl"))
    env_dir = work / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(env_dir)], check=True, timeout=120)
    subprocess.run(
        [str(env_dir / "bin" / "python"), "-m", "pip", "install", "-q", "--no-deps", str(wheel)],
        check=True,
        timeout=300,
        capture_output=True,
    )
    return env_dir


def run_check(venv: Path, cwd: Path, *args) -> subprocess.CompletedProcess:
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("WINGFLAP_FMUCHECK", "WINGFLAP_FMUSIM", "PYTHONPATH", "VIRTUAL_ENV")
    }
    # the venv, the compiler and the system's programs; no fmuCheck, no fmusim
    env["PATH"] = os.pathsep.join([str(venv / "bin"), "/usr/bin", "/bin"])
    return subprocess.run(
        [str(venv / "bin" / "wingflap"), "check", *map(str, args)],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )


def test_wheel_installed_check_passes_good_and_fails_broken(venv, tmp_path):
    if any(Path(d, t).exists() for d in ("/usr/bin", "/bin") for t in ("fmuCheck", "fmusim")):
        pytest.skip("fmuCheck or fmusim is installed in /usr/bin: the PATH cannot leave them out")
    fmus = tmp_path / "fmus"
    good = defect_fmus.build(fmus, None)
    broken = defect_fmus.build(fmus, "ACCEPT_OUTPUT")
    empty = tmp_path / "empty"
    empty.mkdir()
    where = subprocess.run(
        [str(venv / "bin" / "python"), "-c", "import wingflap; print(wingflap.__file__)"],
        cwd=empty,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    assert Path(where).resolve().is_relative_to(venv.resolve()), f"not the wheel's wingflap: {where}"

    ok = run_check(venv, empty, good, "--json", "--skip", "vdmcheck")
    assert ok.returncode == 0, ok.stdout + ok.stderr
    doc = json.loads(ok.stdout)
    got = {c["check"]: c for c in doc["fmus"][0]["checks"]}
    for name in ("fmucheck", "fmusim"):
        assert got[name]["status"] == "not installed", got[name]
    for name in ("validate", "symbols", "host", "negative", "stepsize", "starttime"):
        assert got[name]["status"] == "pass", got[name]
    assert "C host (FMI 2.0)" in got["host"]["detail"]  # compiled from the wheel's package data

    bad = run_check(venv, empty, broken, "--skip", "vdmcheck")
    assert bad.returncode == 1, bad.stdout + bad.stderr
    assert "on the output x" in bad.stdout and "FAIL  Defect" in bad.stdout, bad.stdout

    helped = run_check(venv, empty, "--help")
    assert helped.returncode == 0 and "shared/fmi-tools" not in helped.stdout and "site-packages" not in helped.stdout
    assert list(empty.iterdir()) == []  # it wrote nothing where it ran
