"""The plant's interface, read from its one declaration (``plant_variables.toml``).

The C variable table, modelDescription.xml, the Python model's defaults and the
docs table are all derived from what this module returns.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

DECLARATION = Path(__file__).with_name("plant_variables.toml")


@dataclass(frozen=True)
class Unit:
    """An SI unit with its base-unit exponents and an optional display unit.

    ``display_factor`` follows FMI 2.0: value_display = factor * value_SI.
    """

    name: str
    base: dict
    display_name: str | None = None
    display_factor: float | None = None


@dataclass(frozen=True)
class Variable:
    """One FMU variable. ``start`` is in SI (None for outputs)."""

    name: str
    value_reference: int
    causality: str
    variability: str
    type: str
    unit: str | None
    start: float | int | None
    description: str
    check: str | None = None
    paper: float | None = None
    depends_on_inputs: bool = False

    @property
    def display_unit(self) -> str | None:
        u = units().get(self.unit) if self.unit else None
        return u.display_name if u else None


@dataclass(frozen=True)
class Declaration:
    model: dict
    us_units: dict
    units: dict = field(default_factory=dict)
    variables: tuple = ()


def _si_value(expr: str, us: dict) -> float:
    """Evaluate a display unit's SI value written with ft, lbf, slug, pi."""
    names = dict(us, pi=math.pi)
    return float(eval(expr, {"__builtins__": {}}, names))  # trusted, repo file


@lru_cache(maxsize=None)
def declaration(path: str | None = None) -> Declaration:
    """Parse the declaration file (cached)."""
    p = Path(path) if path else DECLARATION
    with open(p, "rb") as f:
        raw = tomllib.load(f)
    us = raw["us_units"]
    unit_table = {}
    for name, spec in raw["units"].items():
        disp = spec.get("display")
        if disp:
            si = _si_value(disp["si"], us)
            unit_table[name] = Unit(name, dict(spec["base"]), disp["name"], 1.0 / si)
        else:
            unit_table[name] = Unit(name, dict(spec["base"]))
    variables = []
    for vr, v in enumerate(raw["variable"]):
        unit = v.get("unit")
        if unit is not None and unit not in unit_table:
            raise ValueError(f"{p}: variable {v['name']!r} has undeclared unit {unit!r}")
        causality = v["causality"]
        vtype = v.get("type", "Real")
        variability = v.get("variability", {"parameter": "fixed", "input": "continuous",
                                            "output": "continuous"}[causality])
        if vtype == "Integer" and variability == "continuous":
            variability = "discrete"
        start = v.get("start")
        if "paper" in v:
            if "start" in v:
                raise ValueError(f"{p}: variable {v['name']!r} gives both paper and start")
            factor = unit_table[unit].display_factor if unit else 1.0
            start = v["paper"] / (factor or 1.0)
        variables.append(Variable(
            name=v["name"], value_reference=vr, causality=causality,
            variability=variability, type=vtype, unit=unit, start=start,
            description=v["description"], check=v.get("check"), paper=v.get("paper"),
            depends_on_inputs=bool(v.get("depends_on_inputs", False))))
    return Declaration(raw["model"], us, unit_table, tuple(variables))


def variables() -> tuple:
    """All plant variables in value-reference order."""
    return declaration().variables


def units() -> dict:
    return declaration().units


def by_causality(causality: str) -> list:
    return [v for v in variables() if v.causality == causality]


def parameter_names() -> list:
    return [v.name for v in by_causality("parameter")]


def input_names() -> list:
    return [v.name for v in by_causality("input")]


def output_names() -> list:
    return [v.name for v in by_causality("output")]


def default_parameters() -> dict:
    """Parameter name -> SI default (Table 1 of the paper converted)."""
    return {v.name: v.start for v in by_causality("parameter")}


def us_units() -> dict:
    """SI value of ft, lbf and slug."""
    return dict(declaration().us_units)


def ft_per_s(speed_m_s: float) -> float:
    """Convert a speed from m/s to ft/s."""
    return speed_m_s / declaration().us_units["ft"]
