"""Build the native C FMUs (FMI 2.0 co-simulation): the plant, the controllers,
the load source and the actuator, each on the one shared FMI layer.

A model is a folder ``fmu_src/<Model>/`` holding its physics or law
(``model.c``, ``model.h``: the hooks of ``fmu_src/common/fmu_model.h``) and a
declaration ``wingflap/models/<Model>.toml``.  From the declaration this module
generates the C variable table ``variables.h``, ``modelDescription.xml``,
``sources/buildDescription.xml`` and the model's docs table; none of them is
committed.  The FMU's ``sources/`` holds the shared layer
(``fmu_src/common/``), the model's folder, the extra physics files its
declaration names (``[model] sources``, e.g. the plant's section for the LQR)
and the generated files, flat; the binary is compiled from exactly those
sources with the system ``cc`` against the FMI 2.0 headers that fmpy ships.
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

from lxml import etree

from wingflap import declarations as decl
from wingflap.paths import FMU_SRC, REPO, require

PLATFORM = "linux64"
CFLAGS = ["-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror", "-fvisibility=hidden"]
# Libraries the sources link against: none.  The models reach elementary functions
# only through fmu_src/common/wf_math.c, which needs nothing but libc (frexp, ldexp),
# so a binary built from sources/ by a tool that links no libraries (fmpy compile)
# loads in any host (docs/layer/wf_math.md).
LIBRARIES: list[str] = []
LDLIBS = [f"-l{lib}" for lib in LIBRARIES]
COMMON = "common"
# Native models in build order (the plant first: its declaration is included by LQR and MBB).
NATIVE_MODELS = ("WingFlap", "VelocityFeedback", "LQR", "MBB", "FLC", "FuzzyPD", "Disturbance", "Actuator")

DOCS_BEGIN = "<!-- BEGIN GENERATED VARIABLES TABLE {model} (wingflap.fmus.native.variables_markdown) -->"
DOCS_END = "<!-- END GENERATED VARIABLES TABLE {model} -->"

LOG_CATEGORIES = {
    "logStatusError": "errors (always logged, whatever fmi2SetDebugLogging says)",
    "logStatusWarning": "warnings",
    "logCalls": "every FMI function call",
    "logEvents": "step-size cache misses, designs and changes of tunable parameters",
}

_CHECKS = ("none", "finite", "positive", "nonnegative", "interval", "choices", "custom")
_CAUSALITY_C = {"parameter": "WF_PARAMETER", "calculatedParameter": "WF_CALCULATED_PARAMETER",
                "input": "WF_INPUT", "output": "WF_OUTPUT", "local": "WF_LOCAL"}
# Shared sources that are not part of an FMI 2.0 binary: the FMI 3.0 glue
# (wingflap/fmus/fmi3.py builds with it instead of fmi2_glue.c).
FMI2_EXCLUDED = ("fmi3_glue.c",)
# A model whose declaration says model_exchange = true must implement the
# Model Exchange hooks, not take wf_defaults.h's refusing ones.
_NO_ME_MACRO = re.compile(r"^\s*#\s*define\s+WF_NO_MODEL_EXCHANGE\b", re.M)


class BuildError(RuntimeError):
    """A native FMU could not be built; the message says which and why."""


# ------------------------------------------------------------------ helpers

def available_models() -> list[str]:
    """The native models whose folder exists under fmu_src/ (in build order)."""
    return [m for m in NATIVE_MODELS if (FMU_SRC / m / "model.c").is_file()]


def fmi_headers_dir() -> Path:
    """Folder with fmpy's copy of the FMI 2.0 headers (fmi2Functions.h, ...)."""
    import fmpy
    d = Path(fmpy.__file__).parent / "c-code"
    if not (d / "fmi2Functions.h").is_file():
        raise FileNotFoundError(f"FMI 2.0 headers not found in {d} (fmpy installation?)")
    return d


def c_identifier(name: str) -> str:
    """A C identifier for a variable name: ``x[1]`` -> ``x_1``."""
    return re.sub(r"[^0-9A-Za-z_]+", "_", name).strip("_")


def _c_files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.glob("*") if p.suffix in (".c", ".h") and p.is_file())


