"""What the toolkit needs to know of an FMU's interface, read from its
modelDescription.xml with fmpy (cached on path and file_stamp).

FMI 2.0 and FMI 3.0 descriptions read into the same :class:`ModelInfo`: an FMI
3.0 Float64 variable is a "Real", an Int32 an "Integer" (the interface types
the scenario layer checks), ``fmi_version`` tells which API drives the FMU,
and the FMI 3.0 input derivatives (inputs with a ``derivative`` attribute,
wingflap's ``der(u)``) are ``input_derivative_vrs`` (such an FMU accepts input
derivatives: ``can_interpolate_inputs``)."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from functools import lru_cache

from wingflap.fmi.platforms import NATIVE as _NATIVE


@dataclass(frozen=True)
class VariableInfo:
    name: str
    value_reference: int
    type: str  # Real, Integer, Boolean, String, Enumeration
    causality: str
    variability: str
    unit: str | None
    start: object
    depends_on_inputs: bool | None = None  # outputs: does it depend on any input


@dataclass(frozen=True)
class ModelInfo:
    """What the master needs from one modelDescription.xml."""

    model_name: str
    guid: str
    model_identifier: str
    variables: dict  # name -> VariableInfo
    can_interpolate_inputs: bool
    max_output_derivative_order: int
    fmi_version: str = "2.0"
    # FMI 3.0: input name -> value reference of the input that is its time
    # derivative (set with fmi3SetFloat64 where FMI 2.0 has fmi2SetRealInputDerivatives)
    input_derivative_vrs: dict = field(default_factory=dict)

    @property
    def is_fmi3(self) -> bool:
        return self.fmi_version.startswith("3")

    def names(self, causality=None) -> list:
        return [n for n, v in self.variables.items() if causality is None or v.causality in causality]


def file_stamp(path: str) -> tuple:
    """(modification time in ns, size, inode) of a file: what tells an FMU rebuilt or
    replaced at the same path from the one read before (a copy that keeps the
    modification time, cp -p or rsync -a, still differs in size or inode nearly always),
    for caches that live as long as a process: a kept sweep worker's, a Dask worker's."""
    st = os.stat(path)
    return st.st_mtime_ns, st.st_size, st.st_ino


@lru_cache(maxsize=64)
def _model_info_cached(path: str, stamp: tuple) -> ModelInfo:
    from fmpy import read_model_description

    md = read_model_description(path)
    if md.coSimulation is None:
        raise ValueError(f"{path} is not a co-simulation FMU")
    cs = md.coSimulation
    dep = {}
    for u in md.outputs:
        d = u.dependencies
        # FMI 2.0: no 'dependencies' attribute = depends on all knowns (inputs)
        dep[u.variable.name] = True if d is None else any(x.causality == "input" for x in d)
    fmi3 = str(md.fmiVersion).startswith("3")
    variables = {}
    input_ders = {}
    for v in md.modelVariables:
        unit = v.declaredType.unit if (v.unit is None and v.declaredType is not None) else v.unit
        vtype = _FMI3_TYPES.get(v.type, v.type) if fmi3 else v.type
        variables[v.name] = VariableInfo(
            name=v.name,
            value_reference=v.valueReference,
            type=vtype,
            causality=v.causality,
            variability=v.variability,
            unit=unit or None,
            start=v.start,
            depends_on_inputs=dep.get(v.name) if v.causality == "output" else None,
        )
        if fmi3 and v.causality == "input" and v.derivative is not None and v.derivative.causality == "input":
            input_ders[v.derivative.name] = v.valueReference
    # FMI 3.0 has no canInterpolateInputs: input derivatives are variables
    interpolates = bool(input_ders) if fmi3 else bool(cs.canInterpolateInputs)
    return ModelInfo(
        md.modelName,
        md.guid,
        cs.modelIdentifier,
        variables,
        interpolates,
        int(cs.maxOutputDerivativeOrder or 0),
        fmi_version=str(md.fmiVersion),
        input_derivative_vrs=input_ders,
    )


# FMI 3.0 types -> the interface type names of FMI 2.0 (the scenario layer's)
_FMI3_TYPES = {
    "Float64": "Real",
    "Float32": "Real",
    "Int32": "Integer",
    "Int64": "Integer",
    "Int16": "Integer",
    "Int8": "Integer",
    "UInt32": "Integer",
    "UInt16": "Integer",
    "UInt8": "Integer",
    "UInt64": "Integer",
}


def model_info(path) -> ModelInfo:
    """Interface of an FMU (cached on path and :func:`file_stamp`)."""
    p = os.path.abspath(path)
    return _model_info_cached(p, file_stamp(p))


# ------------------------------------------------------------ the binary

PLATFORM = _NATIVE.fmi2  # the machine's own binaries folder (linux64)
PLATFORM_FMI3 = _NATIVE.fmi3  # FMI 3.0's platform tuple folder (x86_64-linux)
_EM_X86_64, _ET_DYN, _PT_LOAD = 62, 3, 1


class BinaryError(ValueError):
    """An FMU's shared library that cannot be loaded here; the message says why."""


