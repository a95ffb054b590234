"""Scenarios: a file (TOML) or a dictionary built in Python -> a validated :class:`Scenario`.

A scenario names FMU instances, their parameters, the connections between
them, the time grid and what to record; optionally variants (``[[case]]``)
and a sweep (``[sweep]``).  The format is declared once in
:mod:`wingflap.cosim.format` (its keys, types and defaults; table in
``docs/scenarios.md``); this module checks what needs the FMUs (names,
causalities, units against each modelDescription.xml) before any FMU runs.
Every error is a :class:`ScenarioError` naming the file (or ``<dict>``), the
key and what is wrong, with the closest known name.

API (stable, also used by wingflap.ssp.export, wingflap.report):
    load(path, dist=None, overrides=None, stop=None) -> Scenario      a file
    from_dict(data, file="<dict>", dist=None, overrides=None, stop=None) -> Scenario
    Scenario.variants() -> list[Scenario]   concrete runs (cases x sweep points)
    Scenario.fmus: {instance: Instance(path, parameters (SI), model, flavour, step)}
    Scenario.connections, .start, .stop, .segments [(until, step)], .record

Precedence of values in a run: shared [parameters] < [fmu.X.parameters] <
case parameters < sweep value < overrides (``--set``).  An override of the
swept parameter is refused (it would make every sweep point the same run).
"""
from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path

import numpy as np

from wingflap.cosim import format as _fmt
from wingflap import units as _units
from wingflap.fmi.info import BinaryError, ModelInfo, VariableInfo, check_binary, model_info  # noqa: F401

PLANT_MODEL = "WingFlap"
ALGORITHMS = _fmt.ALGORITHMS
SETTABLE = ("parameter", "input")
DICT_FILE = "<dict>"          # the "file" of a scenario built in Python


class ScenarioError(ValueError):
    """A bad scenario: ``file``, ``key`` (dotted path in the file) and ``message``."""

    def __init__(self, file, key: str, message: str):
        self.file, self.key, self.message = str(file), key, message
        where = f"{self.file}: {key}: " if key else f"{self.file}: "
        super().__init__(where + message)


def _closest(name: str, names) -> str:
    return _fmt.closest(name, names)


# --------------------------------------------------------------- scenario model

@dataclass
class Instance:
    """One FMU instance: where it is, its parameters (name -> SI value), its interface."""

    name: str
    fmu: str                  # as written in the file
    path: Path
    model: ModelInfo
    parameters: dict = field(default_factory=dict)
    flavour: str = "native"
    step: float | None = None  # its communication step (s), a whole multiple of the
                               # master's; None: the master's (multi-rate, docs/scenarios.md)

    def ratio(self, base_step: float) -> int:
        """Its communication step in master steps (1 when it has none of its own)."""
        return 1 if self.step is None else int(round(self.step / base_step))


@dataclass(frozen=True)
class Connection:
    """``source`` output -> ``target`` input; optional ``derivative``: an output of
    the source instance holding d(source)/dt, passed with fmi2SetRealInputDerivatives."""

    source: str
    target: str
    derivative: str | None = None
    delay: int = 0            # whole communication steps of the sender (computational delay)

    @property
    def src(self):
        return split_name(self.source)

    @property
    def dst(self):
        return split_name(self.target)

    @property
    def der(self):
        return split_name(self.derivative) if self.derivative else None


@dataclass
class Case:
    label: str
    parameters: dict = field(default_factory=dict)   # raw values, keys "var" or "inst.var"
    remove: tuple = ()


@dataclass
class Sweep:
    parameter: str            # "var" (shared) or "inst.var"
    values: list              # raw values as written (numbers or strings)
    label: str = ""


