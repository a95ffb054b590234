"""`wingflap flutter`: flutter crossings of every mode, as a table, JSON or a V-g plot.

    wingflap flutter [--set NAME=VALUE ...] [--json] [--method eigen|pk|both]
                     [--vmin V] [--vmax V] [--plot vg.png]

Speeds in m/s and ft/s, frequencies in rad/s; ``--set`` takes a plant parameter by
its FMU name, in SI. The analysis is :mod:`wingflap.physics.flutter`.
"""

from __future__ import annotations

import argparse
import difflib
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from wingflap.physics import model
from wingflap.physics.flutter import crossings
from wingflap.physics.flutter_plot import plot


def _parse_set(items: Sequence[str]) -> dict:
    names = model.PARAMETER_NAMES
    out = {}
    for item in items:
        if "=" not in item:
            raise ValueError(f"--set expects NAME=VALUE, got {item!r}")
        name, value = item.split("=", 1)
        name = name.strip()
        if name == "V":
            raise ValueError("--set V: the analysis varies the speed V itself; give its range with --vmin/--vmax (m/s)")
        if name not in names:
            close = difflib.get_close_matches(name, names, n=5, cutoff=0.4)
            hint = f"; close names: {', '.join(close)}" if close else ""
            raise ValueError(f"unknown plant parameter {name!r}{hint}")
        try:
            out[name] = float(value)
        except ValueError:
            raise ValueError(f"--set {name}: {value!r} is not a number") from None
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="wingflap flutter", description="Flutter crossings of every mode (speeds in SI and ft/s)."
    )
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a plant parameter by its FMU name, in SI (repeatable)",
    )
    ap.add_argument("--json", action="store_true", help="print the crossings as JSON")
    ap.add_argument("--method", choices=("eigen", "pk", "both"), default="both")
    ap.add_argument("--vmin", type=float, default=None, help="lowest speed of the sweep (m/s)")
    ap.add_argument("--vmax", type=float, default=None, help="highest speed of the sweep (m/s)")
    ap.add_argument("--plot", metavar="FILE.png", default=None, help="write V-g and root-locus plots")
    args = ap.parse_args(argv)
    if args.plot:
        folder = Path(args.plot).resolve().parent
        if not folder.is_dir():
            print(f"wingflap flutter: error: --plot {args.plot}: folder {folder} does not exist", file=sys.stderr)
            return 2
        if not os.access(folder, os.W_OK):
            print(f"wingflap flutter: error: --plot {args.plot}: folder {folder} is not writable", file=sys.stderr)
            return 2
    try:
        overrides = _parse_set(args.set)
        p = model.parameters(overrides)
        model.check_parameters(p)
        found = crossings(p, args.method, args.vmin, args.vmax)
    except (ValueError, model.ParameterError) as e:
        print(f"wingflap flutter: error: {e}", file=sys.stderr)
        return 2
    if args.plot:
        methods = ("eigen", "pk") if args.method == "both" else (args.method,)
        written = plot(p, args.plot, methods, args.vmin, args.vmax)
        print(f"wrote the V-g, V-omega and root-locus plots to {written}", file=sys.stderr if args.json else sys.stdout)
    if args.json:
        print(json.dumps([c.as_dict() for c in found], indent=2))
    else:
        print(f"{'method':<7} {'mode':<10} {'direction':<9} {'V (m/s)':>11} {'V (ft/s)':>11} {'omega (rad/s)':>14}")
        for c in found:
            print(
                f"{c.method:<7} {c.mode:<10} {c.direction:<9} {c.speed_m_s:11.4f} "
                f"{c.speed_ft_s:11.3f} {c.frequency_rad_s:14.4f}"
            )
        if not found:
            print("no crossing in the speed range")
    return 0


if __name__ == "__main__":
    sys.exit(main())
