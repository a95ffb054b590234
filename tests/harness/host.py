"""Python side of the plain C host (host.c): compile it, describe an FMU's
variables to it, run it and parse what it prints.

Reusable for any FMI 2.0 co-simulation FMU (native or pythonfmu): pass
``state=False`` for FMUs that do not claim canGetAndSetFMUstate.
"""
from __future__ import annotations

import shutil
import subprocess
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import fmpy
import numpy as np
from fmpy import read_model_description

HERE = Path(__file__).resolve().parent
HOST_C = HERE / "host.c"
FMI_HEADERS = Path(fmpy.__file__).parent / "c-code"
CFLAGS = ["-std=c99", "-O2", "-g", "-Wall", "-Wextra", "-Werror"]


def compile_host(out_dir: Path, cc: str = "cc") -> Path:
    """Compile host.c into out_dir/host; its path."""
    out = Path(out_dir) / "host"
    cmd = [cc, *CFLAGS, f"-I{FMI_HEADERS}", str(HOST_C), "-o", str(out), "-ldl", "-lm"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"compiling the host failed:\n{' '.join(cmd)}\n{r.stderr}")
    return out


def unzip(fmu: Path, folder: Path) -> Path:
    """Extract an FMU into folder (created); the folder."""
    folder = Path(folder)
    if folder.exists():
        shutil.rmtree(folder)
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(folder)
    return folder


def write_vars_file(fmu_or_dir, path: Path) -> Path:
    """One tab-separated line per variable: vr type causality variability start name."""
    md = read_model_description(str(fmu_or_dir))
    lines = []
    for v in md.modelVariables:
        start = "-" if v.start is None else str(v.start)
        if v.type == "Boolean" and v.start is not None:
            start = "true" if str(v.start).lower() in ("true", "1") else "false"
        lines.append(f"{v.valueReference}\t{v.type}\t{v.causality}\t{v.variability}\t{start}\t{v.name}")
    Path(path).write_text("\n".join(lines) + "\n")
    return Path(path)


@dataclass
class HostResult:
    returncode: int
    stdout: str
    stderr: str
    output_names: list
    rows: dict = field(default_factory=dict)     # (repeat, instance, run) -> array (t, outputs...)
    checks: dict = field(default_factory=dict)   # name -> True/False
    bench: dict = field(default_factory=dict)    # name -> float

    @property
    def ok(self) -> bool:
        return self.returncode == 0 and self.stdout.rstrip().endswith("DONE")


def run_host(host: Path, unzipdir: Path, *, stop: float, step: float, start: float = 0.0,
             every: int = 1, sets: dict | None = None, state: bool = False, instances: int = 1,
             repeat: int = 1, bench: int = 0, wrapper: list | None = None,
             timeout: float = 120) -> HostResult:
    """Run the host on an unzipped FMU and parse its output."""
    unzipdir = Path(unzipdir)
    md = read_model_description(str(unzipdir))
    ident = md.coSimulation.modelIdentifier
    binary = unzipdir / "binaries" / "linux64" / f"{ident}.so"
    vars_file = write_vars_file(unzipdir, unzipdir / "host_vars.txt")
    cmd = [*(wrapper or []), str(host), str(binary), "--guid", md.guid, "--vars", str(vars_file),
           "--resources", (unzipdir / "resources").as_uri() + "/",
           "--start", repr(start), "--stop", repr(stop), "--step", repr(step), "--every", str(every),
           "--instances", str(instances), "--repeat", str(repeat)]
    for k, v in (sets or {}).items():
        cmd += ["--set", f"{k}={v!r}" if isinstance(v, float) else f"{k}={v}"]
    if state:
        cmd.append("--state")
    if bench:
        cmd += ["--bench", str(bench)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    names = [v.name for v in md.modelVariables if v.causality == "output" and v.type != "String"]
    res = HostResult(r.returncode, r.stdout, r.stderr, names)
    rows: dict = {}
    for line in r.stdout.splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "Y":
            key = tuple(int(p) for p in parts[1:4])
            rows.setdefault(key, []).append([float(p) for p in parts[4:]])
        elif parts[0] == "CHECK":
            res.checks[parts[1]] = parts[2] == "ok"
        elif parts[0] == "BENCH":
            res.bench[parts[1]] = float(parts[2])
    res.rows = {k: np.array(v) for k, v in rows.items()}
    return res
