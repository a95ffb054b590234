"""The scenario format, declared once (pydantic models): the keys, their types,
defaults and the checks that need no FMU.

A scenario file (TOML) and a scenario built in Python (``wingflap.cosim.scenario.from_dict``)
are the same nested dictionary; both are validated here first, then against
the FMUs by :mod:`wingflap.cosim.scenario`.  Errors come out as ``(key, message)``:
the dotted key in the file (``connection[2].delay``) and one line saying what is
wrong, with the closest known name for a misspelt key (:mod:`wingflap.cosim.parse`
validates and words the errors).  ``keys_markdown()`` is the table of docs/scenarios.md.
"""

from __future__ import annotations

import difflib
import math
from typing import Annotated, Any, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, field_validator, model_validator

from wingflap import units as _units
from wingflap.paths import FLAVOURS as _BUILT_FLAVOURS

ALGORITHMS = ("gauss-seidel", "jacobi")
FLAVOURS = tuple(_BUILT_FLAVOURS)  # what build_fmu.py makes


def closest(name: str, names) -> str:
    """'; closest: a, b' for the names like ``name`` ('' if none is close)."""
    near = difflib.get_close_matches(str(name), [str(n) for n in names], n=4, cutoff=0.5)
    return f"; closest: {', '.join(near)}" if near else ""


# ----------------------------------------------------------------- value types


def _seconds(value):
    """A time: a number (s) or a string with a unit ('10 ms')."""
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise ValueError(f"expected a time in s (a number or e.g. '10 ms'), got {value!r}")
    if isinstance(value, str):
        try:
            value = _units.to_si(value, "s")
        except _units.UnitError as e:
            raise ValueError(f"expected a time in s (a number or e.g. '10 ms'): {e}") from None
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"must be finite, got {value}")
    return value


Time = Annotated[float, BeforeValidator(_seconds)]


def _value(value):
    """A parameter value as written: a number, a Boolean, or a string with a unit or relative to V_F."""
    if not isinstance(value, (bool, int, float, str)):
        raise ValueError(f"expected a number, true/false or a string such as '1.02 V_F', got {value!r}")
    return value


Value = Annotated[Any, BeforeValidator(_value)]


class _Table(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, populate_by_name=True, frozen=True)


# ----------------------------------------------------------------- the tables


class MasterSpec(_Table):
    """[master]: the time grid and the algorithm."""

    start: Time = Field(0.0, description="start time (s)")
    stop: Time | None = Field(None, description="the end time of the run (s); default with steps: the last until")
    step: Time | None = Field(None, description="communication step of the master (s); default 1 ms")
    steps: list[list[Time]] | None = Field(None, description="a schedule of [until, step] segments instead of one step")
    algorithm: Literal[ALGORITHMS] = Field(
        "gauss-seidel", description="gauss-seidel (receivers see their senders' values of the step) or jacobi"
    )
    plant: str | None = Field(None, description="the instance V_F refers to (default: the one WingFlap)")

    @model_validator(mode="after")
    def _step_or_steps(self):
        if self.steps is not None and self.step is not None:
            raise ValueError("give either step or steps, not both")
        return self


class FmuSpec(_Table):
    """[fmu.NAME]: one FMU instance."""

    fmu: str = Field(
        description='the model name in dist/ (e.g. "WingFlap") or a path to a .fmu (relative to the scenario file)'
    )
    flavour: Literal[FLAVOURS] = Field(
        "native",
        description="which build of a model name: native (C, FMI 2.0, default), pythonfmu "
        "(the laws in Python), or fmi3 (the native models as FMI 3.0 FMUs)",
    )
    parameters: dict[str, Value] = Field(default_factory=dict, description="parameter and input start values")
    step: Time | None = Field(
        None,
        description="its own communication step (s), a whole multiple of the "
        "master's (multi-rate); default: the master's",
    )

    @field_validator("fmu")
    def _not_empty(cls, v):
        if not v:
            raise ValueError("expected a model name or a path to a .fmu, got ''")
        return v


