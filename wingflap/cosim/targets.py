"""What a scenario key may name: its instances' settable variables.

The lowest piece of the scenario code (wingflap.cosim.scenario, .designs and
.variants import it): :class:`ScenarioError` and the look-ups that turn a
name (``"V"``, ``"plant.zeta_beta"``) into the (instance, variable) pairs it
sets, with the closest known name when there is none.
"""

from __future__ import annotations

PLANT_MODEL = "WingFlap"
SETTABLE = ("parameter", "input")
DICT_FILE = "<dict>"  # the "file" of a scenario built in Python


class ScenarioError(ValueError):
    """A bad scenario: ``file``, ``key`` (dotted path in the file) and ``message``."""

    def __init__(self, file, key: str, message: str):
        self.file, self.key, self.message = str(file), key, message
        where = f"{self.file}: {key}: " if key else f"{self.file}: "
        super().__init__(where + message)


def closest(name: str, names) -> str:
    from wingflap.cosim import format as _fmt  # pydantic: not on a sweep worker's path

    return _fmt.closest(name, names)


def split_name(qualified: str):
    """'plant.x[1]' -> ('plant', 'x[1]') (the instance name has no dot)."""
    inst, dot, var = qualified.partition(".")
    return inst, var


def settable(file, key, inst, var: str):
    """The VariableInfo of a parameter or input of an Instance (ScenarioError if not one)."""
    v = inst.model.variables.get(var)
    if v is None:
        raise ScenarioError(
            file,
            key,
            f"{inst.name} ({inst.model.model_name}) has no variable {var!r}{closest(var, inst.model.names(SETTABLE))}",
        )
    if v.causality not in SETTABLE:
        raise ScenarioError(
            file,
            key,
            f"{inst.name}.{var} is an {v.causality}, it cannot be set (only parameters and input start values)",
        )
    if v.variability == "constant":
        raise ScenarioError(file, key, f"{inst.name}.{var} is a constant")
    return v


def is_step(fmus: dict, name: str) -> bool:
    """'ctrl.step': an instance's own communication step (sweepable like a parameter)."""
    inst, var = split_name(name)
    return var == "step" and inst in fmus and "step" not in fmus[inst].model.variables


def targets(file, key, fmus: dict, name: str) -> list:
    """Instances a key applies to: 'inst.var' -> that one; 'var' -> every instance having it."""
    if is_step(fmus, name):
        return [split_name(name)]
    if "." in name:
        inst, var = split_name(name)
        if inst not in fmus:
            raise ScenarioError(file, key, f"no instance {inst!r}{closest(inst, fmus)}")
        settable(file, key, fmus[inst], var)
        return [(inst, var)]
    hits = [
        (i, name)
        for i, f in fmus.items()
        if name in f.model.variables and f.model.variables[name].causality in SETTABLE
    ]
    if not hits:
        every = {n for f in fmus.values() for n in f.model.names(SETTABLE)}
        raise ScenarioError(file, key, f"no FMU instance has a parameter {name!r}{closest(name, every)}")
    return hits


def safe_targets(file, fmus, name) -> set:
    """The targets of a name among these instances (none when its instance is absent)."""
    try:
        return set(targets(file, name, fmus, name))
    except ScenarioError:
        return set()


def unit_of(fmus: dict, name: str):
    """SI unit of a settable name (its first target; None: dimensionless)."""
    if is_step(fmus, name):
        return "s"
    inst, var = targets("", name, fmus, name)[0]
    return fmus[inst].model.variables[var].unit
