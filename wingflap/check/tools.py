"""The independent FMI hosts ``wingflap check`` uses when they are installed:
the FMU Compliance Checker (fmuCheck) and fmusim of the Reference-FMUs.  Find
them (--fmucheck/--fmusim, $WINGFLAP_FMUCHECK/$WINGFLAP_FMUSIM, PATH: nowhere
else), run one over an FMU's default experiment (co-simulation or Model
Exchange; at most limits.MAX_STEPS steps), read their CSV output and judge a
run.  The tests call them directly.  Times in s.
"""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

from wingflap.check import limits

# The wait for one program run when run_fmucheck / run_fmusim are called
# directly (tests on a loaded machine), s; wingflap check's own limit is
# limits.DEFAULT_TIMEOUT_S (--timeout).
TIMEOUT_S = 300
# What a host needs to run a pythonfmu FMU (wingflap.fmi.host.python_preload_env)
# and a portable FMU must not: removed for the third-party tools.
NOT_PORTABLE_ENV = ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME")


def model_description(fmu: Path):
    from fmpy import read_model_description

    return read_model_description(str(fmu), validate=False)


def _tail(text: str, n: int = 25) -> str:
    lines = text.strip().splitlines()
    return "\n".join(lines[-n:])


def portable_env(base: dict | None = None) -> dict:
    """The environment without what only a pythonfmu FMU needs
    (NOT_PORTABLE_ENV): the one a third-party host gives a portable FMU."""
    env = dict(os.environ if base is None else base)
    for name in NOT_PORTABLE_ENV:
        env.pop(name, None)
    return env


# executable names tried on PATH, in order (the upstream release calls it fmuCheck.linux64)
TOOL_NAMES = {"fmucheck": ("fmuCheck", "fmuCheck.linux64"), "fmusim": ("fmusim",)}
TOOL_ENV = {"fmucheck": "WINGFLAP_FMUCHECK", "fmusim": "WINGFLAP_FMUSIM"}
HOW_TO_GET = {
    "fmucheck": "the FMU Compliance Checker 2.0.4: https://github.com/modelica-tools/FMUComplianceChecker/releases",
    "fmusim": "fmusim: the Modelica Reference-FMUs release v0.0.39 (its fmusim-<platform>.zip), "
    "https://github.com/modelica/Reference-FMUs/releases",
}


class NotInstalled(FileNotFoundError):
    """An optional tool is nowhere the checker looks: not a failure by itself."""


def find_tool(check_name: str, given: str | None = None) -> Path:
    """Path of the program behind check ``check_name`` ("fmucheck", "fmusim"):
    ``given`` (--fmucheck/--fmusim), else $WINGFLAP_FMUCHECK/$WINGFLAP_FMUSIM,
    else on PATH.  NotInstalled when it is in none of them (saying how to get
    it); FileNotFoundError when a path given does not exist or cannot run."""
    names = TOOL_NAMES[check_name]
    env = TOOL_ENV[check_name]
    for where, path in ((f"--{check_name}", given), (f"${env}", os.environ.get(env))):
        if path:
            p = Path(path)
            if not p.is_file():
                raise FileNotFoundError(f"{names[0]} {path} ({where}) does not exist")
            if not os.access(p, os.X_OK):
                raise FileNotFoundError(f"{names[0]} {path} ({where}) is not executable")
            return p
    for name in names:
        found = shutil.which(name)
        if found:
            return Path(found)
    raise NotInstalled(
        f"{names[0]} is not installed (not on PATH; --{check_name} PATH or ${env} names it): {HOW_TO_GET[check_name]}"
    )


