"""``wingflap report``: the page, assembled from its sections, and the command line.

    wingflap report [--out DIR] [--stop T] [--quick] [--dist DIR] [--workers N] [--paper PATH]

The page is ``SECTIONS``, in order: each entry is a function ``build(ctx) ->
doc.Section`` (ctx: :class:`wingflap.report.context.Context`; what one section
finds for the next goes into ``ctx.found``). A new section is a module with such
a function, added to the list.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from ..paths import REPO
from . import doc, paper, render, section_comparison, section_digital, section_figures, section_flutter
from .context import Context
from .digital_linear import one_blas_thread
from .signals import ENVELOPE_WINDOW_S

# The page's sections, in order (add a section's build function here).
SECTIONS = [
    section_flutter.build,
    section_figures.build,
    section_comparison.build,
    section_digital.build,
]

TITLE = "Active flutter suppression of a wing-flap section, reproduced"
DOC_LINKS = {"physics": "physics.md", "scenarios": "scenarios.md", "controllers": "controllers.md",
             "notes": "report-notes.md"}


def _resolve_links(obj, out: Path):
    """{physics}, {scenarios}, {controllers}, {notes} -> the docs' paths relative to the
    output folder (docs/report/ -> ../physics.md), wherever the report is written."""
    links = {f"{{{k}}}": os.path.relpath(REPO / "docs" / v, out.resolve()) for k, v in DOC_LINKS.items()}
    if isinstance(obj, str):
        for k, v in links.items():
            obj = obj.replace(k, v)
        return obj
    if isinstance(obj, list):
        return [_resolve_links(x, out) for x in obj]
    if isinstance(obj, dict):
        return {k: _resolve_links(v, out) for k, v in obj.items()}
    return obj


def build(ctx: Context) -> dict:
    """Write the report into ctx.out; return every number (also in report.json)."""
    ctx.out.mkdir(parents=True, exist_ok=True)
    for old in ctx.out.glob("*.png"):
        old.unlink()
    t0 = time.perf_counter()
    sections = []
    for number, make in enumerate(SECTIONS, start=1):
        s = make(ctx)
        s.number = number
        sections.append(s)
    ctx.timings["total_s"] = time.perf_counter() - t0
    cmd = "wingflap report" + (" --quick" if ctx.quick else "") + ("" if ctx.stop is None else f" --stop {ctx.stop:g}")
    intro = [doc.p(
        f"L. Librescu et al., *{paper.load().title}*: its flutter speed, each of its figures re-made by "
        "co-simulating the section (FMI 2.0 FMUs) and its claims checked on the runs, and its four controllers "
        f"compared. Every number on this page was computed when it was generated, by `{cmd}` "
        f"({ctx.timings['total_s']:.0f} s); report.json holds them all. Sections: " +
        ", ".join(f"[{s.number}. {s.title}](#{s.id})" for s in sections) + ".")]
    if ctx.quick:
        intro.append(doc.p("**Quick mode**: short runs and coarse sweeps; the verdicts below are NOT the "
                           "report's findings (see docs/report/ for the full report)."))
    summary = ctx.found.get("figure_summary")
    if summary:
        intro.append(doc.table(["figure", "what the paper shows", "verdict", "the verdict rests on"], summary,
                               "The verdicts."))
    page = _resolve_links({"title": TITLE, "subtitle": "the paper's figures and claims against a "
                           "co-simulation of its model", "intro": intro}, ctx.out)
    for s in sections:
        s.blocks = _resolve_links(s.blocks, ctx.out)
    page["sections"] = sections
    (ctx.out / "index.md").write_text(render.render("md", page), encoding="utf-8")
    (ctx.out / "index.html").write_text(render.render("html", page), encoding="utf-8")
    data = {"quick": ctx.quick, "stop_override_s": ctx.stop, "timings_s": ctx.timings,
            **{s.id: s.data for s in sections}}
    from wingflap.results.run import write_json
    write_json(ctx.out / "report.json", data)
    return data


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="wingflap report",
                                 description="The paper reproduced on one page: flutter, every figure, controllers.")
    ap.add_argument("--out", type=Path, default=Path("report"), help="output folder (default: report/)")
    ap.add_argument("--stop", type=float, default=None, help="cap every run's stop time (s)")
    ap.add_argument("--quick", action="store_true", help="short runs, coarse sweeps (for tests)")
    ap.add_argument("--dist", type=Path, default=None, help="folder of built FMUs (default: dist/)")
    ap.add_argument("--workers", type=int, default=None,
                    help="processes for the runs (default: all cores; --quick: 1)")
    ap.add_argument("--paper", type=Path, default=None,
                    help="the paper's text: check every quote the report stores against it first")
    args = ap.parse_args(argv)
    if args.stop is not None and not (args.stop > ENVELOPE_WINDOW_S * 4):
        print(f"wingflap report: error: --stop must exceed {ENVELOPE_WINDOW_S * 4:g} s "
              f"(four envelope windows), got {args.stop}", file=sys.stderr)
        return 2
    if args.workers is not None and args.workers < 1:
        print(f"wingflap report: error: --workers must be >= 1, got {args.workers}", file=sys.stderr)
        return 2
    if args.paper is not None:
        try:
            n = paper.check_against(args.paper)
        except paper.QuoteError as e:
            print(f"wingflap report: {e}", file=sys.stderr)
            return 1
        print(f"wingflap report: {n} quotes checked against {args.paper}")
    workers = args.workers if args.workers is not None else (1 if args.quick else None)
    ctx = Context(out=args.out, quick=args.quick, stop=args.stop, dist=args.dist, workers=workers)
    from wingflap.physics import flutter
    from wingflap.cosim.master import RunError
    from wingflap.cosim.scenario import ScenarioError
    from .mathsvg import MathError
    try:
        with one_blas_thread():   # small matrices: threads only cost (digital_linear.one_blas_thread)
            data = build(ctx)
    except ScenarioError as e:        # nothing could run (e.g. the FMUs are not built): a usage error
        print(f"wingflap report: {e}", file=sys.stderr)
        return 2
    except (RunError, flutter.FlutterError, section_figures.ReportError, MathError, KeyError) as e:
        print(f"wingflap report: {e}", file=sys.stderr)
        return 1
    print(f"wingflap report: {ctx.out / 'index.md'}, {ctx.out / 'index.html'} ({data['timings_s']['total_s']:.1f} s)")
    for f in data["figures"]["figures"]:
        print(f"  Fig. {f['figure']:2d}: " + "; ".join(
            v["verdict"] if v["load_model"] is None else f"{v['load_model']}: {v['verdict']}" for v in f["verdicts"]))
    return 0
