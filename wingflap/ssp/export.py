"""SSP 1.0 export of a scenario, and a runner for SSP archives in libcosim.

``wingflap export-ssp SCENARIO -o system.ssp`` writes the scenario's system as a
System Structure and Parameterization (SSP 1.0) archive: a zip holding
``SystemStructure.ssd`` (components, connectors, connections, parameter values,
default experiment) and ``resources/<Model>.fmu``. Other tools can run it; the
test suite runs it in libcosim (libcosimpy) and compares with ``wingflap run``.

Dialect (what libcosim 0.11's SSP parser reads; also plain SSP 1.0):
- namespace prefixes ``ssd``, ``ssc``, ``ssv`` (libcosim matches the prefixes
  literally, so they are fixed here), version "1.0";
- one ``ssd:Component`` per FMU instance, ``source="resources/<file>.fmu"``;
  ``ssd:Connectors`` declare every input and output of the FMU with its type
  (``ssc:Real`` etc.) and unit (units defined in ``ssd:Units`` from the FMUs'
  UnitDefinitions);
- the parameter values the master would set, in SI, inline as
  ``ssd:ParameterBindings/ssd:ParameterBinding/ssd:ParameterValues/ssv:ParameterSet``
  (one set per component; floats written with ``repr``: they round-trip exactly);
- ``ssd:DefaultExperiment`` with startTime/stopTime and the OSP annotation
  ``osp:FixedStepAlgorithm baseStepSize`` (libcosim's fixed-step master).

- an FMU's own communication step (``[fmu.X] step``, multi-rate) as the OSP
  annotation ``ssd:Annotations/ssc:Annotation[@type="com.opensimulationplatform"]/
  osp:StepSizeHint value`` of its component (libcosim steps it every
  value/baseStepSize base steps; plain SSP 1.0 has no per-component step and
  other tools ignore the annotation: a note says so).

What SSP cannot carry, and what the export does about it (``notes``: printed by
``wingflap export-ssp`` as ``note: ...`` lines, warned as :class:`SspNote` by
:func:`export_ssp`):
- FMI input derivatives (``derivative = ...``): dropped, with a note (the
  receiver then holds the value over each step: an O(step) change);
- a Gauss-Seidel order: a fixed-step SSP master such as libcosim exchanges
  values once per macro step (Jacobi: every FMU steps from t_n with the others'
  outputs at t_n); a note says so;
- multi-rate exchange between two FMUs whose ratios do not divide one another:
  libcosim transfers S -> R only every lcm(r_S, r_R) base steps, the master at
  every step of R; a note names the connection;
- a computational delay (``delay = N``): neither SSP 1.0 nor libcosim can
  express it, and without it the exported system is a different closed loop
  (one sample of delay at 200 Hz is ~0.7 rad of phase at the flap mode), so the
  export refuses it (SspError) unless asked to drop it (``drop_delays=True``,
  ``--drop-delays``), which a note then records.
Compare an exported system with ``wingflap run`` in its Jacobi mode, without
input derivatives or delays (see tests/test_ssp.py).
"""
from __future__ import annotations

import argparse
import ctypes
import math
import os
import sys
import warnings
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from wingflap.fmi import adapter as _fmi
from wingflap.results.run import atomic_path

SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSP_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"
NSMAP = {"ssd": SSD_NS, "ssc": SSC_NS, "ssv": SSV_NS, "osp": OSP_NS}

SI_BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


class SspError(Exception):
    """An SSP that cannot be written or run; the message names the culprit."""


class SspNote(UserWarning):
    """Something of the scenario the SSP archive does not carry (the message says what)."""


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


# ----------------------------------------------------------------- writing

