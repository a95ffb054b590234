"""``documentation/index.html`` inside every native FMU (FMI 2.0 and 3.0).

One self-contained HTML5 page per FMU (no scripts, no external resources: inline CSS
only; also well-formed XML, so any XML or HTML parser reads it), generated at
packaging time (wingflap.fmus.native.package_fmu) from:
- the model's declaration ``fmu_src/<Model>/model.toml``, the file the C variable table
  and modelDescription.xml are generated from: every variable with its value
  reference, causality, variability, type, unit, display unit, start value and
  description;
- a short text kept beside the C sources, ``fmu_src/<Model>/documentation.toml``
  (``summary``, ``equations``, ``notes``, ``references``): what the model is, its
  equations or law and where they come from;
- the staged FMU itself: the FMI version, interfaces (Co-Simulation, Model Exchange)
  and identifiers from its modelDescription.xml, the platforms from ``binaries/``.
  Variables only the XML has (FMI 3.0's independent ``time``) are listed too, and a
  declared variable whose value reference or causality differs in the XML stops the
  build (DocumentationError): the page never contradicts the XML beside it.
No ``model.png``: a block diagram is not derived from the declaration, and a drawing
kept by hand would drift from it (docs/layer/documentation.md).
"""

from __future__ import annotations

import html
import tomllib
from pathlib import Path

from lxml import etree

from wingflap import declarations as decl
from wingflap.paths import FMU_SRC

TEXT_NAME = "documentation.toml"
PAGE = "documentation/index.html"
TEXT_KEYS = ("summary", "equations", "notes", "references")
# FMI 2.0 ScalarVariable type elements -> the FMI 3.0 element names
FMI3_TYPES = {
    "Real": "Float64",
    "Integer": "Int32",
    "Boolean": "Boolean",
    "String": "String",
    "Enumeration": "Enumeration",
}
COLUMNS = ("vr", "name", "causality", "variability", "type", "unit", "display unit", "start", "description")
CSS = """body{font-family:sans-serif;max-width:72em;margin:1em auto;padding:0 1em;line-height:1.4}
table{border-collapse:collapse;font-size:90%}th,td{border:1px solid #bbb;padding:2px 6px;text-align:left}
th{background:#eee}td.vr,td.start{text-align:right;font-family:monospace}td.name{font-family:monospace}
pre{background:#f6f6f6;padding:.5em;overflow-x:auto}"""


class DocumentationError(RuntimeError):
    """The page cannot be made: a text file is malformed, or the XML disagrees with the declaration."""


def text_file(model: str) -> Path:
    """The model's documentation text: fmu_src/<model>/documentation.toml."""
    return FMU_SRC / model / TEXT_NAME


def inputs(model: str) -> list[Path]:
    """The files the page is generated from besides the declaration (a newer one makes
    the FMU stale): this module and the model's text, where it exists."""
    files = [Path(__file__).resolve()]
    if text_file(model).is_file():
        files.append(text_file(model))
    return files


def model_text(model: str) -> dict:
    """{summary: str, equations, notes, references: [str]} of the model; without a
    documentation.toml, the declaration's description and no equations."""
    path = text_file(model)
    if not path.is_file():
        return {
            "summary": decl.declaration(model).model.get("description", ""),
            "equations": [],
            "notes": [],
            "references": [],
        }
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as e:
        raise DocumentationError(f"{path}: not valid TOML: {e}") from None
    unknown = sorted(set(raw) - set(TEXT_KEYS))
    if unknown:
        raise DocumentationError(f"{path}: unknown key(s) {unknown}; the keys are {list(TEXT_KEYS)}")
    out = {"summary": raw.get("summary", "")}
    if not isinstance(out["summary"], str):
        raise DocumentationError(f"{path}: summary must be a string")
    for key in TEXT_KEYS[1:]:
        items = raw.get(key, [])
        if not (isinstance(items, list) and all(isinstance(s, str) for s in items)):
            raise DocumentationError(f"{path}: {key} must be a list of strings")
        out[key] = items
    return out


