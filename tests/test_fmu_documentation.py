"""documentation/index.html inside every native FMU, FMI 2.0 and 3.0 (issue 16, part 4).

The page is generated from the declaration (wingflap.fmus.documentation); it is held
here to two readers that share no code with it: fmpy's read_model_description on the
modelDescription.xml beside it (the page's variable table must say what the XML says,
variable for variable), and HTML parsers (lxml's XML parser: the page is well-formed;
lxml.html; html5lib, the WHATWG parsing algorithm, where installed). fmpy's own
validation of each FMU must still pass with the page inside.
"""

from __future__ import annotations

import math
import zipfile
from pathlib import Path

import pytest
from lxml import etree
from lxml import html as lxml_html

from wingflap import declarations as decl
from wingflap.fmus import documentation, fmi3, native

MODELS = native.available_models()


@pytest.fixture(scope="module")
def fmus(dist, tmp_path_factory) -> dict:
    """{(fmi version, model): FMU path}: the session's native FMUs and a fresh FMI 3.0 build."""
    folder = tmp_path_factory.mktemp("fmi3_doc")
    built3 = fmi3.ensure_built(folder, models=MODELS)
    out = {("2.0", m): Path(dist) / f"{m}.fmu" for m in MODELS}
    out.update({("3.0", m): p for m, p in built3.items()})
    return out


def read_page(fmu: Path) -> str:
    with zipfile.ZipFile(fmu) as z:
        assert documentation.PAGE in z.namelist(), f"{fmu.name} carries no {documentation.PAGE}"
        return z.read(documentation.PAGE).decode("utf-8")


def table(page: str) -> dict:
    """{name: {column: text}} of the page's variables table, read with lxml.html."""
    doc = lxml_html.document_fromstring(page)
    (tab,) = doc.xpath("//table[@class='variables']")
    heads = [th.text_content() for th in tab.xpath("./thead/tr/th")]
    assert heads == list(documentation.COLUMNS)
    rows = {}
    for tr in tab.xpath("./tbody/tr"):
        cells = [td.text_content() for td in tr.xpath("./td")]
        assert len(cells) == len(heads)
        row = dict(zip(heads, cells))
        assert row["name"] == tr.get("data-name") and row["name"] not in rows
        rows[row["name"]] = row
    return rows


def same_number(a: str, b) -> bool:
    if a == "" or b is None:
        return a == "" and b is None
    return float(a) == float(b) or (math.isnan(float(a)) and math.isnan(float(b)))


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_every_fmu_carries_a_valid_self_contained_page(fmus, version):
    for model in MODELS:
        page = read_page(fmus[version, model])
        assert page.startswith("<!DOCTYPE html>\n")
        root = etree.fromstring(page.split("\n", 1)[1].encode())  # well-formed (polyglot) markup
        assert root.tag == "html" and root.get("lang") == "en"
        assert [c.tag for c in root] == ["head", "body"]
        head = root.find("head")
        assert head.find("meta").get("charset") == "utf-8" and head.findtext("title").startswith(model)
        doc = lxml_html.document_fromstring(page)
        assert doc.xpath("string(//h1)") == model
        # no external resources, no scripts: the page opens offline, inside any tool
        assert not doc.xpath("//script | //link | //img | //iframe | //object | //embed")
        assert not doc.xpath("//@src | //@href[not(starts-with(., '#'))]")
        assert doc.xpath("string(//tr[th='FMI version']/td)") == version
        assert "Librescu" in doc.xpath("string(//ol)")  # the reference
        platforms = doc.xpath("string(//tr[th='platforms (binaries/)']/td)").split(", ")
        with zipfile.ZipFile(fmus[version, model]) as z:
            shipped = sorted(
                {
                    n.split("/")[1]
                    for n in z.namelist()
                    if n.startswith("binaries/") and n.count("/") == 2 and not n.endswith("/")
                }
            )
        assert platforms == shipped


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_every_declared_variable_appears_with_its_unit_and_start(fmus, version):
    for model in MODELS:
        rows = table(read_page(fmus[version, model]))
        for v in decl.declaration(model).variables:
            row = rows[v.name]
            assert row["vr"] == str(v.value_reference) and row["causality"] == v.causality
            assert row["variability"] == v.variability and row["description"] == v.description
            assert row["unit"] == (v.unit or ""), (model, v.name)
            assert same_number(row["start"], v.start), (model, v.name, row["start"], v.start)


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_page_agrees_with_the_model_description_read_by_fmpy(fmus, version):
    """fmpy is the independent reader: every variable it reads is in the page with the
    same value reference, causality, variability, type, unit, start and description,
    and the page lists nothing else. The FMU still validates with the page inside."""
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    for model in MODELS:
        fmu = fmus[version, model]
        assert validate_fmu(str(fmu)) == [], model
        md = read_model_description(str(fmu), validate=True)
        assert md.fmiVersion == version
        rows = table(read_page(fmu))
        assert set(rows) == {v.name for v in md.modelVariables}, model
        for v in md.modelVariables:
            row = rows[v.name]
            got = (
                int(row["vr"]),
                row["causality"],
                row["variability"],
                row["type"],
                row["unit"] or None,
                row["description"],
            )
            want = (v.valueReference, v.causality, v.variability, v.type, v.unit, v.description or "")
            assert got == want, (model, v.name)
            assert same_number(row["start"], v.start), (model, v.name, row["start"], v.start)


def test_html5_parser_reads_the_page_without_errors(fmus):
    """The WHATWG parsing algorithm (html5lib, strict: any parse error raises)."""
    html5lib = pytest.importorskip("html5lib", reason="html5lib not installed (pip install html5lib)")
    parser = html5lib.HTMLParser(strict=True)
    for key, fmu in fmus.items():
        parser.parse(read_page(fmu))
        assert not parser.errors, (key, parser.errors[:3])


def test_a_page_that_would_contradict_the_xml_stops_the_build(tmp_path, plant_fmu):
    """A declared variable with another value reference in the staged XML: one line
    naming the variable and both values, no page."""
    folder = tmp_path / "fmu"
    with zipfile.ZipFile(plant_fmu) as z:
        z.extractall(folder)
    (folder / documentation.PAGE).unlink()
    md = folder / "modelDescription.xml"
    md.write_text(md.read_text().replace('name="b" valueReference="0"', 'name="b" valueReference="99"'))
    with pytest.raises(documentation.DocumentationError, match=r"'b' is value reference 0.*99"):
        documentation.write("WingFlap", folder)
    assert not (folder / documentation.PAGE).exists()


def test_a_malformed_text_file_is_named(tmp_path, monkeypatch):
    (tmp_path / "WingFlap").mkdir()
    (tmp_path / "WingFlap" / documentation.TEXT_NAME).write_text('summary = "x"\nequation = []\n')
    monkeypatch.setattr(documentation, "FMU_SRC", tmp_path)
    with pytest.raises(documentation.DocumentationError, match=r"documentation.toml: unknown key\(s\) \['equation'\]"):
        documentation.model_text("WingFlap")


def test_every_model_has_its_text():
    """Each model folder keeps the page's text beside its C sources."""
    for model in MODELS:
        text = documentation.model_text(model)
        assert documentation.text_file(model).is_file(), model
        assert text["summary"].strip() and text["references"], model
