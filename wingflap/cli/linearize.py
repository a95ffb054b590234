"""`wingflap linearize X.fmu`: A, B, C, D of any FMU at its initialised operating point.

    wingflap linearize X.fmu [--set NAME=VALUE ...] [--method auto|exact|differences]
                       [--step H] [--json]

x' = A x + B u, y = C x + D u about the point the FMU's start values and --set give
(parameters, inputs and start values with initial = exact; numbers in SI or with a
unit: "400 ft/s"), after initialisation; states from Model Exchange. --method auto
uses the FMU's directional derivatives where it provides them, else central
differences (relative step --step, default cbrt(eps)). Prints the matrices with
their row and column names and the eigenvalues of A, or (--json) one JSON object.

Exit status: 0 done, 1 the FMU failed (its message on stderr), 2 a usage error
(bad options, no such file or variable, exact derivatives the FMU does not provide).
Every error is one line on stderr.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from wingflap.cli.run import EXIT_FAILED, EXIT_USAGE, UsageError, parse_set

PROG = "wingflap linearize"


def _matrix(name: str, M: np.ndarray, rows, cols) -> list:
    if M.size == 0:
        return [f"{name}: empty ({len(rows)} x {len(cols)})"]
    width = max([12] + [len(c) + 1 for c in cols])
    first = max([4] + [len(r) for r in rows])
    lines = [f"{name}:", " " * first + "".join(f"{c:>{width}}" for c in cols)]
    for r, row in zip(rows, M):
        lines.append(f"{r:<{first}}" + "".join(f"{x:>{width}.4g}" for x in row))
    return lines


def format_text(lin) -> str:
    """The matrices as named tables and the eigenvalues of A."""
    ders = [f"der({s})" for s in lin.states]
    out = [
        f"{lin.model} (FMI {lin.fmi_version}, {lin.interface}): {lin.method}; "
        f"{len(lin.states)} states, {len(lin.inputs)} inputs, {len(lin.outputs)} outputs"
    ]
    for name, M, rows, cols in (
        ("A", lin.A, ders, lin.states),
        ("B", lin.B, ders, lin.inputs),
        ("C", lin.C, lin.outputs, lin.states),
        ("D", lin.D, lin.outputs, lin.inputs),
    ):
        if rows and cols:
            out += _matrix(name, M, rows, cols)
    ev = lin.eigenvalues()
    if ev.size:
        ev = ev[np.lexsort((ev.imag, ev.real))]
        out.append(
            "eigenvalues of A (1/s): " + ", ".join(f"{e.real:.6g}" + (f"{e.imag:+.6g}j" if e.imag else "") for e in ev)
        )
    return "\n".join(out)


def main(argv=None) -> int:
    from wingflap.fmi.linearize import METHODS, RELATIVE_STEP, LinearizeError, linearize

    ap = argparse.ArgumentParser(prog=PROG, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("fmu", help="an FMI 2.0 or 3.0 FMU")
    ap.add_argument(
        "--set",
        action="append",
        metavar="NAME=VALUE",
        default=[],
        help="a parameter, input or start value before initialisation (repeatable)",
    )
    ap.add_argument("--method", choices=METHODS, default="auto")
    ap.add_argument(
        "--step",
        type=float,
        default=RELATIVE_STEP,
        help=f"relative step of the central differences (default {RELATIVE_STEP:.3g})",
    )
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    try:
        args = ap.parse_args(argv)
    except SystemExit as e:
        return int(e.code or 0) and EXIT_USAGE
    try:
        values = parse_set(args.set, PROG)
        lin = linearize(args.fmu, values=values, method=args.method, relative_step=args.step)
    except UsageError as e:
        print(e, file=sys.stderr)
        return EXIT_USAGE
    except LinearizeError as e:
        print(f"{PROG}: {e}", file=sys.stderr)
        return EXIT_FAILED if e.failed else EXIT_USAGE
    print(json.dumps(lin.to_dict(), indent=1) if args.json else format_text(lin))
    return 0


if __name__ == "__main__":
    sys.exit(main())
