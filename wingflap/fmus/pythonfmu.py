"""Build the pythonfmu flavour of the controllers and the load source (pythonfmu 0.7.0),
and a user's own Python slave.

Each FMU bundles its slave script, controllers/fmu_common.py (and lqr.py for MBB)
and the part of the wingflap package its law needs (``BUNDLED``: the laws and the
declarations the slaves register their variables from), then gets its
modelDescription.xml repaired (wingflap.fmus.description.repair, which also checks
that the variables are the declared ones) and is rezipped. A built-in FMU is
rebuilt only when missing or older than any of its sources.

``build_user_fmu(script, dist)`` (``python build_fmu.py --python my_slave.py``)
does the same for a script of one's own (controllers/template.py is the
documented example): its units and dependencies come from what its class
registered (fmu_common.WingflapSlave), not from a declaration.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import zipfile
from pathlib import Path

from wingflap import declarations as decl
from wingflap.fmus.sources import available_models
from wingflap.paths import CONTROLLERS_SRC, PACKAGE, flavour_dir

# What the FMUs import from wingflap (nothing that needs fmpy/pythonfmu/matplotlib):
# the laws, the declarations module and paths (which finds the declarations).
BUNDLED = (
    "__init__.py",
    "paths.py",
    "declarations.py",
    "physics/__init__.py",
    "physics/model.py",
    "physics/control.py",
    "physics/loads.py",
)
COMMON = "fmu_common.py"


def bundled_data() -> dict:
    """{path in the bundled package: source file}: every model's declaration (the
    slaves register their variables from them, LQR/MBB also read the plant's
    parameters from WingFlap's) and the unit table, at fmu_src/<Model>/model.toml
    and fmu_src/common/units.toml of the bundled package, where its paths finds them."""
    files = {f"fmu_src/{m}/{decl.DECLARATION_NAME}": decl.declaration_file(m) for m in decl.model_names()}
    files[f"fmu_src/common/{decl.UNITS_FILE.name}"] = decl.UNITS_FILE
    return files


# FMU name -> (script, extra controller files). The interface of each is its
# declaration, fmu_src/<name>/model.toml.
FMUS = {
    "VelocityFeedback": ("velocity_feedback.py", ()),
    "LQR": ("lqr.py", ()),
    "MBB": ("mbb.py", ("lqr.py",)),
    "FLC": ("flc.py", ()),
    "Disturbance": ("disturbance.py", ()),
}
TEMPLATE = CONTROLLERS_SRC / "template.py"


class UserFmuError(ValueError):
    """A user's slave script that cannot become an FMU; the message says why."""


def sources(name: str) -> list[Path]:
    """Every file the FMU ``name`` is built from (for the staleness check)."""
    script, extra = FMUS[name]
    files = [CONTROLLERS_SRC / script, CONTROLLERS_SRC / COMMON]
    files += [CONTROLLERS_SRC / f for f in extra]
    files += [PACKAGE / f for f in BUNDLED] + list(bundled_data().values())
    files += [Path(__file__), PACKAGE / "fmus" / "description.py"]
    return files


def is_stale(fmu: Path, name: str) -> bool:
    if not fmu.exists():
        return True
    t = fmu.stat().st_mtime
    return any(src.stat().st_mtime > t for src in sources(name))


def rewrite_model_description(fmu: Path, depends=None, model: str | None = None) -> None:
    """Repair modelDescription.xml inside ``fmu`` (rezips the archive).
    model: the declared model it must match (wingflap.fmus.description.repair)."""
    from wingflap.fmus.description import repair

    tmp = fmu.with_suffix(".fmu.tmp")
    try:
        with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zout:
            for item in zin.infolist():
                data = zin.read(item.filename)
                if item.filename == "modelDescription.xml":
                    data = repair(data, depends=depends, model=model)
                zout.writestr(item, data)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    tmp.replace(fmu)


def _stage_package(stage: Path) -> Path:
    pkg = stage / "wingflap"
    pkg.mkdir()
    for f in BUNDLED:
        (pkg / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(PACKAGE / f, pkg / f)
    for f, src in bundled_data().items():
        (pkg / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, pkg / f)
    return pkg


def build_one(name: str, dist: Path) -> Path:
    """Build dist/<name>.fmu from its sources (always)."""
    from wingflap.extras import require

    FmuBuilder = require("pythonfmu", what="the pythonfmu flavour")[0].FmuBuilder

    script, extra = FMUS[name]
    dist.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"wingflap_{name}_") as td:
        stage = Path(td)
        pkg = _stage_package(stage)
        project = [pkg, CONTROLLERS_SRC / COMMON] + [CONTROLLERS_SRC / f for f in extra]
        out = FmuBuilder.build_FMU(
            CONTROLLERS_SRC / script,
            dest=stage / "out",
            project_files=project,
            canGetAndSetFMUstate=True,
            canSerializeFMUstate=True,
        )
        rewrite_model_description(out, model=name)
        target = dist / f"{name}.fmu"
        shutil.move(str(out), target)
    return target


