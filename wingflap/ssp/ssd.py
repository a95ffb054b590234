"""The SystemStructure.ssd writer and the SSP archive (SSP 1.0).

Dialect (what libcosim 0.11's and ecos 0.7's SSP parsers read; also plain SSP 1.0):
- namespace prefixes ``ssd``, ``ssc``, ``ssv``, ``osp`` (both parsers match the
  prefixes literally, so they are fixed here), version "1.0";
- one ``ssd:Component`` per FMU instance, ``source="resources/<file>.fmu"``;
  ``ssd:Connectors`` declare every input and output of the FMU with its type
  (``ssc:Real`` etc.) and unit (units defined in ``ssd:Units`` from the FMUs'
  UnitDefinitions); ecos requires a connector for every connected variable;
- the parameter values, one ``ssd:ParameterBinding`` per component whose inline
  ``ssv:ParameterSet`` has the one shared name :data:`parameters.PARAMETER_SET`
  (wingflap.ssp.parameters says why);
- ``ssd:DefaultExperiment`` with startTime/stopTime and the OSP annotation
  ``osp:FixedStepAlgorithm baseStepSize`` (libcosim's fixed-step master);
- an FMU's own communication step (multi-rate) as the OSP annotation
  ``osp:StepSizeHint value`` of its component (libcosim steps it every
  value/baseStepSize base steps; ecos and plain SSP 1.0 tools ignore it).
"""

from __future__ import annotations

import math
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from wingflap.results.run import atomic_path
from wingflap.ssp.base import NSMAP, OSP_NS, SI_BASE_UNITS, SSC_NS, SSD_NS, SSV_NS, SspError, SspNote, read_ssd  # noqa: F401
from wingflap.ssp.parameters import add_parameter_binding


@dataclass(frozen=True)
class Component:
    """One FMU instance: its name in the system, the FMU file, parameters (SI), and its
    own communication step (s; None: the system's)."""

    name: str
    fmu: Path
    parameters: dict = field(default_factory=dict)
    step: float | None = None


@dataclass(frozen=True)
class Connection:
    """``start_element.start_connector`` (an output) -> ``end_element.end_connector`` (an input)."""

    start_element: str
    start_connector: str
    end_element: str
    end_connector: str


@dataclass(frozen=True)
class System:
    """A co-simulation system as SSP sees it; times in s."""

    name: str
    components: tuple
    connections: tuple
    start: float
    stop: float
    step: float
    description: str = ""


def fmu_variables(fmu: Path):
    """(model description, {name: ModelVariable}) of an FMU, read with fmpy."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    return md, {v.name: v for v in md.modelVariables}


def _q(ns: str, tag: str) -> str:
    return f"{{{ns}}}{tag}"


def _check_system(system: System) -> None:
    if not system.components:
        raise SspError(f"system {system.name!r} has no components")
    if not (system.step > 0 and math.isfinite(system.step)):
        raise SspError(f"system {system.name!r}: step must be > 0, got {system.step!r}")
    if not system.stop > system.start:
        raise SspError(f"system {system.name!r}: stop {system.stop!r} must be after start {system.start!r}")
    names = [c.name for c in system.components]
    if len(set(names)) != len(names):
        raise SspError(f"system {system.name!r}: duplicate component names in {names}")


def _step_hint(el, comp: Component, base: float) -> None:
    """The component's own step as osp:StepSizeHint (a whole multiple of the base step)."""
    from lxml import etree

    ratio = comp.step / base
    if not (math.isfinite(comp.step) and ratio >= 1 - 1e-9 and abs(ratio - round(ratio)) <= 1e-9 * ratio):
        raise SspError(
            f"component {comp.name!r}: step {comp.step!r} s is not a whole multiple of the system's step {base!r} s"
        )
    ann = etree.SubElement(
        etree.SubElement(el, _q(SSD_NS, "Annotations")), _q(SSC_NS, "Annotation"), type="com.opensimulationplatform"
    )
    etree.SubElement(ann, _q(OSP_NS, "StepSizeHint"), value=repr(float(comp.step)))


def _units(root, used: set, units: dict) -> None:
    from lxml import etree

    units_el = etree.SubElement(root, _q(SSD_NS, "Units"))
    for name in sorted(used):
        bu = units[name].baseUnit
        base = etree.SubElement(etree.SubElement(units_el, _q(SSC_NS, "Unit"), name=name), _q(SSC_NS, "BaseUnit"))
        for key in SI_BASE_UNITS:
            exp = int(getattr(bu, key, 0) or 0) if bu is not None else 0
            if exp:
                base.set(key, str(exp))
        if bu is not None:
            if float(bu.factor) != 1.0:
                base.set("factor", repr(float(bu.factor)))
            if float(bu.offset) != 0.0:
                base.set("offset", repr(float(bu.offset)))


