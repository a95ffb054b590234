"""Build tests/harness/defect_fmu.c into an FMI 2.0 co-simulation FMU: the
good one, or with one defect (a -D flag, see the head of defect_fmu.c)."""

from __future__ import annotations

import subprocess
import zipfile
from pathlib import Path

SOURCE = Path(__file__).with_name("defect_fmu.c")
GUID = "{8c4e810f-3df3-4a00-8276-176fa3c9d000}"
DEFECTS = (
    "HANG_DOSTEP",
    "EXTRA_SYMBOL",
    "IGNORE_STEP",
    "IGNORE_START",
    "ACCEPT_CONSTANT",
    "ACCEPT_OUTPUT",
    "CRASH_NULL",
    "LEAK",
    "USE_AFTER_FREE",
)

MODEL_DESCRIPTION = f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Defect" guid="{GUID}"
  generationTool="wingflap tests/harness" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="Defect" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUstate="true" canSerializeFMUstate="true"/>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.01"/>
  <ModelVariables>
    <ScalarVariable name="x" valueReference="0" causality="output" variability="continuous" initial="exact">
      <Real start="1"/>
    </ScalarVariable>
    <ScalarVariable name="u" valueReference="1" causality="input" variability="continuous">
      <Real start="0.5"/>
    </ScalarVariable>
    <ScalarVariable name="c" valueReference="2" causality="local" variability="constant">
      <Real start="2"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="1" dependencies=""/></Outputs>
  </ModelStructure>
</fmiModelDescription>
"""


def build(folder: Path, defect: str | None = None, name: str | None = None) -> Path:
    """folder/<name>.fmu (default Defect.fmu or Defect-<DEFECT>.fmu): the FMU,
    compiled with cc -DDEFECT; -fvisibility stays default so that only
    EXTRA_SYMBOL adds a global symbol."""
    from fmpy import __file__ as fmpy_file

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    if defect is not None and defect not in DEFECTS:
        raise ValueError(f"no defect {defect}: {', '.join(DEFECTS)}")
    lib = folder / f"Defect-{defect or 'good'}.so"
    headers = Path(fmpy_file).parent / "c-code"
    subprocess.run(
        [
            "cc",
            "-std=c99",
            "-O1",
            "-g",
            "-shared",
            "-fPIC",
            "-Wall",
            "-Wextra",
            "-Werror",
            f"-I{headers}",
            *([f"-D{defect}"] if defect else []),
            str(SOURCE),
            "-o",
            str(lib),
            "-lm",
        ],
        check=True,
    )
    fmu = folder / f"{name or ('Defect' if defect is None else 'Defect-' + defect)}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("modelDescription.xml", MODEL_DESCRIPTION)
        zf.write(lib, "binaries/linux64/Defect.so")
    return fmu
