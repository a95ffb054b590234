"""Build the FMI 3.0 FMUs (co-simulation, and Model Exchange where the model
provides it) of the native models, from the same model files as the FMI 2.0
ones (wingflap.fmus.native): the model's C sources, the shared layer of
``fmu_src/common/`` with ``fmi3_glue.c`` in place of ``fmi2_glue.c``, and its
declaration.

What differs from the FMI 2.0 FMU (docs/layer/fmi3.md):

* ``modelDescription.xml`` in FMI 3.0: ``instantiationToken`` (the GUID),
  ``Float64``/``Int32`` variables with the same names, value references,
  units, starts and descriptions, the units as ``UnitDefinitions`` (BaseUnit
  exponents, DisplayUnit factor: value_display = factor * value_SI, as in
  FMI 2.0), ``ModelStructure`` by value reference;
* the independent variable ``time`` (value reference N = the number of
  declared variables);
* for a model that interpolates its inputs (``interpolates_inputs``), the
  input derivatives ``der(<input>)`` as inputs (value references N + 1 + j,
  ``derivative`` = the input's value reference): FMI 3.0 has no
  fmi2SetRealInputDerivatives, the importer sets them with fmi3SetFloat64;
* with Model Exchange, the states and derivatives the declaration gives
  (``derivative_of``) and the event indicators ``event_indicator[k]``
  (value references after the input derivatives);
* the binaries in ``binaries/x86_64-linux/``, ``binaries/x86_64-windows/`` and
  ``binaries/aarch64-linux/`` (wingflap.fmi.platforms; a platform without its
  cross compiler here is left out, said in one line).

``sources/`` holds build_native's generated ``variables.h`` unchanged (the
glue derives the FMI 3.0-only value references from it), so the sources
rebuild with fmpy compile or a plain cc as they are.

``wingflap build --flavour fmi3 --model LQR --dist /tmp/x`` builds one model
into /tmp/x/fmi3/LQR.fmu; ``python build_fmu.py`` puts all of them into dist/fmi3/.

Imports: wingflap.declarations, wingflap.paths, wingflap.fmi.platforms and
wingflap.fmus.native (fmus layer).
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

from wingflap import declarations as decl
from wingflap.fmi import platforms as plat
from wingflap.fmus import native as _native
from wingflap.fmus.fmi2_xml import add_default_experiment, xml_number
from wingflap.fmus.native import BuildError
from wingflap.paths import FMU_SRC

PLATFORM = plat.NATIVE.fmi3  # the build machine's platform tuple (FMI 2.0: linux64)
FMI_VERSION = "3.0"
GLUE = "fmi3_glue.c"
FMI2_GLUE = "fmi2_glue.c"
GENERATION_TOOL = "wingflap.fmus.fmi3"
_FMI3_TYPE = {"Real": "Float64", "Integer": "Int32"}


# ------------------------------------------------------------- variables


@dataclass
class Var3:
    """One variable of the FMI 3.0 model description."""

    name: str
    value_reference: int
    causality: str
    variability: str
    type: str  # Float64, Int32
    description: str
    unit: str | None = None
    display_unit: str | None = None
    start: float | int | None = None
    initial: str | None = None
    derivative: int | None = None  # value reference of the variable this is the derivative of
    declared: object = None  # the declaration's Variable (None: FMI 3.0-only)
    depends_on: list = field(default_factory=list)  # outputs: input names


@dataclass
class Layout:
    """The FMI 3.0 interface of one model: every variable, and the ME structure."""

    model: str
    variables: list  # [Var3] in ModelVariables order
    time_vr: int
    input_derivatives: dict  # input name -> value reference of der(input)
    states: list  # [(state Var3, derivative Var3)] in the state order
    event_indicators: list  # [Var3]
    model_exchange: bool
    units: dict  # unit name -> decl.Unit (declared and derived)

    def by_vr(self) -> dict:
        return {v.value_reference: v for v in self.variables}


def _derived_unit(unit_name: str | None, units: dict) -> str | None:
    """The unit of d(x)/dt for x in unit_name: a declared unit with the same base
    exponents and s one lower (preferring the name "<unit>/s"), else a new unit
    "(<unit>)/s" added to units."""
    if unit_name is None:
        return "1/s" if "1/s" in units else None
    base = dict(units[unit_name].base)
    base["s"] = base.get("s", 0) - 1
    base = {k: e for k, e in base.items() if e}
    for name in (f"{unit_name}/s", unit_name[:-2] + "s2" if unit_name.endswith("/s") else None):
        if name and name in units and {k: e for k, e in units[name].base.items() if e} == base:
            return name
    for name, u in units.items():
        if {k: e for k, e in u.base.items() if e} == base:
            return name
    name = f"({unit_name})/s"
    units[name] = decl.Unit(name, base)
    return name


def layout(model: str) -> Layout:
    """The FMI 3.0 variables of ``model`` from its declaration (value references
    as in FMI 2.0 for the declared ones, then time, der(inputs), event indicators)."""
    d = decl.declaration(model)
    units = dict(d.units)
    vs = d.variables
    n = len(vs)
    out: list = []
    by_name: dict = {}
    for v in vs:
        initial = None
        start = None
        if v.causality == "parameter":
            initial, start = "exact", v.start
        elif v.causality == "input":
            start = v.start
        elif v.causality in ("output", "calculatedParameter", "local"):
            initial = "calculated"
        if v.type not in _FMI3_TYPE:
            raise BuildError(f"{model}: variable {v.name!r} has type {v.type!r} (FMI 3.0 build: Real or Integer)")
        w = Var3(
            v.name,
            v.value_reference,
            v.causality,
            v.variability,
            _FMI3_TYPE[v.type],
            v.description,
            unit=v.unit if v.type == "Real" else None,
            display_unit=v.display_unit if v.type == "Real" else None,
            start=start,
            initial=initial,
            declared=v,
            depends_on=v.dependencies([i.name for i in d.by_causality("input")]),
        )
        out.append(w)
        by_name[v.name] = w
    time = Var3(
        "time",
        n,
        "independent",
        "continuous",
        "Float64",
        "simulation time (the independent variable)",
        unit="s" if "s" in units else None,
    )
    vr = n + 1
    input_ders = {}
    if d.model.get("interpolates_inputs"):
        for v in d.by_causality("input"):
            if v.type != "Real":  # fmi3_glue.c gives every input of such a model a der(<input>)
                raise BuildError(f"{model}: interpolates_inputs, but input {v.name!r} is {v.type}, not Real")
            u = _derived_unit(v.unit, units)
            w = Var3(
                f"der({v.name})",
                vr,
                "input",
                "continuous",
                "Float64",
                f"time derivative of input {v.name} over the coming step (first-order hold; "
                "FMI 2.0: fmi2SetRealInputDerivatives, order 1)",
                unit=u,
                display_unit=None,
                start=0.0,
                derivative=v.value_reference,
            )
            out.append(w)
            input_ders[v.name] = vr
            vr += 1
    me = d.model_exchange
    states = []
    if me:
        for dv in d.derivatives:
            state, der = by_name[dv.derivative_of], by_name[dv.name]
            der.derivative = state.value_reference
            states.append((state, der))
    zs = []
    nz = d.event_indicators if me else 0
    for k in range(nz):
        w = Var3(
            f"event_indicator[{k + 1}]",
            vr,
            "local",
            "continuous",
            "Float64",
            f"event indicator {k + 1} of the model (an event where it changes sign)",
            initial="calculated",
        )
        out.append(w)
        zs.append(w)
        vr += 1
    return Layout(model, [time] + out, n, input_ders, states, zs, me, units)


# ------------------------------------------------------ modelDescription


def model_description_xml(model: str) -> str:
    """modelDescription.xml (FMI 3.0: co-simulation, and Model Exchange where the
    declaration says model_exchange = true) of ``model``."""
    d = decl.declaration(model)
    meta = d.model
    lay = layout(model)
    root = etree.Element(
        "fmiModelDescription",
        {
            "fmiVersion": "3.0",
            "modelName": meta["name"],
            "instantiationToken": meta["guid"],
            "description": meta["description"],
            "version": meta["version"],
            "generationTool": GENERATION_TOOL,
            "variableNamingConvention": "structured",
        },
    )
    common = {
        "modelIdentifier": meta["name"],
        "needsExecutionTool": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canGetAndSetFMUState": "true",
        "canSerializeFMUState": "true",
        "providesDirectionalDerivatives": "true" if meta.get("directional_derivatives") else "false",
        "providesAdjointDerivatives": "false",
        "providesPerElementDependencies": "false",
    }
    if lay.model_exchange:
        etree.SubElement(
            root,
            "ModelExchange",
            {**common, "needsCompletedIntegratorStep": "false", "providesEvaluateDiscreteStates": "false"},
        )
    etree.SubElement(
        root,
        "CoSimulation",
        {
            **common,
            "canHandleVariableCommunicationStepSize": "true",
            "maxOutputDerivativeOrder": "0",
            "providesIntermediateUpdate": "false",
            "mightReturnEarlyFromDoStep": "false",
            "canReturnEarlyAfterIntermediateUpdate": "false",
            "hasEventMode": "false",
            "providesEvaluateDiscreteStates": "false",
        },
    )

    used = {v.unit for v in lay.variables if v.unit}
    ud = etree.SubElement(root, "UnitDefinitions")
    for name, unit in lay.units.items():
        if name not in used:
            continue
        u = etree.SubElement(ud, "Unit", name=name)
        etree.SubElement(u, "BaseUnit", {k: str(e) for k, e in unit.base.items() if e})
        if unit.display_name:
            # value_display = factor * value_SI (FMI 3.0 2.4.3, as 2.0)
            etree.SubElement(u, "DisplayUnit", name=unit.display_name, factor=repr(unit.display_factor))
    if not len(ud):
        root.remove(ud)

    lc = etree.SubElement(root, "LogCategories")
    for name, text in _native.LOG_CATEGORIES.items():
        etree.SubElement(lc, "Category", name=name, description=text.replace("fmi2", "fmi3"))

    add_default_experiment(root, meta)

    mv = etree.SubElement(root, "ModelVariables")
    for v in lay.variables:
        attrs = {
            "name": v.name,
            "valueReference": str(v.value_reference),
            "description": v.description,
            "causality": v.causality,
            "variability": v.variability,
        }
        if v.initial:
            attrs["initial"] = v.initial
        if v.unit:
            attrs["unit"] = v.unit
            if v.display_unit:
                attrs["displayUnit"] = v.display_unit
        if v.start is not None:
            attrs["start"] = xml_number(int(v.start)) if v.type == "Int32" else repr(float(v.start))
        if v.derivative is not None:
            attrs["derivative"] = str(v.derivative)
        etree.SubElement(mv, v.type, attrs)

    ms = etree.SubElement(root, "ModelStructure")
    state_vrs = [s.value_reference for s, _ in lay.states]
    input_vrs = {v.name: v.value_reference for v in lay.variables if v.causality == "input" and v.declared}
    params = [v.value_reference for v in lay.variables if v.causality == "parameter"]

    def deps(vrs) -> str:
        return " ".join(str(x) for x in sorted(set(vrs)))

    def output_deps(v) -> list:
        # Knowns of an output: the inputs and continuous states it depends on
        # (an output that is itself a state: its inputs only, as build_native's)
        ins = [input_vrs[n] for n in v.depends_on]
        if v.value_reference in state_vrs:
            return ins
        own = v.declared.depends_on_states
        return ins + (state_vrs if own is None else [by_name_vr(s) for s in own])

    def by_name_vr(name) -> int:
        return next(w.value_reference for w in lay.variables if w.name == name)

    for v in lay.variables:
        if v.causality == "output":
            etree.SubElement(ms, "Output", valueReference=str(v.value_reference), dependencies=deps(output_deps(v)))
    for _, dv in lay.states:
        # the derivatives of the state-space models depend on every state and input
        etree.SubElement(
            ms,
            "ContinuousStateDerivative",
            valueReference=str(dv.value_reference),
            dependencies=deps(list(input_vrs.values()) + state_vrs),
        )
    # Initial unknowns (FMI 3.0 2.4.8): outputs, calculated parameters, and the
    # continuous states and derivatives, all calculated; in Initialization Mode
    # they depend on the parameters (the design, the initial state) and on the
    # inputs they depend on.
    initial = {}
    for v in lay.variables:
        if v.causality == "output":
            initial[v.value_reference] = params + [input_vrs[n] for n in v.depends_on]
        elif v.causality == "calculatedParameter":
            initial[v.value_reference] = params
    for s, dv in lay.states:
        if s.initial == "calculated":
            initial.setdefault(s.value_reference, params)
        initial[dv.value_reference] = params + list(input_vrs.values())
    for vr in sorted(initial):
        etree.SubElement(ms, "InitialUnknown", valueReference=str(vr), dependencies=deps(initial[vr]))
    for z in lay.event_indicators:
        etree.SubElement(ms, "EventIndicator", valueReference=str(z.value_reference))
    return etree.tostring(root, pretty_print=True, xml_declaration=True, encoding="UTF-8").decode()


# ------------------------------------------------------------------ build


def source_files(model: str) -> list[Path]:
    """build_native's sources of ``model`` with the FMI 3.0 glue in place of the FMI 2.0 one."""
    files = [p for p in _native.source_files(model) if p.name not in (FMI2_GLUE, GLUE)]
    glue = FMU_SRC / _native.COMMON / GLUE
    if not glue.is_file():
        raise BuildError(f"{model}: the FMI 3.0 layer {glue} is missing")
    return files + [glue]


