"""The plain C hosts for co-simulation FMUs, shipped in this package:
fmi2_host.c (FMI 2.0) and fmi3_host.c (FMI 3.0, the same spec file, sequence
and output format): compile them, unzip an FMU, write its spec file, run it,
parse what it prints.

Used by ``wingflap check`` (its ``host`` check), the plant tests and the
benchmarks.  fmi2_host works for any FMI 2.0 CS FMU with a linux64 binary,
native or pythonfmu (those run under :func:`python_preload_env`, are never
reloaded and end the host with ``_Exit``); fmi3_host for any FMI 3.0 CS FMU
with an x86_64-linux binary.  The sequence and the output format are
described once in host_common.h, which both hosts include.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

HOST_SOURCE = Path(__file__).resolve().with_name("fmi2_host.c")
HOST3_SOURCE = Path(__file__).resolve().with_name("fmi3_host.c")
# -O2: the host also times doStep (--bench); -Werror: a warning in the host is a bug
CFLAGS = ["-std=c99", "-O2", "-g", "-Wall", "-Wextra", "-Werror"]
MAX_INSTANCES = 8  # as in host_common.h
# Where each FMI version keeps the Linux x86-64 binary (FMI 3.0 uses platform tuples).
PLATFORM_DIR = {"2.0": "linux64", "3.0": "x86_64-linux"}


def fmi_headers() -> Path:
    """FMI 2.0 and 3.0 headers (fmi2Functions.h, fmi3Functions.h): fmpy ships them."""
    import fmpy

    return Path(fmpy.__file__).parent / "c-code"


def _compile(source: Path, out_dir: Path, cc: str | None, name: str) -> Path:
    cc = cc or os.environ.get("CC", "cc")
    if not source.is_file():
        raise FileNotFoundError(f"C host source {source} is missing from the wingflap package")
    if not shutil.which(cc):
        raise FileNotFoundError(f"no C compiler {cc!r} on PATH")
    out = (Path(out_dir) / name).resolve()
    cmd = [cc, *CFLAGS, f"-I{fmi_headers()}", str(source), "-o", str(out), "-ldl", "-lm"]
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode:
        raise RuntimeError(f"compiling the C host failed: {' '.join(cmd)}\n{p.stderr}")
    return out


def compile_host(out_dir: Path, cc: str | None = None, name: str = "fmi2_host") -> Path:
    """Compile fmi2_host.c (the FMI 2.0 host) into out_dir/name; its path.

    cc: the compiler (default $CC, else cc).  FileNotFoundError when there is
    no compiler or no source; RuntimeError with the compiler's messages when
    compiling fails."""
    return _compile(HOST_SOURCE, out_dir, cc, name)


def compile_host3(out_dir: Path, cc: str | None = None, name: str = "fmi3_host") -> Path:
    """Compile fmi3_host.c (the FMI 3.0 host) into out_dir/name; its path.
    Errors as compile_host."""
    return _compile(HOST3_SOURCE, out_dir, cc, name)


def fmi_major(md) -> str:
    """The FMI version of a model description as the hosts know it, "2.0" or
    "3.0"; ValueError for any other (FMI 1.0)."""
    v = str(getattr(md, "fmiVersion", "") or "")
    if v.startswith("2."):
        return "2.0"
    if v.startswith("3."):
        return "3.0"
    raise ValueError(f"FMI version {v or '?'}: the C hosts run FMI 2.0 and 3.0 co-simulation only")


def unzip(fmu: Path, folder: Path) -> Path:
    """Extract an FMU into folder (emptied first); the folder."""
    folder = Path(folder)
    if folder.exists():
        shutil.rmtree(folder)
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(folder)
    return folder


def model_description(fmu_or_dir):
    from fmpy import read_model_description

    return read_model_description(str(fmu_or_dir), validate=False)


def is_pythonfmu(md) -> bool:
    return (md.generationTool or "").lower().startswith("pythonfmu")


def python_preload_env(base: dict | None = None) -> dict:
    """Environment under which a C host can run a pythonfmu FMU.

    The FMU's binary embeds CPython but does not link libpython: the host
    process must provide it (LD_PRELOAD) and tell the interpreter where its
    standard library (PYTHONHOME) and packages (PYTHONPATH) are.
    """
    env = dict(os.environ if base is None else base)
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    lib = Path(libdir) / (sysconfig.get_config_var("LDLIBRARY") or "")
    if lib.suffix != ".so" and not lib.name.endswith(".so.1.0"):
        raise RuntimeError(f"this Python has no shared libpython ({lib}); a pythonfmu FMU cannot run in a C host")
    env["LD_PRELOAD"] = " ".join(x for x in (str(lib), env.get("LD_PRELOAD", "")) if x)
    env["PYTHONHOME"] = sys.base_prefix
    paths = [p for p in sys.path if p and Path(p).is_dir()]
    env["PYTHONPATH"] = os.pathsep.join(paths)
    return env


def _type_code(variable, fmi3: bool = False) -> str | None:
    # String variables are not set (neither spec nor host carries them): the
    # FMU keeps its own start value, which is what setting the start would do.
    # The same for FMI 3.0 arrays and the types fmi3_host.c does not read.
    if not fmi3:
        return {"Real": "R", "Integer": "I", "Enumeration": "I", "Boolean": "B"}.get(variable.type)
    if getattr(variable, "dimensions", None):
        return None
    return {"Float64": "R", "Int32": "I", "Int64": "L", "Enumeration": "L", "Boolean": "B"}.get(variable.type)


def _number(variable, value) -> float:
    if value is None:
        return 0.0
    if variable.type == "Boolean":
        return 1.0 if str(value).lower() in ("true", "1") else 0.0
    return float(value)


def spec_text(
    fmu_dir: Path,
    md=None,
    *,
    start: float | None = None,
    stop: float | None = None,
    step: float | None = None,
    sets: dict | None = None,
    state: bool | None = None,
    wiggle: bool = True,
    rounds: int = 1,
    instances: int = 1,
    together: int = 0,
    reload: bool = False,
    every: int = 0,
    bench: int = 0,
    log: bool = False,
) -> str:
    """The spec file of the C host for an unpacked FMU: fmi2_host.c's for an
    FMI 2.0 FMU, fmi3_host.c's for an FMI 3.0 one (keys: see host_common.h).

    start, stop, step: default the FMU's default experiment (stop: start + 1 s,
    step: a thousandth of the run).  sets: {name: value} for parameters and
    inputs instead of their start values.  state: run the FMU-state round trips
    (None: as far as the FMU claims them).  wiggle: Real inputs at
    start + A sin(7.3 t), A = 1 % of max(1, |start|), so that a run is not all
    zeros; False: constant inputs.  reload is refused for pythonfmu FMUs
    (their interpreter cannot restart), which also end with _Exit."""
    fmu_dir = Path(fmu_dir)
    md = md or model_description(fmu_dir)
    cs = md.coSimulation
    if cs is None:
        raise ValueError("not a co-simulation FMU")
    version = fmi_major(md)
    fmi3 = version == "3.0"
    if fmi3 and bench:
        raise ValueError("bench: fmi3_host.c does not time steps (fmi2_host.c does)")
    library = fmu_dir / "binaries" / PLATFORM_DIR[version] / f"{cs.modelIdentifier}.so"
    if not library.is_file():
        raise FileNotFoundError(f"no linux64 binary {library.relative_to(fmu_dir)}")
    python = is_pythonfmu(md)
    if reload and python:
        raise ValueError("a pythonfmu FMU cannot be reloaded in one process (reload=False)")
    if not 1 <= instances <= MAX_INSTANCES or not 0 <= together <= MAX_INSTANCES:
        raise ValueError(f"instances must be 1..{MAX_INSTANCES}, together 0..{MAX_INSTANCES}")
    de = md.defaultExperiment
    if start is None:
        start = float(de.startTime) if de and de.startTime is not None else 0.0
    if stop is None:
        stop = float(de.stopTime) if de and de.stopTime is not None else start + 1.0
    if step is None:
        step = float(de.stepSize) if de and de.stepSize is not None else (stop - start) / 1000
    if state is None:
        get_set, serialize = bool(cs.canGetAndSetFMUstate), bool(cs.canSerializeFMUstate)
    else:
        get_set = serialize = bool(state)
    sets = dict(sets or {})
    settable = {
        v.name
        for v in md.modelVariables
        if _type_code(v, fmi3)
        and (v.causality == "input" or (v.causality == "parameter" and v.variability in ("fixed", "tunable")))
    }
    unknown = sorted(set(sets) - settable)
    if unknown:
        raise ValueError(f"no settable parameter or input named {', '.join(unknown)}")
    # FMI 2.0 passes the resources as a URI, FMI 3.0 as a native path (both end in '/')
    resources = f"{(fmu_dir / 'resources').resolve()}/" if fmi3 else f"{(fmu_dir / 'resources').as_uri()}/"
    lines = [
        f"library {library}",
        f"guid {md.guid}",
        f"resources {resources}",
        f"time {float(start)!r} {float(stop)!r} {float(step)!r}",
        f"state {int(get_set)} {int(serialize)}",
        f"rounds {int(rounds)}",
        f"instances {int(instances)}",
        f"together {int(together)}",
        f"reload {int(bool(reload))}",
        f"every {int(every)}",
        f"bench {int(bench)}",
        f"log {int(bool(log))}",
        # pythonfmu 0.7.0 corrupts the heap in its exit-time finaliser
        # (docs/models/pythonfmu.md): end such a host with _Exit()
        f"quick_exit {int(python)}",
    ]
    for v in md.modelVariables:
        code = _type_code(v, fmi3)
        if code is None:
            continue
        value = _number(v, sets.get(v.name, v.start))
        if (
            v.causality == "parameter"
            and v.variability in ("fixed", "tunable")
            and (v.start is not None or v.name in sets)
        ):
            lines.append(f"param {code} {v.valueReference} {value!r} {v.name}")
        elif v.causality == "input":
            amp = 0.01 * max(1.0, abs(value)) if code == "R" and wiggle else 0.0
            lines.append(f"input {code} {v.valueReference} {value!r} {amp!r} {v.name}")
        elif v.causality == "output":
            lines.append(f"output {code} {v.valueReference} {v.name}")
    return "\n".join(lines) + "\n"


@dataclass
class HostResult:
    returncode: int
    stdout: str
    stderr: str
    output_names: list
    rows: dict = field(default_factory=dict)  # (round, instance, run) -> array (t, outputs...)
    checks: dict = field(default_factory=dict)  # comparison name -> True/False
    failures: list = field(default_factory=list)  # every "FAIL ..." line (comparisons and calls)
    bench: dict = field(default_factory=dict)  # name -> ns

    @property
    def passed(self) -> bool:
        """Every FMI call and comparison passed (the last line says PASS)."""
        lines = self.stdout.strip().splitlines()
        return bool(lines) and lines[-1].startswith("PASS")

    @property
    def ok(self) -> bool:
        """passed, and the process exited cleanly."""
        return self.returncode == 0 and self.passed


def parse(stdout: str) -> tuple[dict, dict, list, dict]:
    """(rows, checks, failures, bench) from the host's stdout."""
    rows: dict = {}
    checks: dict = {}
    failures: list = []
    bench: dict = {}
    for line in stdout.splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "Y":
            rows.setdefault(tuple(int(p) for p in parts[1:4]), []).append([float(p) for p in parts[4:]])
        elif parts[0] in ("ok", "FAIL") and len(parts) > 1:
            if parts[0] == "FAIL":
                failures.append(line)
            if not parts[1].startswith(("call[", "load")):  # comparisons only
                checks[parts[1]] = parts[0] == "ok"
        elif parts[0] == "BENCH":
            bench[parts[1]] = float(parts[2])
    return {k: np.array(v) for k, v in rows.items()}, checks, failures, bench


