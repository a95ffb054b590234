"""Repair of the modelDescription.xml that pythonfmu 0.7.0 writes.

pythonfmu leaves out what FMI 2.0 checkers and importers need; ``repair`` adds it:
- ``unit`` (and ``displayUnit``) on every Real variable whose unit is known, with
  the UnitDefinitions (base units, display units) of those units from the one unit
  table, wingflap/models/units.toml (wingflap.declarations.units()). A unit is known
  from the model's declaration (``model="LQR"``: wingflap/models/LQR.toml, the
  native FMU's interface, which the XML must then match variable for variable), or
  else from the XML itself (fmu_common.WingflapSlave.to_xml writes the units a
  slave registered), or from the ``units`` argument;
- ModelStructure/Outputs with honest ``dependencies``: from the declaration, else
  from the XML (WingflapSlave.to_xml writes them), else ``depends``, else every
  input (the safe statement for an output nobody described: a master then treats it
  as direct feedthrough); InitialUnknowns for the outputs and calculated parameters
  (initial = calculated), with no dependencies attribute (= all knowns);
- generationDateAndTime in xs:dateTime form with a Z suffix;
- canGetAndSetFMUstate / canSerializeFMUstate (pythonfmu 0.7.0 implements both:
  Fmi2Slave._get_fmu_state / _set_fmu_state and JSON serialisation);
- DefaultExperiment if missing.
Pure lxml-free standard library (xml.etree), so it runs anywhere.
"""

from __future__ import annotations

import datetime as _dt
import xml.etree.ElementTree as ET
from collections.abc import Mapping

from wingflap import declarations as _decl

_BASE_ORDER = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
_CHILD_ORDER = (
    "ModelExchange",
    "CoSimulation",
    "UnitDefinitions",
    "TypeDefinitions",
    "LogCategories",
    "DefaultExperiment",
    "VendorAnnotations",
    "ModelVariables",
    "ModelStructure",
)


def _fmt(x: float) -> str:
    return f"{x:.17g}"


def _unit_element(name: str) -> ET.Element:
    spec = _decl.units()[name]
    u = ET.Element("Unit", name=name)
    ET.SubElement(u, "BaseUnit", {k: str(spec.base[k]) for k in _BASE_ORDER if spec.base.get(k)})
    if spec.display_name:
        ET.SubElement(u, "DisplayUnit", name=spec.display_name, factor=_fmt(spec.display_factor))
    return u


def _start_text(v) -> str | None:
    if v.start is None:
        return None
    return str(int(v.start)) if v.type == "Integer" else repr(float(v.start))


def check_interface(svs: list, model: str) -> None:
    """Raise ValueError unless the ScalarVariables ``svs`` are, in order, the declared
    variables of ``model``: name, value reference, causality, variability, type,
    start and description (a wiring check of the pythonfmu flavour's registration)."""
    declared = _decl.declaration(model).variables
    if len(svs) != len(declared):
        raise ValueError(f"{model}: modelDescription.xml has {len(svs)} variables, the declaration {len(declared)}")
    for sv, v in zip(svs, declared):
        typed = sv[0] if len(sv) else None
        got = {
            "name": sv.get("name"),
            "valueReference": sv.get("valueReference"),
            "causality": sv.get("causality") or "local",
            "variability": sv.get("variability") or "continuous",
            "type": typed.tag if typed is not None else None,
            "start": typed.get("start") if typed is not None else None,
            "description": sv.get("description"),
        }
        want = {
            "name": v.name,
            "valueReference": str(v.value_reference),
            "causality": v.causality,
            "variability": v.variability,
            "type": v.type,
            "start": _start_text(v),
            "description": v.description,
        }
        if got["start"] is not None and want["start"] is not None and v.type == "Real":
            got["start"] = repr(float(got["start"]))
        for key in want:
            if got[key] != want[key]:
                raise ValueError(
                    f"{model}: variable {v.name!r} (value reference {v.value_reference}): "
                    f"{key} is {got[key]!r} in modelDescription.xml, "
                    f"{want[key]!r} in {_decl.declaration(model).path}"
                )


def _date_time(now: _dt.datetime | None) -> str:
    t = (now or _dt.datetime.now(_dt.UTC)).astimezone(_dt.UTC)
    return t.strftime("%Y-%m-%dT%H:%M:%SZ")