def ensure_built(dist: Path | None = None, force: bool = False, models=None) -> dict:
    """{"VelocityFeedback": Path, "LQR": ..., "MBB": ..., "FLC": ..., "Disturbance": ...},
    building only the FMUs that are missing or older than their sources.
    models: only those of these that the flavour has (default: all)."""
    dist = Path(dist) if dist else flavour_dir("pythonfmu")
    built = {}
    for name in FMUS if models is None else [m for m in FMUS if m in models]:
        fmu = dist / f"{name}.fmu"
        if force or is_stale(fmu, name):
            build_one(name, dist)
        built[name] = fmu
    return built


# ------------------------------------------------------- a user's own slave


def _reserved_names() -> tuple[set, set]:
    """(module names, model names) a user's script and class must not take: the
    modules every wingflap pythonfmu FMU bundles (pythonfmu imports a slave's modules
    by name into the one interpreter of the process, so two FMUs with a module of the
    same name would share the first one loaded), and the built-in models (a scenario's
    ``fmu = "LQR"`` means the built-in one)."""
    modules = {Path(s).stem for s, _ in FMUS.values()} | {Path(COMMON).stem, "wingflap", "pythonfmu"}
    names = set(FMUS) | set(available_models())
    return modules, names


def build_user_fmu(script, dist=None, extra_files=()) -> Path:
    """Turn a user's Python slave (a module with one Fmi2Slave subclass, normally a
    fmu_common.WingflapSlave like controllers/template.py) into ``dist/<Class>.fmu``
    with a repaired model description; the FMU's path.

    The FMU bundles the script, fmu_common.py, the wingflap package parts of
    ``BUNDLED`` (so the slave may use wingflap.physics.control etc.) and ``extra_files``.
    Units and dependencies are those the class registered; an output registered
    without ``depends_on`` is said to depend on every input. dist: output folder
    (default: dist/). Raises UserFmuError naming what is wrong.
    """
    from wingflap.extras import require

    FmuBuilder = require("pythonfmu", what="the pythonfmu flavour")[0].FmuBuilder

    script = Path(script).expanduser().resolve()
    if not script.is_file():
        raise UserFmuError(f"no such Python slave script: {script}")
    if script.suffix != ".py":
        raise UserFmuError(f"{script}: a slave script must be a .py file")
    modules, reserved = _reserved_names()
    stem = script.stem
    if stem in modules or not stem.isidentifier():
        raise UserFmuError(
            f"{script}: rename the script: {stem!r} is "
            + (
                "not a Python module name"
                if not stem.isidentifier()
                else f"a module of the built-in FMUs ({', '.join(sorted(modules))})"
            )
        )
    extra = [Path(f).expanduser().resolve() for f in extra_files]
    for f in extra:
        if not f.exists():
            raise UserFmuError(f"no such file to bundle: {f}")
    dist = Path(dist) if dist else flavour_dir("native")
    dist.mkdir(parents=True, exist_ok=True)
    saved_path, before = list(sys.path), set(sys.modules)
    with tempfile.TemporaryDirectory(prefix=f"wingflap_user_{stem}_") as td:
        stage = Path(td)
        src = stage / "src"
        src.mkdir()
        # Built from a staged copy beside fmu_common.py: pythonfmu's builder imports
        # the script by name from its folder, and the script imports fmu_common.
        shutil.copy2(script, src / script.name)
        shutil.copy2(CONTROLLERS_SRC / COMMON, src / COMMON)
        pkg = _stage_package(stage)
        sys.modules.pop(stem, None)  # a same-named module from an earlier build
        try:
            out = FmuBuilder.build_FMU(
                src / script.name,
                dest=stage / "out",
                project_files=[pkg, src / COMMON, *extra],
                canGetAndSetFMUstate=True,
                canSerializeFMUstate=True,
            )
        except (ImportError, SyntaxError, TypeError, ValueError, AttributeError, NameError) as e:
            raise UserFmuError(f"{script}: pythonfmu could not build it: {type(e).__name__}: {e}") from e
        finally:
            sys.path[:] = saved_path
            for m in set(sys.modules) - before:  # the staged modules (not wingflap's)
                if m == stem or m == Path(COMMON).stem:
                    sys.modules.pop(m, None)
        if out.stem in reserved:
            raise UserFmuError(
                f"{script}: rename the class {out.stem}: the name of a built-in model "
                f"({', '.join(sorted(reserved))}); a scenario's fmu = {out.stem!r} means that one"
            )
        try:
            rewrite_model_description(out)
        except ValueError as e:
            raise UserFmuError(f"{script}: {e}") from e
        target = dist / out.name
        shutil.move(str(out), target)
    return target
