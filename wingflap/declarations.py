"""The models' interfaces, read from their declarations (``fmu_src/<Model>/model.toml``).

A model is one folder of ``fmu_src/`` (wingflap.paths.FMU_SRC) holding its C
sources and its declaration ``model.toml``: models are discovered
(:func:`model_names`), there is no list of them to edit.  The folder's name is
the model's name (and its FMU's modelIdentifier).

One declaration per model; everything else is derived from it: the C variable
table, modelDescription.xml and the docs table of the native FMU
(``wingflap.fmus.native``), the Python model's defaults, the pythonfmu
flavour's variables.  ``fmu_src/common/units.toml`` is the one unit table of
all models.

The module-level functions without a ``model`` argument describe the plant
(``WingFlap``), as they always have.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

from wingflap.paths import DECLARATION_NAME, FMU_SRC, UNITS_NAME

MODELS_DIR = FMU_SRC  # one folder per model
UNITS_FILE = FMU_SRC / "common" / UNITS_NAME
PLANT = "WingFlap"
DECLARATION = FMU_SRC / PLANT / DECLARATION_NAME

CAUSALITIES = ("parameter", "calculatedParameter", "input", "output", "local")
CHECK_RULES = ("finite", "positive", "nonnegative", "interval", "choices", "custom")


class DeclarationError(ValueError):
    """A declaration file that does not describe a model; the message names file and variable."""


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
class Check:
    """A parameter's declared check: ``rule`` of CHECK_RULES (None: only finiteness).

    interval: ``lo``/``hi`` with ``lo_open``/``hi_open`` and the interval ``text``
    as written ("(-1, 1)"); choices: ``choices`` (values) with ``labels``;
    ``reason``: appended to the message in parentheses.
    """

    rule: str | None = None
    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    hi_open: bool = False
    text: str = ""
    choices: tuple = ()
    labels: tuple = ()
    reason: str = ""

    def requirement(self) -> str:
        """What the value must satisfy, as the error message says it ("must lie in (-1, 1)")."""
        if self.rule == "positive":
            return "must be > 0"
        if self.rule == "nonnegative":
            return "must be >= 0"
        if self.rule == "interval":
            s = f"must lie in {self.text}"
        elif self.rule == "choices":
            names = [f"{c} ({lab})" if lab else str(c) for c, lab in zip(self.choices, self.labels)]
            s = f"must be {names[0]} or {names[1]}" if len(names) == 2 else "must be one of " + ", ".join(names)
        else:
            return ""
        return f"{s} ({self.reason})" if self.reason else s

    def holds(self, x) -> bool:
        """Does a finite value satisfy the rule (custom rules: True, the model checks)?"""
        if self.rule == "positive":
            return x > 0
        if self.rule == "nonnegative":
            return x >= 0
        if self.rule == "interval":
            return ((x > self.lo) if self.lo_open else (x >= self.lo)) and (
                (x < self.hi) if self.hi_open else (x <= self.hi)
            )
        if self.rule == "choices":
            return x in self.choices
        return True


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
    check: str | None = None  # the rule's name (Check.rule)
    paper: float | None = None
    depends_on_inputs: bool = False  # outputs: depends on any input
    depends_on: tuple | None = None  # outputs: the inputs it depends on (None: all or none)
    rule: Check = field(default_factory=Check)
    model: str = PLANT
    # Model Exchange: a local variable that is the time derivative of the state
    # variable named here (the derivatives, in declaration order, are the
    # continuous states x[0..] of fmu_model.h)
    derivative_of: str | None = None
    # outputs of a model with continuous states: the states it depends on
    # (None: all of them, the safe statement)
    depends_on_states: tuple | None = None

    @property
    def display_unit(self) -> str | None:
        u = units().get(self.unit) if self.unit else None
        return u.display_name if u else None

    def dependencies(self, inputs: list) -> list:
        """Names of the inputs this output depends on."""
        if self.depends_on is not None:
            return list(self.depends_on)
        return list(inputs) if self.depends_on_inputs else []


@dataclass(frozen=True)
class Declaration:
    model: dict
    us_units: dict
    units: dict = field(default_factory=dict)
    variables: tuple = ()
    path: Path | None = None
    # [test]: settings the tests that run every model use (parameters, inputs
    # as [a, b] for a + b sin(omega t), tune = [name, value]); not part of the FMU
    test: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.model["name"]

    def by_causality(self, causality: str) -> list:
        return [v for v in self.variables if v.causality == causality]

    @property
    def model_exchange(self) -> bool:
        """Does the FMU provide Model Exchange too ([model] model_exchange = true)?"""
        return bool(self.model.get("model_exchange", False))

    @property
    def event_indicators(self) -> int:
        """Number of event indicators ([model] event_indicators, default 0)."""
        return int(self.model.get("event_indicators", 0))

    @property
    def derivatives(self) -> list:
        """The derivative variables (derivative_of set), in declaration order:
        the order of the continuous states x[0..] in the FMU."""
        return [v for v in self.variables if v.derivative_of is not None]

    @property
    def states(self) -> list:
        """The continuous-state variables, in the order of their derivatives."""
        return [self.variable(v.derivative_of) for v in self.derivatives]

    def variable(self, name: str) -> Variable:
        for v in self.variables:
            if v.name == name:
                return v
        raise KeyError(f"{self.name} has no variable {name!r}")

    @property
    def plant_block(self) -> int | None:
        """Value reference of the first plant parameter, for models that
        include the plant's parameters (LQR, MBB); None otherwise."""
        return 0 if self.model.get("plant_parameters") else None


