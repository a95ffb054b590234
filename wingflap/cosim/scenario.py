"""Scenarios: a file (TOML) or a dictionary built in Python -> a validated :class:`Scenario`.

A scenario names FMU instances, their parameters, the connections between
them, the time grid and what to record; optionally variants (``[[case]]``)
and a sweep (``[sweep]``).  The format is declared once in
:mod:`wingflap.cosim.format` (its keys, types and defaults; table in
``docs/scenarios.md``); this module checks what needs the FMUs (names,
causalities, units against each modelDescription.xml) before any FMU runs.
Every error is a :class:`ScenarioError` naming the file (or ``<dict>``), the
key and what is wrong, with the closest known name.

Split by job: wingflap.cosim.targets (ScenarioError, what a name sets),
.timegrid (segments, an FMU's own step), .designs (the sweep's points: grid,
random, lhs, sobol, a table), .variants (one concrete run resolved to SI).

API (stable, also used by wingflap.ssp.export, wingflap.report):
    load(path, dist=None, overrides=None, stop=None) -> Scenario      a file
    from_dict(data, file="<dict>", dist=None, overrides=None, stop=None) -> Scenario
    Scenario.variants() -> list[Scenario]   concrete runs (cases x sweep points)
    Scenario.fmus: {instance: Instance(path, parameters (SI), model, flavour, step)}
    Scenario.connections, .start, .stop, .segments [(until, step)], .record

Precedence of values in a run: shared [parameters] < [fmu.X.parameters] <
case parameters < sweep point < overrides (``--set``).  An override of a
swept parameter is refused (it would make every sweep point the same run).
"""

from __future__ import annotations

import os
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from wingflap import units as _units
from wingflap.cosim import designs as _designs
from wingflap.cosim import variants as _variants
from wingflap.cosim.designs import Sweep
from wingflap.cosim.recording import metric_settings, plot_settings, recorded, variable
from wingflap.cosim.targets import (  # noqa: F401
    DICT_FILE,
    PLANT_MODEL,
    SETTABLE,
    ScenarioError,
    closest,
    settable,
    split_name,
    targets,
    unit_of,
)
from wingflap.cosim.timegrid import _fmu_step, _segments, segment_steps, time_grid  # noqa: F401
from wingflap.cosim.variants import flutter_speed_for  # noqa: F401
from wingflap.fmi.info import (  # noqa: F401
    BinaryError,
    ModelInfo,
    VariableInfo,
    check_binary,
    model_info,
)

_closest = closest
_settable = settable
_targets = targets


# --------------------------------------------------------------- scenario model


@dataclass
class Instance:
    """One FMU instance: where it is, its parameters (name -> SI value), its interface."""

    name: str
    fmu: str  # as written in the file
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
    delay: int = 0  # whole communication steps of the sender (computational delay)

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
    parameters: dict = field(default_factory=dict)  # raw values, keys "var" or "inst.var"
    remove: tuple = ()


