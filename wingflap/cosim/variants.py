"""One concrete run of a scenario: every value resolved to SI, in order of precedence

    shared [parameters] < [fmu.X.parameters] < case parameters < sweep point < overrides (--set)

``variant(scenario, case, point)`` (point: a tuple of raw values, one per swept
parameter, or None) is what Scenario.variants() returns for each case x point.
V_F is computed here for the plant's parameters of the run (cached: runs at
many speeds share one flutter search).
"""

from __future__ import annotations

import math
from dataclasses import replace
from functools import lru_cache

from wingflap import units as _units
from wingflap.cosim.targets import (
    PLANT_MODEL,
    ScenarioError,
    is_step,
    safe_targets,
    split_name,
    targets,
)
from wingflap.cosim.timegrid import _fmu_step

_targets = targets
_safe_targets = safe_targets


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


def variant(sc, case, point) -> object:
    """Resolve every value of one run (SI), in order of precedence:
    shared [parameters] < [fmu.X.parameters] < case parameters < sweep value < overrides."""
    file = sc.file
    fmus = {k: v for k, v in sc.fmus.items() if k not in case.remove}
    layers = [("parameters", sc.shared)]
    layers += [
        (f"fmu.{inst}.parameters", {f"{inst}.{k}": v for k, v in p.items()})
        for inst, p in sc.raw_fmu_parameters.items()
        if inst in fmus
    ]
    layers.append((f"case[{case.label}].parameters", case.parameters))
    steps = {}
    if point is not None:
        values = dict(zip(sc.sweep.names, point))
        steps = {n: values.pop(n) for n in list(values) if is_step(fmus, n)}
        layers.append(("sweep.values", values))
    layers.append(("--set", sc.overrides))
    assigned = {}  # (inst, var) -> (key, raw)
    by_case = set()  # targets the case itself sets
    for prefix, table in layers:
        for name, value in table.items():
            if prefix == "--set":
                key = f"--set {name}"
                targets = _safe_targets(file, fmus, name)  # its instance may be removed in this case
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
        except Exception as e:  # non-physical plant parameters, no flutter in range
            if relative:
                raise ScenarioError(file, relative[0][2], f"cannot compute V_F: {e}") from None
    for inst, var, key, value in relative:
        if plant is None:
            raise ScenarioError(
                file,
                key,
                f'{value!r} needs V_F but there is no single {PLANT_MODEL} instance (set [master] plant = "NAME")',
            )
        resolved[inst][var] = convert(key, inst, var, value, V_F)

    new_fmus = {k: replace(f, parameters=resolved[k]) for k, f in fmus.items()}
    for name, raw in steps.items():  # a swept communication step (multi-rate): checked as [fmu.X] step
        inst = split_name(name)[0]
        try:
            from wingflap.cosim import format as _fmt  # pydantic: not on a sweep worker's path

            h = _fmt._seconds(raw)
        except ValueError as e:
            raise ScenarioError(file, f"sweep.parameters.{name}", str(e)) from None
        new_fmus[inst] = replace(
            new_fmus[inst], step=_fmu_step(file, f"sweep.parameters.{name}", h, sc.start, sc.segments)
        )
    conns = [c for c in sc.connections if c.src[0] in new_fmus and c.dst[0] in new_fmus]
    driven = {}
    for c in conns:  # an input has one source (per run: cases may remove the other sources)
        if c.target in driven:
            where = f"case[{case.label}]" if case.label else "connection"
            raise ScenarioError(
                file,
                where,
                f"{c.target} is driven by both {driven[c.target]} and "
                f"{c.source}{' (remove one instance in each [[case]])' if not case.label else ''}",
            )
        driven[c.target] = c.source
    record = [q for q in sc.record if split_name(q)[0] in new_fmus]
    control = sc.metrics.get("control")
    metrics = dict(
        sc.metrics, control=control if control in record or (control and split_name(control)[0] in new_fmus) else None
    )
    if metrics["control"] and split_name(metrics["control"])[0] in new_fmus and metrics["control"] not in record:
        record.append(metrics["control"])
    swept = {}
    if point is not None:
        for name, raw in zip(sc.sweep.names, point):
            inst, var = _targets(file, "sweep.parameter", fmus, name)[0]
            swept[name] = (new_fmus[inst].step if is_step(fmus, name) else resolved[inst][var], raw)
    case_label = case.label
    if case_label and replaced:
        case_label += " [--set " + ", ".join(f"{o} = {sc.overrides[o]}" for o in replaced) + "]"
    parts = [p for p in (case_label, _sweep_label(sc, swept)) if p]
    label = ", ".join(parts)
    return replace(
        sc,
        fmus=new_fmus,
        connections=conns,
        record=record,
        metrics=metrics,
        cases=[],
        sweep=None,
        label=label,
        case_label=case.label,
        sweep_value=next(iter(swept.values()))[0] if swept else None,
        sweep_text=_sweep_text(swept),
        sweep_point=swept,
        V_F=V_F,
    )


def _sweep_text(swept: dict):
    """The point as written: the value itself for one parameter, 'V = .., P_m = ..' for several."""
    if not swept:
        return None
    if len(swept) == 1:
        return str(next(iter(swept.values()))[1])
    return ", ".join(f"{k} = {raw}" for k, (_, raw) in swept.items())


def _sweep_label(sc, swept: dict) -> str:
    """'V = 0.9 V_F, P_m = 0.5 lbf/ft': every swept value, by its label."""
    if not swept:
        return ""
    return ", ".join(
        f"{lab} = {raw}" if isinstance(raw, str) else f"{lab} = {si:g}"
        for lab, (si, raw) in zip(sc.sweep.labels, swept.values())
    )