def experiment(md, stop_time: float | None = None) -> tuple[float, float, float]:
    """(start, stop, step) of a run: the default experiment (stop: start + 1 s;
    step: the CS fixedInternalStepSize of FMI 3.0, else a thousandth of the run,
    when not given); stop_time overrides stop; at most limits.MAX_STEPS steps
    (the Reference-FMUs' Roberts declares 1e8 s and makes 1e-6 s steps inside)."""
    de = md.defaultExperiment
    start = float(de.startTime) if de and de.startTime is not None else 0.0
    stop = float(de.stopTime) if de and de.stopTime is not None else start + 1.0
    if stop_time is not None:
        stop = float(stop_time)
    if de and de.stepSize is not None:
        step = float(de.stepSize)
    else:  # FMI 3.0 may name the FMU's own step; else a thousandth of the run
        fixed = getattr(md.coSimulation, "fixedInternalStepSize", None) if md.coSimulation else None
        step = float(fixed) if fixed else (stop - start) / 1000
    stop, _ = limits.bounded_stop(start, stop, step)
    return start, stop, step


def read_tool_csv(path: Path) -> tuple:
    """(column names, rows) of a CSV written by fmuCheck or fmusim: one
    header line of quoted names, "time" first, then numbers."""
    import csv

    import numpy as np

    with open(path, newline="") as f:
        rows = [r for r in csv.reader(f) if r]
    if not rows:
        raise ValueError(f"{path} is empty")
    names = [c.strip() for c in rows[0]]

    def number(x):  # a String output (the Reference-FMUs' Feedthrough) is not a number: NaN
        try:
            return float(x)
        except ValueError:
            return float("nan")

    if any(len(r) != len(names) for r in rows[1:]):
        raise ValueError(f"{path}: rows of other lengths than its header ({len(names)} columns)")
    table = np.array([[number(x) for x in r] for r in rows[1:]], dtype=float).reshape(-1, len(names))
    if len(table) and np.isnan(table[:, 0]).any():
        raise ValueError(f"{path}: its time column holds something that is not a number")
    return names, table


def run_fmucheck(
    fmu: Path,
    workdir: Path,
    tool: Path,
    stop_time: float | None = None,
    step: float | None = None,
    input_csv: Path | None = None,
    every_step: bool = False,
    timeout: float = TIMEOUT_S,
    kind: str = "cs",
) -> dict:
    """Run ``fmuCheck -k KIND`` on an FMU (default experiment; stop_time/step override).

    kind: "cs" (co-simulation: STEP is the communication step) or "me" (Model
    Exchange: fmuCheck's forward Euler at STEP).  The FMU's start values are
    used (fmuCheck sets none); input_csv: its -i file (inputs, linearly
    interpolated); every_step: a row at every step (-n 0), else at most 500.
    Returns dict(returncode, log, stdout, stderr, csv: the output file,
    start, stop, step, kind); times in s."""
    if kind not in ("cs", "me"):
        raise ValueError(f"fmuCheck kind {kind!r}: cs or me")
    md = model_description(fmu)
    start, stop, h = experiment(md, stop_time)
    h = float(step) if step else h
    # the co-simulation files keep their names (tests read TAG.fmucheck.log)
    tag = Path(fmu).stem + ("" if kind == "cs" else ".me")
    log, out, tmp = workdir / f"{tag}.fmucheck.log", workdir / f"{tag}.fmucheck.csv", workdir / f"{tag}.fmucheck.tmp"
    for f in (log, out):
        f.unlink(missing_ok=True)
    tmp.mkdir(parents=True, exist_ok=True)
    cmd = [
        str(tool),
        "-k",
        kind,
        "-l",
        "4",
        "-e",
        str(log),
        "-o",
        str(out),
        "-h",
        repr(h),
        "-s",
        repr(stop),
        "-t",
        str(tmp),
    ]
    if every_step:
        cmd += ["-n", "0"]
    if input_csv is not None:
        cmd += ["-i", str(input_csv)]
    p = limits.run([*cmd, str(Path(fmu).resolve())], timeout=timeout, env=portable_env(), what=f"fmuCheck -k {kind}")
    return dict(
        returncode=p.returncode,
        log=log.read_text(errors="replace") if log.is_file() else "",
        stdout=p.stdout,
        stderr=p.stderr,
        csv=out,
        start=start,
        stop=stop,
        step=h,
        kind=kind,
    )