def check_elf(data: bytes, what: str) -> None:
    """Refuse what dlopen would crash on (SIGBUS on a truncated file) or reject:
    not a 64-bit little-endian x86-64 ELF shared object, or any loadable segment,
    program or section header table beyond the end of the file."""
    import struct

    size = len(data)
    if size < 64 or data[:4] != b"\x7fELF":
        raise BinaryError(f"{what} is not an ELF shared library ({size} bytes, starts {data[:4]!r})")
    if data[4] != 2 or data[5] != 1:
        raise BinaryError(f"{what} is not a 64-bit little-endian ELF file (not built for {PLATFORM})")
    e_type, e_machine = struct.unpack_from("<HH", data, 16)
    if e_machine != _EM_X86_64:
        raise BinaryError(
            f"{what} is built for another machine (ELF e_machine {e_machine}, {PLATFORM} needs x86-64 = {_EM_X86_64})"
        )
    if e_type != _ET_DYN:
        raise BinaryError(f"{what} is not a shared library (ELF type {e_type})")
    phoff, shoff = struct.unpack_from("<QQ", data, 32)
    phentsize, phnum, shentsize, shnum = struct.unpack_from("<HHHH", data, 54)
    if phoff + phnum * phentsize > size:
        raise BinaryError(
            f"{what} is truncated: its program headers end at byte {phoff + phnum * phentsize}, the file has {size}"
        )
    if shnum and shoff + shnum * shentsize > size:
        raise BinaryError(
            f"{what} is truncated: its section headers end at byte {shoff + shnum * shentsize}, the file has {size}"
        )
    for k in range(phnum):
        p_type, _, p_offset, _, _, p_filesz = struct.unpack_from("<IIQQQQ", data, phoff + k * phentsize)
        if p_type == _PT_LOAD and p_offset + p_filesz > size:
            raise BinaryError(
                f"{what} is truncated: a loadable segment ends at byte {p_offset + p_filesz}, the file has {size}"
            )


@lru_cache(maxsize=64)
def _binary_checked(path: str, stamp: tuple, model_identifier: str, platform: str = PLATFORM) -> None:
    import zipfile

    member = f"binaries/{platform}/{model_identifier}{_NATIVE.suffix}"
    try:
        with zipfile.ZipFile(path) as zf:
            try:
                data = zf.read(member)
            except KeyError:
                raise BinaryError(f"{path} has no {member} (no binary for {platform})") from None
    except zipfile.BadZipFile as e:
        raise BinaryError(f"{path} is not an FMU (not a zip archive: {e})") from None
    check_elf(data, f"{path}:{member}")


def check_binary(path, model_identifier: str, fmi_version: str = "2.0") -> None:
    """BinaryError unless the FMU's Linux x86-64 library (FMI 2.0: binaries/linux64/,
    FMI 3.0: binaries/x86_64-linux/) can be handed to dlopen safely."""
    p = os.path.abspath(path)
    platform = PLATFORM_FMI3 if str(fmi_version).startswith("3") else PLATFORM
    _binary_checked(p, file_stamp(p), model_identifier, platform)