class ConnectionSpec(_Table):
    """[[connection]]: an output to an input."""

    source: str = Field(alias="from", description='an output, "instance.variable"')
    to: str = Field(description='an input, "instance.variable" (one source per input and run)')
    derivative: str | None = Field(
        None, description="an output of the source holding d(from)/dt (first-order hold: fmi2SetRealInputDerivatives)"
    )
    delay: int = Field(0, description="whole communication steps of the sender (a computational delay)")

    @field_validator("delay")
    def _delay(cls, v):
        if v < 0:
            raise ValueError(f"must be a whole number of the sender's steps >= 0, got {v!r}")
        return v


class CaseSpec(_Table):
    """[[case]]: a variant of the base scenario."""

    label: str = Field(description='its name in legends and file names, label = "..."')
    parameters: dict[str, Value] = Field(default_factory=dict, description='"inst.var" or shared names')
    remove: list[str] = Field(default_factory=list, description="instances left out of this case")

    @field_validator("label")
    def _label(cls, v):
        if not v:
            raise ValueError('each case needs a label = "..."')
        return v


DESIGNS = ("grid", "random", "lhs", "sobol")
MAX_RUNS = 100_000  # default sweep.max_runs: a typo in num should not start a week of runs


class SweptSpec(_Table):
    """[sweep.parameters] NAME = {...}: one swept parameter."""

    values: list[Value] | None = Field(None, description="its values (grid only)")
    start: Value | None = Field(None, alias="from", description="lower end of its range")
    to: Value | None = Field(None, description="upper end of its range (>= from)")
    num: int | None = Field(None, description="evenly spaced values from..to (grid, >= 2)")
    label: str | None = Field(None, description="its name in labels and columns (default: the parameter)")

    @model_validator(mode="after")
    def _values_or_range(self):
        if self.values is not None:
            if not self.values:
                raise ValueError("values: expected a non-empty list")
            if self.start is not None or self.to is not None or self.num is not None:
                raise ValueError("values: give values = [...] or from and to, not both")
        elif self.start is None or self.to is None:
            raise ValueError("give values = [...] or from and to (and num for a grid)")
        elif self.num is not None and self.num < 2:
            raise ValueError(f"num: must be an integer >= 2, got {self.num!r}")
        nums = [x for x in (self.start, self.to) if isinstance(x, (int, float)) and not isinstance(x, bool)]
        if len(nums) == 2 and nums[1] < nums[0]:
            raise ValueError(f"to: {self.to!r} is below from = {self.start!r} (a range goes from low to high)")
        return self


