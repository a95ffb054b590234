"""Every native FMU's binaries for the three platforms (wingflap.fmi.platforms),
tested where they run.

Oracles:
- the linux64 / x86_64-linux run of the same FMU, by the same C host
  (wingflap/fmi/host/, cross-compiled with the same flags) through the same
  spec and sequence as `wingflap check`'s host check (host_spec: parameters,
  initialisation, steps, FMU-state get/set and serialise, reset, two
  instances): the win64 binaries under wine, the aarch64 ones under qemu;
- the export tables read by binutils (nm -D for ELF, objdump -p for the DLL),
  not by our code, and the set of functions the linux64 binary exports.

Bit for bit: with constant inputs every platform's outputs equal linux64's
(np.array_equal).  With the check's wiggled inputs (start + A sin(7.3 t)) the
win64 rows may differ in the last bits: the *host's* sin is msvcrt's there, so
the inputs differ by an ulp (the FMU never calls sin from a C library:
wf_math.c); they are held to 1e-14 of each signal's scale.  aarch64 uses
glibc's sin like x86-64 and is bit-identical with either input.

Skips, with the reason, where wine, qemu or a cross compiler is absent.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

from wingflap.check.checks import host_spec
from wingflap.fmi import host
from wingflap.fmi import platforms as plat
from wingflap.fmus import fmi3 as build_fmi3
from wingflap.fmus import native as build_native

MODELS = build_native.available_models()
STOP = 0.5  # s of each run (500 steps of the default 1 ms)
WIN_WIGGLE_TOL = 1e-14
CASES = [(m, "2.0", p.name) for m in MODELS for p in plat.for_fmi("2.0") if p is not plat.NATIVE] + [
    (m, "3.0", p.name) for m in MODELS for p in plat.for_fmi("3.0") if p is not plat.NATIVE
]


def _skip_unless_buildable(p: plat.Platform) -> None:
    why = p.compiler_missing()
    if why:
        pytest.skip(f"{p.name}: {why}")


def _skip_unless_runnable(p: plat.Platform) -> None:
    _skip_unless_buildable(p)
    why = p.runner_missing()
    if why:
        pytest.skip(why)


@pytest.fixture(scope="session")
def fmu_dir(native_fmu, tmp_path_factory):
    """fmu_dir(model, version) -> the freshly built FMU of that model, unpacked."""
    done: dict = {}

    def get(model: str, version: str) -> Path:
        key = (model, version)
        if key not in done:
            if version == "2.0":
                fmu = native_fmu(model)
            else:
                fmu = build_fmi3.ensure_built(tmp_path_factory.mktemp(f"fmi3_{model}"), models=[model])[model]
            folder = tmp_path_factory.mktemp(f"unpacked_{model}_{version[0]}")
            with zipfile.ZipFile(fmu) as zf:
                zf.extractall(folder)
            done[key] = folder
        return done[key]

    return get


@pytest.fixture(scope="session")
def hosts(tmp_path_factory):
    """hosts(platform, version) -> the package's C host compiled for it (once)."""
    done: dict = {}
    folder = tmp_path_factory.mktemp("hosts")

    def get(p: plat.Platform, version: str) -> Path:
        if (p.name, version) not in done:
            done[p.name, version] = plat.compile_host(p, version, folder / p.name)
        return done[p.name, version]

    return get


def _spec(folder: Path, constant: bool) -> str:
    """The host check's spec (host_spec) printing the outputs after every step;
    constant: each Real input held at start + A (A = the wiggle's amplitude)."""
    text = host_spec(folder, host.model_description(folder), stop_time=STOP)
    text = re.sub(r"^every \d+$", "every 1", text, flags=re.M)
    if constant:

        def hold(m):
            value, amp = float(m.group(2)), float(m.group(3))
            return f"input {m.group(1)} {value + amp!r} 0.0 {m.group(4)}"

        text = re.sub(r"^input (R \d+) (\S+) (\S+) (.*)$", hold, text, flags=re.M)
    return text


def _run(p: plat.Platform, folder: Path, version: str, hosts, constant: bool):
    r = plat.run_host(p, folder, _spec(folder, constant), hosts(p, version))
    assert r.ok, f"{p.name} host failed (rc {r.returncode}):\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}"
    assert r.rows, "the host printed no outputs"
    return r


# ------------------------------------------------------------- run them


@pytest.mark.parametrize("model,version,platform", CASES)
def test_binary_runs_as_linux64_does(model, version, platform, fmu_dir, hosts):
    """The platform's binary, by the host built for it, through the check's
    sequence: every FMI call and the host's own comparisons pass (reset and
    FMU-state round trips reproduce the run bit-exactly, two instances agree),
    and the outputs equal linux64's: bit for bit with constant inputs; with the
    wiggled inputs bit for bit on aarch64 and within 1e-14 on win64 (msvcrt's
    sin in the host)."""
    p = plat.BY_NAME[platform]
    _skip_unless_runnable(p)
    folder = fmu_dir(model, version)
    for constant in (True, False):
        ref = _run(plat.NATIVE, folder, version, hosts, constant)
        got = _run(p, folder, version, hosts, constant)
        assert got.checks == ref.checks
        assert sorted(got.rows) == sorted(ref.rows)
        for key in ref.rows:
            a, b = ref.rows[key], got.rows[key]
            assert a.shape == b.shape and np.all(np.isfinite(a))
            if constant or p is plat.AARCH64:
                assert np.array_equal(a, b), (
                    f"{platform} {key}: not bit-identical (largest difference {np.max(np.abs(a - b)):.3g})"
                )
            else:
                scale = np.maximum(1.0, np.max(np.abs(a), axis=0))
                assert np.max(np.abs(a - b) / scale) <= WIN_WIGGLE_TOL


