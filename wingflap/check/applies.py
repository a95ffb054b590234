"""What an FMU is (FMI version, interfaces, from modelDescription.xml) and
which checks apply to it: a check that does not is "n/a" with a one-line
reason, never a failure.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from wingflap.check.outcome import Result
from wingflap.check.tools import model_description

# In the order they run.  The first three read the files only; the rest run
# the FMU's binary.
CHECKS = (
    "validate",
    "vdmcheck",
    "symbols",
    "host",
    "negative",
    "stepsize",
    "starttime",
    "memcheck",
    "host[win64]",
    "host[aarch64-linux]",
    "cosim",
    "fmucheck",
    "fmusim",
    "crosscheck",
)
# The interface whose time limit a check spends (fmucheck and fmusim: each
# interface they run; limits.Budget).
INTERFACE_OF = {
    "validate": "static",
    "vdmcheck": "static",
    "symbols": "static",
    "host": "cs",
    "negative": "cs",
    "stepsize": "cs",
    "starttime": "cs",
    "memcheck": "cs",
    "cosim": "cs",
    "crosscheck": "cs",
    "host[win64]": "cs",
    "host[aarch64-linux]": "cs",
}
# The checks with their own C program over FMI 2.0 calls (wingflap/fmi/host/fmi2_probe.c)
FMI2_ONLY = ("negative", "starttime")


@dataclass
class Interfaces:
    """What an FMU is, from its modelDescription.xml."""

    fmi_version: str  # as declared: "2.0", "3.0", "1.0", ...
    cs: bool  # declares <CoSimulation>
    me: bool  # declares <ModelExchange>
    se: bool = False  # declares <ScheduledExecution> (FMI 3.0)

    @property
    def major(self) -> str:
        """The first digit of fmiVersion ("1", "2", "3"), or "?"."""
        v = (self.fmi_version or "").strip()
        return v[0] if v[:1] in ("1", "2", "3") else "?"

    @property
    def names(self) -> list:
        return [k for k, on in (("cs", self.cs), ("me", self.me), ("se", self.se)) if on]

    def label(self) -> str:
        """E.g. "FMI 3.0 CS+ME"."""
        return f"FMI {self.fmi_version or '?'} " + ("+".join(n.upper() for n in self.names) or "no interface")


def interfaces(md) -> Interfaces:
    return Interfaces(
        str(md.fmiVersion or ""),
        md.coSimulation is not None,
        md.modelExchange is not None,
        getattr(md, "scheduledExecution", None) is not None,
    )


def not_applicable(name: str, itf: Interfaces, pythonfmu: bool = False) -> str | None:
    """Why check ``name`` does not apply to an FMU of these interfaces, in one
    line; None when it applies.  pythonfmu: the FMU embeds CPython."""
    v = itf.fmi_version or "?"
    se_only = itf.se and not (itf.cs or itf.me)
    if name == "vdmcheck" and itf.major != "2":
        return f"VDMCheck2 checks the FMI 2.0 static semantics only (this FMU is FMI {v})"
    if name in ("host", "stepsize", "memcheck", *FMI2_ONLY):
        if itf.major not in ("2", "3"):
            return f"the C hosts run FMI 2.0 and 3.0 co-simulation only (this FMU is FMI {v})"
        if se_only:
            return "Scheduled Execution only: the C hosts run co-simulation (no CS or ME interface to check)"
        if not itf.cs:
            return "the C hosts run co-simulation, and this FMU has Model Exchange only"
    if name in FMI2_ONLY and itf.major != "2":
        return f"its probe (fmi2_probe.c) makes FMI 2.0 calls; not written for FMI {v} yet"
    if name == "memcheck" and pythonfmu:
        return "the FMU embeds CPython: valgrind reports the interpreter's own pools, not the FMU's"
    if name == "cosim":
        if itf.major == "3":
            # tried: libcosimpy 0.0.6 dies with SIGSEGV loading an FMI 3.0 FMU
            return "libcosimpy (libcosim on FMI Library 2) loads FMI 1.0/2.0 only"
        if not itf.cs:
            return "libcosim runs co-simulation, and this FMU has Model Exchange only"
    if name == "fmucheck" and itf.major == "3":
        return "fmuCheck (FMI Library 2.0.3) reads FMI 1.0/2.0 only"
    if name == "fmusim" and se_only:
        return "fmusim v0.0.39 has no Scheduled Execution, and this FMU declares nothing else"
    if name == "crosscheck" and (itf.major != "2" or not itf.cs):
        return f"cross-check folders (fmus/2.0/cs/...) hold FMI 2.0 co-simulation only (this FMU is {itf.label()})"
    return None


def _not_applicable_result(name: str, fmu: Path) -> Result | None:
    """The n/a Result of check ``name`` on ``fmu``, or None when it applies (or
    when modelDescription.xml cannot be read: the check then fails by itself)."""
    from wingflap.fmi.host import is_pythonfmu

    try:
        md = model_description(fmu)
        itf = interfaces(md)
    except Exception:
        return None
    why = not_applicable(name, itf, is_pythonfmu(md))
    return Result(name, "n/a", why) if why else None
