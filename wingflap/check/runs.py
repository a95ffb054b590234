"""The checks of `wingflap check` that run a known program over the FMU:
fmpy's validation, VDMCheck2, the plain C hosts, libcosimpy, fmuCheck, fmusim
and the cross-check folders (wingflap.check.checks runs them; each returns a
Result).  Every program runs under limits.run: its own process group, killed
at the time limit.  Times in s.
"""

from __future__ import annotations

import atexit
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import zipfile
from pathlib import Path

from wingflap.check import limits
from wingflap.check.applies import _not_applicable_result, interfaces
from wingflap.check.outcome import Result
from wingflap.check.tools import (
    NotInstalled,
    _tail,
    experiment,
    find_tool,
    fmucheck_verdict,
    fmusim_verdict,
    model_description,
    portable_env,
    run_fmucheck,
    run_fmusim,
)
from wingflap.fmi import host
from wingflap.fmi.host import is_pythonfmu, python_preload_env

VDMCHECK_VERSION = "1.1.3"
LIMIT_S = limits.DEFAULT_TIMEOUT_S  # each program run's time limit by default, s (--timeout)
VDMCHECK_FETCH = Path(__file__).parents[1] / "fmi" / "host" / "vdmcheck.sh"  # package data: works after pip install


def host_spec(
    fmu_dir: Path, md, stop_time: float | None = None, start: float | None = None, step: float | None = None
) -> str:
    """The spec file of the C host (wingflap/fmi/host/fmi2_host.c) for an unpacked FMU.

    The check's sequence: two rounds in one process (never reloaded), FMU-state
    round trips as far as claimed, Real inputs wiggled, then one instance alone
    and two at once.  stop_time: instead of the default experiment's (tests use
    a short run)."""
    return host.spec_text(
        fmu_dir,
        md,
        start=start,
        stop=stop_time,
        step=step,
        state=None,
        wiggle=True,
        rounds=2,
        instances=1,
        together=2,
        reload=False,
    )


_host_binaries: dict = {}  # FMI version -> compiled host
_host_lock = threading.Lock()  # --jobs: one compile per version


def build_host(workdir: Path, fmi_version: str = "2.0") -> Path:
    """Compile the C host of an FMI version ("2.0": fmi2_host.c, "3.0":
    fmi3_host.c) with the system cc (once per process and version)."""
    with _host_lock:
        return _build_host(workdir, fmi_version)


def _build_host(workdir: Path, fmi_version: str) -> Path:
    version = "3.0" if str(fmi_version).startswith("3") else "2.0"
    binary = _host_binaries.get(version)
    if binary and binary.exists():
        return binary
    # one folder for the process's hosts (a run's per-FMU folders come and go)
    folder = Path(tempfile.mkdtemp(prefix="wingflap-hosts-"))
    atexit.register(shutil.rmtree, folder, True)
    if version == "3.0":
        binary = host.compile_host3(folder, name="check_host3")
    else:
        binary = host.compile_host(folder, name="check_host")
    _host_binaries[version] = binary
    return binary


# ------------------------------------------------------------------- checks


def check_validate(fmu: Path) -> Result:
    from fmpy.validation import validate_fmu

    try:
        problems = validate_fmu(str(fmu))
    except Exception as e:  # a broken archive is a failure, not a crash
        return Result("validate", "fail", f"fmpy could not read the FMU: {e}")
    if problems:
        return Result("validate", "fail", "\n".join(problems))
    return Result("validate", "pass", "fmpy: no problems")


def find_vdmcheck(jar: str | None = None, fetch: bool = True) -> Path:
    """Path of vdmcheck2.jar: given, $VDMCHECK_JAR, the cache, or fetched by
    wingflap/fmi/host/vdmcheck.sh (mvn, Maven Central).  Raises FileNotFoundError saying why."""
    jar = jar or os.environ.get("VDMCHECK_JAR")
    if jar:
        if not Path(jar).is_file():
            raise FileNotFoundError(f"VDMCheck2 jar {jar} does not exist")
        return Path(jar)
    cache = Path(
        os.environ.get("VDMCHECK_CACHE")
        or Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "wingflap"
    )
    cached = cache / f"vdmcheck-{VDMCHECK_VERSION}" / "vdmcheck2.jar"
    if cached.is_file():
        return cached
    if not fetch:
        raise FileNotFoundError(f"no VDMCheck2 jar at {cached}")
    if not VDMCHECK_FETCH.is_file():
        raise FileNotFoundError(f"no VDMCheck2 jar at {cached}; pass --vdmcheck-jar or set VDMCHECK_JAR")
    if not shutil.which("mvn"):
        raise NotInstalled(
            f"VDMCheck2 is not installed: no jar at {cached} and no mvn to fetch it from "
            f"Maven Central (apt install maven, or --vdmcheck-jar JAR / $VDMCHECK_JAR)"
        )
    p = subprocess.run(["bash", str(VDMCHECK_FETCH)], capture_output=True, text=True, timeout=600)
    if p.returncode or not p.stdout.strip():
        raise FileNotFoundError(f"fetching VDMCheck2 failed: {_tail(p.stderr, 5)}")
    return Path(p.stdout.strip().splitlines()[-1])