@dataclass
class Scenario:
    """A validated scenario. A *concrete* scenario (no cases, no sweep) is one run."""

    name: str
    file: Path
    description: str
    fmus: dict  # instance -> Instance (parameters resolved, SI)
    connections: list
    start: float
    stop: float
    segments: list  # [(until, step)], communication step per segment
    algorithm: str
    record: list  # "inst.var" names
    plot: dict
    metrics: dict
    plant: str | None  # instance the V_F values refer to
    shared: dict  # raw [parameters]
    raw_fmu_parameters: dict  # instance -> raw parameters as written
    cases: list = field(default_factory=list)
    sweep: Sweep | None = None
    overrides: dict = field(default_factory=dict)  # "var"/"inst.var" -> raw value (--set)
    label: str = ""  # of a variant
    case_label: str = ""
    sweep_value: float | None = None  # SI value of the (first) swept parameter (variants)
    sweep_text: str | None = None  # as written (one parameter), "V = .., P_m = .." (several)
    sweep_point: dict = field(default_factory=dict)  # swept name -> (SI value, as written)
    results: dict = field(default_factory=dict)  # [results]: store, record_interval
    V_F: float | None = None  # m/s, when the plant is known
    # the variants resolved (and so checked) at load; dataclasses.replace() drops it
    _variants: list | None = field(default=None, init=False, repr=False, compare=False)

    # ----------------------------------------------------------------- runs
    @property
    def is_concrete(self) -> bool:
        return not self.cases and self.sweep is None

    def variants(self) -> list:
        """Concrete runs: every case (or the base) x every sweep value."""
        if self.is_concrete:
            return [self]
        if self._variants is not None:
            return list(self._variants)
        cases = self.cases or [Case(label="")]
        points = self.sweep.points if self.sweep else [None]
        return [_variants.variant(self, case, point) for case in cases for point in points]

    def n_runs(self) -> int:
        """How many concrete runs (cases x sweep points), without resolving them."""
        return max(1, len(self.cases)) * (len(self.sweep.points) if self.sweep else 1)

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
            "name": self.name,
            "file": str(self.file),
            "label": self.label,
            "case": self.case_label,
            "description": self.description,
            "start": self.start,
            "stop": self.stop,
            "segments": [[u, h] for u, h in self.segments],
            "algorithm": self.algorithm,
            "V_F_m_s": self.V_F,
            "overrides": dict(self.overrides),
            "sweep": None
            if self.sweep is None and self.sweep_value is None
            else {
                "parameter": self.sweep.parameter if self.sweep else next(iter(self.sweep_point), None),
                "value": self.sweep_value,
                "text": self.sweep_text,
                "point": {k: {"value": si, "text": str(raw)} for k, (si, raw) in self.sweep_point.items()},
            },
            "fmus": {
                k: {"fmu": str(i.path), "flavour": i.flavour, "step": i.step, "parameters": i.parameters}
                for k, i in self.fmus.items()
            },
            "connections": [
                {"from": c.source, "to": c.target, "derivative": c.derivative, "delay": c.delay}
                for c in self.connections
            ],
            "record": list(self.record),
        }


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
        raise ScenarioError(
            file, key, f"unknown FMU {spec!r}{_closest(spec, known)} ({flavour} models: {', '.join(known)})"
        ) from None
    if not p.is_file():
        where = f" --dist {dist}" if dist else ""
        from wingflap.paths import REPO  # a checkout has build_fmu.py; an installed package, the command

        build = "python build_fmu.py" if (REPO / "build_fmu.py").is_file() else "wingflap build"
        raise ScenarioError(file, key, f"{p} does not exist: build it with `{build}{where}`")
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


def load(path, dist: Path | None = None, overrides: dict | None = None, stop: float | None = None) -> Scenario:
    """Read and validate a scenario file (see :func:`from_dict`)."""
    return from_dict(read_file(path), file=Path(path), dist=dist, overrides=overrides, stop=stop)


