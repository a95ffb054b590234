"""What a native FMU is built from: the models found in ``fmu_src/`` and each
one's C sources.

A model is a folder ``fmu_src/<Model>/`` (wingflap.paths.FMU_SRC, or
$WINGFLAP_FMU_SRC) holding its declaration ``model.toml`` and its physics or
law (``model.c``, ``model.h``: the hooks of ``fmu_src/common/fmu_model.h``,
and any other ``.c``/``.h``).  Models are discovered: a folder with a
declaration and a ``model.c`` is a model, built, documented and tested with no
list to edit.  The FMU's ``sources/`` holds the shared layer
(``fmu_src/common/``), the model's folder and the extra physics files its
declaration names (``[model] sources``, e.g. the plant's section for the LQR),
flat.

Imports: wingflap.declarations and wingflap.paths only (base layer).
"""

from __future__ import annotations

import re
from pathlib import Path

from wingflap import declarations as decl
from wingflap.paths import FMU_SRC, require

COMMON = "common"
# Libraries the sources link against: none.  The models reach elementary functions
# only through fmu_src/common/wf_math.c, which needs nothing but libc (frexp, ldexp),
# so a binary built from sources/ by a tool that links no libraries (fmpy compile)
# loads in any host (docs/layer/wf_math.md).
LIBRARIES: list[str] = []
# Shared sources that are not part of an FMI 2.0 binary: the FMI 3.0 glue
# (wingflap/fmus/fmi3.py builds with it instead of fmi2_glue.c).
FMI2_EXCLUDED = ("fmi3_glue.c",)
# A model whose declaration says model_exchange = true must implement the
# Model Exchange hooks, not take wf_defaults.h's refusing ones.
_NO_ME_MACRO = re.compile(r"^\s*#\s*define\s+WF_NO_MODEL_EXCHANGE\b", re.M)


class BuildError(RuntimeError):
    """A native FMU could not be built; the message says which and why."""


def available_models() -> list[str]:
    """The native models: every folder of fmu_src/ with a declaration (model.toml)
    and a model.c, the plant first (LQR and MBB include its declaration), then
    by name."""
    names = [m for m in decl.model_names() if (FMU_SRC / m / "model.c").is_file()]
    return sorted(names, key=lambda m: (m != decl.PLANT, m))


def fmi_headers_dir() -> Path:
    """Folder with fmpy's copy of the FMI 2.0 and 3.0 headers (fmi2Functions.h, ...)."""
    import fmpy

    d = Path(fmpy.__file__).parent / "c-code"
    if not (d / "fmi2Functions.h").is_file():
        raise FileNotFoundError(f"FMI 2.0 headers not found in {d} (fmpy installation?)")
    return d


def c_identifier(name: str) -> str:
    """A C identifier for a variable name: ``x[1]`` -> ``x_1``."""
    return re.sub(r"[^0-9A-Za-z_]+", "_", name).strip("_")


def _c_files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.glob("*") if p.suffix in (".c", ".h") and p.is_file())


def source_files(model: str) -> list[Path]:
    """The hand-written C sources of ``model`` (flattened into sources/)."""
    d = decl.declaration(model)
    require(FMU_SRC, "the models' C sources (fmu_src)")
    folder = FMU_SRC / model
    if not (folder / "model.c").is_file():
        raise BuildError(
            f"{model}: no {folder / 'model.c'} (the model's C sources are missing: "
            "is this a wingflap checkout or a complete installation?)"
        )
    files = [p for p in _c_files(FMU_SRC / COMMON) if p.name not in FMI2_EXCLUDED] + _c_files(folder)
    for rel in d.model.get("sources", []):
        p = FMU_SRC / rel
        if not p.is_file():
            raise BuildError(f"{model}: [model] sources names {rel}, which is not under {FMU_SRC}")
        files.append(p)
    names = [p.name for p in files]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise BuildError(f"{model}: source files with the same name: {sorted(dup)}")
    if not any(p.name == "fmi2_glue.c" for p in files):
        raise BuildError(f"{model}: the FMI layer {FMU_SRC / COMMON / 'fmi2_glue.c'} is missing")
    if d.model_exchange and _NO_ME_MACRO.search((folder / "model.c").read_text()):
        raise BuildError(
            f"{model}: the declaration says model_exchange = true but {folder / 'model.c'} "
            "defines WF_NO_MODEL_EXCHANGE (co-simulation only)"
        )
    return files


def uses_plant_layout(model: str) -> bool:
    return any(p.name == "section.h" for p in source_files(model))


def generator_inputs(model: str) -> list[Path]:
    """Every file the FMU is built from: a newer one makes the FMU stale (the
    sources, the declarations, and the modules that generate and compile)."""
    here = Path(__file__).resolve().parent
    generators = [here / f for f in ("sources.py", "generate.py", "fmi2_xml.py", "native.py")]
    generators += [here.parent / "fmi" / "platforms.py", here.parent / "declarations.py"]
    files = source_files(model) + [decl.declaration(model).path, decl.UNITS_FILE, *generators]
    from wingflap.fmus import documentation  # the page every FMU carries (issue 16)

    files += documentation.inputs(model)
    if uses_plant_layout(model):
        files.append(decl.DECLARATION)
    return files
