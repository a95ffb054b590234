"""Run an SSP archive in ecos (PyPI ``ecospy``, the Vico engine; needs libtbb12).

ecos applies one *named* parameter set at start-up and nothing when none is named
(wingflap.ssp.parameters): :func:`load_ecos` names the archive's one set. Its
fixed-step master is Jacobi (every instance steps from t_k, then the connections
transfer), like libcosim's; it ignores osp:StepSizeHint (every component steps at
the base step), so a multi-rate archive runs single-rate there. Variables are
addressed ``instance::variable``.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from wingflap.ssp.parameters import parameter_sets, the_parameter_set
from wingflap.ssp.ssd import SspError, step_count

if TYPE_CHECKING:
    import numpy as np


def _ecos():
    try:
        import ecospy
    except (ImportError, OSError) as e:  # OSError: libecosc.so cannot load (libtbb12 missing)
        raise SspError(
            f"ecos is not usable here (pip install ecospy; its library needs Debian's libtbb12): {e}"
        ) from None
    return ecospy


def load_ecos(path: Path, step: float, parameter_set: str | None = None):
    """An initialised ecos simulation of an SSP archive with a fixed step (s), the
    archive's parameter set applied (``parameter_set``: that one of its sets; a name
    the archive does not have is refused, where ecos would silently apply nothing)."""
    ecospy = _ecos()
    path = Path(path)
    if not path.exists():
        raise SspError(f"no SSP at {path}")
    name = parameter_set if parameter_set is not None else the_parameter_set(path)
    names = list(parameter_sets(path))
    if parameter_set is not None and parameter_set not in names:
        # ecos itself would apply nothing and run the FMUs' defaults, silently
        raise SspError(f"{path} has no parameter set {parameter_set!r} (has: {', '.join(map(repr, names)) or 'none'})")
    ecospy.EcosLib.set_log_level("err")
    try:
        sim = ecospy.EcosSimulation(ssp_path=str(path.resolve()), step_size=float(step))
    except Exception as e:  # ecospy raises a bare Exception with the library's message
        raise SspError(f"ecos could not load {path}: {e}") from None
    from wingflap.ssp.ssd import default_experiment

    if not sim.init(default_experiment(path)[0], name):
        sim.free()
        raise SspError(f"ecos could not initialise {path}: {ecospy.EcosLib.get_last_error()}")
    return sim


def run_ssp_ecos(path: Path, step: float, stop: float, outputs, parameter_set: str | None = None) -> np.ndarray:
    """Run an SSP in ecos's fixed-step (Jacobi) master from its start to ``stop``.

    Same arguments and result as wingflap.ssp.libcosim.run_ssp_libcosim: an array
    (N+1, 1 + len(outputs)), time (s) then each output, one row per communication
    point (after initialisation, then after each step).
    """
    import numpy as np

    outputs = list(outputs)
    _, n_steps = step_count(path, step, stop)
    sim = load_ecos(path, step, parameter_set)
    try:
        ids = []
        for name in outputs:
            inst, _, var = name.partition(".")
            ident = f"{inst}::{var}"
            try:
                sim.get_real(ident)
            except Exception as e:
                raise SspError(f"output {name!r}: ecos has no Real variable {ident!r} in {path}: {e}") from None
            ids.append(ident)
        result = np.empty((n_steps + 1, 1 + len(ids)))
        get = sim.get_real
        result[0] = [sim.get_time()] + [get(i) for i in ids]
        for k in range(1, n_steps + 1):
            sim.step(1)
            result[k] = [sim.get_time()] + [get(i) for i in ids]
        sim.terminate()
    finally:
        sim.free()
    return result