def from_dict(
    data, file=DICT_FILE, dist: Path | None = None, overrides: dict | None = None, stop: float | None = None
) -> Scenario:
    """Validate a scenario given as a dictionary (the file's tables as dicts and
    lists; or a ``scenario_format.ScenarioSpec``) and resolve it against the FMUs.

    dist: folder of built FMUs for model names (default: dist/; never built
    here: ``python build_fmu.py`` builds them); overrides: {key: value} like
    ``--set`` ("var" for a shared parameter, "inst.var", or "master.KEY");
    stop: override of the stop time (s).  Raises ScenarioError.
    """
    overrides = dict(overrides or {})
    master_over = {k[len("master.") :]: v for k, v in overrides.items() if k.startswith("master.")}
    value_over = {k: v for k, v in overrides.items() if not k.startswith("master.")}
    if master_over and isinstance(data, dict):
        data = dict(data, master=dict(data.get("master", {}), **master_over))
        if "step" in master_over:
            data["master"].pop("steps", None)
    from wingflap.cosim import parse as _parse  # pydantic: not on a sweep worker's path

    try:
        spec = _parse.parse(data)
    except _parse.FormatError as e:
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
    record = recorded(file, record_raw, fmus)
    plot = plot_settings(file, spec.plot, record, fmus)
    metrics = metric_settings(file, spec.metrics, fmus, connections, plant)
    cases = _cases(file, spec.case, fmus)
    sweep = _designs.build(file, spec.sweep, fmus, len(cases))
    if sweep is not None:
        for swept_name in sweep.names:
            swept = set(_targets(file, "sweep.parameter", fmus, swept_name))
            for k in value_over:
                if swept & set(_targets(file, f"--set {k}", fmus, k)):
                    raise ScenarioError(
                        file,
                        f"--set {k}",
                        f"{k} is a swept parameter ([sweep] {swept_name!r}): "
                        "--set would make every sweep point the same run; "
                        "drop --set or edit the sweep's values",
                    )

    sc = Scenario(
        name=name,
        file=Path(file) if str(file) != DICT_FILE else Path(DICT_FILE),
        description=spec.description,
        fmus=fmus,
        connections=connections,
        start=m.start,
        stop=stop_t,
        segments=segments,
        algorithm=m.algorithm,
        record=record,
        plot=plot,
        metrics=metrics,
        plant=plant,
        shared=dict(spec.parameters),
        raw_fmu_parameters=raw_params,
        cases=cases,
        sweep=sweep,
        overrides=value_over,
        results={"store": spec.results.store, "record_interval": spec.results.record_interval},
    )
    # Resolve the base now (and every variant): every value error shows at load time.
    every = None if sc.is_concrete else sc.variants()
    base = _variants.variant(sc, Case(label=""), None) if sc.is_concrete else every[0]
    sc.V_F = base.V_F
    sc.fmus = {k: replace(f, parameters=base.fmus[k].parameters if k in base.fmus else {}) for k, f in sc.fmus.items()}
    sc._variants = every  # resolved from the same values: the run needs not resolve them again
    return sc


# ------------------------------------------------------------ pieces of load


def _connections(file, specs, fmus) -> list:
    out = []
    for i, c in enumerate(specs):
        key = f"connection[{i}]"
        si, sv = variable(file, key + ".from", fmus, c.source)
        di, dv = variable(file, key + ".to", fmus, c.to)
        if sv.causality != "output":
            raise ScenarioError(
                file,
                key + ".from",
                f"{c.source} is an {sv.causality}, not an output: a connection goes from an output to an input",
            )
        if dv.causality != "input":
            raise ScenarioError(
                file,
                key + ".to",
                f"{c.to} is an {dv.causality}, not an input: a connection goes from an output to an input",
            )
        if si == di:
            raise ScenarioError(file, key, f"connects {si} to itself")
        if sv.type != "Real" or dv.type != "Real":
            raise ScenarioError(
                file, key, f"only Real connections are supported ({c.source} is {sv.type}, {c.to} is {dv.type})"
            )
        if sv.unit and dv.unit and not _units.compatible(sv.unit, dv.unit):
            raise ScenarioError(file, key, f"units differ: {c.source} is in {sv.unit}, {c.to} in {dv.unit}")
        der = c.derivative
        if der is not None:
            ri, rv = variable(file, key + ".derivative", fmus, der)
            if ri != si:
                raise ScenarioError(file, key + ".derivative", f"{der} must be an output of {si}, the source")
            if rv.causality != "output" or rv.type != "Real":
                raise ScenarioError(file, key + ".derivative", f"{der} is not a Real output")
            recv = fmus[di].model
            if recv.is_fmi3 and dv.name not in recv.input_derivative_vrs:
                raise ScenarioError(
                    file,
                    key + ".derivative",
                    f"{di} ({recv.model_name}, FMI 3.0) has no input der({dv.name}) to take the derivative of {c.to}",
                )
            if not recv.is_fmi3 and not recv.can_interpolate_inputs:
                raise ScenarioError(
                    file,
                    key + ".derivative",
                    f"{di} ({recv.model_name}) does not accept input derivatives (canInterpolateInputs=false)",
                )
            if c.delay:
                raise ScenarioError(file, key + ".delay", "a delayed connection cannot also pass a derivative")
        out.append(Connection(c.source, c.to, der, c.delay))
    return out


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


def __getattr__(name):  # ALGORITHMS stays importable from here without importing pydantic
    if name == "ALGORITHMS":
        from wingflap.cosim.format import ALGORITHMS

        return ALGORITHMS
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
