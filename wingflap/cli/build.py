"""`wingflap build` and `python build_fmu.py`: build every FMU into dist/, or only
those whose sources changed.

    wingflap build [--flavour native|pythonfmu|fmi3] [--model NAME] [--force] [--dist DIR]
                   [--cross-check DIR]
    wingflap build --update-docs [--model NAME] [--docs-dir DIR]
    wingflap build --python my_slave.py [--dist DIR]

Flavours (a scenario picks one per FMU with ``flavour = "..."``):

* ``native`` (default): ``dist/<Model>.fmu``, C on the shared FMI layer, FMI 2.0
  co-simulation (and Model Exchange where the model provides it), with linux64
  and win64 binaries; every folder of fmu_src/ with a model.toml is a model.
* ``pythonfmu``: ``dist/pythonfmu/<Model>.fmu``, the laws written in Python
  (Python hosts only; docs/models/pythonfmu.md).
* ``fmi3``: ``dist/fmi3/<Model>.fmu``, the native models as FMI 3.0 FMUs with
  x86_64-linux, x86_64-windows and aarch64-linux binaries.

A platform whose cross compiler is not installed is left out (one line says
which).  Exit status: 0 built, 1 a build failed (one line, then the
compiler's messages), 2 a usage error.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from wingflap import extras
from wingflap.extras import MissingExtra
from wingflap.fmus import build, docs, pythonfmu
from wingflap.paths import FLAVOURS


def parser(prog: str = "wingflap build") -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=prog, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dist", type=Path, default=None, help="output folder (default: dist/)")
    ap.add_argument("--force", action="store_true", help="rebuild even if up to date")
    ap.add_argument(
        "--flavour",
        action="append",
        choices=tuple(FLAVOURS),
        default=None,
        help="build only this flavour (repeatable; default: all)",
    )
    ap.add_argument(
        "--model",
        action="append",
        default=None,
        metavar="NAME",
        help="build only this model (repeatable; default: every model of fmu_src/)",
    )
    ap.add_argument(
        "--cross-check",
        type=Path,
        metavar="DIR",
        default=None,
        help="also write FMI cross-check folders (<Model>_ref.csv, ...) under DIR",
    )
    ap.add_argument(
        "--update-docs",
        action="store_true",
        help="only rewrite the generated variables tables in docs/ (of --model, default all)",
    )
    ap.add_argument(
        "--docs-dir",
        type=Path,
        default=None,
        metavar="DIR",
        help="with --update-docs: the docs folder (default: the checkout's docs/)",
    )
    ap.add_argument(
        "--python",
        type=Path,
        metavar="SCRIPT",
        action="append",
        default=None,
        help="build only this Python slave of your own (a pythonfmu Fmi2Slave, e.g. "
        "controllers/template.py) into DIST/<Class>.fmu; repeatable; always rebuilt",
    )
    return ap


def _one_line(e: Exception, prog: str) -> None:
    """A build error: its first line, then (a compiler's messages) up to 40 more."""
    text = str(e).strip()
    lines = text.splitlines() or [type(e).__name__]
    print(f"{prog}: {lines[0]}", file=sys.stderr)
    if lines[1:]:
        print("\n".join(lines[1:41]), file=sys.stderr)


def main(argv: list[str] | None = None, prog: str = "wingflap build") -> int:
    ap = parser(prog)
    args = ap.parse_args(argv)
    tag = prog.removeprefix("python ")  # error lines: "build_fmu.py: ..." / "wingflap build: ..."
    if args.update_docs:
        try:
            changed = docs.update_docs(args.model or None, docs_dir=args.docs_dir)
        except OSError as e:  # no docs folder there (an installed package has none): one line
            print(
                f"{tag}: --update-docs: {e.strerror or e}: {e.filename or args.docs_dir} "
                "(name the folder with --docs-dir)",
                file=sys.stderr,
            )
            return 2
        print("docs updated: " + (", ".join(changed) if changed else "none (up to date)"))
        return 0
    if args.python:
        if args.flavour or args.cross_check or args.force or args.model:
            ap.error("--python builds only the given scripts: drop --flavour/--model/--cross-check/--force")
        for script in args.python:
            try:
                path = pythonfmu.build_user_fmu(script, args.dist)
            except pythonfmu.UserFmuError as e:
                print(f"{tag}: {e}", file=sys.stderr)
                return 1
            print(f"{path.stem:<26} {path}")
        return 0
    if args.model:
        known = build.models("native")
        unknown = [m for m in args.model if m not in known]
        if unknown:
            ap.error(f"no model {', '.join(unknown)} in fmu_src/ (models: {', '.join(known)})")
    flavours = args.flavour
    if not flavours and not extras.have("pythonfmu"):
        # every flavour this installation can build: a core install has no pythonfmu; say so, once
        flavours = tuple(f for f in FLAVOURS if f != "pythonfmu")
        print(
            f"{prog}: the pythonfmu flavour left out: it needs the pythonfmu extra (pip install 'wingflap[pythonfmu]')",
            file=sys.stderr,
        )
    try:
        fmus = build.build_all(args.dist, force=args.force, flavours=flavours, models=args.model)
    except MissingExtra as e:  # one line naming the extra to install; nothing was built: exit 2
        print(e.for_command(prog), file=sys.stderr)
        return 2
    except Exception as e:  # BuildError, MissingData, a compiler or pythonfmu failure: one line
        _one_line(e, tag)
        return 1
    for name, path in sorted(fmus.items()):
        print(f"{name:<26} {path}")
    if args.cross_check:
        from wingflap.fmi import crosscheck

        crosscheck.write_all({k: v for k, v in fmus.items() if "/" not in k}, args.cross_check)
    return 0


if __name__ == "__main__":
    sys.exit(main())
