"""modelDescription.xml (FMI 2.0) and sources/buildDescription.xml of a native
FMU, from the model's declaration.

Imports: wingflap.declarations and wingflap.fmus.sources.
"""

from __future__ import annotations

from lxml import etree

from wingflap import declarations as decl
from wingflap.fmus.sources import LIBRARIES, source_files

LOG_CATEGORIES = {
    "logStatusError": "errors (always logged, whatever fmi2SetDebugLogging says)",
    "logStatusWarning": "warnings",
    "logCalls": "every FMI function call",
    "logEvents": "step-size cache misses, designs and changes of tunable parameters",
}


def xml_number(x) -> str:
    """A number as modelDescription.xml writes it (FMI 2.0 and 3.0): an int as is, else repr of the float."""
    return str(x) if isinstance(x, int) and not isinstance(x, bool) else repr(float(x))


def add_default_experiment(root, meta: dict) -> None:
    """<DefaultExperiment> from the declaration's [model] defaults (s), the same in FMI 2.0 and 3.0."""
    etree.SubElement(
        root,
        "DefaultExperiment",
        {
            "startTime": xml_number(meta.get("default_start", 0.0)),
            "stopTime": xml_number(meta.get("default_stop", 10.0)),
            "stepSize": xml_number(meta.get("default_step", 1e-3)),
        },
    )


