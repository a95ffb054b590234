"""What a scenario records, plots and measures ([record], [plot], [metrics]),
checked against its FMUs' variables: every error names the file and key.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from wingflap import units as _units

if TYPE_CHECKING:  # annotations only: pydantic is not on a sweep worker's path
    from wingflap.cosim import format as _fmt
from wingflap.cosim.targets import ScenarioError, closest, split_name

_closest = closest


def variable(file, key, fmus, qualified: str) -> tuple:
    if not isinstance(qualified, str) or "." not in qualified:
        raise ScenarioError(file, key, f'expected "instance.variable", got {qualified!r}')
    inst, var = split_name(qualified)
    if inst not in fmus:
        raise ScenarioError(file, key, f"no instance {inst!r}{_closest(inst, fmus)}")
    info = fmus[inst].model.variables.get(var)
    if info is None:
        raise ScenarioError(
            file,
            key,
            f"{inst} ({fmus[inst].model.model_name}) has no variable "
            f"{var!r}{_closest(var, fmus[inst].model.variables)}",
        )
    return inst, info


def recorded(file, rec, fmus) -> list:
    if rec is None:  # default: every Real output of every instance
        return [
            f"{i}.{n}"
            for i, f in fmus.items()
            for n, v in f.model.variables.items()
            if v.causality == "output" and v.type == "Real"
        ]
    if not rec:
        raise ScenarioError(file, "record", 'expected a non-empty list of "inst.var" names')
    for j, q in enumerate(rec):
        inst, info = variable(file, f"record[{j}]", fmus, q)
        if info.type != "Real":
            raise ScenarioError(file, f"record[{j}]", f"{q} is {info.type}; only Real variables are recorded")
    if len(set(rec)) != len(rec):
        raise ScenarioError(file, "record", "a variable is listed twice")
    return list(rec)


def plot_settings(file, spec: _fmt.PlotSpec, record, fmus) -> dict:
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
    return {
        "variables": list(variables),
        "units": dict(spec.units),
        "title": spec.title,
        "labels": dict(spec.labels),
        "map": spec.map,
        "boundary": spec.boundary,
    }


def metric_settings(file, spec: _fmt.MetricsSpec, fmus, connections, plant) -> dict:
    control = spec.control
    if control is None and plant is not None:
        # default: the plant's control input, if something drives it
        q = f"{plant}.u"
        control = q if any(c.target == q for c in connections) else None
    if control is not None:
        variable(file, "metrics.control", fmus, control)
    return {"decay_fraction": float(spec.decay_fraction), "control": control}