def repair(
    xml: bytes | str,
    depends: Mapping[str, list] | None = None,
    units: Mapping[str, str] | None = None,
    now: _dt.datetime | None = None,
    default_experiment: tuple = (0.0, 10.0, 1e-3),
    model: str | None = None,
) -> bytes:
    """The repaired modelDescription.xml (UTF-8 bytes).

    model: a declared model (wingflap/models/<model>.toml): the variables must be
    the declared ones (``check_interface``); units and dependencies are the declared.
    Otherwise units come from ``units`` (variable name -> unit), else from the XML's
    unit attributes, and dependencies from ``depends`` (output name -> input names),
    else from the XML's dependencies attributes, else every input.
    Every unit must be one of units.toml. default_experiment: (start, stop, step),
    used only if the file has none.
    """
    root = ET.fromstring(xml.encode() if isinstance(xml, str) else xml)
    if root.tag != "fmiModelDescription" or root.get("fmiVersion") != "2.0":
        raise ValueError("not an FMI 2.0 modelDescription.xml")
    root.set("generationDateAndTime", _date_time(now))
    cs = root.find("CoSimulation")
    if cs is None:
        raise ValueError("modelDescription.xml has no CoSimulation element")
    cs.set("canGetAndSetFMUstate", "true")
    cs.set("canSerializeFMUstate", "true")

    mv = root.find("ModelVariables")
    svs = list(mv.findall("ScalarVariable")) if mv is not None else []
    index = {sv.get("name"): i + 1 for i, sv in enumerate(svs)}  # FMI indices are 1-based
    inputs = [sv.get("name") for sv in svs if sv.get("causality") == "input"]
    outputs = [sv.get("name") for sv in svs if sv.get("causality") == "output"]
    names = {sv.get("name") for sv in svs}
    stated = {}  # output -> inputs, as the XML states them (WingflapSlave.to_xml)
    for u in root.findall("ModelStructure/Outputs/Unknown"):
        if u.get("dependencies") is not None:
            out = svs[int(u.get("index")) - 1].get("name")
            stated[out] = [svs[int(i) - 1].get("name") for i in u.get("dependencies").split()]
    if model is not None:
        check_interface(svs, model)
        declared = _decl.declaration(model).variables
        given_units = {v.name: v.unit for v in declared if v.unit}
        depends = {v.name: v.dependencies(inputs) for v in declared if v.causality == "output"}
        for out, ins in stated.items():  # what the slave wrote must be the declared
            if sorted(ins, key=index.get) != sorted(depends[out], key=index.get):
                raise ValueError(
                    f"{model}: output {out!r} depends on {ins} in modelDescription.xml, "
                    f"on {depends[out]} in the declaration"
                )
    else:
        given_units = dict(units or {})
        depends = dict(stated if depends is None else depends)
    for name in given_units:
        if name not in names:
            raise ValueError(f"a unit is given for {name!r}, which is not a variable")

    # Units: the given (declared) ones, else what the XML states
    table = _decl.units()
    used = []
    for sv in svs:
        real = sv.find("Real")
        if real is None:
            continue
        name = sv.get("name")
        written = real.get("unit")
        unit = given_units.get(name) if model is not None else given_units.get(name, written)
        if model is not None and written is not None and written != unit:
            raise ValueError(
                f"{model}: variable {name!r} has unit {written!r} in modelDescription.xml, {unit!r} in the declaration"
            )
        real.attrib.pop("unit", None)
        real.attrib.pop("displayUnit", None)
        if not unit:
            continue
        if unit not in table:
            raise ValueError(
                f"variable {name!r}: unit {unit!r} is not in {_decl.UNITS_FILE} "
                f"(units: {', '.join(table)}); add it there with its base units"
            )
        real.set("unit", unit)
        if table[unit].display_name:
            real.set("displayUnit", table[unit].display_name)
        if unit not in used:
            used.append(unit)
    old = root.find("UnitDefinitions")
    if old is not None:
        root.remove(old)
    if used:
        ud = ET.Element("UnitDefinitions")
        for u in sorted(used):
            ud.append(_unit_element(u))
        root.append(ud)

    if root.find("DefaultExperiment") is None:
        start, stop, step = default_experiment
        root.append(ET.Element("DefaultExperiment", startTime=_fmt(start), stopTime=_fmt(stop), stepSize=_fmt(step)))

    # ModelStructure
    for out, ins in depends.items():
        if out not in outputs:
            raise ValueError(f"depends names {out!r}, which is not an output")
        for i in ins:
            if i not in inputs:
                raise ValueError(f"output {out!r} is said to depend on {i!r}, which is not an input")
    old = root.find("ModelStructure")
    if old is not None:
        root.remove(old)
    ms = ET.Element("ModelStructure")
    if outputs:
        o = ET.SubElement(ms, "Outputs")
        for out in outputs:
            ins = depends.get(out, inputs)
            ET.SubElement(
                o,
                "Unknown",
                index=str(index[out]),
                dependencies=" ".join(str(index[i]) for i in sorted(ins, key=index.get)),
            )
    # FMI 2.0 section 2.2.8: InitialUnknowns lists the outputs and the calculated
    # parameters (all initial = calculated here), sorted by index.
    initial = [sv.get("name") for sv in svs if sv.get("causality") in ("output", "calculatedParameter")]
    if initial:
        iu = ET.SubElement(ms, "InitialUnknowns")
        for name in initial:
            ET.SubElement(iu, "Unknown", index=str(index[name]))
    root.append(ms)

    # Put the children in the schema's order.
    children = list(root)
    for c in children:
        root.remove(c)
    rank = {tag: i for i, tag in enumerate(_CHILD_ORDER)}
    for c in sorted(children, key=lambda c: rank.get(c.tag, len(rank))):
        root.append(c)
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)
