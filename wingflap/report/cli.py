"""``wingflap report``'s work: the page, assembled from its sections.

The command line (options, exit status, what is printed) is :mod:`wingflap.cli.report`.

The page is ``SECTIONS``, in order: each entry is a function ``build(ctx) ->
doc.Section`` (ctx: :class:`wingflap.report.context.Context`; what one section
finds for the next goes into ``ctx.found``). A new section is a module with such
a function, added to the list.
"""
from __future__ import annotations

import os
import time
from pathlib import Path

from ..paths import REPO
from . import doc, paper, render, section_comparison, section_digital, section_figures, section_flutter
from .context import Context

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
