"""FMI cross-check folders: write them for built FMUs, and check one against a
fresh simulation.

Layout (the FMI cross-check repository's rules, co-simulation, linux64):

    DIR/fmus/2.0/cs/linux64/wingflap/<version>/<Model>/
        <Model>.fmu        the FMU itself
        <Model>_ref.opt    StartTime, StopTime, StepSize (communication step), RelTol,
                           OutputIntervalLength (row spacing of _ref.csv)
        <Model>_in.csv     input signals (only if the FMU has inputs)
        <Model>_ref.csv    reference outputs
        README.md          how the reference was made

Simulation (both for writing and for checking): fmpy's FMU2Slave; every
parameter at its start value; the default experiment (start, stop, step);
inputs set before each fmi2DoStep to the _in.csv value at the step's start
time (linear interpolation between rows); outputs sampled every
``stride`` steps so that a file stays under the rules' 1 MB / 1000 rows.

Input signals are generic and deterministic: Real input number i is
start + A (sin(2 pi f_i t) + sin(2 pi 1.7 f_i t) / 2), f_i = 0.5 + 0.3 i Hz,
A = 0.01 max(1, |start|) in the input's SI unit: small, smooth, not periodic
over the run, and different for each input, so that swapped inputs show.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np

from wingflap.fmi.platforms import NATIVE

TOOL = "wingflap"
PLATFORM = NATIVE.fmi2  # the cross-check repository's folder of the binaries run here
MAX_ROWS = 500  # cross-check rules: keep result files small (< 1000 rows, < 1 MB)
REL_TOL = 1e-6  # a fresh run of the same FMU must reproduce the reference to this


def tool_version() -> str:
    try:
        from importlib.metadata import version

        return version("wingflap")
    except Exception:
        return "0.0.0"


def model_folder(out_dir: Path, model: str) -> Path:
    return Path(out_dir) / "fmus" / "2.0" / "cs" / PLATFORM / TOOL / tool_version() / model


def find_folder(out_dir: Path, model: str) -> Path:
    """The cross-check folder of ``model`` under ``out_dir`` (any tool version),
    or ``out_dir`` itself if it is one."""
    out_dir = Path(out_dir)
    if (out_dir / f"{model}_ref.opt").is_file():
        return out_dir
    hits = sorted(out_dir.glob(f"fmus/2.0/cs/{PLATFORM}/*/*/{model}/{model}_ref.opt"))
    if not hits:
        raise FileNotFoundError(f"no cross-check folder for {model} under {out_dir}")
    return hits[-1].parent


# ---------------------------------------------------------------- experiment


def experiment(md) -> dict:
    """StartTime, StopTime, StepSize from the default experiment; RelTol ours."""
    de = md.defaultExperiment
    start = float(de.startTime) if de and de.startTime is not None else 0.0
    stop = float(de.stopTime) if de and de.stopTime is not None else start + 1.0
    step = float(de.stepSize) if de and de.stepSize is not None else (stop - start) / 1000
    if not (stop > start and 0 < step <= stop - start):
        raise ValueError(f"{md.modelName}: bad default experiment start={start} stop={stop} step={step}")
    return {"StartTime": start, "StopTime": stop, "StepSize": step, "RelTol": REL_TOL}


def n_steps(opt: dict) -> int:
    return int(round((opt["StopTime"] - opt["StartTime"]) / opt["StepSize"]))


def stride(opt: dict) -> int:
    """Steps between two output rows: at most MAX_ROWS intervals."""
    return max(1, math.ceil(n_steps(opt) / MAX_ROWS))


def real_inputs(md) -> list:
    return [v for v in md.modelVariables if v.causality == "input" and v.type == "Real"]


def outputs(md) -> list:
    return [
        v
        for v in md.modelVariables
        if v.causality == "output" and v.type in ("Real", "Integer", "Boolean", "Enumeration")
    ]


def input_signals(md, opt: dict) -> np.ndarray:
    """The _in.csv table: time and one column per Real input (see module doc)."""
    k = stride(opt)
    t = opt["StartTime"] + np.arange(0, n_steps(opt) + 1, k) * opt["StepSize"]
    if t[-1] < opt["StopTime"]:
        t = np.append(t, opt["StopTime"])
    cols = [t]
    for i, v in enumerate(real_inputs(md)):
        start = float(v.start) if v.start is not None else 0.0
        a = 0.01 * max(1.0, abs(start))
        f = 0.5 + 0.3 * i
        cols.append(start + a * (np.sin(2 * np.pi * f * t) + 0.5 * np.sin(2 * np.pi * 1.7 * f * t)))
    return np.column_stack(cols)


# ---------------------------------------------------------------- simulation


def simulate(fmu: Path, opt: dict, inputs: np.ndarray | None, md=None) -> np.ndarray:
    """Run the FMU (see module doc); rows of [time, outputs...]."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = md or read_model_description(str(fmu), validate=False)
    ins = real_inputs(md)
    outs = outputs(md)
    unzipdir = extract(str(fmu))
    slave = FMU2Slave(
        guid=md.guid,
        unzipDirectory=unzipdir,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="crosscheck",
    )
    try:
        slave.instantiate()
        slave.setupExperiment(startTime=opt["StartTime"], stopTime=opt["StopTime"])
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        h, t0, n, k = opt["StepSize"], opt["StartTime"], n_steps(opt), stride(opt)
        rows = []

        def sample(t):
            rows.append([t] + _get(slave, outs))

        sample(t0)
        for i in range(n):
            t = t0 + i * h
            if ins:
                u = [float(np.interp(t, inputs[:, 0], inputs[:, j + 1])) for j in range(len(ins))]
                slave.setReal([v.valueReference for v in ins], u)
            slave.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            if (i + 1) % k == 0 or i + 1 == n:
                sample(t0 + (i + 1) * h)
        slave.terminate()
    finally:
        try:
            slave.freeInstance()
        finally:
            shutil.rmtree(unzipdir, ignore_errors=True)
    return np.array(rows, dtype=float)


