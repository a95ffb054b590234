"""A scenario dictionary validated against the format (:mod:`wingflap.cosim.format`),
pydantic's first error worded as one ``FormatError``: the dotted key in the file
(``connection[2].delay``) and one line saying what is wrong, with the closest known
name for a misspelt key.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ValidationError

from wingflap.cosim.format import ScenarioSpec, closest


class FormatError(ValueError):
    """The first problem of a scenario dictionary: ``key`` (dotted) and ``message``."""

    def __init__(self, key: str, message: str):
        self.key, self.message = key, message
        super().__init__(f"{key}: {message}" if key else message)


def _key(loc) -> str:
    """A pydantic location as the dotted key of the file: connection[2].from."""
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else ("." if out else "") + str(part)
    return out


def _inner(annotation):
    """(the model class inside an annotation, whether it sits in a dict's values)."""
    import typing

    if typing.get_origin(annotation) is dict:
        return _inner(typing.get_args(annotation)[1])[0], True
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation, False
    for a in typing.get_args(annotation):  # Optional[...], list[...]
        inner, in_dict = _inner(a)
        if inner is not None:
            return inner, in_dict
    return None, False


def _model_at(loc):
    """The table (pydantic model class) at a location of the file; None if not a table."""
    model, skip_key = ScenarioSpec, False
    for part in loc:
        if model is None:
            return None
        if isinstance(part, int):
            continue
        if skip_key:  # a dict key (an instance name): stay on its value's model
            skip_key = False
            continue
        field = _field(model, part)
        if field is None:
            return None
        model, skip_key = _inner(field.annotation)
    return None if skip_key else model


def _field(model, name):
    """A model's field by name or alias."""
    f = model.model_fields.get(name)
    return f if f is not None else next((f for f in model.model_fields.values() if f.alias == name), None)


def _field_names(model) -> list:
    return [f.alias or n for n, f in model.model_fields.items() if n != "output"]


def _translate(e: ValidationError) -> FormatError:
    err = e.errors()[0]
    loc, kind, value = tuple(err["loc"]), err["type"], err.get("input")
    # dict[str, FmuSpec] puts the instance name into loc: keep it in the key
    key = _key(loc)
    if kind == "extra_forbidden":
        parent = _model_at(loc[:-1])
        names = _field_names(parent) if parent else []
        return FormatError(
            key, f"unknown key{closest(loc[-1], names)}" + (f" (known: {', '.join(names)})" if names else "")
        )
    if kind == "missing":
        parent = _model_at(loc[:-1])
        field = _field(parent, loc[-1]) if parent else None
        what = f" ({field.description})" if field is not None and field.description else ""
        if loc == ("fmu",):
            return FormatError(key, 'no FMU instances: add [fmu.NAME] tables with fmu = "WingFlap"')
        return FormatError(key, f"missing{what}")
    if kind == "literal_error":
        expected = err.get("ctx", {}).get("expected", "")
        return FormatError(key, f"{value!r} is not one of {expected.replace(chr(39), '')}")
    if kind in ("value_error", "assertion_error"):
        msg = str(err.get("ctx", {}).get("error", err["msg"]))
        # a model-level check names its own key: "values: expected ..." -> sweep.values
        head, sep, rest = msg.partition(": ")
        parent = _model_at(loc)
        if sep and parent is not None and head in _field_names(parent):
            return FormatError(_key(loc + (head,)), rest)
        return FormatError(key, msg)
    expected = {
        "string_type": "a string",
        "int_type": "an integer",
        "float_type": "a number",
        "bool_type": "true or false",
        "list_type": "a list",
        "dict_type": "a table",
        "model_type": "a table",
        "model_attributes_type": "a table",
    }.get(kind)
    if expected is None and kind.endswith("_type"):
        expected = kind[:-5].replace("_", " ")
    if kind.startswith("int_") and kind != "int_type":
        expected = "an integer"
    return FormatError(key, f"expected {expected or err['msg']}, got {value!r}")


def parse(raw: Any) -> ScenarioSpec:
    """The validated ScenarioSpec of a scenario dictionary (FormatError on the first problem)."""
    if isinstance(raw, ScenarioSpec):
        return raw
    if not isinstance(raw, dict):
        raise FormatError("", f"expected a table of scenario keys, got {type(raw).__name__}")
    if not raw:
        raise FormatError("", "the scenario is empty: it needs [master] stop = ... and [fmu.NAME] tables")
    try:
        return ScenarioSpec.model_validate(raw)
    except ValidationError as e:
        raise _translate(e) from None