def run_spec(
    host: Path,
    spec_file: Path,
    *,
    wrapper: list | None = None,
    env: dict | None = None,
    timeout: float = 120,
    output_names: list | None = None,
) -> HostResult:
    """Run the host on a spec file and parse its output (TimeoutExpired on a hang)."""
    r = subprocess.run(
        [*(wrapper or []), str(host), str(spec_file)], capture_output=True, text=True, timeout=timeout, env=env
    )
    rows, checks, failures, bench = parse(r.stdout)
    return HostResult(r.returncode, r.stdout, r.stderr, list(output_names or []), rows, checks, failures, bench)


def run_host(
    host: Path,
    unzipdir: Path,
    *,
    stop: float,
    step: float,
    start: float = 0.0,
    every: int = 1,
    sets: dict | None = None,
    state: bool = False,
    instances: int = 1,
    repeat: int = 1,
    bench: int = 0,
    wrapper: list | None = None,
    timeout: float = 120,
) -> HostResult:
    """Run the host on an unzipped FMU with constant inputs and parse its output.

    repeat rounds in one process (a native FMU's library is reloaded for each),
    instances at once, state: the FMU-state round trips, every: print the
    outputs every so many steps, bench: time that many doSteps instead,
    wrapper: a command the host runs under (valgrind)."""
    unzipdir = Path(unzipdir)
    md = model_description(unzipdir)
    python = is_pythonfmu(md)
    text = spec_text(
        unzipdir,
        md,
        start=start,
        stop=stop,
        step=step,
        sets=sets,
        state=state,
        wiggle=False,
        rounds=repeat,
        instances=instances,
        reload=not python,
        every=every,
        bench=bench,
    )
    spec_file = unzipdir / "host.spec"
    spec_file.write_text(text)
    fmi3 = fmi_major(md) == "3.0"
    names = [v.name for v in md.modelVariables if v.causality == "output" and _type_code(v, fmi3)]
    return run_spec(
        host,
        spec_file,
        wrapper=wrapper,
        env=python_preload_env() if python else None,
        timeout=timeout,
        output_names=names,
    )