def _si_value(expr: str, us: dict) -> float:
    """Evaluate a display unit's SI value written with ft, lbf, slug, pi."""
    names = dict(us, pi=math.pi)
    return float(eval(expr, {"__builtins__": {}}, names))  # trusted, repo file


@cache
def _unit_table(path: str) -> tuple:
    with open(path, "rb") as f:
        raw = tomllib.load(f)
    us = raw["us_units"]
    table = {}
    for name, spec in raw["units"].items():
        disp = spec.get("display")
        if disp:
            table[name] = Unit(name, dict(spec["base"]), disp["name"], 1.0 / _si_value(disp["si"], us))
        else:
            table[name] = Unit(name, dict(spec["base"]))
    return us, table


_INTERVAL = re.compile(r"^\s*([\(\[])\s*([^,]+?)\s*,\s*([^\]\)]+?)\s*([\)\]])\s*$")


def _parse_check(p, name, raw) -> Check:
    if raw is None or raw == "none":
        return Check()
    if isinstance(raw, str):
        if raw not in ("finite", "positive", "nonnegative", "custom"):
            raise DeclarationError(f"{p}: variable {name!r}: unknown check {raw!r} (one of {', '.join(CHECK_RULES)})")
        return Check(raw)
    if not isinstance(raw, dict):
        raise DeclarationError(f"{p}: variable {name!r}: check must be a rule name or a table")
    reason = raw.get("reason", "")
    if "interval" in raw:
        m = _INTERVAL.match(raw["interval"])
        if not m:
            raise DeclarationError(f"{p}: variable {name!r}: interval {raw['interval']!r} is not like '(-1, 1]'")
        return Check(
            "interval",
            float(m.group(2)),
            float(m.group(3)),
            m.group(1) == "(",
            m.group(4) == ")",
            raw["interval"].strip(),
            reason=reason,
        )
    if "choices" in raw:
        ch = raw["choices"]
        if isinstance(ch, dict):  # { 0 = "none", 1 = "pulse", ... }
            values = tuple(int(k) for k in ch)
            labels = tuple(str(v) for v in ch.values())
        else:
            values, labels = tuple(int(c) for c in ch), tuple("" for _ in ch)
        return Check("choices", choices=values, labels=labels, reason=reason)
    raise DeclarationError(f"{p}: variable {name!r}: check table needs 'interval' or 'choices'")


