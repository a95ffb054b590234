"""Values with units in scenario files: ``"457 ft/s"``, ``"1 lbf/ft"``, ``"1.02 V_F"``.

Everything inside the toolkit is SI. A scenario value is either a plain number
(taken to be in the SI unit the receiving FMU variable declares) or a string
that pint parses, converted here once into that SI unit. ``"<k> V_F"`` (also
``"V_F"``, ``"k*V_F"``) means k times the computed flutter speed, in m/s.

FMI unit names (``"N.m/m"``, ``"N/m2"``, ``"kg/m3"``) are turned into pint
expressions by :func:`fmi_to_pint`: ``.`` is a product, a trailing integer an
exponent. Angles: pint treats ``rad`` as dimensionless, so ``"3 deg"`` goes
into a ``rad`` variable as 0.05236.
"""

from __future__ import annotations

import math
import re
import threading
from functools import cache, lru_cache

_registry = None
_registry_lock = threading.Lock()


def registry():
    """The one pint registry of the process, made on first use: pint's import and the
    registry take ~0.5 s, which a sweep worker running concrete (SI) variants never
    needs. Made under a lock: two threads of a Dask worker reading units at once must
    not make two registries (pint refuses to mix their quantities). pint's US
    definitions (ft, lbf, slug) are the exact NIST ones, the same as
    plant_variables.toml's [us_units]."""
    global _registry
    if _registry is None:
        with _registry_lock:
            if _registry is None:
                import pint

                _registry = pint.UnitRegistry()
    return _registry


def __getattr__(name):  # UREG stays the registry's public name (PEP 562: made when first read)
    if name == "UREG":
        return registry()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


_V_F = re.compile(r"^\s*(?P<k>[-+]?(\d+(\.\d*)?|\.\d+)([eE][-+]?\d+)?)?\s*\*?\s*V_F\s*$")


class UnitError(ValueError):
    """A value that cannot be read or converted; the message says why."""


def fmi_to_pint(unit: str | None) -> str:
    """An FMI/SI unit name as a pint expression: 'N.m/m2' -> 'N*m/m**2'; None/'' -> '1'."""
    if not unit or unit.strip() in ("1", "-"):
        return "1"
    expr = re.sub(r"(?<=[A-Za-z])\.(?=[A-Za-z])", "*", unit.strip())
    expr = re.sub(r"(?<=[A-Za-z])(\d+)", r"**\1", expr)
    return expr


@cache
def pint_unit(unit: str | None):
    """The pint unit for an FMI unit name (cached); UnitError if pint does not know it."""
    try:
        return registry().Unit(fmi_to_pint(unit))
    except Exception as e:  # pint raises several error types
        raise UnitError(f"unknown unit {unit!r} ({e})") from None


def compatible(unit_a: str | None, unit_b: str | None) -> bool:
    """True if a value in unit_a can be passed unchanged to a variable in unit_b.

    Same dimension AND a conversion factor of 1 (the master never rescales).
    """
    try:
        a, b = pint_unit(unit_a), pint_unit(unit_b)
    except UnitError:
        return (unit_a or "") == (unit_b or "")
    if a.dimensionality != b.dimensionality:
        return False
    return math.isclose(registry().Quantity(1.0, a).to(b).magnitude, 1.0, rel_tol=1e-12)


def is_flutter_relative(value) -> bool:
    """True for strings like '1.02 V_F'."""
    return isinstance(value, str) and _V_F.match(value) is not None


def to_si(value, unit: str | None = None, V_F: float | None = None):
    """Convert a scenario value to the SI unit ``unit`` (an FMI unit name).

    value: int/float/bool (already SI, returned unchanged), or a string with a
    unit ("457 ft/s") or relative to the flutter speed ("1.02 V_F"; V_F in m/s
    must then be given, and ``unit`` must be a speed).
    """
    if isinstance(value, bool) or isinstance(value, (int, float)):
        return value
    if not isinstance(value, str):
        raise UnitError(f"expected a number or a string with a unit, got {type(value).__name__} {value!r}")
    return _str_to_si(value, unit, V_F)


@lru_cache(maxsize=4096)
def _str_to_si(value: str, unit: str | None, V_F: float | None) -> float:
    """to_si of a string (cached: every variant of a sweep converts the same strings
    again, and pint's parser was most of the time it took to resolve one)."""
    m = _V_F.match(value)
    if m:
        if V_F is None:
            raise UnitError(f"{value!r} is relative to the flutter speed V_F, which is not known here")
        if unit is not None and pint_unit(unit).dimensionality != registry().Unit("m/s").dimensionality:
            raise UnitError(f"{value!r} is a speed but the variable's unit is {unit!r}")
        k = float(m.group("k")) if m.group("k") else 1.0
        return k * V_F
    try:
        q = registry().Quantity(value)
    except Exception as e:
        raise UnitError(f"cannot read {value!r} as a number with a unit ({e})") from None
    target = pint_unit(unit)
    if not isinstance(q, registry().Quantity):  # pint returns a plain number for "2.5"
        return float(q)
    import pint  # imported by registry() above

    try:
        return float(q.to(target).magnitude)
    except pint.DimensionalityError:
        raise UnitError(
            f"{value!r} has dimension {q.dimensionality}, the variable's unit "
            f"{unit or '1'!r} has {target.dimensionality}"
        ) from None


# ------------------------------------------------------------ the display policy


def unit_label(unit: str | None) -> str:
    """How a unit is written beside a number: the FMI name, '1' for dimensionless."""
    return unit if unit else "1"


def display(si_unit: str | None, shown: str | None = None) -> tuple:
    """(factor, label) to show a value in SI unit ``si_unit`` as ``shown``.

    The one unit policy of everything a person reads (terminal lines, summary
    tables, every plot): a variable is shown in the unit its scenario's
    [plot] units names for it, else in SI; the unit is always written beside
    it.  value_shown = factor * value_SI.  Files for programs (time-history CSV,
    run JSON) stay SI, their headers naming the SI unit.
    """
    if not shown:
        return 1.0, unit_label(si_unit)
    f = registry().Quantity(1.0, pint_unit(si_unit)).to(registry().Unit(shown)).magnitude
    return float(f), shown