def _xml_variables(root) -> dict:
    """{name: {vr, causality, variability, type, unit, start, description}} of a staged
    modelDescription.xml, FMI 2.0 or 3.0 (the defaults of each standard filled in)."""
    fmi3 = root.get("fmiVersion", "").startswith("3")
    mv = root.find("ModelVariables")
    out = {}
    for el in mv if mv is not None else []:
        if not isinstance(el.tag, str):
            continue  # comments
        if fmi3:
            typed, vtype = el, el.tag
        else:
            typed = next((c for c in el if isinstance(c.tag, str)), None)
            vtype = typed.tag if typed is not None else None
        out[el.get("name")] = {
            "vr": int(el.get("valueReference")),
            "causality": el.get("causality") or "local",
            "variability": el.get("variability")
            or ("continuous" if vtype in ("Real", "Float64", "Float32") else "discrete"),
            "type": vtype,
            "unit": typed.get("unit") if typed is not None else None,
            "display unit": typed.get("displayUnit") if typed is not None else None,
            "start": typed.get("start") if typed is not None else None,
            "description": el.get("description") or "",
        }
    return out


def _start(v) -> str:
    if v.start is None:
        return ""
    return str(int(v.start)) if v.type in ("Integer", "Enumeration") else repr(float(v.start))


def rows(model: str, root) -> list[dict]:
    """The variables table: the declared variables (declaration order), then those only
    the XML has; each row a dict over COLUMNS (strings)."""
    xml = _xml_variables(root)
    fmi3 = root.get("fmiVersion", "").startswith("3")
    out = []
    for v in decl.declaration(model).variables:
        x = xml.get(v.name)
        if x is None or x["vr"] != v.value_reference or x["causality"] != v.causality:
            got = "missing" if x is None else f"value reference {x['vr']}, causality {x['causality']}"
            raise DocumentationError(
                f"{model}: variable {v.name!r} is value reference {v.value_reference}, "
                f"causality {v.causality} in {decl.declaration(model).path}, but "
                f"{got} in modelDescription.xml"
            )
        out.append(
            {
                "vr": str(v.value_reference),
                "name": v.name,
                "causality": v.causality,
                "variability": v.variability,
                "type": FMI3_TYPES.get(v.type, v.type) if fmi3 else v.type,
                "unit": v.unit or "",
                "display unit": v.display_unit or "",
                "start": _start(v),
                "description": v.description,
            }
        )
    declared = {r["name"] for r in out}
    for name, x in sorted(xml.items(), key=lambda kv: kv[1]["vr"]):
        if name not in declared:
            out.append(
                {
                    "vr": str(x["vr"]),
                    "name": name,
                    "causality": x["causality"],
                    "variability": x["variability"],
                    "type": x["type"] or "",
                    "unit": x["unit"] or "",
                    "display unit": x["display unit"] or "",
                    "start": x["start"] or "",
                    "description": x["description"],
                }
            )
    return out


def interfaces(root) -> dict:
    """FMI version, interfaces and identifiers of a modelDescription.xml root."""
    kinds = [k for k in ("CoSimulation", "ModelExchange", "ScheduledExecution") if root.find(k) is not None]
    first = root.find(kinds[0]) if kinds else None
    exp = root.find("DefaultExperiment")
    return {
        "fmiVersion": root.get("fmiVersion", ""),
        "interfaces": kinds,
        "modelIdentifier": first.get("modelIdentifier") if first is not None else "",
        "token": root.get("instantiationToken") or root.get("guid") or "",
        "version": root.get("version") or "",
        "generationTool": root.get("generationTool") or "",
        "defaultExperiment": dict(exp.attrib) if exp is not None else {},
    }


def platforms(folder: Path) -> list[str]:
    """The platform folders of binaries/ holding a binary, sorted."""
    b = Path(folder) / "binaries"
    return sorted(p.name for p in b.iterdir() if p.is_dir() and any(p.iterdir())) if b.is_dir() else []