def ssd_xml(system: System) -> bytes:
    """The SystemStructure.ssd document of a system (UTF-8 bytes).

    Checks what a tool would otherwise reject later: unknown component in a
    connection, a connector that is not an output/input of its FMU, a
    parameter the FMU does not have (or is not a parameter/input there).
    """
    from lxml import etree

    _check_system(system)
    interfaces, units = {}, {}
    names = [c.name for c in system.components]
    for comp in system.components:
        md, variables = fmu_variables(comp.fmu)
        interfaces[comp.name] = variables
        for u in md.unitDefinitions:
            units.setdefault(u.name, u)

    root = etree.Element(
        _q(SSD_NS, "SystemStructureDescription"),
        nsmap=NSMAP,
        name=system.name,
        version="1.0",
        generationTool="wingflap.ssp",
    )
    sys_el = etree.SubElement(root, _q(SSD_NS, "System"), name=system.name)
    if system.description:
        sys_el.set("description", system.description)
    elements = etree.SubElement(sys_el, _q(SSD_NS, "Elements"))
    used_units = set()
    for comp in system.components:
        variables = interfaces[comp.name]
        el = etree.SubElement(
            elements,
            _q(SSD_NS, "Component"),
            name=comp.name,
            type="application/x-fmu-sharedlibrary",
            source=f"resources/{Path(comp.fmu).name}",
        )
        conns = etree.SubElement(el, _q(SSD_NS, "Connectors"))
        for v in variables.values():
            if v.causality not in ("input", "output"):
                continue
            t = etree.SubElement(
                etree.SubElement(conns, _q(SSD_NS, "Connector"), name=v.name, kind=v.causality), _q(SSC_NS, v.type)
            )
            if v.type == "Real" and v.unit and v.unit in units:
                t.set("unit", v.unit)
                used_units.add(v.unit)
        if comp.parameters:
            add_parameter_binding(el, comp, variables)
        if comp.step is not None:
            _step_hint(el, comp, system.step)

    conn_el = etree.SubElement(sys_el, _q(SSD_NS, "Connections"))
    for cn in system.connections:
        for inst, var, kind in (
            (cn.start_element, cn.start_connector, "output"),
            (cn.end_element, cn.end_connector, "input"),
        ):
            if inst not in interfaces:
                raise SspError(f"connection {cn}: no component named {inst!r} (have {names})")
            v = interfaces[inst].get(var)
            if v is None or v.causality != kind:
                raise SspError(f"connection {cn}: {inst}.{var} is not an {kind} of its FMU")
        etree.SubElement(
            conn_el,
            _q(SSD_NS, "Connection"),
            startElement=cn.start_element,
            startConnector=cn.start_connector,
            endElement=cn.end_element,
            endConnector=cn.end_connector,
        )
    if used_units:
        _units(root, used_units, units)

    exp = etree.SubElement(
        root, _q(SSD_NS, "DefaultExperiment"), startTime=repr(float(system.start)), stopTime=repr(float(system.stop))
    )
    ann = etree.SubElement(
        etree.SubElement(exp, _q(SSD_NS, "Annotations")), _q(SSC_NS, "Annotation"), type="com.opensimulationplatform"
    )
    algo = etree.SubElement(ann, _q(OSP_NS, "Algorithm"))
    etree.SubElement(algo, _q(OSP_NS, "FixedStepAlgorithm"), baseStepSize=repr(float(system.step)))
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def write_ssp(system: System, path: Path) -> Path:
    """Write the system as an SSP archive at ``path``, atomically (temp file + os.replace).

    A failure leaves no file at ``path`` (and no temp file behind).
    """
    path = Path(path)
    sources = {}
    for comp in system.components:
        fmu = Path(comp.fmu)
        if not fmu.is_file():
            raise SspError(f"component {comp.name!r}: FMU file {fmu} does not exist")
        arc = f"resources/{fmu.name}"
        if arc in sources and sources[arc] != fmu.resolve():
            raise SspError(f"two different FMUs named {fmu.name}: {sources[arc]} and {fmu}")
        sources[arc] = fmu.resolve()
    xml = ssd_xml(system)
    with atomic_path(path) as tmp:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("SystemStructure.ssd", xml)
            for arc, src in sources.items():
                # FMUs are zips already: store them, deflating again gains nothing.
                z.write(src, arc, compress_type=zipfile.ZIP_STORED)
    return path


def default_experiment(path: Path) -> tuple:
    """(startTime, stopTime or None, baseStepSize or None) of an SSP archive's SSD, in s."""
    root = read_ssd(path)
    exp = root.find(_q(SSD_NS, "DefaultExperiment"))
    if exp is None:
        return 0.0, None, None
    stop = exp.get("stopTime")
    fixed = exp.find(f".//{_q(OSP_NS, 'FixedStepAlgorithm')}")
    step = fixed.get("baseStepSize") if fixed is not None else None
    return (float(exp.get("startTime", "0")), float(stop) if stop else None, float(step) if step else None)


def to_nanoseconds(t: float, what: str) -> int:
    """libcosim's time unit: an integer number of nanoseconds."""
    exact = float(t) * 1e9
    ns = round(exact)
    if abs(ns - exact) > 1e-9 * abs(exact) + 1e-6:
        raise SspError(f"{what} = {t!r} s is not a whole number of nanoseconds (libcosim's time unit)")
    return int(ns)


def step_count(path: Path, step: float, stop: float) -> tuple:
    """(start s, number of steps) from the SSD's start to ``stop``; a stop that is not a
    whole number of steps is refused (counted in nanoseconds, as libcosim counts)."""
    step_ns, stop_ns = to_nanoseconds(step, "step"), to_nanoseconds(stop, "stop")
    start = default_experiment(path)[0]
    start_ns = to_nanoseconds(start, "startTime")
    if step_ns <= 0:
        raise SspError(f"step must be > 0, got {step!r}")
    if stop_ns <= start_ns:
        raise SspError(f"stop {stop!r} s must be after the start time {start!r} s")
    n_steps, rest = divmod(stop_ns - start_ns, step_ns)
    if rest:
        raise SspError(f"stop {stop!r} s is not a whole number of steps of {step!r} s from the start")
    return start, int(n_steps)
