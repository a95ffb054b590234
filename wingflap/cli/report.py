"""`wingflap report`: the paper reproduced on one page (Markdown + HTML + PNG figures).

    wingflap report [--out DIR] [--stop T] [--quick] [--dist DIR] [--workers N] [--paper PATH]

The page itself is :mod:`wingflap.report` (its sections: :data:`wingflap.report.cli.SECTIONS`).
Needs the ``report`` extra (Jinja2, threadpoolctl); without it, one line says so, exit 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from wingflap.extras import MissingExtra, require

PROG = "wingflap report"


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog=PROG, description="The paper reproduced on one page: flutter, every figure, controllers."
    )
    ap.add_argument("--out", type=Path, default=Path("report"), help="output folder (default: report/)")
    ap.add_argument("--stop", type=float, default=None, help="cap every run's stop time (s)")
    ap.add_argument("--quick", action="store_true", help="short runs, coarse sweeps (for tests)")
    ap.add_argument("--dist", type=Path, default=None, help="folder of built FMUs (default: dist/)")
    ap.add_argument("--workers", type=int, default=None, help="processes for the runs (default: all cores; --quick: 1)")
    ap.add_argument(
        "--paper",
        type=Path,
        default=None,
        help="the paper's text: check every quote the report stores against it first",
    )
    return ap


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    try:
        require("report")
    except MissingExtra as e:
        print(e.for_command(PROG), file=sys.stderr)
        return 2
    from wingflap.cosim.master import RunError
    from wingflap.cosim.scenario import ScenarioError
    from wingflap.physics import flutter
    from wingflap.report import cli as page
    from wingflap.report import paper, section_figures
    from wingflap.report.context import Context
    from wingflap.report.digital_linear import one_blas_thread
    from wingflap.report.mathsvg import MathError
    from wingflap.report.signals import ENVELOPE_WINDOW_S

    if args.stop is not None and not (args.stop > ENVELOPE_WINDOW_S * 4):
        print(
            f"{PROG}: error: --stop must exceed {ENVELOPE_WINDOW_S * 4:g} s (four envelope windows), got {args.stop}",
            file=sys.stderr,
        )
        return 2
    if args.workers is not None and args.workers < 1:
        print(f"{PROG}: error: --workers must be >= 1, got {args.workers}", file=sys.stderr)
        return 2
    if args.paper is not None:
        try:
            n = paper.check_against(args.paper)
        except paper.QuoteError as e:
            print(f"{PROG}: {e}", file=sys.stderr)
            return 1
        print(f"{PROG}: {n} quotes checked against {args.paper}")
    workers = args.workers if args.workers is not None else (1 if args.quick else None)
    ctx = Context(out=args.out, quick=args.quick, stop=args.stop, dist=args.dist, workers=workers)
    try:
        with one_blas_thread():  # small matrices: threads only cost (digital_linear.one_blas_thread)
            data = page.build(ctx)
    except ScenarioError as e:  # nothing could run (e.g. the FMUs are not built): a usage error
        print(f"{PROG}: {e}", file=sys.stderr)
        return 2
    except (RunError, flutter.FlutterError, section_figures.ReportError, MathError, KeyError) as e:
        print(f"{PROG}: {e}", file=sys.stderr)
        return 1
    print(f"{PROG}: {ctx.out / 'index.md'}, {ctx.out / 'index.html'} ({data['timings_s']['total_s']:.1f} s)")
    for f in data["figures"]["figures"]:
        print(
            f"  Fig. {f['figure']:2d}: "
            + "; ".join(
                v["verdict"] if v["load_model"] is None else f"{v['load_model']}: {v['verdict']}" for v in f["verdicts"]
            )
        )
    return 0
