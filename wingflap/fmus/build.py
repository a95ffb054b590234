"""Build every FMU into dist/, or only those whose sources changed.

Flavours (a scenario picks one per FMU with ``flavour = "..."``):

* ``native`` (default): ``dist/<Model>.fmu``, C on the shared FMI layer
  (wingflap.fmus.native): the plant, the controllers, the load source and the
  actuator.  They load in any FMI 2.0 host with nothing set in the environment.
* ``pythonfmu``: ``dist/pythonfmu/<Model>.fmu``, the same laws written in Python
  (wingflap.fmus.pythonfmu): the readable reference flavour of the
  controllers and the load source, and the way to write a controller of one's
  own.  They need a Python host (fmpy, libcosimpy) or the preload recipe of
  docs/models/pythonfmu.md.
* ``fmi3``: ``dist/fmi3/<Model>.fmu``, the native models as FMI 3.0 FMUs
  (co-simulation, and Model Exchange where the model provides it) from the
  same model files (wingflap.fmus.fmi3, docs/layer/fmi3.md).
"""

from __future__ import annotations

from pathlib import Path

from wingflap.fmus import fmi3 as build_fmi3
from wingflap.fmus import native as build_native
from wingflap.fmus import pythonfmu as build_controllers
from wingflap.fmus.pythonfmu import FMUS
from wingflap.fmus.sources import available_models
from wingflap.paths import FLAVOURS, flavour_dir


class UnknownFMU(KeyError):
    """No such model in the flavour; args[0] says what exists."""


def models(flavour: str = "native") -> list[str]:
    """The model names a flavour builds."""
    if flavour in ("native", "fmi3"):  # fmi3: the native models' FMI 3.0 build
        return available_models()
    return list(FMUS)


def fmu_path(name: str, flavour: str = "native", dist: Path | None = None) -> Path:
    """Where ``build_fmu.py`` puts model ``name`` of ``flavour`` (it may not exist yet)."""
    if name not in models(flavour):
        raise UnknownFMU(f"no {flavour} FMU named {name!r}; {flavour} models: {', '.join(models(flavour))}")
    return flavour_dir(flavour, dist) / f"{name}.fmu"


def build_all(dist: Path | None = None, force: bool = False, flavours=None, models=None) -> dict:
    """Build (when missing or older than their sources) every FMU of the
    flavours (default: all); {"LQR": path, ..., "pythonfmu/LQR": path, ..., "fmi3/LQR": path, ...}.
    models: only these (default: every model of each flavour)."""
    flavours = flavours or tuple(FLAVOURS)
    fmus = {}
    if "native" in flavours:
        folder = flavour_dir("native", dist)
        folder.mkdir(parents=True, exist_ok=True)
        fmus.update(build_native.ensure_built(folder, force=force, models=models))
    if "pythonfmu" in flavours:
        folder = flavour_dir("pythonfmu", dist)
        folder.mkdir(parents=True, exist_ok=True)
        built = build_controllers.ensure_built(folder, force=force, models=models)
        fmus.update({f"pythonfmu/{k}": v for k, v in built.items()})
    if "fmi3" in flavours:
        folder = flavour_dir("fmi3", dist)
        folder.mkdir(parents=True, exist_ok=True)
        built = build_fmi3.ensure_built(folder, force=force, models=models)
        fmus.update({f"fmi3/{k}": v for k, v in built.items()})
    return fmus
