"""Build and feed the plant fuzz target (fuzz_plant.c) from a built WingFlap.fmu.

The target is compiled from the C sources the FMU carries (sources/), so it
fuzzes exactly what was shipped.  Used by tests/test_fuzz.py (a few seconds)
and benchmarks/fuzz_plant.py (bounded long runs).
"""
from __future__ import annotations

import os
import shutil
import struct
import subprocess
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
TARGET = HERE / "fuzz_plant.c"
# Debian: `apt-get install clang` brings libFuzzer (libclang-common-*-dev).
CLANG_CANDIDATES = ("clang", "clang-16", "clang-15", "clang-14")


def fmi_headers() -> Path:
    import fmpy
    return Path(fmpy.__file__).parent / "c-code"


def find_clang() -> str | None:
    for name in CLANG_CANDIDATES:
        path = shutil.which(name)
        if path:
            return path
    return None


def unpack(fmu: Path, folder: Path) -> Path:
    folder = Path(folder)
    shutil.rmtree(folder, ignore_errors=True)
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder)
    return folder


def guid(fmu: Path) -> str:
    from fmpy import read_model_description
    return read_model_description(str(fmu), validate=False).guid


def plant_sources(unpacked: Path) -> list[Path]:
    src = Path(unpacked) / "sources"
    files = sorted(src.glob("*.c"))
    if not files:
        raise FileNotFoundError(f"{src}: the FMU carries no C sources to fuzz")
    return files


def _compile(cmd: list) -> None:
    p = subprocess.run([str(c) for c in cmd], capture_output=True, text=True)
    if p.returncode:
        raise RuntimeError("compile failed:\n" + " ".join(map(str, cmd)) + "\n" + p.stderr)


def build(fmu: Path, workdir: Path, kind: str = "libfuzzer") -> Path:
    """Compile the fuzz target; kind 'libfuzzer' (clang, ASan+UBSan) or
    'standalone' (cc, -O0 -g, no sanitizer: for valgrind)."""
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    unpacked = unpack(fmu, workdir / "fmu")
    sources = plant_sources(unpacked)
    define = f'-DFUZZ_GUID="{guid(fmu)}"'
    inc = [f"-I{fmi_headers()}", f"-I{unpacked / 'sources'}"]
    if kind == "libfuzzer":
        clang = find_clang()
        if not clang:
            raise FileNotFoundError("no clang on PATH (Debian: apt-get install clang)")
        out = workdir / "fuzz_plant"
        _compile([clang, "-g", "-O1", "-std=c99", "-D_POSIX_C_SOURCE=200809L",
                  "-fsanitize=fuzzer,address,undefined", "-fno-sanitize-recover=undefined",
                  define, *inc, TARGET, *sources, "-lm", "-o", out])
    elif kind == "standalone":
        out = workdir / "fuzz_plant_standalone"
        _compile([os.environ.get("CC", "cc"), "-g", "-O0", "-std=c99", "-D_POSIX_C_SOURCE=200809L",
                  "-DFUZZ_STANDALONE", define, *inc, TARGET, *sources, "-lm", "-o", out])
    else:
        raise ValueError(f"unknown kind {kind!r}")
    return out


# ------------------------------------------------------------------ corpus
# Opcodes of fuzz_plant.c's program mode.
SET_REAL, GET_REAL, DO_STEP, SETUP, ENTER, EXIT, TERMINATE, RESET = range(8)
GET_STATE, SET_STATE, SERIALIZE, DESERIALIZE = range(8, 12)


def _real(x: float) -> bytes:
    """Operand: a literal double (selector byte >= 16, then 8 bytes)."""
    return bytes([255]) + struct.pack("<d", x)


def program(*ops: bytes) -> bytes:
    return b"\x01" + b"".join(ops)


def seed_corpus(fmu: Path, folder: Path) -> Path:
    """A few meaningful inputs to start from: a valid serialized state (and its
    variants), a normal run with state save/restore, bad values, bad steps."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    md = read_model_description(str(fmu), validate=False)
    unz = extract(str(fmu))
    try:
        s = FMU2Slave(guid=md.guid, unzipDirectory=unz, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="seed")
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        inputs = [v.valueReference for v in md.modelVariables if v.causality == "input"]
        for k in range(5):
            s.setReal(inputs, [1.0] * len(inputs))
            s.doStep(k * 1e-3, 1e-3)
        blob = bytes(s.serializeFMUstate(s.getFMUstate()))
        s.terminate()
        s.freeInstance()
    finally:
        shutil.rmtree(unz, ignore_errors=True)
    seeds = {
        "state_valid": b"\x00" + blob,
        "state_truncated": b"\x00" + blob[: len(blob) // 2],
        "state_flipped": b"\x00" + blob[:8] + bytes([blob[8] ^ 0xFF]) + blob[9:],
        "state_empty": b"\x00",
    }
    vr_u = inputs[0] if inputs else 0
    init = bytes([SETUP, 2]) + _real(0.0) + _real(0.0) + _real(1.0) + bytes([ENTER, 0, EXIT, 0])
    run = b"".join(bytes([SET_REAL, vr_u]) + _real(1.0) + bytes([DO_STEP, 0]) + _real(1e-3) for _ in range(5))
    seeds["run_save_restore"] = program(init, run, bytes([GET_STATE, 0, SERIALIZE, 0]), run,
                                        bytes([SET_STATE, 0, DESERIALIZE, 0, 3, 0]), run)
    seeds["bad_steps"] = program(init, bytes([DO_STEP, 0, 0, DO_STEP, 0, 3, DO_STEP, 1]) + _real(1e-3) + _real(5.0),
                                 bytes([DO_STEP, 0]) + _real(10.0))
    seeds["bad_values"] = program(bytes([SET_REAL, 0, 10, SET_REAL, 3, 9, SET_REAL, 1, 6]), init,
                                  bytes([SET_REAL, vr_u, 10, DO_STEP, 0]) + _real(1e-3))
    seeds["illegal_order"] = program(bytes([DO_STEP, 0]) + _real(1e-3),
                                     bytes([EXIT, 0, TERMINATE, 0, GET_STATE, 0, RESET, 0]), init,
                                     bytes([ENTER, 0, TERMINATE, 0, TERMINATE, 0, DO_STEP, 0]) + _real(1e-3))
    for name, data in seeds.items():
        (folder / name).write_bytes(data)
    return folder