def _get(slave, outs) -> list:
    values = []
    for v in outs:
        if v.type == "Real":
            values.append(slave.getReal([v.valueReference])[0])
        elif v.type == "Boolean":
            values.append(float(slave.getBoolean([v.valueReference])[0]))
        else:
            values.append(float(slave.getInteger([v.valueReference])[0]))
    return values


# ------------------------------------------------------------------- files


def write_csv(path: Path, names: list, table: np.ndarray) -> None:
    """CSV by the cross-check rules: header of quoted names, time first."""
    header = ",".join(f'"{n}"' for n in names)
    np.savetxt(path, table, delimiter=",", header=header, comments="", fmt="%.17g")


def read_csv(path: Path):
    """(names, table) of a cross-check CSV."""
    with open(path) as f:
        header = f.readline().strip()
    names = [n.strip().strip('"') for n in header.split(",")]
    table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if table.shape[1] != len(names):
        raise ValueError(f"{path}: {len(names)} names but {table.shape[1]} columns")
    if np.any(np.diff(table[:, 0]) < 0):
        raise ValueError(f"{path}: time column not monotonically increasing")
    return names, table


def write_opt(path: Path, opt: dict) -> None:
    """_ref.opt: the rules' four required lines and the optional
    OutputIntervalLength (the reference's row spacing, s)."""
    lines = [f"{k}, {opt[k]!r}" for k in ("StartTime", "StopTime", "StepSize", "RelTol")]
    lines.append(f"OutputIntervalLength, {stride(opt) * opt['StepSize']!r}")
    path.write_text("\n".join(lines) + "\n")


def read_opt(path: Path) -> dict:
    from fmpy.util import read_ref_opt_file

    return read_ref_opt_file(str(path))


README = """# {model}: FMI cross-check reference

Exported by {tool} {version} (FMI 2.0 co-simulation, {platform}).

- `{model}_ref.opt`: start {StartTime} s, stop {StopTime} s, communication step {StepSize} s;
  RelTol {RelTol} is what a fresh run of this FMU must reproduce.
- `{model}_in.csv`: {inputs}.
- `{model}_ref.csv`: outputs {outputs}, every {stride} communication steps.

Made by `python build_fmu.py --cross-check DIR` with fmpy's FMU2Slave: every parameter at
its start value; before each fmi2DoStep the inputs are set to `_in.csv` at the step's start
time (linear interpolation between rows), no input derivatives. Check it with
`wingflap check --cross-check DIR {model}.fmu`.
"""


