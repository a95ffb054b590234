"""Optional dependencies (pyproject.toml's extras) and the one line that names a missing one.

The core install (``pip install wingflap``) builds, runs, analyses flutter and checks
FMUs. What only some commands need is an extra; where such a library is imported,
:func:`require` turns an ImportError into :class:`MissingExtra`, whose message says
which extra to install, and the command line prints it and exits 2 (a usage error:
nothing ran). Base layer: imports nothing of wingflap.
"""

from __future__ import annotations

import importlib
import types

# extra -> the modules it provides (pyproject.toml [project.optional-dependencies])
EXTRAS = {
    "cluster": ("dask", "distributed"),
    "ssp": ("libcosimpy",),
    "report": ("jinja2", "threadpoolctl"),
    "pythonfmu": ("pythonfmu",),
    "store": ("pyarrow", "pandas", "xarray"),
}


class MissingExtra(ImportError):
    """An optional dependency is not installed; ``str()`` says which extra brings it."""

    def __init__(self, extra: str, module: str, what: str | None = None):
        self.extra, self.module, self.what = extra, module, what
        super().__init__(
            f"{what or 'this'} needs the {extra} extra: pip install 'wingflap[{extra}]' (no module named {module!r})"
        )

    def for_command(self, command: str) -> str:
        """The one line a command prints: ``wingflap report needs the report extra: pip install ...``."""
        return f"{command} needs the {self.extra} extra: pip install 'wingflap[{self.extra}]'"


def require(extra: str, *modules: str, what: str | None = None) -> list[types.ModuleType]:
    """Import ``modules`` (default: every module of ``extra``), or raise MissingExtra naming it.

    ``what`` says who needs it in the message (e.g. "a sweep on a Dask scheduler")."""
    if extra not in EXTRAS:
        raise ValueError(f"unknown extra {extra!r} (one of {', '.join(EXTRAS)})")
    out = []
    for name in modules or EXTRAS[extra]:
        try:
            out.append(importlib.import_module(name))
        except ImportError as e:
            missing = getattr(e, "name", None) or name
            raise MissingExtra(extra, missing, what) from None
    return out


def have(extra: str) -> bool:
    """Whether every module of ``extra`` can be imported (without importing it twice)."""
    import importlib.util

    return all(importlib.util.find_spec(name) is not None for name in EXTRAS[extra])