def source_files(model: str) -> list[Path]:
    """The hand-written C sources of ``model`` (flattened into sources/)."""
    d = decl.declaration(model)
    require(FMU_SRC, "the models' C sources (fmu_src)")
    folder = FMU_SRC / model
    if not (folder / "model.c").is_file():
        raise BuildError(f"{model}: no {folder / 'model.c'} (the model's C sources are missing: "
                         "is this a wingflap checkout or a complete installation?)")
    files = [p for p in _c_files(FMU_SRC / COMMON) if p.name not in FMI2_EXCLUDED] + _c_files(folder)
    for rel in d.model.get("sources", []):
        p = FMU_SRC / rel
        if not p.is_file():
            raise BuildError(f"{model}: [model] sources names {rel}, which is not under {FMU_SRC}")
        files.append(p)
    names = [p.name for p in files]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise BuildError(f"{model}: source files with the same name: {sorted(dup)}")
    if not any(p.name == "fmi2_glue.c" for p in files):
        raise BuildError(f"{model}: the FMI layer {FMU_SRC / COMMON / 'fmi2_glue.c'} is missing")
    if d.model_exchange and _NO_ME_MACRO.search((folder / "model.c").read_text()):
        raise BuildError(f"{model}: the declaration says model_exchange = true but {folder / 'model.c'} "
                         "defines WF_NO_MODEL_EXCHANGE (co-simulation only)")
    return files


def uses_plant_layout(model: str) -> bool:
    return any(p.name == "section.h" for p in source_files(model))


def generator_inputs(model: str) -> list[Path]:
    """Every file the FMU is built from: a newer one makes the FMU stale."""
    here = Path(__file__).resolve()
    files = source_files(model) + [decl.declaration(model).path, decl.UNITS_FILE,
                                   here.parents[1] / "declarations.py", here]
    if uses_plant_layout(model):
        files.append(decl.DECLARATION)
    return files


def _c_double(x: float) -> str:
    if x == float("inf"):
        return "HUGE_VAL"
    if x == float("-inf"):
        return "-HUGE_VAL"
    r = repr(float(x))
    return r if any(ch in r for ch in ".en") else r + ".0"


def _c_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _group_index(d: decl.Declaration, v) -> int:
    """Position of v among the variables of its causality."""
    return [w.name for w in d.by_causality(v.causality)].index(v.name)


# --------------------------------------------------------------- variables.h