def _variables(p, raw_vars, unit_table, model_name, first_vr=0) -> list:
    out = []
    for i, v in enumerate(raw_vars):
        name = v["name"]
        unit = v.get("unit")
        if unit is not None and unit not in unit_table:
            raise DeclarationError(f"{p}: variable {name!r} has unit {unit!r}, which units.toml does not define")
        causality = v["causality"]
        if causality not in CAUSALITIES:
            raise DeclarationError(f"{p}: variable {name!r}: causality {causality!r} is not one of {CAUSALITIES}")
        vtype = v.get("type", "Real")
        default_var = {
            "parameter": "fixed",
            "calculatedParameter": "fixed",
            "input": "continuous",
            "output": "continuous",
            "local": "continuous",
        }[causality]
        variability = v.get("variability", default_var)
        if vtype == "Integer" and variability == "continuous":
            variability = "discrete"
        start = v.get("start")
        if "paper" in v:
            if "start" in v:
                raise DeclarationError(f"{p}: variable {name!r} gives both paper and start")
            factor = unit_table[unit].display_factor if unit else 1.0
            start = v["paper"] / (factor or 1.0)
        if causality in ("parameter", "input") and start is None:
            raise DeclarationError(f"{p}: {causality} {name!r} needs a start value")
        rule = _parse_check(p, name, v.get("check"))
        dep = v.get("depends_on")
        der = v.get("derivative_of")
        if der is not None and (causality != "local" or vtype != "Real"):
            raise DeclarationError(f"{p}: variable {name!r}: derivative_of needs a local Real variable")
        if causality == "local" and "start" in v:
            raise DeclarationError(f"{p}: local {name!r} is calculated by the model: no start value")
        dstates = v.get("depends_on_states")
        out.append(
            Variable(
                name=name,
                value_reference=first_vr + i,
                causality=causality,
                variability=variability,
                type=vtype,
                unit=unit,
                start=start,
                description=v["description"],
                check=rule.rule,
                paper=v.get("paper"),
                depends_on_inputs=bool(v.get("depends_on_inputs", False)) or bool(dep),
                depends_on=tuple(dep) if dep is not None else None,
                rule=rule,
                model=model_name,
                derivative_of=der,
                depends_on_states=tuple(dstates) if dstates is not None else None,
            )
        )
    return out


def declaration_file(model: str) -> Path:
    """Where ``model``'s declaration is: fmu_src/<model>/model.toml."""
    return MODELS_DIR / model / DECLARATION_NAME


def model_names() -> list:
    """Every declared model: the folders of fmu_src/ holding a model.toml, sorted."""
    return sorted(p.parent.name for p in MODELS_DIR.glob(f"*/{DECLARATION_NAME}"))


@cache
def declaration(model: str | None = None) -> Declaration:
    """The parsed declaration of ``model`` (default: the plant), cached.

    ``model`` is a model name (``"LQR"``) or a path to a declaration file."""
    if model is None:
        p = DECLARATION
    elif model.endswith(".toml") or "/" in model:
        p = Path(model)
    else:
        p = declaration_file(model)
    if not p.is_file():
        raise DeclarationError(f"no declaration {p} (models: {', '.join(model_names())})")
    with open(p, "rb") as f:
        raw = tomllib.load(f)
    us, unit_table = _unit_table(str(UNITS_FILE))
    if "model" not in raw or "name" not in raw["model"]:
        raise DeclarationError(f"{p}: no [model] name")
    meta = dict(raw["model"])
    name = meta["name"]
    if p.name == DECLARATION_NAME and p.parent.name != name:
        raise DeclarationError(
            f"{p}: [model] name = {name!r}, but the folder is {p.parent.name!r} "
            "(a model's folder is named as the model)"
        )
    variables = []
    if meta.get("plant_parameters"):
        # The plant's parameters first, at the plant's value references, with its
        # names, units, starts, checks and variability (a design on the plant).
        plant = declaration(PLANT)
        for v in plant.by_causality("parameter"):
            variables.append(
                Variable(**{**v.__dict__, "description": f"plant parameter: {v.description}", "model": name})
            )
    variables += _variables(p, raw.get("variable", []), unit_table, name, first_vr=len(variables))
    names = [v.name for v in variables]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise DeclarationError(f"{p}: variables declared twice: {sorted(dup)}")
    inputs = {v.name for v in variables if v.causality == "input"}
    for v in variables:
        for d in v.depends_on or ():
            if d not in inputs:
                raise DeclarationError(f"{p}: output {v.name!r} depends on {d!r}, which is not an input")
    _check_model_exchange(p, meta, variables)
    test = _check_test(p, raw.get("test", {}), variables)
    return Declaration(meta, us, unit_table, tuple(variables), p, test)