@dataclass
class Scenario:
    """A validated scenario. A *concrete* scenario (no cases, no sweep) is one run."""

    name: str
    file: Path
    description: str
    fmus: dict                # instance -> Instance (parameters resolved, SI)
    connections: list
    start: float
    stop: float
    segments: list            # [(until, step)], communication step per segment
    algorithm: str
    record: list              # "inst.var" names
    plot: dict
    metrics: dict
    plant: str | None         # instance the V_F values refer to
    shared: dict              # raw [parameters]
    raw_fmu_parameters: dict  # instance -> raw parameters as written
    cases: list = field(default_factory=list)
    sweep: Sweep | None = None
    overrides: dict = field(default_factory=dict)   # "var"/"inst.var" -> raw value (--set)
    label: str = ""           # of a variant
    case_label: str = ""
    sweep_value: float | None = None    # SI value of the swept parameter (variants)
    sweep_text: str | None = None       # as written
    V_F: float | None = None            # m/s, when the plant is known

    # ----------------------------------------------------------------- runs
    @property
    def is_concrete(self) -> bool:
        return not self.cases and self.sweep is None

    def variants(self) -> list:
        """Concrete runs: every case (or the base) x every sweep value."""
        if self.is_concrete:
            return [self]
        cases = self.cases or [Case(label="")]
        values = self.sweep.values if self.sweep else [None]
        return [_variant(self, case, value) for case in cases for value in values]

    def time_grid(self) -> np.ndarray:
        """Communication points t_0 .. t_N (s): exact multiples of each segment's step."""
        return time_grid(self.start, self.segments)

    def title(self) -> str:
        """The figure title: [plot] title or the description, with the overrides applied."""
        base = self.plot.get("title") or self.description or self.name
        if self.overrides:
            base += " (--set " + ", ".join(f"{k} = {v}" for k, v in self.overrides.items()) + ")"
        return base

    def as_dict(self) -> dict:
        """JSON-able description (for the run summary)."""
        return {
            "name": self.name, "file": str(self.file), "label": self.label,
            "case": self.case_label, "description": self.description,
            "start": self.start, "stop": self.stop,
            "segments": [[u, h] for u, h in self.segments], "algorithm": self.algorithm,
            "V_F_m_s": self.V_F,
            "overrides": dict(self.overrides),
            "sweep": None if self.sweep is None and self.sweep_value is None else {
                "parameter": self.sweep.parameter if self.sweep else None,
                "value": self.sweep_value, "text": self.sweep_text},
            "fmus": {k: {"fmu": str(i.path), "flavour": i.flavour, "step": i.step,
                         "parameters": i.parameters} for k, i in self.fmus.items()},
            "connections": [{"from": c.source, "to": c.target, "derivative": c.derivative,
                             "delay": c.delay} for c in self.connections],
            "record": list(self.record),
        }


def split_name(qualified: str):
    """'plant.x[1]' -> ('plant', 'x[1]') (the instance name has no dot)."""
    inst, dot, var = qualified.partition(".")
    return inst, var


def segment_steps(start: float, segments) -> list:
    """Steps of each (until, h) segment from start (s): round((until - t0) / h)."""
    steps, t0 = [], start
    for until, h in segments:
        steps.append(int(round((until - t0) / h)))
        t0 = until
    return steps


def time_grid(start: float, segments) -> np.ndarray:
    """The communication points (s): each segment's steps, its last point exactly until."""
    pts = [np.array([start])]
    t0 = start
    for (until, h), n in zip(segments, segment_steps(start, segments)):
        pts.append(t0 + h * np.arange(1, n + 1))
        pts[-1][-1] = until
        t0 = until
    return np.concatenate(pts)


# ------------------------------------------------------------------- loading

