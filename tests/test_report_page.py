"""The report's quotes (package data, checked against the paper) and its rendering
(Jinja2 templates, math as offline SVG): no raw LaTeX or tags on the page, no
repeated titles, whole quotes, unique ids."""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

from wingflap.report import doc, paper, render
from wingflap.report.figures import BY_NUMBER, FIGURES

# the project's copy of the paper, beside the checkout (../shared/seed/), or WINGFLAP_PAPER
PAPER = Path(
    os.environ.get("WINGFLAP_PAPER")
    or Path(__file__).resolve().parents[2] / "shared" / "seed" / "000_6b60f48315a6a14a.txt"
)


@pytest.mark.skipif(not PAPER.exists(), reason=f"no {PAPER} (the paper's text; set WINGFLAP_PAPER to its path)")
def test_every_stored_quote_is_verbatim_in_the_paper():
    assert paper.check_against(PAPER) == len(list(paper.load().strings()))


def test_a_quote_missing_from_the_paper_is_named(tmp_path):
    f = tmp_path / "paper.txt"
    f.write_text("Another paper entirely.")
    with pytest.raises(paper.QuoteError, match=r"paper\.V_F_quote is not a verbatim quote"):
        paper.check_against(f)
    with pytest.raises(paper.QuoteError, match="cannot read the paper"):
        paper.check_against(tmp_path / "missing.txt")
    from wingflap.cli import report as report_cli

    assert report_cli.main(["--paper", str(f), "--out", str(tmp_path / "r")]) == 1


def test_quotes_are_whole_sentences_and_every_figure_has_them():
    p = paper.load()
    assert sorted(p.figures) == [f.number for f in FIGURES] == list(range(2, 14))
    for n, f in p.figures.items():
        assert f.caption.startswith(f"Fig. {n}.") and f.passages
        for q in f.passages:
            t = q.text()
            assert t[0].isupper() and t.rstrip().endswith("."), (n, t[:40])
    # Fig. 13's claim was cut mid-sentence; it is now the whole sentence, across the captions
    t13 = p.figures[13].passages[0]
    assert t13.split and t13.text().endswith("not able to stabilize the aeroelastic system.")


def test_display_removes_tags_and_stray_spaces_but_keeps_the_words():
    f12 = paper.load().figures[12].passages[0].text()
    d = paper.display(f12)
    assert "<sub>" not in d and "<sup>" not in d and "  " not in d
    assert r"$\mathrm{sc}_{1}$" in d and "$10^{7}$" in d
    cap = paper.display(paper.load().figures[2].caption_body())
    assert not cap.startswith("Fig.") and "$(t_p = 10 \\text{ s})$" in cap

    # only whitespace changed, and the HTML sub/superscripts
    def norm(s):
        s = re.sub(r"\\mathrm\{(\w+)\}_\{", r"\1", s)
        return re.sub(r"[\s${}^]|<su[bp]>|</su[bp]>", "", s)

    for fig in paper.load().figures.values():
        for q in fig.passages:
            assert norm(paper.display(q.text())) == norm(q.text())


def test_inline_html_escapes_text_and_draws_math_offline():
    math = render.MathRenderer()
    out = str(render.inline_html(r"a < b & **c** at $g_{\dot{\alpha}} = 0.3$ and `x<y>` V_F", math))
    assert "a &lt; b &amp; <strong>c</strong>" in out and "<code>x&lt;y&gt;</code>" in out
    assert "<svg" in out and "$" not in re.sub(r'aria-label="[^"]*"', "", out)
    assert "V<sub>F</sub>" in out
    assert "<metadata" not in out and "<style" not in out and "http://" in out  # only the SVG namespaces


def test_two_formulas_on_one_page_have_distinct_ids():
    math = render.MathRenderer()
    a, b = math(r"\alpha"), math(r"\alpha")
    ids = re.findall(r'id="([^"]+)"', a + b)
    assert len(ids) == len(set(ids)) > 0


def test_a_page_renders_to_markdown_and_html():
    s = doc.Section(
        "one",
        "First section",
        [
            doc.p("See [below](#two)."),
            doc.h("A figure", "fig1"),
            doc.panel(
                [doc.figure("a.png", "Figure 1. A plot.", "a plot")],
                [
                    doc.quote(r"the caption $V_f > V_F$", "caption"),
                    doc.checks([{"statement": "it holds", "status": "holds", "evidence": "1 < 2", "why": ""}]),
                    doc.verdict("reproduced"),
                ],
            ),
            doc.table(["a | b", "c"], [["1", "2"]]),
        ],
        number=1,
    )
    t = doc.Section("two", "Second", [doc.p("end")], number=2)
    page = {"title": "T", "subtitle": "s", "intro": [doc.p("intro")], "sections": [s, t]}
    md = render.render("md", page)
    assert "## 1. First section" in md and "](#2-second)" in md and "a \\| b" in md
    assert "![a plot](a.png)" in md and "$V_f > V_F$" in md and "<" not in md.replace("1 < 2", "")
    html = render.render("html", page)
    assert html.count("<h2>") == 2 and 'href="#two"' in html and 'id="two"' in html
    assert '<div class="panel">' in html and "<svg" in html and "<script" not in html
    assert "$" not in re.sub(r'aria-label="[^"]*"', "", html)


def test_figure_data_names_runs_by_exact_labels():
    for f in FIGURES:
        assert f.runs, f.number
        for name, key in f.runs.items():
            assert isinstance(key, tuple) and len(key) == 2, (f.number, name)
    assert BY_NUMBER[13].runs["MBB b"] == ("MBB, u_max = 0.1", None)