def _check_test(p, test: dict, variables: list) -> dict:
    """The [test] table: parameters and inputs it names exist with that causality."""
    by_name = {v.name: v for v in variables}
    unknown = set(test) - {"parameters", "inputs", "tune"}
    if unknown:
        raise DeclarationError(f"{p}: [test] has unknown keys {sorted(unknown)} (parameters, inputs, tune)")
    for key, causality in (("parameters", "parameter"), ("inputs", "input")):
        for name, value in test.get(key, {}).items():
            if name not in by_name or by_name[name].causality != causality:
                raise DeclarationError(f"{p}: [test] {key} names {name!r}, which is not a declared {causality}")
            if key == "inputs" and (not isinstance(value, list) or len(value) != 2):
                raise DeclarationError(f"{p}: [test] inputs.{name} must be [a, b] (a + b sin(omega t))")
    tune = test.get("tune")
    if tune is not None and (
        not isinstance(tune, list)
        or len(tune) != 2
        or tune[0] not in by_name
        or by_name[tune[0]].variability != "tunable"
    ):
        raise DeclarationError(f"{p}: [test] tune must be [name, value] of a tunable parameter, got {tune!r}")
    return dict(test)


def _check_model_exchange(p, meta: dict, variables: list) -> None:
    """The Model Exchange part of a declaration: each derivative names a distinct
    Real continuous state variable; states and event indicators only with
    model_exchange = true; depends_on_states names states."""
    by_name = {v.name: v for v in variables}
    ders = [v for v in variables if v.derivative_of is not None]
    states = []
    for v in ders:
        s = by_name.get(v.derivative_of)
        if s is None:
            raise DeclarationError(f"{p}: {v.name!r} is the derivative of {v.derivative_of!r}, which is not declared")
        if s.type != "Real" or s.variability != "continuous" or s.causality not in ("local", "output"):
            raise DeclarationError(f"{p}: state {s.name!r} (of {v.name!r}) must be a continuous Real local or output")
        if s.name in states:
            raise DeclarationError(f"{p}: state {s.name!r} has two derivatives")
        states.append(s.name)
    nz = meta.get("event_indicators", 0)
    if not isinstance(nz, int) or isinstance(nz, bool) or nz < 0:
        raise DeclarationError(f"{p}: [model] event_indicators = {nz!r} must be an integer >= 0")
    if not meta.get("model_exchange") and (ders or nz):
        raise DeclarationError(f"{p}: continuous states or event indicators need [model] model_exchange = true")
    for v in variables:
        if v.depends_on_states is None:
            continue
        if v.causality != "output":
            raise DeclarationError(f"{p}: {v.name!r}: depends_on_states is for outputs")
        for s in v.depends_on_states:
            if s not in states:
                raise DeclarationError(f"{p}: output {v.name!r} depends on {s!r}, which is not a continuous state")


# ------------------------------------------------------- the plant (defaults)


def variables(model: str | None = None) -> tuple:
    """All variables of a model (default: the plant) in value-reference order."""
    return declaration(model).variables


def units() -> dict:
    """The unit table (units.toml): name -> Unit."""
    return _unit_table(str(UNITS_FILE))[1]


def by_causality(causality: str, model: str | None = None) -> list:
    return [v for v in variables(model) if v.causality == causality]


def parameter_names(model: str | None = None) -> list:
    return [v.name for v in by_causality("parameter", model)]


def input_names(model: str | None = None) -> list:
    return [v.name for v in by_causality("input", model)]


def output_names(model: str | None = None) -> list:
    return [v.name for v in by_causality("output", model)]


def default_parameters(model: str | None = None) -> dict:
    """Parameter name -> SI default (for the plant: Table 1 of the paper converted)."""
    return {v.name: v.start for v in by_causality("parameter", model)}


def us_units() -> dict:
    """SI value of ft, lbf and slug."""
    return dict(_unit_table(str(UNITS_FILE))[0])


def ft_per_s(speed_m_s: float) -> float:
    """Convert a speed from m/s to ft/s."""
    return speed_m_s / us_units()["ft"]