def fmu_variables(fmu: Path):
    """(model description, {name: ModelVariable}) of an FMU, read with fmpy."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    return md, {v.name: v for v in md.modelVariables}


def _value_text(vtype: str, value) -> str:
    """A parameter value as SSP writes it (xs:double, xs:int, xs:boolean, string)."""
    if vtype == "Real":
        x = float(value)
        if not math.isfinite(x):
            raise ValueError(f"not a finite number: {value!r}")
        return repr(x)
    if vtype in ("Integer", "Enumeration"):
        if isinstance(value, float) and not value.is_integer():
            raise ValueError(f"not an integer: {value!r}")
        return str(int(value))
    if vtype == "Boolean":
        return "true" if bool(value) else "false"
    return str(value)


def ssd_xml(system: System) -> bytes:
    """The SystemStructure.ssd document of a system (UTF-8 bytes).

    Checks what a tool would otherwise reject later: unknown component in a
    connection, a connector that is not an output/input of its FMU, a
    parameter the FMU does not have (or is not a parameter/input there).
    """
    from lxml import etree

    def ssd(tag):
        return f"{{{SSD_NS}}}{tag}"

    def ssc(tag):
        return f"{{{SSC_NS}}}{tag}"

    def ssv(tag):
        return f"{{{SSV_NS}}}{tag}"

    if not system.components:
        raise SspError(f"system {system.name!r} has no components")
    if not (system.step > 0 and math.isfinite(system.step)):
        raise SspError(f"system {system.name!r}: step must be > 0, got {system.step!r}")
    if not system.stop > system.start:
        raise SspError(f"system {system.name!r}: stop {system.stop!r} must be after start {system.start!r}")

    interfaces, units = {}, {}
    names = [c.name for c in system.components]
    if len(set(names)) != len(names):
        raise SspError(f"system {system.name!r}: duplicate component names in {names}")
    for comp in system.components:
        md, variables = fmu_variables(comp.fmu)
        interfaces[comp.name] = variables
        for u in md.unitDefinitions:
            units.setdefault(u.name, u)

    root = etree.Element(ssd("SystemStructureDescription"), nsmap=NSMAP,
                         name=system.name, version="1.0",
                         generationTool="wingflap.ssp.export")
    sys_el = etree.SubElement(root, ssd("System"), name=system.name)
    if system.description:
        sys_el.set("description", system.description)
    elements = etree.SubElement(sys_el, ssd("Elements"))
    used_units = set()
    for comp in system.components:
        variables = interfaces[comp.name]
        el = etree.SubElement(elements, ssd("Component"), name=comp.name,
                              type="application/x-fmu-sharedlibrary",
                              source=f"resources/{Path(comp.fmu).name}")
        conns = etree.SubElement(el, ssd("Connectors"))
        for v in variables.values():
            if v.causality not in ("input", "output"):
                continue
            c = etree.SubElement(conns, ssd("Connector"), name=v.name, kind=v.causality)
            t = etree.SubElement(c, ssc(v.type))
            if v.type == "Real" and v.unit and v.unit in units:
                t.set("unit", v.unit)
                used_units.add(v.unit)
        if comp.parameters:
            binding = etree.SubElement(etree.SubElement(el, ssd("ParameterBindings")),
                                       ssd("ParameterBinding"))
            pset = etree.SubElement(etree.SubElement(binding, ssd("ParameterValues")),
                                    ssv("ParameterSet"), version="1.0", name=f"{comp.name}_parameters")
            params = etree.SubElement(pset, ssv("Parameters"))
            for pname, value in comp.parameters.items():
                v = variables.get(pname)
                if v is None:
                    raise SspError(f"component {comp.name!r}: FMU {Path(comp.fmu).name} has no variable "
                                   f"{pname!r} to set")
                if v.causality not in ("parameter", "input"):
                    raise SspError(f"component {comp.name!r}: {pname!r} is an {v.causality}, not a "
                                   f"parameter or input; it cannot be set")
                try:
                    text = _value_text(v.type, value)
                except (TypeError, ValueError) as e:
                    raise SspError(f"component {comp.name!r}: parameter {pname!r}: {e}") from None
                p = etree.SubElement(params, ssv("Parameter"), name=pname)
                etree.SubElement(p, ssv(v.type), value=text)
        if comp.step is not None:
            ratio = comp.step / system.step if system.step > 0 else 0.0
            if not (math.isfinite(comp.step) and ratio >= 1 - 1e-9 and abs(ratio - round(ratio)) <= 1e-9 * ratio):
                raise SspError(f"component {comp.name!r}: step {comp.step!r} s is not a whole multiple of the "
                               f"system's step {system.step!r} s")
            ann = etree.SubElement(etree.SubElement(el, ssd("Annotations")), ssc("Annotation"),
                                   type="com.opensimulationplatform")
            etree.SubElement(ann, f"{{{OSP_NS}}}StepSizeHint", value=repr(float(comp.step)))

    conn_el = etree.SubElement(sys_el, ssd("Connections"))
    for cn in system.connections:
        for inst, var, kind in ((cn.start_element, cn.start_connector, "output"),
                                (cn.end_element, cn.end_connector, "input")):
            if inst not in interfaces:
                raise SspError(f"connection {cn}: no component named {inst!r} (have {names})")
            v = interfaces[inst].get(var)
            if v is None or v.causality != kind:
                raise SspError(f"connection {cn}: {inst}.{var} is not an {kind} of its FMU")
        etree.SubElement(conn_el, ssd("Connection"), startElement=cn.start_element,
                         startConnector=cn.start_connector, endElement=cn.end_element,
                         endConnector=cn.end_connector)

    if used_units:
        units_el = etree.SubElement(root, ssd("Units"))
        for name in sorted(used_units):
            u = units[name]
            unit_el = etree.SubElement(units_el, ssc("Unit"), name=name)
            base = etree.SubElement(unit_el, ssc("BaseUnit"))
            bu = u.baseUnit
            for key in SI_BASE_UNITS:
                exp = int(getattr(bu, key, 0) or 0) if bu is not None else 0
                if exp:
                    base.set(key, str(exp))
            if bu is not None:
                if float(bu.factor) != 1.0:
                    base.set("factor", repr(float(bu.factor)))
                if float(bu.offset) != 0.0:
                    base.set("offset", repr(float(bu.offset)))

    exp = etree.SubElement(root, ssd("DefaultExperiment"),
                           startTime=repr(float(system.start)), stopTime=repr(float(system.stop)))
    ann = etree.SubElement(etree.SubElement(exp, ssd("Annotations")), ssc("Annotation"),
                           type="com.opensimulationplatform")
    algo = etree.SubElement(ann, f"{{{OSP_NS}}}Algorithm")
    etree.SubElement(algo, f"{{{OSP_NS}}}FixedStepAlgorithm", baseStepSize=repr(float(system.step)))
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def write_ssp(system: System, path: Path) -> Path:
    """Write the system as an SSP archive at ``path``, atomically (temp file + os.replace).

    A failure leaves no file at ``path`` (and no temp file behind).
    """
    path = Path(path)
    xml = ssd_xml(system)
    sources = {}
    for comp in system.components:
        fmu = Path(comp.fmu)
        if not fmu.is_file():
            raise SspError(f"component {comp.name!r}: FMU file {fmu} does not exist")
        arc = f"resources/{fmu.name}"
        if arc in sources and sources[arc] != fmu.resolve():
            raise SspError(f"two different FMUs named {fmu.name}: {sources[arc]} and {fmu}")
        sources[arc] = fmu.resolve()
    with atomic_path(path) as tmp:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("SystemStructure.ssd", xml)
            for arc, src in sources.items():
                # FMUs are zips already: store them, deflating again gains nothing.
                z.write(src, arc, compress_type=zipfile.ZIP_STORED)
    return path


# ----------------------------------------------------------------- running

def _samples_function():
    """cosim_observer_slave_get_real_samples with the count libcosim copied (fmi_adapter)."""
    return _fmi.libcosim_real_samples()


def _last_error() -> str:
    return _fmi.libcosim_last_error()


def to_nanoseconds(t: float, what: str) -> int:
    """libcosim's time unit: an integer number of nanoseconds."""
    exact = float(t) * 1e9
    ns = round(exact)
    if abs(ns - exact) > 1e-9 * abs(exact) + 1e-6:
        raise SspError(f"{what} = {t!r} s is not a whole number of nanoseconds (libcosim's time unit)")
    return int(ns)


