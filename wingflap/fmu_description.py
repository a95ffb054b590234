"""Repair of the modelDescription.xml that pythonfmu 0.7.0 writes.

pythonfmu leaves out what FMI 2.0 checkers and importers need; ``repair`` adds it:
- UnitDefinitions (with base units and display units) and ``unit`` on every Real
  variable whose unit is known: the plant declaration's units for variables named
  like plant variables (wingflap.variables), ``EXTRA_UNITS`` for the others;
- ModelStructure/Outputs with honest ``dependencies`` (each output on the inputs
  named in ``depends``; default: on every input -- true for our memoryless control
  laws, which declare only the inputs they use) and InitialUnknowns for outputs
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
from typing import Mapping

from . import variables as _decl

# Units of controller/disturbance variables that are not plant variables:
# name -> (unit, base exponents). A unit already in the plant table needs no base.
EXTRA_UNIT_BASES = {
    "s": {"s": 1},
    "N.s/m": {"kg": 1, "s": -1},
    "N.m.s/m/rad": {"kg": 1, "m": 1, "s": -1, "rad": -1},
    "s/m": {"s": 1, "m": -1},
    "s/rad": {"s": 1, "rad": -1},
    "N/m/s": {"kg": 1, "s": -3},
    "m/s2": {"m": 1, "s": -2},
    # LQR/MBB weights: J = x' Q x + r_u u^2 is dimensionless with x[4..10]
    # dimensionless or rad, x[1..3] in 1/s or rad/s, u in N.m/m (= N = kg.m/s2).
    "s2": {"s": 2},
    "1/(N.m/m)2": {"kg": -2, "m": -2, "s": 4},
}
EXTRA_UNITS = {
    "g_h": "N.s/m", "g_alpha": "N.m.s/m/rad",
    "u_max": "N.m/m", "delta": "N.m/m",
    "sc1": "s/m", "sc2": "s/rad", "sc3": "N.m/m",
    "P_m": "N/m", "t_p": "s", "t_0": "s", "w_0": "m/s", "L_g": "m",
    "f_b_dot": "N/m/s", "w_G_dot": "m/s2",
    "q_vel": "s2", "r_u": "1/(N.m/m)2",   # q_disp, q_lag: dimensionless (rad counts as 1)
}
_BASE_ORDER = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
_CHILD_ORDER = ("ModelExchange", "CoSimulation", "UnitDefinitions", "TypeDefinitions",
                "LogCategories", "DefaultExperiment", "VendorAnnotations",
                "ModelVariables", "ModelStructure")


def unit_of(name: str) -> str | None:
    """The SI unit of a variable by name (plant declaration first, then EXTRA_UNITS)."""
    for v in _decl.variables():
        if v.name == name:
            return v.unit
    return EXTRA_UNITS.get(name)


def _fmt(x: float) -> str:
    return f"{x:.17g}"


def _unit_element(name: str) -> ET.Element:
    table = _decl.units()
    u = ET.Element("Unit", name=name)
    if name in table:
        spec = table[name]
        base, disp, factor = spec.base, spec.display_name, spec.display_factor
    else:
        base, disp, factor = EXTRA_UNIT_BASES[name], None, None
    ET.SubElement(u, "BaseUnit", {k: str(base[k]) for k in _BASE_ORDER if base.get(k)})
    if disp:
        ET.SubElement(u, "DisplayUnit", name=disp, factor=_fmt(factor))
    return u


def _date_time(now: _dt.datetime | None) -> str:
    t = (now or _dt.datetime.now(_dt.timezone.utc)).astimezone(_dt.timezone.utc)
    return t.strftime("%Y-%m-%dT%H:%M:%SZ")


def repair(xml: bytes | str, depends: Mapping[str, list] | None = None,
           units: Mapping[str, str] | None = None, now: _dt.datetime | None = None,
           default_experiment: tuple = (0.0, 10.0, 1e-3)) -> bytes:
    """The repaired modelDescription.xml (UTF-8 bytes).

    depends: output name -> names of the inputs it depends on (default: all inputs).
    units: variable name -> unit, overriding the automatic lookup (``unit_of``).
    default_experiment: (start, stop, step) used only if the file has none.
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
    svs = list(mv.findall("ScalarVariable"))
    index = {sv.get("name"): i + 1 for i, sv in enumerate(svs)}   # FMI indices are 1-based

    # Units
    used = []
    for sv in svs:
        real = sv.find("Real")
        if real is None:
            continue
        name = sv.get("name")
        unit = (units or {}).get(name) or unit_of(name)
        if unit:
            if unit not in _decl.units() and unit not in EXTRA_UNIT_BASES:
                raise ValueError(f"variable {name!r}: unit {unit!r} has no definition")
            real.set("unit", unit)
            disp = _decl.units().get(unit)
            if disp is not None and disp.display_name:
                real.set("displayUnit", disp.display_name)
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
        root.append(ET.Element("DefaultExperiment", startTime=_fmt(start),
                               stopTime=_fmt(stop), stepSize=_fmt(step)))

    # ModelStructure
    inputs = [sv.get("name") for sv in svs if sv.get("causality") == "input"]
    outputs = [sv.get("name") for sv in svs if sv.get("causality") == "output"]
    depends = dict(depends or {})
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
            ET.SubElement(o, "Unknown", index=str(index[out]),
                          dependencies=" ".join(str(index[i]) for i in sorted(ins, key=index.get)))
        iu = ET.SubElement(ms, "InitialUnknowns")
        for out in outputs:   # sorted by index, as FMI 2.0 requires
            ET.SubElement(iu, "Unknown", index=str(index[out]))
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
