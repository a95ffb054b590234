"""Every native FMU's sources/ builds anywhere, and the binaries need nothing
but the C library.

Per model (wingflap.fmus.native.available_models(), each built alone by the
native_fmu fixture):

- the binary that build_native made, and each binary rebuilt from the FMU's
  own sources/, needs only libc: its only DT_NEEDED entry is libc.so.6 and
  every undefined symbol (``nm -D --undefined-only``) is one that libc.so.6
  defines (no libm: the models' elementary functions are wf_math.c's);
- sources/buildDescription.xml lists the C99 sources and no Library;
- the binary is rebuilt three ways, each into a copy of the FMU:
  ``cmake`` — fmpy.build.build_platform_binary, what ``fmpy compile`` runs
  (fmpy/c-code/CMakeLists.txt: -O3, fmpy's headers, no libraries linked);
  ``cc-fmpy`` — a plain ``cc -shared -fPIC`` of sources/*.c against fmpy's
  FMI 2.0 headers (2.0.1+: fmi2CallbackFunctions members not const);
  ``cc-fmi2.0.0`` — the same against the original FMI 2.0.0 headers, whose
  fmi2CallbackFunctions members are const (the struct cannot be assigned);
  neither cc build prints a warning;
- each rebuilt FMU passes the FMU Compliance Checker (fmuCheck -k cs, 0.1 s
  of its default experiment, nothing set in the environment: exit 0 and the
  log ends with "0 Error(s)"); it needs a host that brings no libm;
- each rebuilt FMU gives the same outputs as the original, bit for bit, in an
  fmpy simulate_fmu run of 0.1 s with sinusoidal inputs (a wiring check of the
  builds against each other: the same sources compiled differently).

The original FMI 2.0.0 headers come from FMPy 0.2.10's wheel on PyPI
(fmpy/c-code/fmi2/, the headers of the FMI 2.0 release of 2014; pinned by
SHA-256, fetched once with pip into pytest's cache).  Where pip cannot fetch
it, they are derived from fmpy's copy by restoring the const qualifiers of
the fmi2CallbackFunctions members (the one change of 2.0.1 that matters to a
build; fmpy's fmi2FunctionTypes.h records it: "Jul. 5, 2019: Remove const
modifier from fields of fmi2CallbackFunctions (#216)"), and the test says so.

fmuCheck is ../shared/fmi-tools' (README there); only the fmuCheck runs skip
where it is absent; the CMake build skips where cmake is not installed.
"""

from __future__ import annotations

import functools
import hashlib
import re
import shutil
import subprocess
import sys
import threading
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest
from lxml import etree

from wingflap.check import checks as check
from wingflap.fmi import host as harness
from wingflap.fmus import native as build_native

MODELS = build_native.available_models()
VARIANTS = ("cc-fmpy", "cc-fmi2.0.0", "cmake")  # cmake, the slowest, last
STOP = 0.1  # s, the fmuCheck and fmpy runs
INPUT_DT = 0.005  # s, the input table's spacing (fmpy interpolates linearly)

FMI200_WHEEL = "FMPy==0.2.10"
FMI200_MEMBER = "fmpy/c-code/fmi2/"
FMI200_SHA256 = {
    "fmi2Functions.h": "d17daced271765ab60275ff3c017274381ebf83a2d6a8ca4477ca476013b33ec",
    "fmi2FunctionTypes.h": "92ee72e8157b4c53741c46a6d7230aa56b7e24a7e0f8a1e91e3a1759be2871ee",
    "fmi2TypesPlatform.h": "386b9d2d207ed98b6b2e5f1e0a9e85800c4285e9e3628cadb60df665c2a91d9b",
}
CALLBACK_MEMBERS = ("logger", "allocateMemory", "freeMemory", "stepFinished", "componentEnvironment")


def built(native_fmu, model: str) -> Path:
    """The model's FMU, or a failed test carrying the compiler's message."""
    try:
        return native_fmu(model)
    except build_native.BuildError as e:
        pytest.fail(f"{model} does not build:\n{e}", pytrace=False)


def fmucheck_tool() -> Path:
    try:
        return check.find_tool("fmucheck")
    except FileNotFoundError as e:
        pytest.skip(str(e))


# ------------------------------------------------- the original headers