def model_description_xml(model: str = decl.PLANT, sources: list[str] | None = None) -> str:
    """modelDescription.xml (FMI 2.0: co-simulation, and Model Exchange where the
    declaration says model_exchange = true) of ``model`` from its declaration."""
    d = decl.declaration(model)
    meta = d.model
    vs = d.variables
    if sources is None:
        sources = [p.name for p in source_files(model) if p.suffix == ".c"]
    root = etree.Element(
        "fmiModelDescription",
        {
            "fmiVersion": "2.0",
            "modelName": meta["name"],
            "guid": meta["guid"],
            "description": meta["description"],
            "version": meta["version"],
            "generationTool": "wingflap.fmus.native",
            "variableNamingConvention": "structured",
            "numberOfEventIndicators": str(d.event_indicators if d.model_exchange else 0),
        },
    )
    if d.model_exchange:
        # The same binary serves both interfaces (one modelIdentifier).  Nothing
        # is done in fmi2CompletedIntegratorStep: no step events.
        me = etree.SubElement(
            root,
            "ModelExchange",
            {
                "modelIdentifier": meta["name"],
                "needsExecutionTool": "false",
                "completedIntegratorStepNotNeeded": "true",
                "canBeInstantiatedOnlyOncePerProcess": "false",
                "canNotUseMemoryManagementFunctions": "false",
                "canGetAndSetFMUstate": "true",
                "canSerializeFMUstate": "true",
                "providesDirectionalDerivative": "true" if meta.get("directional_derivatives") else "false",
            },
        )
        sf = etree.SubElement(me, "SourceFiles")
        for name in sources:
            etree.SubElement(sf, "File", name=name)
    cs = etree.SubElement(
        root,
        "CoSimulation",
        {
            "modelIdentifier": meta["name"],
            "needsExecutionTool": "false",
            "canHandleVariableCommunicationStepSize": "true",
            "canInterpolateInputs": "true" if meta.get("interpolates_inputs") else "false",
            "maxOutputDerivativeOrder": "0",
            "canRunAsynchronuously": "false",
            "canBeInstantiatedOnlyOncePerProcess": "false",
            "canNotUseMemoryManagementFunctions": "false",
            "canGetAndSetFMUstate": "true",
            "canSerializeFMUstate": "true",
            "providesDirectionalDerivative": "true" if meta.get("directional_derivatives") else "false",
        },
    )
    sf = etree.SubElement(cs, "SourceFiles")
    for name in sources:
        etree.SubElement(sf, "File", name=name)

    used_units = {v.unit for v in vs if v.unit}
    ud = etree.SubElement(root, "UnitDefinitions")
    for name, unit in d.units.items():
        if name not in used_units:
            continue
        u = etree.SubElement(ud, "Unit", name=name)
        etree.SubElement(u, "BaseUnit", {k: str(e) for k, e in unit.base.items()})
        if unit.display_name:
            # FMI 2.0: value_display = factor * value_SI (+ offset)
            etree.SubElement(u, "DisplayUnit", name=unit.display_name, factor=repr(unit.display_factor))
    if not len(ud):
        root.remove(ud)

    lc = etree.SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES.items():
        etree.SubElement(lc, "Category", name=name, description=text)

    add_default_experiment(root, meta)

    mv = etree.SubElement(root, "ModelVariables")
    index_of = {v.name: i + 1 for i, v in enumerate(vs)}  # ModelVariables index, 1-based
    for v in vs:
        attrs = {
            "name": v.name,
            "valueReference": str(v.value_reference),
            "description": v.description,
            "causality": v.causality,
            "variability": v.variability,
        }
        if v.causality == "parameter":
            attrs["initial"] = "exact"
        elif v.causality in ("output", "calculatedParameter", "local"):
            attrs["initial"] = "calculated"  # locals: the states (from parameters) and derivatives
        sv = etree.SubElement(mv, "ScalarVariable", attrs)
        tattrs = {}
        if v.derivative_of is not None:
            tattrs["derivative"] = str(index_of[v.derivative_of])
        if v.type == "Real" and v.unit:
            tattrs["unit"] = v.unit
            if v.display_unit:
                tattrs["displayUnit"] = v.display_unit
        if v.causality in ("parameter", "input"):
            tattrs["start"] = str(int(v.start)) if v.type == "Integer" else repr(float(v.start))
        etree.SubElement(sv, v.type, tattrs)

    index = index_of
    inputs = [v.name for v in d.by_causality("input")]
    states = [v.name for v in d.states]
    ms = etree.SubElement(root, "ModelStructure")
    outs = d.by_causality("output")
    if outs:
        outputs = etree.SubElement(ms, "Outputs")
        for v in outs:
            # Knowns (FMI 2.0): inputs and continuous states.  A model without
            # declared states has none: its outputs depend on inputs only.
            on_states = (
                [] if v.name in states else (list(v.depends_on_states) if v.depends_on_states is not None else states)
            )
            deps = sorted(index[n] for n in v.dependencies(inputs) + on_states)
            etree.SubElement(outputs, "Unknown", index=str(index[v.name]), dependencies=" ".join(str(i) for i in deps))
    if d.derivatives:
        # In the order of the continuous states; no dependency list: a
        # derivative may depend on every state and input (x' = f(x, u)).
        ders = etree.SubElement(ms, "Derivatives")
        for v in d.derivatives:
            etree.SubElement(ders, "Unknown", index=str(index[v.name]))
    # Outputs, calculated parameters, states and their derivatives are
    # calculated during initialisation; there they depend on parameters too:
    # no dependency list, which FMI 2.0 reads as "may depend on every known".
    # Sorted by index, as required.
    initial = [
        v
        for v in vs
        if v.causality in ("output", "calculatedParameter") or v.name in states or v.derivative_of is not None
    ]
    if initial:
        iu = etree.SubElement(ms, "InitialUnknowns")
        for v in initial:
            etree.SubElement(iu, "Unknown", index=str(index[v.name]))
    return etree.tostring(root, pretty_print=True, xml_declaration=True, encoding="UTF-8").decode()


def build_description_xml(model: str, sources: list[str]) -> str:
    """sources/buildDescription.xml (the FMI 3.0 format, read by fmpy and others):
    the C99 sources of the binary, and a Library element for each entry of
    LIBRARIES (none: the sources need only the C standard library, which the
    FMI 3.0 build description does not list)."""
    root = etree.Element("fmiBuildDescription", fmiVersion="3.0")
    bc = etree.SubElement(root, "BuildConfiguration", modelIdentifier=decl.declaration(model).name)
    sfs = etree.SubElement(bc, "SourceFileSet", language="C99")
    for name in sources:
        etree.SubElement(sfs, "SourceFile", name=name)
    for lib in LIBRARIES:
        etree.SubElement(bc, "Library", name=lib, description=f"lib{lib}: link with -l{lib}")
    return etree.tostring(root, pretty_print=True, xml_declaration=True, encoding="UTF-8").decode()