def vdmcheck_command(fmu: Path, jar: str | None = None) -> list:
    """The command line of VDMCheck2 on an FMU; NotInstalled (no java, or no
    jar and no mvn to fetch it) or FileNotFoundError (a jar given that does not
    exist, a fetch that failed) says why it cannot run."""
    if not shutil.which("java"):
        raise NotInstalled(
            "java is not installed (VDMCheck2 runs on Java 11 or later: apt install default-jre-headless)"
        )
    return ["java", "-jar", str(find_vdmcheck(jar)), str(Path(fmu).resolve())]


def vdmcheck_result(returncode: int, output: str) -> Result:
    """The vdmcheck Result of a finished VDMCheck2 run (its stdout + stderr)."""
    out = output.strip()
    if returncode == 0 and "No errors found." in out:
        return Result("vdmcheck", "pass", f"VDMCheck2 {VDMCHECK_VERSION}: no errors found")
    return Result("vdmcheck", "fail", out or f"VDMCheck2 exit status {returncode}")


def check_vdmcheck(fmu: Path, jar: str | None = None, timeout: float = LIMIT_S) -> Result:
    na = _not_applicable_result("vdmcheck", fmu)
    if na:
        return na
    try:
        cmd = vdmcheck_command(fmu, jar)
    except NotInstalled as e:
        return Result("vdmcheck", "not installed", str(e))
    except (FileNotFoundError, subprocess.TimeoutExpired) as e:
        return Result("vdmcheck", "skipped", str(e))
    # the JVM's start is most of it (~3 s); a model description cannot make it hang,
    # but a JVM on a loaded machine can be slow: twice the limit
    p = limits.run(cmd, timeout=2 * timeout, what="VDMCheck2")
    return vdmcheck_result(p.returncode, p.stdout + p.stderr)


def check_host(fmu: Path, workdir: Path, stop_time: float | None = None, timeout: float = LIMIT_S) -> Result:
    """The C host of the FMU's FMI version (fmi2_host.c, fmi3_host.c) over the
    default experiment (stop_time: a shorter run, s; at most limits.MAX_STEPS
    steps).  limits.Timeout when it hangs, naming the FMI call it hangs in."""
    na = _not_applicable_result("host", fmu)
    if na:
        return na
    try:
        md = model_description(fmu)
        version = host.fmi_major(md)
        unpacked = host.unzip(fmu, workdir / f"unpacked-{Path(fmu).stem}")
        spec = workdir / f"{Path(fmu).stem}.spec"
        progress = workdir / f"{Path(fmu).stem}.progress"
        start, stop, step = experiment(md, stop_time)
        spec.write_text(host_spec(unpacked, md, stop, start=start, step=step) + f"progress {progress}\n")
        env = python_preload_env() if is_pythonfmu(md) else portable_env()
    except (OSError, ValueError, RuntimeError, zipfile.BadZipFile) as e:
        return Result("host", "fail", str(e))
    try:
        binary = build_host(workdir, version)
    except FileNotFoundError as e:  # no cc
        return Result("host", "not installed", f"{e} (apt install gcc): the C hosts are compiled at check time")
    except RuntimeError as e:
        return Result("host", "fail", str(e))
    name = f"C host (FMI {version})"
    p = limits.run([binary, spec], timeout=timeout, env=env, what=f"the {name}", progress=progress)
    r = host.HostResult(p.returncode, p.stdout, p.stderr, [], *host.parse(p.stdout))
    n = sum(line.startswith("ok ") for line in r.stdout.splitlines())
    if r.ok:
        recipe = " (pythonfmu preload recipe, _Exit at the end)" if is_pythonfmu(md) else ""
        return Result(
            "host", "pass", f"{name}{recipe}: {n} checks passed ({len(r.checks)} of them bit-exact comparisons)"
        )
    free = "fmi3FreeInstance" if version == "3.0" else "fmi2FreeInstance"
    if r.returncode < 0 and r.passed:
        # Every FMI call passed; the crash is in library teardown at exit
        # (seen with pythonfmu: Py_FinalizeEx runs from a static destructor).
        why = (
            f"every FMI check passed ({n}), then the {name} died at process exit "
            f"with signal {-r.returncode} (in library teardown, after {free})"
        )
    elif r.returncode < 0:
        why = f"the {name} died with signal {-r.returncode}"
    else:
        why = f"the {name} exit status {r.returncode}"
    failed = [c for c, ok in r.checks.items() if not ok]
    if failed:
        why += f"; failed: {', '.join(failed)}"
    last = r.stdout.strip().splitlines()[-1:]  # the host's verdict, or why it could not start
    return Result("host", "fail", "\n".join([why] + r.failures[:20] + last + [_tail(r.stderr, 10)]))