def variables_header(model: str = decl.PLANT) -> str:
    """The C variable table of ``model`` (value references, names, starts, checks)."""
    d = decl.declaration(model)
    meta = d.model
    vs = d.variables
    ins, outs = d.by_causality("input"), d.by_causality("output")
    lines = [
        f"/* GENERATED by wingflap.fmus.native from {d.path.name}: do not edit. */",
        "#ifndef WINGFLAP_VARIABLES_H",
        "#define WINGFLAP_VARIABLES_H",
        "",
        "#include <math.h>",
        "",
        f"#define WF_MODEL_IDENTIFIER {_c_string(meta['name'])}",
        f"#define WF_GUID {_c_string(meta['guid'])}",
        f"#define WF_NVARS {len(vs)}",
        f"#define WF_NPARAMETERS {len(d.by_causality('parameter'))}",
        f"#define WF_NCALCULATED {len(d.by_causality('calculatedParameter'))}",
        f"#define WF_NINPUTS {len(ins)}",
        f"#define WF_NOUTPUTS {len(outs)}",
        f"#define WF_CAN_INTERPOLATE_INPUTS {1 if meta.get('interpolates_inputs') else 0}",
        "/* Model Exchange: provided or not; the declared continuous states (the",
        "   model's MODEL_NCS) and event indicators (MODEL_NZ), checked by the glue */",
        f"#define WF_MODEL_EXCHANGE {1 if d.model_exchange else 0}",
        f"#define WF_NSTATES {len(d.derivatives)}",
        f"#define WF_NEVENT_INDICATORS {d.event_indicators}",
    ]
    if d.plant_block is not None:
        lines.append(f"#define WF_PLANT_BLOCK {d.plant_block}   /* VR of the first plant parameter */")
    lines += [
        "",
        "enum { WF_PARAMETER, WF_CALCULATED_PARAMETER, WF_INPUT, WF_OUTPUT, WF_LOCAL };",
        "enum { WF_FIXED, WF_TUNABLE, WF_CONTINUOUS, WF_DISCRETE };",
        "enum { WF_REAL, WF_INTEGER };",
        "enum { " + ", ".join(f"WF_CHECK_{c.upper()}" for c in _CHECKS) + " };",
        "",
        "typedef struct {",
        "    const char *name;",
        "    int causality, variability, type, check;",
        "    int index;          /* position among the variables of its causality */",
        "    double start;       /* SI; 0 for outputs and calculated parameters */",
        "    double lo, hi;      /* WF_CHECK_INTERVAL bounds */",
        "    int lo_open, hi_open;",
        "    int nchoices;       /* WF_CHECK_CHOICES */",
        "    const int *choices;",
        "    const char *rule;   /* what the value must satisfy, as messages say it */",
        "    int state;          /* a continuous state: its index in x; else -1 */",
        "    int derivative;     /* the derivative of continuous state x[derivative]; else -1 */",
        "} wf_variable_t;",
        "",
        "/* value references */",
    ]
    for v in vs:
        lines.append(f"#define VR_{c_identifier(v.name)} {v.value_reference}")
    lines.append("/* positions among the inputs, outputs and calculated parameters */")
    for i, v in enumerate(ins):
        lines.append(f"#define IN_{c_identifier(v.name)} {i}")
    for i, v in enumerate(outs):
        lines.append(f"#define OUT_{c_identifier(v.name)} {i}")
    for i, v in enumerate(d.by_causality("calculatedParameter")):
        lines.append(f"#define CP_{c_identifier(v.name)} {i}")
    lines.append("")
    for v in vs:
        if v.rule.rule == "choices":
            lines.append(f"static const int WF_CHOICES_{v.value_reference}[] = "
                         "{" + ", ".join(str(c) for c in v.rule.choices) + "};")
    lines += ["", "static const wf_variable_t WF_VARIABLES[WF_NVARS] = {"]
    state_index = {st.name: i for i, st in enumerate(d.states)}
    for v in vs:
        r = v.rule
        check = r.rule or "none"
        if check not in _CHECKS:
            raise BuildError(f"{model}: variable {v.name!r}: unknown check rule {check!r}")
        start = v.start if v.start is not None else 0.0
        choices = (f"{len(r.choices)}, WF_CHOICES_{v.value_reference}" if check == "choices" else "0, 0")
        lines.append(
            f"    {{{_c_string(v.name)}, {_CAUSALITY_C[v.causality]}, WF_{v.variability.upper()}, "
            f"WF_{v.type.upper()}, WF_CHECK_{check.upper()}, {_group_index(d, v)}, {_c_double(start)}, "
            f"{_c_double(r.lo)}, {_c_double(r.hi)}, {int(r.lo_open)}, {int(r.hi_open)}, {choices}, "
            f"{_c_string(r.requirement())}, {state_index.get(v.name, -1)}, "
            f"{state_index[v.derivative_of] if v.derivative_of else -1}}},")
    lines += ["};", ""]
    lines.append("static const unsigned WF_INPUT_VRS[WF_NINPUTS > 0 ? WF_NINPUTS : 1] = {"
                 + (", ".join(str(v.value_reference) for v in ins) or "0") + "};")
    lines.append("static const unsigned WF_OUTPUT_VRS[WF_NOUTPUTS > 0 ? WF_NOUTPUTS : 1] = {"
                 + (", ".join(str(v.value_reference) for v in outs) or "0") + "};")
    lines += ["", "#endif", ""]
    return "\n".join(lines)


def plant_layout_header() -> str:
    """plant_layout.h: the plant's parameter, input and output positions, for the
    section physics shared by the plant and the designs on it (LQR, MBB)."""
    d = decl.declaration(decl.PLANT)
    params, ins, outs = d.by_causality("parameter"), d.by_causality("input"), d.by_causality("output")
    if [v.value_reference for v in params] != list(range(len(params))):
        raise BuildError("the plant's parameters must come first in its declaration")
    lines = [f"/* GENERATED by wingflap.fmus.native from {d.path.name}: do not edit. */",
             "#ifndef WINGFLAP_PLANT_LAYOUT_H", "#define WINGFLAP_PLANT_LAYOUT_H", "",
             f"#define PL_NPARAMS {len(params)}", f"#define PL_NINPUTS {len(ins)}",
             f"#define PL_NOUTPUTS {len(outs)}", "/* parameters, by position in the plant block */"]
    lines += [f"#define PL_{c_identifier(v.name)} {i}" for i, v in enumerate(params)]
    lines += ["/* inputs (columns of B, D) and outputs (rows of C, D) */"]
    lines += [f"#define PL_IN_{c_identifier(v.name)} {i}" for i, v in enumerate(ins)]
    lines += [f"#define PL_OUT_{c_identifier(v.name)} {i}" for i, v in enumerate(outs)]
    lines += ["", "#endif", ""]
    return "\n".join(lines)


