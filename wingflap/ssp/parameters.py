"""The parameter sets of an exported SSP: one named set that every SSP tool applies.

What SSP 1.0 says (SystemStructureDescription.xsd, TParameterBindings): a component
may have several ``ssd:ParameterBinding``; *all* are applied, a later one winning
over an earlier one for the same parameter, before the FMU enters initialisation
mode. The ``name`` of an ``ssv:ParameterSet`` is required but carries no meaning.

What the tools do (read in their sources):
- libcosim 0.11 (``ssp_loader.cpp``): the set it runs by default (``""``, the one
  ``cosim_ssp_fixed_step_execution_create`` and so libcosimpy use) holds the *first*
  binding of each component; further bindings are ignored unless a set is named.
- ecos 0.7 (``ssp_loader.cpp``, ``simulation.cpp``): bindings are grouped by set
  *name* across all components, and only the set named at start-up is applied
  (``init(parameter_set=...)``, ``ecos simulate --parameterSet``); with none named,
  nothing is applied, silently.

So the export writes exactly one binding per component, all sets named
:data:`PARAMETER_SET`: the standard (all bindings), libcosim (the first) and ecos
(the named set, across components) then apply the same values. A set per component
with its own name (what the export wrote before) makes ecos apply one component's
values at most. The name is that of libcosim's own SSP example (``initialValues``).
Values are inline (``ssd:ParameterValues``): both read inline sets and ``.ssv`` files.
"""

from __future__ import annotations

import math
from pathlib import Path

from wingflap.ssp.base import SSD_NS, SSV_NS, SspError, read_ssd

PARAMETER_SET = "initialValues"


def value_text(vtype: str, value) -> str:
    """A parameter value as SSP writes it (xs:double, xs:int, xs:boolean, string);
    floats with ``repr``: they round-trip exactly."""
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


def add_parameter_binding(element, comp, variables: dict, name: str = PARAMETER_SET) -> None:
    """Append the one ``ssd:ParameterBindings`` of ``comp`` (its parameters, SI) to its
    ``ssd:Component`` element; ``variables``: {name: fmpy ModelVariable} of its FMU."""
    from lxml import etree

    binding = etree.SubElement(
        etree.SubElement(element, f"{{{SSD_NS}}}ParameterBindings"), f"{{{SSD_NS}}}ParameterBinding"
    )
    pset = etree.SubElement(
        etree.SubElement(binding, f"{{{SSD_NS}}}ParameterValues"), f"{{{SSV_NS}}}ParameterSet", version="1.0", name=name
    )
    params = etree.SubElement(pset, f"{{{SSV_NS}}}Parameters")
    fmu = Path(comp.fmu).name
    for pname, value in comp.parameters.items():
        v = variables.get(pname)
        if v is None:
            raise SspError(f"component {comp.name!r}: FMU {fmu} has no variable {pname!r} to set")
        if v.causality not in ("parameter", "input"):
            raise SspError(
                f"component {comp.name!r}: {pname!r} is an {v.causality}, not a parameter or input; it cannot be set"
            )
        try:
            text = value_text(v.type, value)
        except (TypeError, ValueError) as e:
            raise SspError(f"component {comp.name!r}: parameter {pname!r}: {e}") from None
        etree.SubElement(
            etree.SubElement(params, f"{{{SSV_NS}}}Parameter", name=pname), f"{{{SSV_NS}}}{v.type}", value=text
        )


def parameter_sets(path: Path) -> dict:
    """{set name: {component: {parameter: value text}}} of an SSP's inline sets, in
    binding order (what ecos groups by name; libcosim takes each component's first)."""
    out = {}
    for comp in read_ssd(path).iter(f"{{{SSD_NS}}}Component"):
        for pset in comp.iterfind(
            f"{{{SSD_NS}}}ParameterBindings/{{{SSD_NS}}}ParameterBinding/"
            f"{{{SSD_NS}}}ParameterValues/{{{SSV_NS}}}ParameterSet"
        ):
            values = out.setdefault(pset.get("name"), {}).setdefault(comp.get("name"), {})
            for p in pset.iterfind(f"{{{SSV_NS}}}Parameters/{{{SSV_NS}}}Parameter"):
                typed = p[0]
                values[p.get("name")] = typed.get("value")
    return out


def the_parameter_set(path: Path) -> str | None:
    """The name of the one parameter set of an SSP (None: it has none); an SspError if
    it has several names (ecos would apply only one of them)."""
    names = list(parameter_sets(path))
    if len(names) > 1:
        raise SspError(
            f"{path}: {len(names)} parameter set names ({', '.join(map(repr, names))}); ecos "
            "applies one: name it (parameter_set=...)"
        )
    return names[0] if names else None