# ------------------------------------------------------- what they export


def _elf_exports(path: Path, p: plat.Platform) -> set:
    nm = "aarch64-linux-gnu-nm" if p is plat.AARCH64 and shutil.which("aarch64-linux-gnu-nm") else "nm"
    if not shutil.which(nm):
        pytest.skip(f"no {nm} (binutils)")
    r = subprocess.run([nm, "-D", "--defined-only", str(path)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return {line.split()[-1] for line in r.stdout.splitlines() if len(line.split()) >= 3}


def _objdump(path: Path) -> str:
    tool = "x86_64-w64-mingw32-objdump"
    if not shutil.which(tool):
        pytest.skip(f"no {tool} (binutils-mingw-w64-x86-64)")
    r = subprocess.run([tool, "-p", str(path)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return r.stdout


def _dll_exports(path: Path) -> set:
    text = _objdump(path)
    assert "[Ordinal/Name Pointer] Table" in text, f"{path.name} has no export table"
    table = text.split("[Ordinal/Name Pointer] Table", 1)[1].split("\n\n", 1)[0]
    return {m.group(1) for m in re.finditer(r"^\s*\[\s*\d+\]\s+(\S+)", table, flags=re.M)}


def _exports(path: Path, p: plat.Platform) -> set:
    return _dll_exports(path) if p is plat.WIN64 else _elf_exports(path, p)


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_every_binary_exports_only_the_fmi_functions(model, version, fmu_dir):
    """Per platform: the binary exports fmi2* (fmi3*) functions and nothing else,
    the same set on every platform; the DLL imports only KERNEL32.dll and
    msvcrt.dll (libgcc linked statically)."""
    folder = fmu_dir(model, version)
    prefix = "fmi3" if version == "3.0" else "fmi2"
    sets = {}
    for p in plat.for_fmi(version):
        lib = p.library(folder, model, version)
        if not lib.is_file():
            assert p.compiler_missing(), f"{lib.name} missing for {p.name} though its compiler works"
            continue
        names = _exports(lib, p)
        assert names and all(n.startswith(prefix) for n in names), (
            f"{p.name} exports more than {prefix}*: {sorted(n for n in names if not n.startswith(prefix))}"
        )
        get_state = "fmi2GetFMUstate" if version == "2.0" else "fmi3GetFMUState"
        assert {f"{prefix}DoStep", f"{prefix}FreeInstance", get_state} <= names
        sets[p.name] = names
        if p is plat.WIN64:
            dlls = set(re.findall(r"DLL Name: (\S+)", _objdump(lib)))
            assert dlls <= {"KERNEL32.dll", "msvcrt.dll"}, f"{lib.name} imports {sorted(dlls)}"
    assert len({frozenset(s) for s in sets.values()}) == 1, {k: len(v) for k, v in sets.items()}


def test_fmi2_fmus_carry_no_arm_binary_and_fmi3_three(fmu_dir):
    """FMI 2.0 names no ARM platform: the FMI 2.0 FMU has linux64 (and win64),
    the FMI 3.0 one x86_64-linux, x86_64-windows, aarch64-linux (as far as the
    compilers are here)."""
    for version in ("2.0", "3.0"):
        folder = fmu_dir("WingFlap", version)
        have = {d.name for d in (folder / "binaries").iterdir()}
        want = {p.folder(version) for p in plat.for_fmi(version) if not p.compiler_missing()}
        assert have == want
    assert plat.for_fmi("2.0") == (plat.LINUX64, plat.WIN64)


# ------------------------------------------------------------ the builds


@pytest.mark.parametrize("platform", [p.name for p in plat.PLATFORMS])
def test_a_warning_fails_the_build_on_every_compiler(platform, tmp_path):
    """-Wall -Wextra -Werror on every compiler: an unused variable is an error."""
    p = plat.BY_NAME[platform]
    _skip_unless_buildable(p)
    (tmp_path / "src").mkdir()
    (tmp_path / "src" / "bad.c").write_text("int fmi2Bad(void) { int unused; return 0; }\n")
    with pytest.raises(build_native.BuildError, match="unused"):
        build_native.compile_binary("Bad", tmp_path / "src", tmp_path / f"bad{p.suffix}", platform=p)
    assert {"-Wall", "-Wextra", "-Werror", "-ffp-contract=off"} <= set(plat.COMMON_CFLAGS)


def test_a_missing_cross_compiler_is_left_out_in_one_line(monkeypatch, tmp_path, capsys):
    """Without mingw the build still makes the FMU (linux64 only) and says in
    one line what it left out."""
    import dataclasses

    gone = dataclasses.replace(plat.WIN64, cc="no-such-x86_64-w64-mingw32-gcc")
    monkeypatch.setattr(plat, "PLATFORMS", (plat.LINUX64, gone, plat.AARCH64))
    monkeypatch.setattr(plat, "WIN64", gone)
    monkeypatch.setattr(build_native, "_told", set())
    fmu = build_native.build_fmu("VelocityFeedback", tmp_path)
    with zipfile.ZipFile(fmu) as zf:
        folders = {n.split("/")[1] for n in zf.namelist() if n.startswith("binaries/")}
    assert folders == {"linux64"}
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and "no-such-x86_64-w64-mingw32-gcc" in err[0] and "win64" in err[0], err