class SweepSpec(_Table):
    """[sweep]: one parameter over values, several (grid or a sampling design), or a table of points."""

    parameter: str | None = Field(
        None, description='one swept parameter: a shared name or "inst.var" (or [sweep.parameters] for several)'
    )
    values: list[Value] | None = Field(None, description="its values (or from, to, num)")
    start: Value | None = Field(None, alias="from", description="first value of an evenly spaced sweep")
    to: Value | None = Field(None, description="last value of an evenly spaced sweep")
    num: int | None = Field(None, description="number of evenly spaced values (>= 2)")
    label: str | None = Field(None, description="its name in labels (default: the parameter)")
    design: Literal[DESIGNS] = Field(
        "grid",
        description="grid (every combination), or random, lhs, sobol (scipy.stats.qmc: samples points in the ranges)",
    )
    parameters: dict[str, SweptSpec] | None = Field(
        None, description="several swept parameters: NAME = { from = ..., to = ..., num = N } or { values = [...] }"
    )
    points: list[dict[str, Value]] | None = Field(
        None, description='an explicit table of points: [{ V = "0.9 V_F", "ctrl.step" = "5 ms" }, ...]'
    )
    samples: int | None = Field(None, description="number of points of a random, lhs or sobol design")
    seed: int = Field(0, description="seed of a random, lhs or sobol design (same seed, same points)")
    max_runs: int = Field(MAX_RUNS, description="refuse a scenario with more runs (cases x points) than this")

    @model_validator(mode="after")
    def _one_form(self):
        one = self.parameter is not None
        given = [
            k
            for k, v in (
                ("parameter", one),
                ("parameters", self.parameters is not None),
                ("points", self.points is not None),
            )
            if v
        ]
        if len(given) != 1:
            raise ValueError(
                'give one of parameter = "NAME" (with values or from, to, num), '
                "[sweep.parameters] or points = [...]" + (f" (got {', '.join(given)})" if given else "")
            )
        if one:
            if self.values is not None:
                if not self.values:
                    raise ValueError("values: expected a non-empty list")
            elif None in (self.start, self.to, self.num):
                raise ValueError("give values = [...] or from, to and num")
            elif self.num < 2:
                raise ValueError(f"num: must be an integer >= 2, got {self.num!r}")
        else:
            for k in ("values", "start", "to", "num", "label"):
                if getattr(self, k) is not None:
                    name = {"start": "from"}.get(k, k)
                    raise ValueError(
                        f'{name}: belongs to the one-parameter form (parameter = "NAME"); '
                        "with several, give it per parameter"
                    )
        if self.parameters is not None and not self.parameters:
            raise ValueError("parameters: expected at least one swept parameter")
        if self.points is not None:
            if not self.points:
                raise ValueError("points: expected a non-empty list of tables")
            names = list(self.points[0])
            for k, p in enumerate(self.points):
                if not p or set(p) != set(names):
                    raise ValueError(
                        f"points: point {k} sets {sorted(p)}, point 0 sets {sorted(names)}: "
                        "every point sets the same parameters"
                    )
        sampled = self.design != "grid"
        if self.points is not None and sampled:
            raise ValueError(f"design: {self.design!r} samples ranges; a table of points is run as given (drop design)")
        if sampled and self.samples is None:
            raise ValueError(f"samples: missing (the number of points of the {self.design} design)")
        if not sampled and self.samples is not None:
            raise ValueError('samples: only for design = "random", "lhs" or "sobol"')
        if self.samples is not None and self.samples < 1:
            raise ValueError(f"samples: must be an integer >= 1, got {self.samples!r}")
        if self.max_runs < 1:
            raise ValueError(f"max_runs: must be an integer >= 1, got {self.max_runs!r}")
        return self


class PlotSpec(_Table):
    """[plot]: the figure of a run or of the variants overlaid."""

    variables: list[str] | None = Field(None, description="one panel each (default: the first 4 recorded)")
    units: dict[str, str] = Field(default_factory=dict, description="display unit per variable (pint)")
    title: str = Field("", description="figure title (default: the description)")
    labels: dict[str, str] = Field(default_factory=dict, description="axis label per variable")
    map: str | None = Field(
        None,
        description="the summary column a sweep's map shows, without its unit "
        "(default: the tail ratio of the first plotted variable)",
    )
    boundary: float | None = Field(
        None,
        description="the level of the map drawn as its boundary "
        "(default 0.999 for a tail ratio: the peak is in the last quarter)",
    )


class MetricsSpec(_Table):
    """[metrics]: what the summaries compute."""

    decay_fraction: float = Field(0.1, description="decay time threshold, a fraction of the peak, in (0, 1)")
    control: str | None = Field(
        None, description="the control signal for peak u and energy (default: the plant's u when something drives it)"
    )

    @field_validator("decay_fraction", mode="before")
    def _fraction(cls, v):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v < 1:
            raise ValueError(f"must lie in (0, 1), got {v!r}")
        return float(v)


STORES = ("auto", "files", "parquet")
STORE_AUTO_RUNS = 64  # "auto": the Parquet store above this many runs, else a CSV + JSON per run


