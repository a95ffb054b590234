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

import argparse
from pathlib import Path

from wingflap.paths import FLAVOURS, flavour_dir


class UnknownFMU(KeyError):
    """No such model in the flavour; args[0] says what exists."""


def models(flavour: str = "native") -> list[str]:
    """The model names a flavour builds."""
    if flavour in ("native", "fmi3"):     # fmi3: the native models' FMI 3.0 build
        from wingflap.fmus.native import available_models
        return available_models()
    from wingflap.fmus.pythonfmu import FMUS
    return list(FMUS)


def fmu_path(name: str, flavour: str = "native", dist: Path | None = None) -> Path:
    """Where ``build_fmu.py`` puts model ``name`` of ``flavour`` (it may not exist yet)."""
    if name not in models(flavour):
        raise UnknownFMU(f"no {flavour} FMU named {name!r}; {flavour} models: {', '.join(models(flavour))}")
    return flavour_dir(flavour, dist) / f"{name}.fmu"


def build_all(dist: Path | None = None, force: bool = False, flavours=None) -> dict:
    """Build (when missing or older than their sources) every FMU of the
    flavours (default: all); {"LQR": path, ..., "pythonfmu/LQR": path, ..., "fmi3/LQR": path, ...}."""
    from wingflap.fmus import pythonfmu as build_controllers, fmi3 as build_fmi3, native as build_native

    flavours = flavours or tuple(FLAVOURS)
    fmus = {}
    if "native" in flavours:
        folder = flavour_dir("native", dist)
        folder.mkdir(parents=True, exist_ok=True)
        fmus.update(build_native.ensure_built(folder, force=force))
    if "pythonfmu" in flavours:
        folder = flavour_dir("pythonfmu", dist)
        folder.mkdir(parents=True, exist_ok=True)
        fmus.update({f"pythonfmu/{k}": v for k, v in build_controllers.ensure_built(folder, force=force).items()})
    if "fmi3" in flavours:
        folder = flavour_dir("fmi3", dist)
        folder.mkdir(parents=True, exist_ok=True)
        fmus.update({f"fmi3/{k}": v for k, v in build_fmi3.ensure_built(folder, force=force).items()})
    return fmus


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python build_fmu.py", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dist", type=Path, default=None, help="output folder (default: dist/)")
    ap.add_argument("--force", action="store_true", help="rebuild even if up to date")
    ap.add_argument("--flavour", action="append", choices=tuple(FLAVOURS), default=None,
                    help="build only this flavour (repeatable; default: all)")
    ap.add_argument("--cross-check", type=Path, metavar="DIR", default=None,
                    help="also write FMI cross-check folders (<Model>_ref.csv, ...) under DIR")
    ap.add_argument("--python", type=Path, metavar="SCRIPT", action="append", default=None,
                    help="build only this Python slave of your own (a pythonfmu Fmi2Slave, e.g. "
                         "controllers/template.py) into DIST/<Class>.fmu; repeatable; always rebuilt")
    args = ap.parse_args(argv)
    if args.python:
        import sys

        from wingflap.fmus import pythonfmu as build_controllers
        if args.flavour or args.cross_check or args.force:
            ap.error("--python builds only the given scripts: drop --flavour/--cross-check/--force")
        for script in args.python:
            try:
                path = build_controllers.build_user_fmu(script, args.dist)
            except build_controllers.UserFmuError as e:
                print(f"build_fmu.py: {e}", file=sys.stderr)
                return 1
            print(f"{path.stem:<26} {path}")
        return 0
    try:
        fmus = build_all(args.dist, force=args.force, flavours=args.flavour)
    except Exception as e:     # BuildError, MissingData, a compiler or pythonfmu failure: one line
        import sys
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        print(f"build_fmu.py: {first}", file=sys.stderr)
        rest = str(e).strip().splitlines()[1:]
        if rest:                 # a compiler's messages: the command and its output follow
            print("\n".join(rest[:40]), file=sys.stderr)
        return 1
    for name, path in sorted(fmus.items()):
        print(f"{name:<26} {path}")
    if args.cross_check:
        from wingflap.fmi import crosscheck
        crosscheck.write_all({k: v for k, v in fmus.items() if "/" not in k}, args.cross_check)
    return 0