COSIM_CHILD = r"""
import sys
from libcosimpy.CosimLogging import log_output_level, CosimLogLevel
log_output_level(CosimLogLevel.WARNING)
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimSlave import CosimLocalSlave
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimEnums import CosimExecutionState, CosimErrorCode
fmu, step, n = sys.argv[1], float(sys.argv[2]), int(sys.argv[3])
ex = CosimExecution.from_step_size(step_size=int(round(step * 1e9)))
index = ex.add_local_slave(CosimLocalSlave(fmu_path=fmu, instance_name="check"))
assert index >= 0, "libcosim could not load the FMU"
obs = CosimObserver.create_last_value()
ex.add_observer(obs)
outputs = [v.reference for v in ex.slave_variables(index)
           if v.causality == 2 and v.type == 0]  # output, Real
assert ex.step(n), "cosim_execution_step failed"
status = ex.status()
assert status.error_code == CosimErrorCode.SUCCESS.value or status.error_code == CosimErrorCode.SUCCESS, status
values = obs.last_real_values(index, outputs)
print(f"stepped {n} x {step} s to t = {status.current_time / 1e9} s, {len(values)} Real outputs read")
"""


def check_cosim(fmu: Path, timeout: float = LIMIT_S) -> Result:
    na = _not_applicable_result("cosim", fmu)
    if na:
        return na
    try:
        import libcosimpy  # noqa: F401
    except ImportError:
        return Result("cosim", "not installed", "libcosimpy is not installed (an extra: pip install 'wingflap[ssp]')")
    md = model_description(fmu)
    de = md.defaultExperiment
    step = float(de.stepSize) if de and de.stepSize else 1e-3
    # a native FMU must load without the pythonfmu recipe's variables
    env = None if is_pythonfmu(md) else portable_env()
    p = limits.run(
        [sys.executable, "-c", COSIM_CHILD, str(Path(fmu).resolve()), repr(step), "10"],
        timeout=timeout,
        env=env,
        what="libcosimpy (10 steps)",
    )
    if p.returncode == 0:
        return Result("cosim", "pass", "libcosimpy: " + p.stdout.strip().splitlines()[-1])
    why = f"signal {-p.returncode}" if p.returncode < 0 else f"exit status {p.returncode}"
    return Result("cosim", "fail", f"libcosimpy run ended with {why}\n{_tail(p.stderr, 15)}")


def _why_not_portable(fmu: Path) -> str:
    """A hint for a failure of a third-party host: pythonfmu FMUs cannot load there."""
    try:
        if is_pythonfmu(model_description(fmu)):
            return (
                "\n(a pythonfmu FMU: its binary uses libpython without linking it, so a host "
                "without the preload recipe cannot load it; the native flavour can)"
            )
    except Exception:
        pass
    return ""