# -------------------------------------------------------- modelDescription

def _fmt_number(x) -> str:
    return str(x) if isinstance(x, int) and not isinstance(x, bool) else repr(float(x))


def model_description_xml(model: str = decl.PLANT, sources: list[str] | None = None) -> str:
    """modelDescription.xml (FMI 2.0: co-simulation, and Model Exchange where the
    declaration says model_exchange = true) of ``model`` from its declaration."""
    d = decl.declaration(model)
    meta = d.model
    vs = d.variables
    if sources is None:
        sources = [p.name for p in source_files(model) if p.suffix == ".c"]
    root = etree.Element("fmiModelDescription", {
        "fmiVersion": "2.0",
        "modelName": meta["name"],
        "guid": meta["guid"],
        "description": meta["description"],
        "version": meta["version"],
        "generationTool": "wingflap.fmus.native",
        "variableNamingConvention": "structured",
        "numberOfEventIndicators": str(d.event_indicators if d.model_exchange else 0),
    })
    if d.model_exchange:
        # The same binary serves both interfaces (one modelIdentifier).  Nothing
        # is done in fmi2CompletedIntegratorStep: no step events.
        me = etree.SubElement(root, "ModelExchange", {
            "modelIdentifier": meta["name"],
            "needsExecutionTool": "false",
            "completedIntegratorStepNotNeeded": "true",
            "canBeInstantiatedOnlyOncePerProcess": "false",
            "canNotUseMemoryManagementFunctions": "false",
            "canGetAndSetFMUstate": "true",
            "canSerializeFMUstate": "true",
            "providesDirectionalDerivative": "false",
        })
        sf = etree.SubElement(me, "SourceFiles")
        for name in sources:
            etree.SubElement(sf, "File", name=name)
    cs = etree.SubElement(root, "CoSimulation", {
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
        "providesDirectionalDerivative": "false",
    })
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

    etree.SubElement(root, "DefaultExperiment", {
        "startTime": _fmt_number(meta.get("default_start", 0.0)),
        "stopTime": _fmt_number(meta.get("default_stop", 10.0)),
        "stepSize": _fmt_number(meta.get("default_step", 1e-3)),
    })

    mv = etree.SubElement(root, "ModelVariables")
    index_of = {v.name: i + 1 for i, v in enumerate(vs)}    # ModelVariables index, 1-based
    for v in vs:
        attrs = {"name": v.name, "valueReference": str(v.value_reference),
                 "description": v.description, "causality": v.causality,
                 "variability": v.variability}
        if v.causality == "parameter":
            attrs["initial"] = "exact"
        elif v.causality in ("output", "calculatedParameter", "local"):
            attrs["initial"] = "calculated"    # locals: the states (from parameters) and derivatives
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
            on_states = [] if v.name in states else \
                (list(v.depends_on_states) if v.depends_on_states is not None else states)
            deps = sorted(index[n] for n in v.dependencies(inputs) + on_states)
            etree.SubElement(outputs, "Unknown", index=str(index[v.name]),
                             dependencies=" ".join(str(i) for i in deps))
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
    initial = [v for v in vs if v.causality in ("output", "calculatedParameter")
               or v.name in states or v.derivative_of is not None]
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


# --------------------------------------------------------------------- docs

def docs_file(model: str) -> Path:
    """The docs page holding ``model``'s generated variables table."""
    return REPO / "docs" / ("fmu.md" if model == decl.PLANT else "controllers.md")


def variables_markdown(model: str = decl.PLANT, local: bool = False) -> str:
    """The interface table of ``model``'s docs, generated from the declaration
    (local: the Model Exchange states and derivatives instead of the interface)."""
    d = decl.declaration(model)
    rows = ["| vr | name | causality | variability | type | unit (SI) | display unit | start (SI) | paper (display) | check | description |",
            "|---:|---|---|---|---|---|---|---:|---:|---|---|"]
    for v in d.variables:
        if (v.causality == "local") != local:
            continue
        start = "" if v.start is None else (str(int(v.start)) if v.type == "Integer" else f"{v.start:.10g}")
        paper = "" if v.paper is None else f"{v.paper:g}"
        check = v.rule.requirement() or (v.check if v.check not in (None, "finite") else "")
        rows.append(f"| {v.value_reference} | `{v.name}` | {v.causality} | {v.variability} | {v.type} | "
                    f"{v.unit or '1'} | {v.display_unit or ''} | {start} | {paper} | {check.replace('|', '/')} | "
                    f"{v.description.replace('|', '/')} |")
    return "\n".join(rows) + "\n"


