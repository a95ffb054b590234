"""Where things are: the package's data (C sources and declarations, controller
scripts, shipped scenarios) and dist/ (built FMUs).

The data lives in the repository's top-level folders fmu_src/, controllers/
and scenarios/; a wheel or a plain ``pip install .`` carries them inside the
package as wingflap/fmu_src/, wingflap/controllers/ and wingflap/scenarios/
(pyproject.toml maps them).  The installed copy is used when it is there, else
the checkout's (an editable install or a run from the source tree).
"""

import os
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent
REPO = PACKAGE.parent  # the checkout (meaningful only when running from one)


class MissingData(FileNotFoundError):
    """The package data is not where an installation puts it; the message says so."""


def _data(name: str, marker: str) -> Path:
    """The folder ``name`` of the package data: installed, else the checkout's."""
    for folder in (PACKAGE / name, REPO / name):
        if (folder / marker).exists():
            return folder
    return PACKAGE / name  # absent: whoever needs it raises MissingData naming it


def _fmu_src() -> Path:
    """$WINGFLAP_FMU_SRC (a folder of models of one's own beside common/; tests use a
    temporary copy), else the installed or checked-out fmu_src/."""
    env = os.environ.get("WINGFLAP_FMU_SRC")
    return Path(env).resolve() if env else _data("fmu_src", "common")


FMU_SRC = _fmu_src()
# A model is a folder of FMU_SRC holding this declaration (wingflap.declarations);
# the unit table of all models is FMU_SRC/common/UNITS.
DECLARATION_NAME = "model.toml"
UNITS_NAME = "units.toml"
CONTROLLERS_SRC = _data("controllers", "fmu_common.py")
SCENARIOS = _data("scenarios", ".")


def require(folder: Path, what: str) -> Path:
    """folder, or MissingData saying the installation lacks it."""
    if not folder.is_dir():
        raise MissingData(
            f"{what} not found at {folder}: this wingflap installation is incomplete "
            "(reinstall with `pip install wingflap` or from a checkout)"
        )
    return folder


FLAVOURS = {"native": "", "pythonfmu": "pythonfmu", "fmi3": "fmi3"}  # flavour -> subfolder of dist/


def flavour_dir(flavour: str = "native", dist: Path | None = None) -> Path:
    """The folder of one flavour's FMUs (under ``dist``, default dist_dir())."""
    if flavour not in FLAVOURS:
        raise ValueError(f"unknown flavour {flavour!r} (one of {', '.join(FLAVOURS)})")
    base = Path(dist or dist_dir())
    return base / FLAVOURS[flavour] if FLAVOURS[flavour] else base


def dist_dir() -> Path:
    """Output folder of build_fmu.py: $WINGFLAP_DIST, else dist/ in the checkout when
    running from one, else dist/ in the current folder."""
    env = os.environ.get("WINGFLAP_DIST")
    if env:
        return Path(env)
    if (REPO / "pyproject.toml").is_file() and (REPO / "fmu_src").is_dir():
        return REPO / "dist"
    return Path.cwd() / "dist"
