"""Build the native C FMUs (FMI 2.0 co-simulation, and Model Exchange where the
model provides it): the plant, the controllers, the load source and the
actuator, each on the one shared FMI layer, with a binary for every platform
of wingflap.fmi.platforms that has a compiler here (linux64 and win64).

A model is a folder ``fmu_src/<Model>/`` (wingflap.fmus.sources): its
declaration ``model.toml`` and its C.  From the declaration come the C variable
table ``variables.h`` (wingflap.fmus.generate), ``modelDescription.xml`` and
``sources/buildDescription.xml`` (wingflap.fmus.fmi2_xml) and the model's docs
table (wingflap.fmus.docs); none of them is committed.  Each binary is compiled
from exactly the FMU's sources/ against the FMI headers that fmpy ships.  A
platform whose cross compiler is missing is left out, and the build says so in
one line (:func:`left_out`).

This module also re-exports the names of those modules that callers used from
it before they were split out (available_models, model_description_xml, ...).

Imports: wingflap.declarations, wingflap.paths, wingflap.fmi.platforms and the
modules above (fmus layer).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from wingflap import declarations as decl
from wingflap.fmi import platforms as plat
from wingflap.fmus import documentation
from wingflap.fmus.docs import DOCS_BEGIN, DOCS_END, docs_file, update_docs, variables_markdown  # noqa: F401
from wingflap.fmus.fmi2_xml import LOG_CATEGORIES, build_description_xml, model_description_xml  # noqa: F401
from wingflap.fmus.generate import plant_layout_header, variables_header  # noqa: F401
from wingflap.fmus.sources import (  # noqa: F401
    COMMON,
    FMI2_EXCLUDED,
    LIBRARIES,
    BuildError,
    available_models,
    c_identifier,
    fmi_headers_dir,
    generator_inputs,
    source_files,
    uses_plant_layout,
)
from wingflap.paths import FMU_SRC  # noqa: F401

PLATFORM = plat.NATIVE.fmi2  # the build machine's folder (linux64)
CFLAGS = [*plat.COMMON_CFLAGS, *plat.NATIVE.cflags]
LDLIBS = [f"-l{lib}" for lib in LIBRARIES]
FMI_VERSION = "2.0"

_told: set = set()  # platforms whose absence was already said


def left_out(fmi_version: str) -> list:
    """The platforms of an FMI version with no compiler here (their binaries are
    left out); each is said once per process, in one line on stderr."""
    missing = []
    for p in plat.for_fmi(fmi_version):
        why = None if p is plat.NATIVE else p.compiler_missing()
        if why is None:
            continue
        missing.append(p)
        if p.name not in _told:
            _told.add(p.name)
            print(
                f"wingflap build: {why}: the FMUs carry no {p.name} binary (Debian: "
                f"{'gcc-mingw-w64-x86-64' if p is plat.WIN64 else 'gcc-aarch64-linux-gnu libc6-dev-arm64-cross'})",
                file=sys.stderr,
            )
    return missing


def compile_binary(
    model: str, sources_dir: Path, out: Path, cc: str | None = None, platform: plat.Platform = plat.NATIVE
) -> None:
    """Compile every .c in sources_dir into the shared library ``out`` for ``platform``
    (cc: the compiler instead of the platform's)."""
    cc = cc or platform.compiler() or (os.environ.get("CC", "cc") if platform is plat.NATIVE else platform.cc)
    if not shutil.which(cc):
        raise BuildError(f"{model}: no C compiler {cc!r} on PATH for {platform.name} (install gcc, or set CC)")
    c_files = sorted(str(p) for p in sources_dir.glob("*.c"))
    cmd = [
        cc,
        *plat.COMMON_CFLAGS,
        *platform.cflags,
        f"-I{sources_dir}",
        f"-I{fmi_headers_dir()}",
        *c_files,
        "-o",
        str(out),
        *LDLIBS,
    ]
    out.parent.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise BuildError(f"compiling {model} for {platform.name} failed:\n{' '.join(cmd)}\n{r.stdout}{r.stderr}")


def compile_binaries(model: str, folder: Path, fmi_version: str, cc: str | None = None) -> list:
    """Compile folder/sources into folder/binaries/<platform>/ for every platform of
    the FMI version that has a compiler here; the platforms built."""
    missing = left_out(fmi_version)
    built = [p for p in plat.for_fmi(fmi_version) if p not in missing]
    # one compiler process per platform at once (threads only wait for them)
    with ThreadPoolExecutor(max_workers=len(built)) as pool:
        jobs = [
            pool.submit(
                compile_binary,
                model,
                folder / "sources",
                folder / "binaries" / p.folder(fmi_version) / f"{model}{p.suffix}",
                cc if p is plat.NATIVE else None,
                p,
            )
            for p in built
        ]
        for job in jobs:
            job.result()
    return built


def stage(model: str, folder: Path) -> Path:
    """Write the unzipped FMU of ``model`` (sources, generated files, binaries) into folder."""
    src = folder / "sources"
    src.mkdir(parents=True)
    for p in source_files(model):
        shutil.copy2(p, src / p.name)
    (src / "variables.h").write_text(variables_header(model))
    if uses_plant_layout(model):
        (src / "plant_layout.h").write_text(plant_layout_header())
    c_names = sorted(p.name for p in src.glob("*.c"))
    (src / "buildDescription.xml").write_text(build_description_xml(model, c_names))
    (folder / "modelDescription.xml").write_text(model_description_xml(model, c_names))
    compile_binaries(model, folder, FMI_VERSION)
    return folder


def zip_folder(folder: Path, fmu: Path) -> None:
    """Zip an unzipped FMU with forward-slash paths, in a stable order."""
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zf:
        for p in sorted(folder.rglob("*")):
            if p.is_file():
                zf.write(p, p.relative_to(folder).as_posix())


def package_fmu(model: str, dist: Path, stage_into, tag: str = "build") -> Path:
    """dist/<model>.fmu from the folder stage_into(model, folder) fills: staged and
    zipped beside the target, then renamed onto it; its path."""
    dist = Path(dist)
    dist.mkdir(parents=True, exist_ok=True)
    fmu = dist / f"{model}.fmu"
    with tempfile.TemporaryDirectory(prefix=f"wingflap-{tag}-{model}-", dir=dist) as tmp:
        folder = stage_into(model, Path(tmp) / "fmu")
        documentation.write(model, folder)  # documentation/index.html, from the staged XML (issue 16)
        part = Path(tmp) / fmu.name
        zip_folder(folder, part)
        os.replace(part, fmu)  # atomic: concurrent readers see old or new
    return fmu


def build_fmu(model: str, dist: Path) -> Path:
    """Build dist/<model>.fmu from the sources (always); its path."""
    return package_fmu(model, dist, stage)


def is_stale(fmu: Path, model: str = decl.PLANT) -> bool:
    """Missing, or older than any file it is built from."""
    if not fmu.is_file():
        return True
    built = fmu.stat().st_mtime
    return any(p.stat().st_mtime > built for p in generator_inputs(model))


def ensure_built(dist: Path, force: bool = False, models=None) -> dict:
    """{model: path} of the native FMUs in dist/, rebuilding only those that
    are missing or stale (or all, with force)."""
    out = {}
    for model in models or available_models():
        fmu = Path(dist) / f"{model}.fmu"
        if force or is_stale(fmu, model):
            build_fmu(model, Path(dist))
        out[model] = fmu
    return out