def write_folder(fmu: Path, out_dir: Path) -> Path:
    """Write the cross-check folder of one FMU; returns it."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu), validate=False)
    model = md.modelName
    folder = model_folder(out_dir, model)
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(fmu, folder / f"{model}.fmu")
    opt = experiment(md)
    write_opt(folder / f"{model}_ref.opt", opt)
    ins = real_inputs(md)
    table_in = input_signals(md, opt) if ins else None
    if ins:
        write_csv(folder / f"{model}_in.csv", ["time"] + [v.name for v in ins], table_in)
    else:
        (folder / f"{model}_in.csv").unlink(missing_ok=True)
    ref = simulate(fmu, opt, table_in, md)
    write_csv(folder / f"{model}_ref.csv", ["time"] + [v.name for v in outputs(md)], ref)
    (folder / "README.md").write_text(
        README.format(
            model=model,
            tool=TOOL,
            version=tool_version(),
            platform=PLATFORM,
            stride=stride(opt),
            inputs=", ".join(v.name for v in ins) + " (generic deterministic sines, see wingflap/fmi/crosscheck.py)"
            if ins
            else "none: the FMU has no inputs, so no _in.csv",
            outputs=", ".join(v.name for v in outputs(md)),
            **opt,
        )
    )
    return folder


def write_all(fmus: dict, out_dir: Path) -> dict:
    """Cross-check folders for every FMU ({name: path}); {name: folder}."""
    out_dir = Path(out_dir)
    folders = {}
    for name, path in sorted(fmus.items()):
        folders[name] = write_folder(Path(path), out_dir)
        print(f"cross-check    {folders[name]}")
    return folders


# ------------------------------------------------------------------- check


def check_folder(folder: Path, fmu: Path | None = None) -> list:
    """Problems of a cross-check folder (empty list: it passes).

    Checks the layout and files (fmpy's vendor-repository validation), then
    re-simulates ``fmu`` (default: the folder's own FMU) with the folder's
    _ref.opt and _in.csv and compares with _ref.csv: every output within
    RelTol of the reference (relative to the output's range, at least 1e-300)
    and fmpy's cross-check band criterion.
    """
    import warnings

    from fmpy import read_model_description

    with warnings.catch_warnings():  # fmpy 0.3.32 uses scipy's deprecated ndimage.filters
        warnings.simplefilter("ignore", DeprecationWarning)
        from fmpy.cross_check import validate_result
        from fmpy.cross_check.validate_vendor_repo import read_csv as fmpy_read_csv
        from fmpy.cross_check.validate_vendor_repo import validate_test_fmu

    folder = Path(folder)
    fmu = Path(fmu) if fmu else None
    md = read_model_description(str(fmu or next(folder.glob("*.fmu"))), validate=False)
    model = md.modelName
    folder = find_folder(folder, model) if not (folder / f"{model}_ref.opt").is_file() else folder
    problems = []
    if folder.parent.parent.parent.name == PLATFORM:
        problems += validate_test_fmu(str(folder))
    for required in (f"{model}_ref.opt", f"{model}_ref.csv", "README.md", f"{model}.fmu"):
        if not (folder / required).is_file():
            problems.append(f"{folder}: missing {required}")
    if problems:
        return problems
    opt = read_opt(folder / f"{model}_ref.opt")
    ins = real_inputs(md)
    table_in = None
    if ins:
        if not (folder / f"{model}_in.csv").is_file():
            return [f"{folder}: {model} has inputs but no {model}_in.csv"]
        names_in, table_in = read_csv(folder / f"{model}_in.csv")
        want = ["time"] + [v.name for v in ins]
        if names_in != want:
            return [f"{model}_in.csv columns {names_in} != the FMU's Real inputs {want}"]
    names, ref = read_csv(folder / f"{model}_ref.csv")
    want = ["time"] + [v.name for v in outputs(md)]
    if names != want:
        return [f"{model}_ref.csv columns {names} != the FMU's outputs {want}"]
    fresh = simulate(fmu or folder / f"{model}.fmu", opt, table_in, md)
    if fresh.shape != ref.shape:
        return [f"a fresh run has {fresh.shape[0]} rows, {model}_ref.csv {ref.shape[0]}"]
    if not np.array_equal(fresh[:, 0], ref[:, 0]):
        problems.append("sample times differ from the reference")
    for j, name in enumerate(names[1:], start=1):
        scale = max(np.ptp(ref[:, j]), np.max(np.abs(ref[:, j])), 1e-300)
        err = np.max(np.abs(fresh[:, j] - ref[:, j])) / scale
        if not err <= opt["RelTol"]:
            problems.append(
                f"output {name}: a fresh run differs from the reference by "
                f"{err:.3g} of its range (RelTol {opt['RelTol']:g})"
            )
    fmpy_ref = fmpy_read_csv(str(folder / f"{model}_ref.csv"))
    fmpy_res = fmpy_ref.copy()
    for j, name in enumerate(fmpy_ref.dtype.names):
        fmpy_res[name] = fresh[:, j]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        band = validate_result(fmpy_res, fmpy_ref, opt["StartTime"], opt["StopTime"])
    if band:
        problems.append(f"fmpy cross-check band: {band}")
    return problems