def _run_interfaces(check: str, fmu: Path, runs, budget: limits.Budget | None = None) -> Result:
    """One Result of a tool run per interface of the FMU (Model Exchange
    beside co-simulation where declared): pass only if every run passes; the
    detail's first line names each ("fmuCheck -k cs: ...; -k me: ...").
    runs: [(label, interface, run() -> (ok, summary, what to show on failure))];
    an interface whose budget is spent is not run again (budget)."""
    if not runs:
        return Result(check, "fail", "the FMU declares neither CoSimulation nor ModelExchange")
    parts, shown, ok_all, n_blocked = [], [], True, 0
    for label, kind, run in runs:
        blocked = budget.blocked(kind) if budget else None
        if blocked:
            n_blocked += 1
            parts.append(f"{label}: not run: the {kind} interface already hit its time limit, in {blocked}")
            continue
        try:
            ok, summary, said = run()
        except limits.Timeout as e:
            if budget:
                budget.charge(kind, check, e.message())
            ok, summary, said = False, e.message(), ""
        except (OSError, ValueError) as e:
            ok, summary, said = False, str(e), ""
        first, _, rest = summary.partition("\n")
        parts.append(f"{label}: {first}")
        if not ok:
            ok_all = False
            shown.append("\n".join(x for x in (f"{label}:", rest, said) if x))
    detail = "; ".join(parts)
    if ok_all:
        return Result(check, "skipped" if n_blocked else "pass", detail)
    return Result(check, "fail", "\n".join([detail, *shown]) + _why_not_portable(fmu))


def _each_interface(name: str, fmu: Path, tool: str | None, run, label, budget: limits.Budget | None = None) -> Result:
    """Check ``name`` by a tool run per interface the FMU declares (what
    check_fmucheck and check_fmusim share): n/a, skipped when the tool is not
    found, else _run_interfaces.  run(tool path, "cs" | "me") -> (ok, summary,
    what to show on failure); label("cs" | "me") names a run in the detail."""
    na = _not_applicable_result(name, fmu)
    if na:
        return na
    try:
        path = find_tool(name, tool)
    except NotInstalled as e:
        return Result(name, "not installed", str(e))
    except FileNotFoundError as e:
        return Result(name, "skipped", str(e))
    try:
        kinds = [k for k in interfaces(model_description(fmu)).names if k != "se"]
    except Exception as e:
        return Result(name, "fail", f"cannot read modelDescription.xml: {e}")
    return _run_interfaces(
        name,
        fmu,
        [(label(k) if i == 0 else label(k).split(" ", 1)[1], k, lambda k=k: run(path, k)) for i, k in enumerate(kinds)],
        budget,
    )


def check_fmucheck(
    fmu: Path,
    workdir: Path,
    tool: str | None = None,
    stop_time: float | None = None,
    timeout: float = LIMIT_S,
    budget: limits.Budget | None = None,
) -> Result:
    """The FMU Compliance Checker: XML checks and a run of the default
    experiment at the default step (stop_time: a shorter run, s) of each
    interface, ``-k cs`` and, where the FMU declares Model Exchange, ``-k me``."""

    def run(path, kind):
        r = run_fmucheck(fmu, Path(workdir), path, stop_time, kind=kind, timeout=timeout)
        return (*fmucheck_verdict(r), _tail(r["log"] + r["stderr"], 20))

    return _each_interface("fmucheck", fmu, tool, run, lambda k: f"fmuCheck -k {k}", budget)


def check_fmusim(
    fmu: Path,
    workdir: Path,
    tool: str | None = None,
    stop_time: float | None = None,
    timeout: float = LIMIT_S,
    budget: limits.Budget | None = None,
) -> Result:
    """fmusim (Modelica Reference-FMUs): a run of the default experiment
    (stop_time: a shorter run, s) of each interface: co-simulation, a row per
    communication step, and, where the FMU declares it, Model Exchange with
    CVODE."""

    def run(path, kind):
        r = run_fmusim(fmu, Path(workdir), path, stop_time, interface=kind, timeout=timeout)
        return (*fmusim_verdict(r), "")

    labels = {"cs": "fmusim --interface-type cs", "me": "fmusim --interface-type me --solver cvode"}
    return _each_interface("fmusim", fmu, tool, run, labels.get, budget)


def check_crosscheck(fmu: Path, out_dir: Path, model: str) -> Result:
    na = _not_applicable_result("crosscheck", fmu)
    if na:
        return na
    from wingflap.fmi import crosscheck

    try:
        folder = crosscheck.find_folder(out_dir, model)
        problems = crosscheck.check_folder(folder, fmu)
    except (OSError, ValueError) as e:
        return Result("crosscheck", "fail", str(e))
    if problems:
        return Result("crosscheck", "fail", "\n".join(problems))
    return Result("crosscheck", "pass", f"{folder} agrees with a fresh simulation")
