"""The models' variables tables in docs/, generated from their declarations.

Each model's table sits between two markers in a docs page: the page its
declaration names (``[model] docs = "controllers.md"``, a file of docs/), else
docs/fmu.md for the plant and docs/controllers.md for any other model.  A model
without markers yet gets a section appended with them (``update_docs``), so a
new model folder is documented with no edit by hand.

Imports: wingflap.declarations and wingflap.paths.
"""

from __future__ import annotations

from pathlib import Path

from wingflap import declarations as decl
from wingflap.fmus.sources import available_models
from wingflap.paths import REPO

DOCS_BEGIN = "<!-- BEGIN GENERATED VARIABLES TABLE {model} (wingflap.fmus.native.variables_markdown) -->"
# (the marker keeps the module name it was written with: wingflap.fmus.native re-exports it)
DOCS_END = "<!-- END GENERATED VARIABLES TABLE {model} -->"


def docs_file(model: str, docs_dir: Path | None = None) -> Path:
    """The docs page holding ``model``'s generated variables table (in docs_dir,
    default the checkout's docs/)."""
    page = decl.declaration(model).model.get("docs") or ("fmu.md" if model == decl.PLANT else "controllers.md")
    return Path(docs_dir or REPO / "docs") / page


def variables_markdown(model: str = decl.PLANT, local: bool = False) -> str:
    """The interface table of ``model``'s docs, generated from the declaration
    (local: the Model Exchange states and derivatives instead of the interface)."""
    d = decl.declaration(model)
    rows = [
        "| vr | name | causality | variability | type | unit (SI) | display unit | start (SI) "
        "| paper (display) | check | description |",
        "|---:|---|---|---|---|---|---|---:|---:|---|---|",
    ]
    for v in d.variables:
        if (v.causality == "local") != local:
            continue
        start = "" if v.start is None else (str(int(v.start)) if v.type == "Integer" else f"{v.start:.10g}")
        paper = "" if v.paper is None else f"{v.paper:g}"
        check = v.rule.requirement() or (v.check if v.check not in (None, "finite") else "")
        rows.append(
            f"| {v.value_reference} | `{v.name}` | {v.causality} | {v.variability} | {v.type} | "
            f"{v.unit or '1'} | {v.display_unit or ''} | {start} | {paper} | {check.replace('|', '/')} | "
            f"{v.description.replace('|', '/')} |"
        )
    return "\n".join(rows) + "\n"


def update_docs(models=None, docs_dir: Path | None = None) -> list[str]:
    """Rewrite the generated tables in the docs (docs_dir, default the checkout's
    docs/); the models whose table changed."""
    changed = []
    for model in models or available_models():
        path = docs_file(model, docs_dir)
        text = path.read_text()
        begin, end = DOCS_BEGIN.format(model=model), DOCS_END.format(model=model)
        if begin not in text:
            text = text.rstrip("\n") + f"\n\n### Variables of {model}\n\n{begin}\n{end}\n"
        i, j = text.index(begin) + len(begin), text.index(end)
        new = text[:i] + "\n" + variables_markdown(model) + text[j:]
        if new != path.read_text():
            path.write_text(new)
            changed.append(model)
    return changed
