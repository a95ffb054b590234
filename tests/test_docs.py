"""The docs stay true to the code they describe.

- docs/scenarios.md holds the table of every scenario key that
  wingflap.cosim.format.keys_markdown() generates, between its markers (the
  format is declared once, in code: a key added there must show in the docs);
- every generated variables table (wingflap.fmus.native.variables_markdown) is
  current in the page build_native.docs_file names (docs/fmu.md for the plant,
  docs/controllers.md for the others);
- every relative link in the docs and in README.md points at a file that exists,
  and every #anchor at a heading of that file (GitHub's heading ids);
- every repository path the docs name in backticks exists (a moved source file or a
  removed module shows here).

These compare the docs with the code's own output or with the file tree: wiring
checks of the documentation, no physics.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from wingflap.cosim import format as scenario_format
from wingflap.fmus import native as build_native

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "docs"
KEYS_BEGIN = "<!-- BEGIN GENERATED SCENARIO KEYS (wingflap.cosim.format.keys_markdown) -->"
KEYS_END = "<!-- END GENERATED SCENARIO KEYS -->"
# Pages whose links are checked: ours, the generated report's, and the README's.
PAGES = sorted(DOCS.rglob("*.md")) + [REPO / "README.md"]
# Top-level folders of the repository whose paths the docs name in backticks.
REPO_DIRS = ("fmu_src/", "wingflap/", "tests/", "benchmarks/", "scenarios/", "controllers/", "docs/")

_LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")
_CODE_SPAN = re.compile(r"`([^`\n]+)`")
_FENCE = re.compile(r"^```.*?^```", re.S | re.M)


def _between(text: str, begin: str, end: str) -> str:
    assert begin in text and end in text, f"markers {begin!r} / {end!r} missing"
    i = text.index(begin) + len(begin)
    return text[i : text.index(end, i)]


def test_docs_scenarios_page_holds_the_generated_key_table():
    """docs/scenarios.md between its markers is exactly keys_markdown()."""
    text = (DOCS / "scenarios.md").read_text()
    assert _between(text, KEYS_BEGIN, KEYS_END).strip("\n") == scenario_format.keys_markdown().strip("\n"), (
        "docs/scenarios.md's key table is stale: paste wingflap.cosim.format.keys_markdown() between its markers"
    )


@pytest.mark.parametrize("model", build_native.available_models())
def test_docs_variables_tables_are_current(model):
    """Each model's generated table is the one its declaration gives today."""
    text = build_native.docs_file(model).read_text()
    begin = build_native.DOCS_BEGIN.format(model=model)
    end = build_native.DOCS_END.format(model=model)
    assert _between(text, begin, end).strip("\n") == build_native.variables_markdown(model).strip("\n"), (
        f"{build_native.docs_file(model).name}: the {model} table is stale: "
        "run python3 -m wingflap.fmus.native --update-docs"
    )


def _slug(heading: str) -> str:
    """GitHub's id of a heading: the rendered text, lower case, punctuation dropped,
    spaces as hyphens."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # links -> their text
    text = text.replace("`", "").strip().lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def _anchors(page: Path) -> set:
    out, seen = set(), {}
    for line in _FENCE.sub("", page.read_text()).splitlines():
        m = re.match(r"^#{1,6}\s+(.*?)\s*#*\s*$", line)
        if m:
            slug = _slug(m.group(1))
            n = seen.get(slug, 0)
            seen[slug] = n + 1
            out.add(slug if n == 0 else f"{slug}-{n}")
    return out


def _links(page: Path):
    for target in _LINK.findall(_FENCE.sub("", page.read_text())):
        if re.match(r"^[a-z]+:", target):  # http:, https:, mailto:
            continue
        yield target


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(REPO)))
def test_docs_links_resolve(page):
    """Every relative link names an existing file, and its #anchor a heading there."""
    bad = []
    for target in _links(page):
        path, _, anchor = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        if not dest.exists():
            bad.append(f"{target}: no file {dest.relative_to(REPO) if dest.is_relative_to(REPO) else dest}")
        elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
            bad.append(f"{target}: no heading #{anchor} in {dest.relative_to(REPO)}")
    assert not bad, f"{page.relative_to(REPO)}: broken links:\n" + "\n".join(bad)


def _named_paths(page: Path):
    """Repository paths in backticks: `fmu_src/common/fmi2_glue.c`, `tests/test_x.py::name`."""
    for span in _CODE_SPAN.findall(page.read_text()):
        for token in span.split():
            token = token.split("::")[0].rstrip(".,;:)")
            if token.startswith(REPO_DIRS) and not re.search(r"[<>*{}\[\]$]", token):
                yield token


@pytest.mark.parametrize(
    "page",
    sorted(p for p in DOCS.rglob("*.md") if "report" not in p.relative_to(DOCS).parts),
    ids=lambda p: str(p.relative_to(REPO)),
)
def test_docs_name_only_existing_repository_paths(page):
    """A path the docs name (a source, a test, a scenario) exists in the checkout."""
    missing = sorted({t for t in _named_paths(page) if not (REPO / t).exists()})
    assert not missing, f"{page.relative_to(REPO)} names paths that do not exist: {missing}"