def fmucheck_verdict(r: dict) -> tuple[bool, str]:
    """(passed, summary) of a run_fmucheck result: exit 0, the log's last line
    "0 Error(s)", and output rows up to the stop time."""
    lines = [ln.strip() for ln in r["log"].strip().splitlines()]
    counts = {kind: n for n, kind in re.findall(r"^(\d+) (Warning|Error)\(s\)$", "\n".join(lines), re.M)}
    fmu_reported = re.search(r"(\d+) warning\(s\) and error\(s\)", r["log"])
    summary = (
        f"{counts.get('Error', '?')} Error(s), {counts.get('Warning', '?')} Warning(s); "
        f"the FMU logged {fmu_reported.group(1) if fmu_reported else '?'} warning(s) and error(s)"
    )
    if r["returncode"] != 0:
        return False, f"exit status {r['returncode']}; {summary}"
    if not lines or lines[-1] != "0 Error(s)":
        return False, f"the log does not end with '0 Error(s)' (last line: {lines[-1] if lines else 'none'!r})"
    try:
        _, table = read_tool_csv(r["csv"])
    except (OSError, ValueError) as e:
        return False, f"no output file: {e}"
    # where the FMU ended the run, as fmuCheck logs it: co-simulation names the
    # time; Model Exchange says so, then where the simulation finished
    end = re.search(r"FMU requests to terminate simulation at time (\S+)", r["log"])
    if end is None and "FMU requested simulation termination" in r["log"]:
        end = re.search(r"Simulation finished successfully at time (\S+)", r["log"])
    if len(table) < 2 or abs(table[-1, 0] - r["stop"]) > 0.5 * r["step"]:
        last = float(table[-1, 0]) if len(table) else r["start"]
        if end and abs(last - float(end.group(1))) <= 0.5 * r["step"]:
            # CS: fmi2Discard with fmi2Terminated; ME: terminateSimulation at an
            # event: the FMU ended the run, as FMI 2.0 allows
            return True, f"{summary}; {len(table)} rows to t = {last:g} s, where the FMU ended the run"
        return False, f"the output stops at t = {last!r} s, not at the stop time {r['stop']!r} s; {summary}"
    return True, f"{summary}; {len(table)} rows to t = {table[-1, 0]:g} s"


def run_fmusim(
    fmu: Path,
    workdir: Path,
    tool: Path,
    stop_time: float | None = None,
    step: float | None = None,
    start_values: dict | None = None,
    timeout: float = TIMEOUT_S,
    interface: str = "cs",
) -> dict:
    """Run ``fmusim --interface-type INTERFACE`` on an FMU (FMI 2.0 or 3.0): the
    default experiment (stop_time/step override), one output row per
    communication step ("cs"), or CVODE with an output row every step and at
    events ("me": ``--solver cvode``); start_values {name: value} as
    --start-value.  Returns dict(returncode, stdout, stderr, log, csv, start,
    stop, step, interface); times in s."""
    if interface not in ("cs", "me"):
        raise ValueError(f"fmusim interface {interface!r}: cs or me")
    md = model_description(fmu)
    start, stop, h = experiment(md, stop_time)
    h = float(step) if step else h
    tag = Path(fmu).stem + ("" if interface == "cs" else ".me")
    out, log = workdir / f"{tag}.fmusim.csv", workdir / f"{tag}.fmusim.log"
    for f in (out, log):
        f.unlink(missing_ok=True)
    cmd = [
        str(tool),
        "--interface-type",
        interface,
        "--start-time",
        repr(start),
        "--stop-time",
        repr(stop),
        "--output-interval",
        repr(h),
        "--log-file",
        str(log),
        "--output-file",
        str(out),
    ]
    if interface == "me":
        cmd += ["--solver", "cvode"]
    for name, value in (start_values or {}).items():
        cmd += ["--start-value", name, repr(value) if isinstance(value, float) else str(value)]
    p = limits.run(
        [*cmd, str(Path(fmu).resolve())],
        timeout=timeout,
        env=portable_env(),
        what=f"fmusim --interface-type {interface}",
    )
    return dict(
        returncode=p.returncode,
        stdout=p.stdout,
        stderr=p.stderr,
        csv=out,
        log=log.read_text(errors="replace") if log.is_file() else "",
        start=start,
        stop=stop,
        step=h,
        interface=interface,
    )