def resolve_fmu(file, key: str, spec: str, dist: Path | None, flavour: str = "native") -> Path:
    """A model name (its FMU in dist/, of the flavour) or a path (relative to the
    scenario file).  Never builds: a missing FMU names the command that builds it."""
    from wingflap.fmus import build as _build

    if spec.endswith(".fmu") or "/" in spec or os.sep in spec:
        p = Path(spec).expanduser()
        if not p.is_absolute():
            base = Path(file).resolve().parent if str(file) != DICT_FILE else Path.cwd()
            p = base / p
        if not p.is_file():
            raise ScenarioError(file, key, f"no FMU file {p}")
        return p
    try:
        p = _build.fmu_path(spec, flavour, dist)
    except _build.UnknownFMU:
        known = _build.models(flavour)
        raise ScenarioError(file, key, f"unknown FMU {spec!r}{_closest(spec, known)} "
                            f"({flavour} models: {', '.join(known)})") from None
    if not p.is_file():
        where = f" --dist {dist}" if dist else ""
        raise ScenarioError(file, key, f"{p} does not exist: build it with `python build_fmu.py{where}`")
    return p


def read_file(path) -> dict:
    """The dictionary of a scenario file; ScenarioError (one line) if it is not one."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ScenarioError(path, "", "no such scenario file") from None
    except IsADirectoryError:
        raise ScenarioError(path, "", "is a folder, not a scenario file (give a .toml file)") from None
    except PermissionError:
        raise ScenarioError(path, "", "cannot be read (permission denied)") from None
    except UnicodeDecodeError as e:
        raise ScenarioError(path, "", f"not a TOML text file (not UTF-8: byte {e.start})") from None
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(path, "", f"bad TOML: {e}") from None


def load(path, dist: Path | None = None, overrides: dict | None = None,
         stop: float | None = None) -> Scenario:
    """Read and validate a scenario file (see :func:`from_dict`)."""
    return from_dict(read_file(path), file=Path(path), dist=dist, overrides=overrides, stop=stop)


def from_dict(data, file=DICT_FILE, dist: Path | None = None, overrides: dict | None = None,
              stop: float | None = None) -> Scenario:
    """Validate a scenario given as a dictionary (the file's tables as dicts and
    lists; or a ``scenario_format.ScenarioSpec``) and resolve it against the FMUs.

    dist: folder of built FMUs for model names (default: dist/; never built
    here: ``python build_fmu.py`` builds them); overrides: {key: value} like
    ``--set`` ("var" for a shared parameter, "inst.var", or "master.KEY");
    stop: override of the stop time (s).  Raises ScenarioError.
    """
    overrides = dict(overrides or {})
    master_over = {k[len("master."):]: v for k, v in overrides.items() if k.startswith("master.")}
    value_over = {k: v for k, v in overrides.items() if not k.startswith("master.")}
    if master_over and isinstance(data, dict):
        data = dict(data, master=dict(data.get("master", {}), **master_over))
        if "step" in master_over:
            data["master"].pop("steps", None)
    try:
        spec = _fmt.parse(data)
    except _fmt.FormatError as e:
        raise ScenarioError(file, e.key, e.message) from None
    name = spec.name or (Path(file).stem if str(file) != DICT_FILE else "scenario")
    m = spec.master
    segments, stop_t = _segments(file, m, stop)

    fmus, raw_params = {}, {}
    for inst, fs in spec.fmu.items():
        key = f"fmu.{inst}"
        p = resolve_fmu(file, key + ".fmu", fs.fmu, dist, fs.flavour)
        try:
            info = model_info(p)
        except Exception as e:
            raise ScenarioError(file, key + ".fmu", f"cannot read {p}: {e}") from None
        try:
            check_binary(p, info.model_identifier, info.fmi_version)
        except BinaryError as e:
            raise ScenarioError(file, key + ".fmu", str(e)) from None
        step = _fmu_step(file, key + ".step", fs.step, m.start, segments)
        fmus[inst] = Instance(inst, fs.fmu, p, info, flavour=fs.flavour, step=step)
        for var in fs.parameters:
            _settable(file, f"{key}.parameters.{var}", fmus[inst], var)
        raw_params[inst] = dict(fs.parameters)

    plant = m.plant
    if plant is not None and plant not in fmus:
        raise ScenarioError(file, "master.plant", f"no instance {plant!r}{_closest(plant, fmus)}")
    if plant is None:
        plants = [k for k, i in fmus.items() if i.model.model_name == PLANT_MODEL]
        plant = plants[0] if len(plants) == 1 else None

    for k in spec.parameters:
        _targets(file, f"parameters.{k}", fmus, k)
    for k in value_over:
        _targets(file, f"--set {k}", fmus, k)

    connections = _connections(file, spec.connection, fmus)
    record_raw = spec.record if spec.record is not None else (spec.output.record if spec.output else None)
    record = _record(file, record_raw, fmus)
    plot = _plot(file, spec.plot, record, fmus)
    metrics = _metrics(file, spec.metrics, fmus, connections, plant)
    cases = _cases(file, spec.case, fmus)
    sweep = _sweep(file, spec.sweep, fmus)
    if sweep is not None:
        swept = set(_targets(file, "sweep.parameter", fmus, sweep.parameter))
        for k in value_over:
            if swept & set(_targets(file, f"--set {k}", fmus, k)):
                raise ScenarioError(file, f"--set {k}", f"{k} is the swept parameter ([sweep] parameter = "
                                    f"{sweep.parameter!r}): --set would make every sweep point the same run; "
                                    "drop --set or edit the sweep's values")

    sc = Scenario(name=name, file=Path(file) if str(file) != DICT_FILE else Path(DICT_FILE),
                  description=spec.description, fmus=fmus, connections=connections, start=m.start,
                  stop=stop_t, segments=segments, algorithm=m.algorithm, record=record, plot=plot,
                  metrics=metrics, plant=plant, shared=dict(spec.parameters), raw_fmu_parameters=raw_params,
                  cases=cases, sweep=sweep, overrides=value_over)
    # Resolve the base now (and every variant): every value error shows at load time.
    base = _variant(sc, Case(label=""), None) if sc.is_concrete else sc.variants()[0]
    sc.V_F = base.V_F
    sc.fmus = {k: replace(f, parameters=base.fmus[k].parameters if k in base.fmus else {})
               for k, f in sc.fmus.items()}
    return sc


# ------------------------------------------------------------ pieces of load

def _segments(file, m: _fmt.MasterSpec, stop_override):
    """[(until, step)] from [master] step / steps and stop."""
    start, stop = m.start, m.stop
    if m.steps is not None:
        if not m.steps:
            raise ScenarioError(file, "master.steps", "expected a list of [until, step] pairs")
        segs = []
        for i, seg in enumerate(m.steps):
            k = f"master.steps[{i}]"
            if len(seg) != 2:
                raise ScenarioError(file, k, f"expected [until, step], got {seg!r}")
            until, h = seg
            if not h > 0:
                raise ScenarioError(file, k + "[1]", f"step must be > 0, got {h}")
            segs.append((until, h))
        if stop is None:
            stop = segs[-1][0]
    else:
        h = 1e-3 if m.step is None else m.step
        if not h > 0:
            raise ScenarioError(file, "master.step", f"step must be > 0, got {h}")
        if stop is None:
            raise ScenarioError(file, "master.stop", "missing (the end time of the run, s)")
        segs = [(stop, h)]
    if stop_override is not None:
        stop = float(stop_override)
    if not stop > start:
        raise ScenarioError(file, "master.stop", f"stop = {stop} s is not after start = {start} s")
    # cut or check the segments against stop
    out, t0 = [], start
    for i, (until, h) in enumerate(segs):
        k = f"master.steps[{i}]" if m.steps is not None else "master.stop"
        if until <= t0:
            raise ScenarioError(file, k, f"segment end {until} s is not after {t0} s")
        end = min(until, stop)
        n = (end - t0) / h
        if abs(n - round(n)) > 1e-6 * max(1.0, n) or round(n) < 1:
            if end < until:   # cut by --stop: round the cut down onto the grid
                end = t0 + max(1, math.floor(n + 1e-9)) * h
            else:
                raise ScenarioError(file, k, f"step {h} s does not divide the segment "
                                    f"[{t0}, {end}] s ({n:.6g} steps)")
        out.append((end, h))
        t0 = end
        if t0 >= stop:
            break
    if t0 < stop - 1e-12:
        raise ScenarioError(file, "master.stop", f"stop = {stop} s is after the last segment end {t0} s")
    return out, t0


def _fmu_step(file, key, h, start: float, segments) -> float | None:
    """An FMU's own communication step (s): a whole multiple of the master's step
    in every segment, and every segment a whole number of them (multi-rate)."""
    if h is None:
        return None
    if not h > 0:
        raise ScenarioError(file, key, f"must be > 0, got {h}")
    t0 = start
    for until, base in segments:
        r = h / base
        if abs(r - round(r)) > 1e-9 * max(1.0, r) or round(r) < 1:
            raise ScenarioError(file, key, f"step {h!r} s is not a whole multiple of the master's step "
                                f"{base!r} s ({r:.6g} master steps)")
        n = (until - t0) / h
        if abs(n - round(n)) > 1e-9 * max(1.0, n):
            raise ScenarioError(file, key, f"step {h!r} s does not divide the master's segment "
                                f"[{t0!r}, {until!r}] s ({n:.6g} steps)")
        t0 = until
    return h


def _settable(file, key, inst: Instance, var: str) -> VariableInfo:
    v = inst.model.variables.get(var)
    if v is None:
        raise ScenarioError(file, key, f"{inst.name} ({inst.model.model_name}) has no variable "
                            f"{var!r}{_closest(var, inst.model.names(SETTABLE))}")
    if v.causality not in SETTABLE:
        raise ScenarioError(file, key, f"{inst.name}.{var} is an {v.causality}, it cannot be set "
                            "(only parameters and input start values)")
    if v.variability == "constant":
        raise ScenarioError(file, key, f"{inst.name}.{var} is a constant")
    return v


def _targets(file, key, fmus: dict, name: str) -> list:
    """Instances a key applies to: 'inst.var' -> that one; 'var' -> every instance having it."""
    if "." in name:
        inst, var = split_name(name)
        if inst not in fmus:
            raise ScenarioError(file, key, f"no instance {inst!r}{_closest(inst, fmus)}")
        _settable(file, key, fmus[inst], var)
        return [(inst, var)]
    hits = [(i, name) for i, f in fmus.items()
            if name in f.model.variables and f.model.variables[name].causality in SETTABLE]
    if not hits:
        every = {n for f in fmus.values() for n in f.model.names(SETTABLE)}
        raise ScenarioError(file, key, f"no FMU instance has a parameter {name!r}{_closest(name, every)}")
    return hits


def _var(file, key, fmus, qualified: str) -> tuple:
    if not isinstance(qualified, str) or "." not in qualified:
        raise ScenarioError(file, key, f"expected \"instance.variable\", got {qualified!r}")
    inst, var = split_name(qualified)
    if inst not in fmus:
        raise ScenarioError(file, key, f"no instance {inst!r}{_closest(inst, fmus)}")
    info = fmus[inst].model.variables.get(var)
    if info is None:
        raise ScenarioError(file, key, f"{inst} ({fmus[inst].model.model_name}) has no variable "
                            f"{var!r}{_closest(var, fmus[inst].model.variables)}")
    return inst, info


def _connections(file, specs, fmus) -> list:
    out = []
    for i, c in enumerate(specs):
        key = f"connection[{i}]"
        si, sv = _var(file, key + ".from", fmus, c.source)
        di, dv = _var(file, key + ".to", fmus, c.to)
        if sv.causality != "output":
            raise ScenarioError(file, key + ".from", f"{c.source} is an {sv.causality}, not an output: "
                                "a connection goes from an output to an input")
        if dv.causality != "input":
            raise ScenarioError(file, key + ".to", f"{c.to} is an {dv.causality}, not an input: "
                                "a connection goes from an output to an input")
        if si == di:
            raise ScenarioError(file, key, f"connects {si} to itself")
        if sv.type != "Real" or dv.type != "Real":
            raise ScenarioError(file, key, f"only Real connections are supported "
                                f"({c.source} is {sv.type}, {c.to} is {dv.type})")
        if sv.unit and dv.unit and not _units.compatible(sv.unit, dv.unit):
            raise ScenarioError(file, key, f"units differ: {c.source} is in {sv.unit}, "
                                f"{c.to} in {dv.unit}")
        der = c.derivative
        if der is not None:
            ri, rv = _var(file, key + ".derivative", fmus, der)
            if ri != si:
                raise ScenarioError(file, key + ".derivative", f"{der} must be an output of {si}, the source")
            if rv.causality != "output" or rv.type != "Real":
                raise ScenarioError(file, key + ".derivative", f"{der} is not a Real output")
            recv = fmus[di].model
            if recv.is_fmi3 and dv.name not in recv.input_derivative_vrs:
                raise ScenarioError(file, key + ".derivative", f"{di} ({recv.model_name}, FMI 3.0) has no "
                                    f"input der({dv.name}) to take the derivative of {c.to}")
            if not recv.is_fmi3 and not recv.can_interpolate_inputs:
                raise ScenarioError(file, key + ".derivative", f"{di} ({recv.model_name}) "
                                    "does not accept input derivatives (canInterpolateInputs=false)")
            if c.delay:
                raise ScenarioError(file, key + ".delay", "a delayed connection cannot also pass a derivative")
        out.append(Connection(c.source, c.to, der, c.delay))
    return out


def _record(file, rec, fmus) -> list:
    if rec is None:   # default: every Real output of every instance
        return [f"{i}.{n}" for i, f in fmus.items() for n, v in f.model.variables.items()
                if v.causality == "output" and v.type == "Real"]
    if not rec:
        raise ScenarioError(file, "record", "expected a non-empty list of \"inst.var\" names")
    for j, q in enumerate(rec):
        inst, info = _var(file, f"record[{j}]", fmus, q)
        if info.type != "Real":
            raise ScenarioError(file, f"record[{j}]", f"{q} is {info.type}; only Real variables are recorded")
    if len(set(rec)) != len(rec):
        raise ScenarioError(file, "record", "a variable is listed twice")
    return list(rec)


def _plot(file, spec: _fmt.PlotSpec, record, fmus) -> dict:
    variables = spec.variables if spec.variables is not None else record[:4]
    for j, q in enumerate(variables):
        if q not in record:
            raise ScenarioError(file, f"plot.variables[{j}]", f"{q!r} is not recorded{_closest(q, record)}")
    for q, u in spec.units.items():
        if q not in record:
            raise ScenarioError(file, f"plot.units.{q}", f"{q!r} is not recorded{_closest(q, record)}")
        inst, var = split_name(q)
        si = fmus[inst].model.variables[var].unit
        try:
            _units.UREG.Quantity(1.0, _units.pint_unit(si)).to(_units.UREG.Unit(u))
        except Exception as e:
            raise ScenarioError(file, f"plot.units.{q}", f"cannot show {si or '1'} in {u!r}: {e}") from None
    return {"variables": list(variables), "units": dict(spec.units),
            "title": spec.title, "labels": dict(spec.labels)}


def _metrics(file, spec: _fmt.MetricsSpec, fmus, connections, plant) -> dict:
    control = spec.control
    if control is None and plant is not None:
        # default: the plant's control input, if something drives it
        q = f"{plant}.u"
        control = q if any(c.target == q for c in connections) else None
    if control is not None:
        _var(file, "metrics.control", fmus, control)
    return {"decay_fraction": float(spec.decay_fraction), "control": control}


def _cases(file, specs, fmus) -> list:
    out, labels = [], set()
    for i, c in enumerate(specs):
        key = f"case[{i}]"
        if c.label in labels:
            raise ScenarioError(file, key + ".label", f"label {c.label!r} used twice")
        labels.add(c.label)
        for j, r in enumerate(c.remove):
            if r not in fmus:
                raise ScenarioError(file, f"{key}.remove[{j}]", f"no instance {r!r}{_closest(r, fmus)}")
        for k in c.parameters:
            _targets(file, f"{key}.parameters.{k}", {n: f for n, f in fmus.items() if n not in c.remove}, k)
        out.append(Case(c.label, dict(c.parameters), tuple(c.remove)))
    return out


def _sweep(file, spec: _fmt.SweepSpec | None, fmus) -> Sweep | None:
    if spec is None:
        return None
    _targets(file, "sweep.parameter", fmus, spec.parameter)
    values = spec.values if spec.values is not None else _linspace(file, spec.start, spec.to, spec.num)
    return Sweep(spec.parameter, list(values), spec.label or spec.parameter)


def _linspace(file, lo, hi, num):
    """Evenly spaced raw values; 'k V_F' endpoints stay relative to V_F."""
    rel = _units.is_flutter_relative
    if rel(lo) != rel(hi):
        raise ScenarioError(file, "sweep", "from and to must both be relative to V_F or both not")
    if rel(lo):
        k0, k1 = (_units.to_si(x, None, V_F=1.0) for x in (lo, hi))
        return [f"{k:.12g} V_F" for k in np.linspace(k0, k1, num)]
    if isinstance(lo, str) or isinstance(hi, str):
        try:
            q0, q1 = _units.UREG.Quantity(lo), _units.UREG.Quantity(hi)
            q1 = q1.to(q0.units)
        except Exception as e:
            raise ScenarioError(file, "sweep", f"cannot read from/to: {e}") from None
        return [f"{x!r} {q0.units:~}" for x in np.linspace(q0.magnitude, q1.magnitude, num)]
    return [float(x) for x in np.linspace(float(lo), float(hi), num)]


# ----------------------------------------------------------------- variants

@lru_cache(maxsize=256)
def _flutter_cached(items: tuple) -> float:
    from wingflap.physics.flutter import flutter_speed
    return float(flutter_speed(dict(items)))


def flutter_speed_for(params: dict) -> float:
    """V_F (m/s, bending-torsion, wingflap.physics.flutter) for plant parameters (cached)."""
    from wingflap.physics import model
    p = model.parameters({k: v for k, v in params.items() if k in model.PARAMETER_NAMES})
    # V_F is the speed the search finds: the flight speed V is not an input of
    # it, so runs at many speeds share one search
    return _flutter_cached(tuple(sorted((k, v) for k, v in p.items() if k != "V")))


def _variant(sc: Scenario, case: Case, sweep_raw) -> Scenario:
    """Resolve every value of one run (SI), in order of precedence:
    shared [parameters] < [fmu.X.parameters] < case parameters < sweep value < overrides."""
    file = sc.file
    fmus = {k: v for k, v in sc.fmus.items() if k not in case.remove}
    layers = [("parameters", sc.shared)]
    layers += [(f"fmu.{inst}.parameters", {f"{inst}.{k}": v for k, v in p.items()})
               for inst, p in sc.raw_fmu_parameters.items() if inst in fmus]
    layers.append((f"case[{case.label}].parameters", case.parameters))
    if sweep_raw is not None:
        layers.append(("sweep.values", {sc.sweep.parameter: sweep_raw}))
    layers.append(("--set", sc.overrides))
    assigned = {}   # (inst, var) -> (key, raw)
    by_case = set()  # targets the case itself sets
    for prefix, table in layers:
        for name, value in table.items():
            if prefix == "--set":
                key = f"--set {name}"
                targets = _safe_targets(file, fmus, name)   # its instance may be removed in this case
            else:
                key = f"{prefix}.{split_name(name)[1] if prefix.startswith('fmu.') else name}"
                targets = _targets(file, key, fmus, name)
            for target in targets:
                assigned[target] = (key, value)
                if prefix.startswith("case["):
                    by_case.add(target)
    # overrides that replace a value the case sets itself: its label must say so
    replaced = [o for o in sc.overrides if _safe_targets(file, fmus, o) & by_case]

    def convert(key, inst, var, value, V_F):
        info = fmus[inst].model.variables[var]
        try:
            v = _units.to_si(value, info.unit, V_F=V_F)
        except _units.UnitError as e:
            raise ScenarioError(file, key, str(e)) from None
        if info.type in ("Integer", "Enumeration"):
            if isinstance(v, bool) or float(v) != int(v):
                raise ScenarioError(file, key, f"{inst}.{var} is an {info.type}, got {value!r}")
            return int(v)
        if info.type == "Boolean":
            if not isinstance(v, bool):
                raise ScenarioError(file, key, f"{inst}.{var} is a Boolean, got {value!r}")
            return v
        if info.type == "String":
            return str(value)
        if isinstance(v, bool):
            raise ScenarioError(file, key, f"{inst}.{var} is Real, got {value!r}")
        v = float(v)
        if not math.isfinite(v):
            raise ScenarioError(file, key, f"{inst}.{var} = {v} is not finite")
        return v

    resolved = {inst: {} for inst in fmus}
    relative = []
    for (inst, var), (key, value) in assigned.items():
        if _units.is_flutter_relative(value):
            relative.append((inst, var, key, value))
        else:
            resolved[inst][var] = convert(key, inst, var, value, None)
    V_F = None
    plant = sc.plant if sc.plant in fmus else None
    if plant is not None:
        try:
            V_F = flutter_speed_for(resolved[plant])
        except Exception as e:   # non-physical plant parameters, no flutter in range
            if relative:
                raise ScenarioError(file, relative[0][2], f"cannot compute V_F: {e}") from None
    for inst, var, key, value in relative:
        if plant is None:
            raise ScenarioError(file, key, f"{value!r} needs V_F but there is no single {PLANT_MODEL} "
                                "instance (set [master] plant = \"NAME\")")
        resolved[inst][var] = convert(key, inst, var, value, V_F)

    new_fmus = {k: replace(f, parameters=resolved[k]) for k, f in fmus.items()}
    conns = [c for c in sc.connections if c.src[0] in new_fmus and c.dst[0] in new_fmus]
    driven = {}
    for c in conns:   # an input has one source (per run: cases may remove the other sources)
        if c.target in driven:
            where = f"case[{case.label}]" if case.label else "connection"
            raise ScenarioError(file, where, f"{c.target} is driven by both {driven[c.target]} and "
                                f"{c.source}{' (remove one instance in each [[case]])' if not case.label else ''}")
        driven[c.target] = c.source
    record = [q for q in sc.record if split_name(q)[0] in new_fmus]
    control = sc.metrics.get("control")
    metrics = dict(sc.metrics, control=control if control in record or
                   (control and split_name(control)[0] in new_fmus) else None)
    if metrics["control"] and split_name(metrics["control"])[0] in new_fmus and metrics["control"] not in record:
        record.append(metrics["control"])
    sweep_si = None
    if sweep_raw is not None:
        inst, var = _targets(file, "sweep.parameter", fmus, sc.sweep.parameter)[0]
        sweep_si = resolved[inst][var]
    case_label = case.label
    if case_label and replaced:
        case_label += " [--set " + ", ".join(f"{o} = {sc.overrides[o]}" for o in replaced) + "]"
    parts = [p for p in (case_label, _sweep_label(sc, sweep_raw, sweep_si)) if p]
    label = ", ".join(parts)
    return replace(sc, fmus=new_fmus, connections=conns, record=record, metrics=metrics,
                   cases=[], sweep=None, label=label, case_label=case.label,
                   sweep_value=sweep_si,
                   sweep_text=None if sweep_raw is None else str(sweep_raw), V_F=V_F)


def _safe_targets(file, fmus, name) -> set:
    """The targets of a name among these instances (none when its instance is absent)."""
    try:
        return set(_targets(file, name, fmus, name))
    except ScenarioError:
        return set()


def _sweep_label(sc, raw, si):
    if raw is None:
        return ""
    return f"{sc.sweep.label} = {raw}" if isinstance(raw, str) else f"{sc.sweep.label} = {si:g}"