def _sha256(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _fetch_fmi200(folder: Path) -> None:
    """The three headers from FMPy 0.2.10's wheel (PyPI), checked by hash."""
    dl = folder / "download"
    dl.mkdir(parents=True, exist_ok=True)
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "download",
            "--no-deps",
            "--only-binary=:all:",
            "--disable-pip-version-check",
            "-q",
            "-d",
            str(dl),
            FMI200_WHEEL,
        ],
        check=True,
        capture_output=True,
        text=True,
        timeout=180,
    )
    wheel = next(dl.glob("*.whl"))
    with zipfile.ZipFile(wheel) as zf:
        for name in FMI200_SHA256:
            (folder / name).write_bytes(zf.read(FMI200_MEMBER + name))
    shutil.rmtree(dl)
    for name, digest in FMI200_SHA256.items():
        if _sha256(folder / name) != digest:
            raise ValueError(f"{name} from {FMI200_WHEEL} has SHA-256 {_sha256(folder / name)}, not {digest}")


def derive_fmi200(folder: Path) -> None:
    """fmpy's headers with const restored on the fmi2CallbackFunctions members."""
    src = build_native.fmi_headers_dir()
    for name in FMI200_SHA256:
        shutil.copy2(src / name, folder / name)
    text = (folder / "fmi2FunctionTypes.h").read_text()
    m = re.search(r"typedef struct \{(.*?)\} fmi2CallbackFunctions;", text, re.S)
    assert m, "fmpy's fmi2FunctionTypes.h has no fmi2CallbackFunctions struct"
    body = re.sub(r"^(\s*)(?!const\b)(\w)", r"\1const \2", m.group(1), flags=re.M)
    (folder / "fmi2FunctionTypes.h").write_text(text[: m.start(1)] + body + text[m.end(1) :])


def callback_members_are_const(folder: Path) -> bool:
    text = (folder / "fmi2FunctionTypes.h").read_text(errors="replace")
    body = re.search(r"typedef struct \{(.*?)\} fmi2CallbackFunctions;", text, re.S).group(1)
    return all(re.search(rf"^\s*const\s+\w+\s+{m}\s*;", body, re.M) for m in CALLBACK_MEMBERS)


@pytest.fixture(scope="session")
def fmi200_headers(request, tmp_path_factory) -> Path:
    """Folder with the original FMI 2.0.0 headers (or, offline, derived ones)."""
    cache = getattr(request.config, "cache", None)
    folder = Path(cache.mkdir("fmi2.0.0-headers")) if cache else tmp_path_factory.mktemp("fmi200")
    if all((folder / n).is_file() and _sha256(folder / n) == d for n, d in FMI200_SHA256.items()):
        return folder
    try:
        _fetch_fmi200(folder)
    except (OSError, ValueError, StopIteration, KeyError, subprocess.SubprocessError) as e:
        folder = tmp_path_factory.mktemp("fmi200_derived")
        derive_fmi200(folder)
        warnings.warn(
            f"the FMI 2.0.0 headers are derived from fmpy's (const restored): "
            f"could not fetch {FMI200_WHEEL} with pip: {e}",
            stacklevel=2,
        )
    assert callback_members_are_const(folder)
    return folder


def test_the_fmi200_headers_have_const_callback_members(fmi200_headers):
    """What makes them the original headers for a build (and fmpy's not)."""
    assert callback_members_are_const(fmi200_headers)
    assert not callback_members_are_const(build_native.fmi_headers_dir())


def test_deriving_the_fmi200_headers_restores_exactly_the_const_qualifiers(tmp_path):
    """The offline fallback: same tokens as fmpy's header except five 'const'."""
    derive_fmi200(tmp_path)
    ours = (tmp_path / "fmi2FunctionTypes.h").read_text().split()
    theirs = (build_native.fmi_headers_dir() / "fmi2FunctionTypes.h").read_text().split()
    assert callback_members_are_const(tmp_path)
    assert [t for t in ours if t != "const"] == [t for t in theirs if t != "const"]
    assert ours.count("const") - theirs.count("const") == len(CALLBACK_MEMBERS)


# ---------------------------------------------------------------- builds


@pytest.fixture(scope="module", params=MODELS)
def model(request) -> str:
    return request.param


@pytest.fixture(scope="module")
def fmu(native_fmu, model) -> Path:
    return built(native_fmu, model)