def fmusim_verdict(r: dict) -> tuple[bool, str]:
    """(passed, summary) of a run_fmusim result: exit 0 and a row at every
    communication point up to the stop time, or up to where the FMU ended the
    run (Model Exchange: also the rows at events, between and on the points)."""
    import numpy as np

    n = int(round((r["stop"] - r["start"]) / r["step"]))
    said = _tail(r["stderr"] + "\n" + r["log"], 10)
    if r["returncode"] != 0:
        return False, f"exit status {r['returncode']}\n{said}"
    try:
        _, table = read_tool_csv(r["csv"])
    except (OSError, ValueError) as e:
        return False, f"no output file: {e}\n{said}"
    if r.get("interface") == "me":
        return _fmusim_me_verdict(r, table, n, said)
    times = r["start"] + r["step"] * np.arange(len(table))
    on_grid = len(table) >= 2 and np.allclose(table[:, 0], times, rtol=0, atol=0.5 * r["step"])
    if on_grid and len(table) < n + 1:
        # fmusim exits 0 before the stop time only when the FMU asked to terminate
        # (fmi2Discard with fmi2Terminated, which FMI 2.0 allows); errors exit non-zero
        return True, (f"{len(table)} rows to t = {table[-1, 0]:g} s, where the FMU ended the run (exit status 0)")
    if len(table) != n + 1 or abs(table[-1, 0] - r["stop"]) > 0.5 * r["step"]:
        last = table[-1, 0] if len(table) else r["start"]
        return False, f"{len(table)} rows to t = {last!r} s, expected {n + 1} to {r['stop']!r} s\n{said}"
    return True, f"{len(table)} rows ({n} steps of {r['step']:g} s) to t = {table[-1, 0]:g} s"


def _fmusim_me_verdict(r: dict, table, n: int, said: str) -> tuple[bool, str]:
    """fmusim's Model Exchange output: times never decrease, every output
    point from the start to the last row is there (CVODE adds a row before and
    after each event, on or between the points), and the last row is at the
    stop time -- or before it with exit status 0, where the FMU asked to
    terminate (fmusim exits non-zero on errors)."""
    import numpy as np

    t = table[:, 0]
    if len(t) < 2 or np.any(np.diff(t) < 0):
        return False, f"{len(t)} rows, times not in order\n{said}"
    k = np.round((t - r["start"]) / r["step"])
    on = np.abs(t - (r["start"] + k * r["step"])) <= 1e-6 * r["step"]
    points = np.unique(k[on]).astype(int)
    last = int(points[-1]) if len(points) else -1
    if len(points) != last + 1 or last < 1:
        missing = sorted(set(range(last + 1)) - set(points.tolist()))[:3]
        return False, f"output points missing (at t = {[r['start'] + m * r['step'] for m in missing]} s)\n{said}"
    extra = len(t) - len(points)
    rows = f"{len(t)} rows ({len(points)} output points every {r['step']:g} s, {extra} more at events)"
    if abs(t[-1] - r["stop"]) <= 0.5 * r["step"] and last == n:
        return True, f"{rows} to t = {t[-1]:g} s"
    if t[-1] < r["stop"]:
        return True, f"{rows} to t = {t[-1]:g} s, where the FMU ended the run (exit status 0)"
    return False, f"{rows} to t = {t[-1]!r} s, expected the stop time {r['stop']!r} s\n{said}"