def update_docs(models=None) -> list[str]:
    """Rewrite the generated tables in the docs; the models whose table changed."""
    changed = []
    for model in models or available_models():
        path = docs_file(model)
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


# -------------------------------------------------------------------- build

def compile_binary(model: str, sources_dir: Path, out: Path, cc: str | None = None) -> None:
    """Compile every .c in sources_dir into the shared library out."""
    cc = cc or os.environ.get("CC", "cc")
    if not shutil.which(cc):
        raise BuildError(f"{model}: no C compiler {cc!r} on PATH (install gcc, or set CC)")
    c_files = sorted(str(p) for p in sources_dir.glob("*.c"))
    cmd = [cc, *CFLAGS, f"-I{sources_dir}", f"-I{fmi_headers_dir()}", *c_files, "-o", str(out), *LDLIBS]
    out.parent.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise BuildError(f"compiling {model} failed:\n{' '.join(cmd)}\n{r.stdout}{r.stderr}")


def stage(model: str, folder: Path) -> Path:
    """Write the unzipped FMU of ``model`` (sources, generated files, binary) into folder."""
    src = folder / "sources"
    src.mkdir(parents=True)
    for p in source_files(model):
        shutil.copy2(p, src / p.name)
    (src / "variables.h").write_text(variables_header(model))
    if uses_plant_layout(model):
        (src / "plant_layout.h").write_text(plant_layout_header())
    c_names = sorted(p.name for p in src.glob("*.c"))
    (src / "buildDescription.xml").write_text(build_description_xml(model, c_names))
    (folder / "modelDescription.xml").write_text(model_description_xml(model, c_names))
    compile_binary(model, src, folder / "binaries" / PLATFORM / f"{model}.so")
    return folder


def zip_folder(folder: Path, fmu: Path) -> None:
    """Zip an unzipped FMU with forward-slash paths, in a stable order."""
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zf:
        for p in sorted(folder.rglob("*")):
            if p.is_file():
                zf.write(p, p.relative_to(folder).as_posix())


def package_fmu(model: str, dist: Path, stage_into, tag: str = "build") -> Path:
    """dist/<model>.fmu from the folder stage_into(model, folder) fills: staged and
    zipped beside the target, then renamed onto it; its path."""
    dist = Path(dist)
    dist.mkdir(parents=True, exist_ok=True)
    fmu = dist / f"{model}.fmu"
    with tempfile.TemporaryDirectory(prefix=f"wingflap-{tag}-{model}-", dir=dist) as tmp:
        folder = stage_into(model, Path(tmp) / "fmu")
        part = Path(tmp) / fmu.name
        zip_folder(folder, part)
        os.replace(part, fmu)        # atomic: concurrent readers see old or new
    return fmu


def build_fmu(model: str, dist: Path) -> Path:
    """Build dist/<model>.fmu from the sources (always); its path."""
    return package_fmu(model, dist, stage)


def is_stale(fmu: Path, model: str = decl.PLANT) -> bool:
    """Missing, or older than any file it is built from."""
    if not fmu.is_file():
        return True
    built = fmu.stat().st_mtime
    return any(p.stat().st_mtime > built for p in generator_inputs(model))


def ensure_built(dist: Path, force: bool = False, models=None) -> dict:
    """{model: path} of the native FMUs in dist/, rebuilding only those that
    are missing or stale (or all, with force)."""
    out = {}
    for model in models or available_models():
        fmu = Path(dist) / f"{model}.fmu"
        if force or is_stale(fmu, model):
            build_fmu(model, Path(dist))
        out[model] = fmu
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m wingflap.fmus.native", description=__doc__)
    ap.add_argument("models", nargs="*", help=f"models to build (default: all of {', '.join(NATIVE_MODELS)})")
    ap.add_argument("--dist", type=Path, default=None)
    ap.add_argument("--force", action="store_true")
    ap.add_argument("--update-docs", action="store_true", help="rewrite the variables tables in docs/")
    args = ap.parse_args(argv)
    if args.update_docs:
        changed = update_docs(args.models or None)
        print("docs updated: " + (", ".join(changed) if changed else "none (up to date)"))
        return 0
    from wingflap.paths import dist_dir
    for model, path in ensure_built(args.dist or dist_dir(), force=args.force,
                                    models=args.models or None).items():
        print(f"{model:<16} {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