def generator_inputs(model: str) -> list[Path]:
    """Every file the FMI 3.0 FMU is built from: a newer one makes it stale."""
    return _native.generator_inputs(model) + [FMU_SRC / _native.COMMON / GLUE, Path(__file__).resolve()]


def stage(model: str, folder: Path) -> Path:
    """Write the unzipped FMI 3.0 FMU of ``model`` into folder."""
    src = folder / "sources"
    src.mkdir(parents=True)
    for p in source_files(model):
        shutil.copy2(p, src / p.name)
    (src / "variables.h").write_text(_native.variables_header(model))
    if _native.uses_plant_layout(model):
        (src / "plant_layout.h").write_text(_native.plant_layout_header())
    c_names = sorted(p.name for p in src.glob("*.c"))
    (src / "buildDescription.xml").write_text(_native.build_description_xml(model, c_names))
    (folder / "modelDescription.xml").write_text(model_description_xml(model))
    _native.compile_binaries(model, folder, FMI_VERSION)
    return folder


def build_fmu(model: str, dist: Path) -> Path:
    """Build dist/<model>.fmu (FMI 3.0) from the sources (always); its path."""
    return _native.package_fmu(model, dist, stage, tag="build3")


def is_stale(fmu: Path, model: str) -> bool:
    """Missing, or older than any file it is built from."""
    if not fmu.is_file():
        return True
    built = fmu.stat().st_mtime
    return any(p.stat().st_mtime > built for p in generator_inputs(model))


def ensure_built(dist: Path, force: bool = False, models=None) -> dict:
    """{model: path} of the FMI 3.0 FMUs in dist/ (the fmi3 flavour's folder),
    rebuilding only those that are missing or stale (or all, with force)."""
    out = {}
    for model in models or _native.available_models():
        fmu = Path(dist) / f"{model}.fmu"
        if force or is_stale(fmu, model):
            build_fmu(model, Path(dist))
        out[model] = fmu
    return out