def _e(s) -> str:
    return html.escape(str(s), quote=True)


def _list(items, tag="ul") -> list[str]:
    return [f"<{tag}>"] + [f"<li>{_e(s)}</li>" for s in items] + [f"</{tag}>"]


def page(model: str, root, binaries: list[str]) -> str:
    """The HTML page (a str) of ``model``, for the modelDescription.xml root and the
    platform folders of its FMU."""
    d = decl.declaration(model)
    text = model_text(model)
    info = interfaces(root)
    fmi2 = info["fmiVersion"].startswith("2")
    title = f"{model}: {d.model.get('description', '')}".strip().rstrip(":")
    out = [
        "<!DOCTYPE html>",
        '<html lang="en">',
        "<head>",
        '<meta charset="utf-8"/>',
        f"<title>{_e(title)}</title>",
        f"<style>{CSS}</style>",
        "</head>",
        "<body>",
        f'<h1 id="model">{_e(model)}</h1>',
        f'<p class="summary">{_e(" ".join(text["summary"].split()))}</p>',
    ]
    if text["equations"]:
        out += ['<h2 id="equations">Equations</h2>', "<pre>" + "\n".join(_e(s) for s in text["equations"]) + "</pre>"]
    if text["notes"]:
        out += ['<h2 id="notes">Notes</h2>'] + _list(text["notes"])
    out += ['<h2 id="fmi">FMI</h2>', "<table>", "<tbody>"]
    exp = info["defaultExperiment"]
    for key, value in (
        ("FMI version", info["fmiVersion"]),
        ("interfaces", ", ".join(info["interfaces"])),
        ("model identifier", info["modelIdentifier"]),
        ("instantiation token" if not fmi2 else "GUID", info["token"]),
        ("model version", info["version"]),
        ("generated by", info["generationTool"]),
        ("default experiment", ", ".join(f"{k} = {v} s" for k, v in exp.items())),
        ("platforms (binaries/)", ", ".join(binaries) or "none"),
    ):
        out.append(f"<tr><th>{_e(key)}</th><td>{_e(value)}</td></tr>")
    out += [
        "</tbody>",
        "</table>",
        f"<p>sources/ holds the C sources and buildDescription.xml: on another platform "
        f"(macOS{', or ARM: FMI 2.0 names no ARM platform' if fmi2 else ''}) build the binary "
        f"with <code>fmpy compile {_e(model)}.fmu</code>. The sources need only libc.</p>",
    ]
    out += [
        '<h2 id="variables">Variables</h2>',
        "<p>Values in SI; display = factor &#215; SI for the display unit "
        "(the paper's US units). Start values of outputs are computed.</p>",
        '<table class="variables">',
        "<thead>",
        "<tr>" + "".join(f"<th>{_e(c)}</th>" for c in COLUMNS) + "</tr>",
        "</thead>",
        "<tbody>",
    ]
    for r in rows(model, root):
        cells = "".join(f'<td class="{c.replace(" ", "-")}">{_e(r[c])}</td>' for c in COLUMNS)
        out.append(f'<tr data-name="{_e(r["name"])}">{cells}</tr>')
    out += ["</tbody>", "</table>", '<h2 id="references">References</h2>'] + _list(text["references"], "ol")
    out += ["</body>", "</html>"]
    return "\n".join(out) + "\n"


def write(model: str, folder: Path) -> Path:
    """Write documentation/index.html into the staged (unzipped) FMU ``folder``, from its
    modelDescription.xml and binaries/; the page's path."""
    folder = Path(folder)
    md = folder / "modelDescription.xml"
    try:
        root = etree.parse(str(md)).getroot()
    except (OSError, etree.XMLSyntaxError) as e:
        raise DocumentationError(f"{model}: cannot read the staged {md}: {e}") from None
    out = folder / PAGE
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(page(model, root, platforms(folder)), encoding="utf-8")
    return out