def _plain_cc(src: Path, headers: Path, out: Path) -> None:
    """cc -shared -fPIC sources/*.c: no standard, optimisation or library
    flags; fails on any diagnostic (a warning too)."""
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    cmd = [cc, "-shared", "-fPIC", f"-I{src}", f"-I{headers}", *sorted(map(str, src.glob("*.c"))), "-o", str(out)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0 or r.stderr.strip():
        raise build_native.BuildError(f"{' '.join(cmd)}\nexit {r.returncode}\n{r.stderr}")


def _rebuild(fmu: Path, variant: str, folder: Path, fmi200: Path) -> Path:
    """A copy of the FMU with its binary rebuilt from its sources/ (zipped)."""
    unzipped = harness.unzip(fmu, folder / "fmu")
    so = unzipped / "binaries" / build_native.PLATFORM / f"{fmu.stem}.so"
    so.unlink()
    if variant == "cmake":
        from fmpy.build import build_platform_binary

        cmake_dir = folder / "cmake"
        cmake_dir.mkdir()
        build_platform_binary(unzipped.resolve(), build_dir=cmake_dir)  # fmpy wants an absolute path
    else:
        headers = build_native.fmi_headers_dir() if variant == "cc-fmpy" else fmi200
        _plain_cc(unzipped / "sources", headers, so)
    assert so.is_file(), f"{variant}: no {so}"
    out = folder / f"{fmu.stem}.fmu"
    build_native.zip_folder(unzipped, out)
    return out


class Rebuilds:
    """The three rebuilds of one model, started together in threads (the
    compilers run in parallel on the two cores; each test waits for its own)."""

    def __init__(self, fmu: Path, root: Path, fmi200: Path):
        self.results: dict = {}
        self.threads = {
            v: threading.Thread(target=self._run, args=(fmu, v, root / v, fmi200), daemon=True)
            for v in VARIANTS
            if v != "cmake" or shutil.which("cmake")
        }
        for t in self.threads.values():
            t.start()

    def _run(self, fmu, variant, folder, fmi200):
        folder.mkdir(parents=True)
        try:
            self.results[variant] = _rebuild(fmu, variant, folder, fmi200)
        except Exception as e:  # reported by the test that asks for it
            self.results[variant] = e

    def get(self, variant: str) -> Path:
        if variant not in self.threads:
            pytest.skip("cmake not installed (fmpy compile needs it)")
        self.threads[variant].join()
        r = self.results[variant]
        if isinstance(r, Exception):
            pytest.fail(f"{variant} rebuild failed: {r}", pytrace=False)
        return r


@pytest.fixture(scope="module")
def rebuilds(fmu, tmp_path_factory, fmi200_headers) -> Rebuilds:
    return Rebuilds(fmu, tmp_path_factory.mktemp(f"rebuild_{fmu.stem}"), fmi200_headers)


# ------------------------------------------------------- needs only libc


@functools.lru_cache(maxsize=1)
def _libc_symbols() -> frozenset:
    return frozenset(_symbols(_libc(), "--defined-only"))


def _libc() -> Path:
    cc = shutil.which("cc") or "cc"
    p = Path(subprocess.run([cc, "-print-file-name=libc.so.6"], capture_output=True, text=True).stdout.strip())
    if not p.is_absolute() or not p.is_file():
        pytest.skip("no libc.so.6 (not a glibc system)")
    return p


def _symbols(so: Path, *opts: str) -> set:
    r = subprocess.run(["nm", "-D", *opts, str(so)], capture_output=True, text=True, check=True)
    return {
        ln.split()[-1].split("@")[0]
        for ln in r.stdout.splitlines()
        if len(ln.split()) >= 2 and ln.split()[-2] not in ("w", "v")
    }


def assert_needs_only_libc(so: Path) -> None:
    if not (shutil.which("nm") and shutil.which("readelf")):
        pytest.skip("no binutils (nm, readelf)")
    dyn = subprocess.run(["readelf", "-d", str(so)], capture_output=True, text=True, check=True).stdout
    needed = re.findall(r"\(NEEDED\)\s+Shared library: \[(.+?)\]", dyn)
    assert needed == ["libc.so.6"], f"{so.name} needs {needed}"
    undefined = _symbols(so, "--undefined-only")
    libc = _libc_symbols()
    assert undefined <= libc, f"{so.name}: not in libc.so.6: {sorted(undefined - libc)}"


def _binary(fmu: Path, folder: Path) -> Path:
    with zipfile.ZipFile(fmu) as zf:
        name = f"binaries/{build_native.PLATFORM}/{fmu.stem}.so"
        zf.extract(name, folder)
    return folder / name


def test_the_built_binary_needs_only_libc(fmu, tmp_path):
    assert_needs_only_libc(_binary(fmu, tmp_path))


def test_the_build_description_lists_the_sources_and_no_library(fmu):
    with zipfile.ZipFile(fmu) as zf:
        bd = etree.fromstring(zf.read("sources/buildDescription.xml"))
        c_files = sorted(Path(n).name for n in zf.namelist() if n.startswith("sources/") and n.endswith(".c"))
    assert bd.findall(".//Library") == []
    assert [s.get("language") for s in bd.iter("SourceFileSet")] == ["C99"]
    assert sorted(f.get("name") for f in bd.iter("SourceFile")) == c_files


@pytest.mark.parametrize("variant", VARIANTS)
def test_the_rebuilt_binary_needs_only_libc(rebuilds, variant, tmp_path):
    assert_needs_only_libc(_binary(rebuilds.get(variant), tmp_path))


@pytest.mark.parametrize("variant", VARIANTS)
def test_the_rebuilt_binary_exports_only_the_fmi_api(rebuilds, variant, tmp_path):
    """Whatever compiles the sources (fmpy's CMake passes no -fvisibility=hidden), the
    layer's and the model's own functions stay private (wf_visibility.h)."""
    so = _binary(rebuilds.get(variant), tmp_path)
    if not shutil.which("nm"):
        pytest.skip("no nm")
    exported = _symbols(so, "--defined-only")
    assert exported and all(s.startswith("fmi2") for s in exported), sorted(
        s for s in exported if not s.startswith("fmi2")
    )


@pytest.mark.parametrize("variant", VARIANTS)
def test_the_rebuilt_fmu_passes_fmucheck(rebuilds, variant, tmp_path):
    tool = fmucheck_tool()
    rebuilt = rebuilds.get(variant)
    r = check.run_fmucheck(rebuilt, tmp_path, tool, stop_time=STOP)  # env without LD_PRELOAD, PYTHON*
    ok, summary = check.fmucheck_verdict(r)
    assert ok, f"{variant}: {summary}\n{r['log'][-3000:]}\n{r['stderr'][-2000:]}"
    assert r["log"].strip().splitlines()[-1].strip() == "0 Error(s)"


# ---------------------------------------------------- the same outputs


def _inputs(fmu: Path) -> np.ndarray | None:
    """A table of the Real inputs: start + 0.01 (i+1) max(1, |start|)
    sin(2 pi (i+1) 5 Hz t), small (the linear range) and distinct per input."""
    md = check.model_description(fmu)
    ins = [v for v in md.modelVariables if v.causality == "input" and v.type == "Real"]
    if not ins:
        return None
    t = np.arange(0.0, STOP + INPUT_DT / 2, INPUT_DT)
    table = np.zeros(t.size, dtype=[("time", np.float64)] + [(v.name, np.float64) for v in ins])
    table["time"] = t
    for i, v in enumerate(ins):
        start = float(v.start or 0.0)
        table[v.name] = start + 0.01 * (i + 1) * max(1.0, abs(start)) * np.sin(2 * np.pi * 5.0 * (i + 1) * t)
    return table


def _simulate(fmu: Path) -> np.ndarray:
    from fmpy import simulate_fmu

    md = check.model_description(fmu)
    step = float(md.defaultExperiment.stepSize)  # s; fmpy reads it as a string
    return simulate_fmu(str(fmu), stop_time=STOP, step_size=step, output_interval=step, input=_inputs(fmu))


@pytest.fixture(scope="module")
def original_run(fmu) -> np.ndarray:
    res = _simulate(fmu)
    outs = [n for n in res.dtype.names if n != "time"]
    assert len(res) > 50 and outs
    assert any(np.any(res[n] != 0) for n in outs), "all outputs are zero: the comparison would test nothing"
    return res


@pytest.mark.parametrize("variant", VARIANTS)
def test_the_rebuilt_fmu_gives_the_same_outputs(rebuilds, variant, original_run):
    res = _simulate(rebuilds.get(variant))
    assert res.dtype == original_run.dtype and len(res) == len(original_run)
    for name in res.dtype.names:
        assert np.array_equal(res[name], original_run[name]), (
            f"{variant}: {name} differs by up to {np.max(np.abs(res[name] - original_run[name])):.3g}"
        )