# ------------------------------------------------------- the compiled step loop
# wingflap.cosim.master's native loop (cosim_loop.c, shipped in this package): compiled
# at first use into a cache folder, one shared library per source/compiler/flags.

COSIM_LOOP_SOURCE = Path(__file__).resolve().with_name("cosim_loop.c")
# -ffp-contract=off: no fused multiply-add, so that the loop rounds as Python does
# (its Python twin in wingflap/cosim/loops.py must give bit-identical trajectories)
COSIM_LOOP_CFLAGS = ["-std=c99", "-O2", "-fPIC", "-shared", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror"]


def cache_dir() -> Path:
    """Where compiled helpers are kept: $WINGFLAP_CACHE, else $XDG_CACHE_HOME/wingflap,
    else ~/.cache/wingflap."""
    env = os.environ.get("WINGFLAP_CACHE")
    if env:
        return Path(env)
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "wingflap"


def compile_cosim_loop(out_dir: Path | None = None, cc: str | None = None) -> Path:
    """The shared library of cosim_loop.c in out_dir (default: cache_dir()),
    compiled unless a library of the same source, compiler and flags is there.

    cc: the compiler (default $CC, else cc).  FileNotFoundError when there is no
    compiler or no source; RuntimeError with the compiler's messages when
    compiling fails.  Safe against concurrent first uses (a sweep's workers):
    each compiles into its own temporary file, then renames it into place."""
    import hashlib
    import tempfile

    cc = cc or os.environ.get("CC", "cc")
    if not COSIM_LOOP_SOURCE.is_file():
        raise FileNotFoundError(f"the step loop's source {COSIM_LOOP_SOURCE} is missing from the wingflap package")
    compiler = shutil.which(cc)
    if not compiler:
        raise FileNotFoundError(f"no C compiler {cc!r} on PATH")
    header = fmi_headers() / "fmi2FunctionTypes.h"
    key = hashlib.sha256()
    for part in (
        COSIM_LOOP_SOURCE.read_bytes(),
        header.read_bytes(),
        compiler.encode(),
        " ".join(COSIM_LOOP_CFLAGS).encode(),
    ):
        key.update(part)
        key.update(b"\0")
    folder = Path(out_dir) if out_dir is not None else cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    out = folder / f"cosim_loop-{key.hexdigest()[:16]}.so"
    if out.is_file():
        return out
    fd, tmp = tempfile.mkstemp(prefix=".cosim_loop-", suffix=".so", dir=folder)
    os.close(fd)
    try:
        cmd = [compiler, *COSIM_LOOP_CFLAGS, f"-I{fmi_headers()}", str(COSIM_LOOP_SOURCE), "-o", tmp]
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode:
            raise RuntimeError(f"compiling the step loop failed: {' '.join(cmd)}\n{p.stderr}")
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return out