class ResultsSpec(_Table):
    """[results]: how a results folder stores the runs."""

    store: Literal[STORES] = Field(
        "auto",
        description=f"files (a CSV + JSON per run), parquet (summary.parquet + histories.parquet) "
        f"or auto (parquet above {STORE_AUTO_RUNS} runs)",
    )
    record_interval: int | Time | None = Field(
        None,
        description='store every N-th communication point (an integer) or one per interval ("5 ms"); '
        "metrics use every point",
    )

    @field_validator("record_interval", mode="before")
    def _interval(cls, v):
        if isinstance(v, bool):
            raise ValueError(f"expected an integer number of steps or a time such as '5 ms', got {v!r}")
        if isinstance(v, int):
            if v < 1:
                raise ValueError(f"must be a whole number of steps >= 1, got {v!r}")
            return v
        t = _seconds(v)
        if not t > 0:
            raise ValueError(f"must be > 0, got {v!r}")
        return t


class OutputSpec(_Table):
    """[output] (old place of record)."""

    record: list[str] | None = None


class ScenarioSpec(_Table):
    """A scenario: the top level of the file."""

    name: str | None = Field(None, description="the results folder name (default: the file name)")
    description: str = Field("", description="one line; the default figure title")
    record: list[str] | None = Field(None, description="recorded variables (default: every Real output)")
    master: MasterSpec = Field(default_factory=MasterSpec, description="[master] table")
    parameters: dict[str, Value] = Field(
        default_factory=dict, description="shared: set in every instance that has the name"
    )
    fmu: dict[str, FmuSpec] = Field(description='the FMU instances: [fmu.NAME] tables with fmu = "WingFlap"')
    connection: list[ConnectionSpec] = Field(default_factory=list, description="[[connection]] tables")
    case: list[CaseSpec] = Field(default_factory=list, description="[[case]] tables")
    sweep: SweepSpec | None = Field(None, description="[sweep] table")
    plot: PlotSpec = Field(default_factory=PlotSpec, description="[plot] table")
    metrics: MetricsSpec = Field(default_factory=MetricsSpec, description="[metrics] table")
    results: ResultsSpec = Field(default_factory=ResultsSpec, description="[results] table")
    output: OutputSpec | None = Field(None, description="old place of record")

    @field_validator("name")
    def _name(cls, v):
        if v is not None and (not v or "/" in v):
            raise ValueError(f"expected a non-empty name without '/', got {v!r}")
        return v

    @field_validator("fmu")
    def _some_fmu(cls, v):
        if not v:
            raise ValueError('no FMU instances: add [fmu.NAME] tables with fmu = "WingFlap"')
        for inst in v:
            if "." in inst or not inst:
                raise ValueError(f"instance name {inst!r}: an instance name must not contain '.'")
        return v


# ----------------------------------------------------------------- docs


def keys_markdown() -> str:
    """The table of every key of the format (docs/scenarios.md)."""
    rows = ["| key | default | meaning |", "|---|---|---|"]
    tables = [
        ("", ScenarioSpec),
        ("master.", MasterSpec),
        ("fmu.NAME.", FmuSpec),
        ("connection[].", ConnectionSpec),
        ("case[].", CaseSpec),
        ("sweep.", SweepSpec),
        ("sweep.parameters.NAME.", SweptSpec),
        ("plot.", PlotSpec),
        ("metrics.", MetricsSpec),
        ("results.", ResultsSpec),
    ]
    for prefix, model in tables:
        for name, f in model.model_fields.items():
            if model is ScenarioSpec and name == "output":
                continue
            default = (
                "required"
                if f.is_required()
                else ("" if f.default is None or f.default_factory is not None else f"`{f.default!r}`")
            )
            rows.append(f"| `{prefix}{f.alias or name}` | {default} | {f.description or ''} |")
    return "\n".join(rows) + "\n"