def default_experiment(path: Path) -> tuple:
    """(startTime, stopTime or None, baseStepSize or None) of an SSP archive's SSD, in s."""
    from lxml import etree

    path = Path(path)
    try:
        if path.suffix == ".ssp":
            with zipfile.ZipFile(path) as z:
                root = etree.fromstring(z.read("SystemStructure.ssd"))
        else:
            ssd = path / "SystemStructure.ssd" if path.is_dir() else path
            root = etree.parse(str(ssd)).getroot()
    except (OSError, KeyError, zipfile.BadZipFile, etree.XMLSyntaxError) as e:
        raise SspError(f"cannot read the SystemStructure.ssd of {path}: {e}") from None
    exp = root.find(f"{{{SSD_NS}}}DefaultExperiment")
    if exp is None:
        return 0.0, None, None
    stop = exp.get("stopTime")
    fixed = exp.find(f".//{{{OSP_NS}}}FixedStepAlgorithm")
    step = fixed.get("baseStepSize") if fixed is not None else None
    return (float(exp.get("startTime", "0")), float(stop) if stop else None,
            float(step) if step else None)


def load_libcosim(path: Path, step: float):
    """A libcosim execution of an SSP archive (or .ssd / folder) with a fixed step (s)."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    path = Path(path)
    if not path.exists():
        raise SspError(f"no SSP at {path}")
    log_output_level(CosimLogLevel.ERROR)
    step_ns = to_nanoseconds(step, "step")
    if step_ns <= 0:
        raise SspError(f"step must be > 0, got {step!r}")
    try:
        return CosimExecution.from_ssp_file(str(path.resolve()), step_size=step_ns)
    except AssertionError:
        raise SspError(f"libcosim could not load {path}: {_last_error()}") from None


def run_ssp_libcosim(path: Path, step: float, stop: float, outputs) -> "np.ndarray":
    """Run an SSP in libcosim's fixed-step (Jacobi) master from its start to ``stop``.

    path: .ssp archive; step: macro step (s); stop: end time (s, from the
    DefaultExperiment start, normally 0); outputs: names "instance.variable".
    Returns an array (N+1, 1 + len(outputs)): time (s) in column 0, then each
    output, one row per communication point t_0, t_0 + step, ..., stop (the
    values right after initialisation, then after each step).
    """
    import numpy as np
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimObserver import CosimObserver

    outputs = list(outputs)
    step_ns, stop_ns = to_nanoseconds(step, "step"), to_nanoseconds(stop, "stop")
    start_ns = to_nanoseconds(default_experiment(path)[0], "startTime")
    if stop_ns <= start_ns:
        raise SspError(f"stop {stop!r} s must be after the start time {start_ns * 1e-9!r} s")
    n_steps = (stop_ns - start_ns) // step_ns
    if n_steps * step_ns != stop_ns - start_ns:
        raise SspError(f"stop {stop!r} s is not a whole number of steps of {step!r} s from the start")
    ex = load_libcosim(path, step)

    index = {info.name.decode(): info.index for info in ex.slave_infos()}
    refs = []
    for name in outputs:
        inst, _, var = name.partition(".")
        if inst not in index or not var:
            raise SspError(f"output {name!r}: no component {inst!r} in {path} (have {sorted(index)})")
        variables = {v.name.decode(): v for v in ex.slave_variables(index[inst])}
        v = variables.get(var)
        if v is None:
            raise SspError(f"output {name!r}: component {inst!r} has no variable {var!r}")
        if v.type != CosimVariableType.REAL.value:
            raise SspError(f"output {name!r} is not a Real variable")
        refs.append((index[inst], v.reference))

    n = int(n_steps) + 1
    observer = CosimObserver.create_time_series(buffer_size=n + 1)
    ex.add_observer(observer)
    for slave, ref in refs:
        if not observer.start_time_series(slave, ref, CosimVariableType.REAL):
            raise SspError(f"libcosim cannot observe {outputs[refs.index((slave, ref))]}: {_last_error()}")
    if not ex.simulate_until(stop_ns):
        raise SspError(f"libcosim failed running {path}: {_last_error()}")

    get = _samples_function()
    result = np.empty((n, 1 + len(refs)))
    values = np.empty(n)
    steps = np.empty(n, dtype=np.int64)
    times = np.empty(n, dtype=np.int64)
    dptr = ctypes.POINTER(ctypes.c_double)
    iptr = ctypes.POINTER(ctypes.c_int64)
    for j, (slave, ref) in enumerate(refs):
        got = get(observer.ptr(), slave, ref, 0, n, values.ctypes.data_as(dptr),
                  steps.ctypes.data_as(iptr), times.ctypes.data_as(iptr))
        if got != n:
            raise SspError(f"libcosim returned {got} samples of {outputs[j]}, expected {n}: {_last_error()}")
        if j == 0:
            result[:, 0] = times * 1e-9
        elif not np.array_equal(times * 1e-9, result[:, 0]):
            raise SspError(f"samples of {outputs[j]} are at other times than those of {outputs[0]}")
        result[:, 1 + j] = values
    if not refs:
        result[:, 0] = (start_ns + np.arange(n) * step_ns) * 1e-9
    del observer, ex
    return result


# ------------------------------------------------------------- scenarios

class VariantChoiceError(SspError):
    """A scenario with several runs and no (or no such) --variant: a usage error."""


def pick_variant(scenario, variant=None):
    """One concrete run of a scenario: by its label (or index) when it has several."""
    runs = scenario.variants()
    if variant is None:
        if len(runs) == 1:
            return runs[0]
        labels = "; ".join(f"[{i}] {r.label!r}" for i, r in enumerate(runs))
        raise VariantChoiceError(f"{scenario.file}: {len(runs)} runs (cases x sweep); choose one with "
                       f"--variant LABEL or INDEX: {labels}")
    if isinstance(variant, int) or (isinstance(variant, str) and variant.isdigit()):
        i = int(variant)
        if not 0 <= i < len(runs):
            raise VariantChoiceError(f"{scenario.file}: variant index {i} out of range 0..{len(runs) - 1}")
        return runs[i]
    for r in runs:
        if r.label == variant:
            return r
    import difflib
    near = difflib.get_close_matches(variant, [r.label for r in runs], n=3, cutoff=0.3)
    raise VariantChoiceError(f"{scenario.file}: no run labelled {variant!r}"
                   + (f"; closest: {', '.join(map(repr, near))}" if near else ""))


def system_from_scenario(scenario, variant=None, drop_delays: bool = False) -> tuple:
    """(System, notes) for one concrete run of a scenario (wingflap.cosim.scenario.Scenario).

    Parameters are the SI values the master sets (shared [parameters], per-FMU
    tables, case and sweep values, "k V_F" and unit strings resolved by the
    Scenario); per-FMU communication steps become osp:StepSizeHint annotations.
    notes lists what SSP cannot carry (see the module docstring): derivative
    connections (dropped), a Gauss-Seidel order, multi-rate exchanges libcosim
    times differently, and, with drop_delays, the dropped delays. A delayed
    connection without drop_delays is an SspError.
    """
    sc = pick_variant(scenario, variant)
    fmi3 = [k for k, i in sc.fmus.items() if i.model.is_fmi3]
    if fmi3:
        raise SspError(f"{sc.file}: {', '.join(fmi3)} {'is an FMI 3.0 FMU' if len(fmi3) == 1 else 'are FMI 3.0 FMUs'}; "
                       "libcosim (the SSP runner here) loads FMI 1.0 and 2.0 only: export the FMI 2.0 "
                       "flavour (flavour = \"native\")")
    steps = {h for _, h in sc.segments}
    if len(steps) != 1:
        raise SspError(f"{sc.file}: master.steps has {len(steps)} different step sizes; an SSP "
                       "fixed-step experiment has one (export a scenario with a single step)")
    base = float(steps.pop())
    notes = []
    delayed = [c for c in sc.connections if c.delay]
    if delayed and not drop_delays:
        raise SspError(f"{sc.file}: " + ", ".join(f"{c.source} -> {c.target} has delay = {c.delay}"
                                                  for c in delayed)
                       + ": SSP 1.0 (and libcosim) cannot express a computational delay, and without it "
                       "the archive would describe a different closed loop; export a variant without "
                       "delays, or drop them knowingly (--drop-delays)")
    if delayed:
        notes.append("computational delays dropped (SSP has none): "
                     + ", ".join(f"{c.source} -> {c.target} (delay {c.delay})" for c in delayed))
    derivs = [c for c in sc.connections if c.derivative]
    if derivs:
        notes.append("derivative connections dropped (SSP 1.0 has no input derivatives): "
                     + ", ".join(f"{c.derivative} for {c.target}" for c in derivs))
    if sc.algorithm != "jacobi" and sc.connections:
        notes.append(f"the scenario's master runs {sc.algorithm}; libcosim's fixed-step master "
                     "is Jacobi (compare with [master] algorithm = \"jacobi\")")
    ratio = {name: inst.ratio(base) for name, inst in sc.fmus.items()}
    if any(r > 1 for r in ratio.values()):
        notes.append("per-FMU steps written as the OSP annotation osp:StepSizeHint ("
                     + ", ".join(f"{n}: {sc.fmus[n].step:g} s" for n, r in ratio.items() if r > 1)
                     + "); plain SSP 1.0 tools ignore it and step every component at the base step")
    odd = [c for c in sc.connections if max(ratio[c.src[0]], ratio[c.dst[0]]) % min(ratio[c.src[0]],
                                                                                     ratio[c.dst[0]])]
    if odd:
        notes.append("libcosim exchanges a connection only every lcm of its two FMUs' ratios, the master at "
                     "every step of the receiver; they differ for "
                     + ", ".join(f"{c.source} -> {c.target} (ratios {ratio[c.src[0]]}, {ratio[c.dst[0]]})"
                                 for c in odd))
    components = tuple(Component(name, Path(inst.path), dict(inst.parameters),
                                 float(inst.step) if ratio[name] > 1 else None)
                       for name, inst in sc.fmus.items())
    connections = tuple(Connection(*c.src, *c.dst) for c in sc.connections)
    desc = sc.description + (f" [{sc.label}]" if sc.label else "")
    system = System(name=sc.name, components=components, connections=connections,
                    start=float(sc.start), stop=float(sc.stop), step=base,
                    description=desc.strip())
    return system, notes


def export_ssp(scenario, path, variant=None, drop_delays: bool = False) -> Path:
    """Write one run of a scenario (a Scenario or a scenario file) as an SSP archive;
    what it cannot carry is warned as SspNote (see system_from_scenario)."""
    if isinstance(scenario, (str, os.PathLike)):
        from wingflap.cosim import scenario as _scenario
        scenario = _scenario.load(scenario)
    system, notes = system_from_scenario(scenario, variant, drop_delays=drop_delays)
    out = write_ssp(system, Path(path))
    for note in notes:
        warnings.warn(f"{Path(path).name}: {note}", SspNote, stacklevel=2)
    return out


def main(argv=None) -> int:
    from wingflap.cosim import scenario as _scenario
    from wingflap.cli.run import UsageError, parse_set

    ap = argparse.ArgumentParser(
        prog="wingflap export-ssp",
        description="Export one run of a scenario as an SSP 1.0 archive (SystemStructure.ssd + "
                    "resources/*.fmu), runnable by SSP tools such as libcosim.")
    ap.add_argument("scenario", type=Path)
    ap.add_argument("-o", "--output", type=Path, default=None,
                    help="archive to write (default: <scenario name>.ssp)")
    ap.add_argument("--variant", default=None,
                    help="label (or index) of the run to export when the scenario has cases/a sweep")
    ap.add_argument("--set", action="append", metavar="KEY=VALUE",
                    help="override a parameter, as for wingflap run")
    ap.add_argument("--stop", type=float, default=None, help="stop time (s), overrides the file")
    ap.add_argument("--dist", type=Path, default=None, help="folder of built FMUs (default: dist/)")
    ap.add_argument("--list", action="store_true", help="list the scenario's runs and exit")
    ap.add_argument("--drop-delays", action="store_true",
                    help="export a scenario with delayed connections without the delays (SSP has none)")
    args = ap.parse_args(argv)
    try:
        sc = _scenario.load(args.scenario, dist=args.dist, overrides=parse_set(args.set, prog="wingflap export-ssp"),
                            stop=args.stop)
        if args.list:
            for i, r in enumerate(sc.variants()):
                print(f"[{i}] {r.label or '(single run)'}")
            return 0
        system, notes = system_from_scenario(sc, args.variant, drop_delays=args.drop_delays)
        out = args.output or Path(f"{system.name}.ssp")
        write_ssp(system, out)
    except (_scenario.ScenarioError, UsageError, VariantChoiceError) as e:   # nothing could be done
        print(f"wingflap export-ssp: {e}", file=sys.stderr)
        return 2
    except SspError as e:                                       # what SSP cannot express
        print(f"wingflap export-ssp: {e}", file=sys.stderr)
        return 1
    for note in notes:
        print(f"note: {note}", file=sys.stderr)
    print(f"{out}: {len(system.components)} FMU(s), {len(system.connections)} connection(s), "
          f"step {system.step:g} s, stop {system.stop:g} s")
    return 0
