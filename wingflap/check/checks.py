"""`wingflap check FMU...`: compliance checks of FMI 2.0 and FMI 3.0 FMUs,
co-simulation and Model Exchange.

The FMI version and interfaces come from modelDescription.xml (fmiVersion,
<CoSimulation>, <ModelExchange>).  Per FMU, each check passes, fails, is
skipped (it applies but cannot run: says why, and counts as a failure unless
the check was named with ``--skip``) or is n/a (it does not apply to this FMI
version or interface: says why, and is not a failure):

  validate    fmpy's validation of modelDescription.xml (FMI 2.0 and 3.0):
              no problems
  vdmcheck    VDMCheck2 (INTO-CPS, VDM-SL model of the FMI 2.0 static
              semantics): "No errors found."  FMI 2.0 only.
  host        a plain C importer compiled now with the system cc,
              wingflap/fmi/host/fmi2_host.c for FMI 2.0 and fmi3_host.c for
              FMI 3.0 co-simulation: instantiate, set every parameter to its
              start value, initialise, step to the default stop time reading
              every output, get/set and (de)serialise the FMU state where the
              FMU claims it, reset, run again, terminate, free; twice in one
              process, then two instances at once, every rerun bit-identical.
              pythonfmu FMUs run with the preload recipe (libpython,
              PYTHONHOME, PYTHONPATH).  Co-simulation only.
  cosim       libcosimpy (libcosim, FMI Library based): load, a few steps.
              FMI 1.0/2.0 co-simulation only.
  fmucheck    the FMU Compliance Checker (Modelica Association, FMI Library):
              `fmuCheck -k cs` and, where the FMU has Model Exchange,
              `fmuCheck -k me` over the default experiment: each exits 0, its
              log ends with "0 Error(s)" and its output reaches the stop time.
              FMI 1.0/2.0 only.
  fmusim      fmusim of the Modelica Reference-FMUs: `--interface-type cs`
              and, with Model Exchange, `--interface-type me --solver cvode`
              over the default experiment at the default step, every output
              point written to the stop time.  FMI 2.0 and 3.0.
  crosscheck  with --cross-check DIR only: the FMU's cross-check folder
              DIR/fmus/2.0/cs/linux64/<tool>/<version>/<Model>/ (written by
              ``build_fmu.py --cross-check DIR``) agrees with a fresh run.
              FMI 2.0 co-simulation only.

fmuCheck and fmusim are found from --fmucheck/--fmusim PATH, else on PATH,
else in ../shared/fmi-tools/ beside the repository; they (and, for a native
FMU, libcosimpy and the C host) run with LD_PRELOAD, PYTHONPATH and PYTHONHOME
removed from the environment: a portable FMU needs none of them.

Exit status: 0 every check passed or was n/a, 1 some check failed or was
skipped without --skip, 2 bad usage.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from dataclasses import asdict, dataclass, field
from pathlib import Path

from wingflap.fmi import host
from wingflap.fmi.host import is_pythonfmu, python_preload_env  # python_preload_env: also for tests/test_controllers.py
from wingflap.check.tools import (  # noqa: F401  (re-exported: wingflap.check.checks is where users and tests find them)
    NOT_PORTABLE_ENV, SHARED_TOOLS, TIMEOUT_S, TOOL_NAMES, _tail, experiment, find_tool, fmucheck_verdict,
    fmusim_verdict, model_description, portable_env, read_tool_csv, run_fmucheck, run_fmusim)

CHECKS = ("validate", "vdmcheck", "host", "cosim", "fmucheck", "fmusim", "crosscheck")
VDMCHECK_VERSION = "1.1.3"
VDMCHECK_FETCH = Path(__file__).parents[1] / "fmi" / "host" / "vdmcheck.sh"  # package data: works after pip install


# "n/a": the check does not apply to the FMU's FMI version or interfaces (not
# a failure); "skipped": it applies but did not run (a failure unless --skip).
STATUSES = ("pass", "fail", "skipped", "n/a")


@dataclass
class Result:
    check: str
    status: str  # one of STATUSES
    detail: str = ""
    seconds: float = 0.0  # wall time of the check


@dataclass
class Report:
    fmu: str
    model: str = ""
    results: list = field(default_factory=list)
    fmi_version: str = ""     # modelDescription.xml's fmiVersion
    interfaces: list = field(default_factory=list)   # "cs", "me"

    def ok(self, skip=()) -> bool:
        return all(r.status in ("pass", "n/a") or (r.status == "skipped" and r.check in skip)
                   for r in self.results)


@dataclass
class Interfaces:
    """What an FMU is, from its modelDescription.xml."""
    fmi_version: str   # as declared: "2.0", "3.0", "1.0", ...
    cs: bool           # declares <CoSimulation>
    me: bool           # declares <ModelExchange>

    @property
    def major(self) -> str:
        """The first digit of fmiVersion ("1", "2", "3"), or "?"."""
        v = (self.fmi_version or "").strip()
        return v[0] if v[:1] in ("1", "2", "3") else "?"

    @property
    def names(self) -> list:
        return [k for k, on in (("cs", self.cs), ("me", self.me)) if on]

    def label(self) -> str:
        """E.g. "FMI 3.0 CS+ME"."""
        return f"FMI {self.fmi_version or '?'} " + ("+".join(n.upper() for n in self.names) or "no interface")


def interfaces(md) -> Interfaces:
    return Interfaces(str(md.fmiVersion or ""), md.coSimulation is not None, md.modelExchange is not None)


def not_applicable(name: str, itf: Interfaces) -> str | None:
    """Why check ``name`` does not apply to an FMU of these interfaces, in one
    line; None when it applies."""
    v = itf.fmi_version or "?"
    if name == "vdmcheck" and itf.major != "2":
        return f"VDMCheck2 checks the FMI 2.0 static semantics only (this FMU is FMI {v})"
    if name == "host":
        if itf.major not in ("2", "3"):
            return f"the C hosts run FMI 2.0 and 3.0 co-simulation only (this FMU is FMI {v})"
        if not itf.cs:
            return "the C hosts run co-simulation, and this FMU has Model Exchange only"
    if name == "cosim":
        if itf.major == "3":
            # tried: libcosimpy 0.0.6 dies with SIGSEGV loading an FMI 3.0 FMU
            return "libcosimpy (libcosim on FMI Library 2) loads FMI 1.0/2.0 only"
        if not itf.cs:
            return "libcosim runs co-simulation, and this FMU has Model Exchange only"
    if name == "fmucheck" and itf.major == "3":
        return "fmuCheck (FMI Library 2.0.3) reads FMI 1.0/2.0 only"
    if name == "crosscheck" and (itf.major != "2" or not itf.cs):
        return f"cross-check folders (fmus/2.0/cs/...) hold FMI 2.0 co-simulation only (this FMU is {itf.label()})"
    return None


def _not_applicable_result(name: str, fmu: Path) -> Result | None:
    """The n/a Result of check ``name`` on ``fmu``, or None when it applies (or
    when modelDescription.xml cannot be read: the check then fails by itself)."""
    try:
        itf = interfaces(model_description(fmu))
    except Exception:
        return None
    why = not_applicable(name, itf)
    return Result(name, "n/a", why) if why else None


# ------------------------------------------------------------------ helpers


def host_spec(fmu_dir: Path, md, stop_time: float | None = None) -> str:
    """The spec file of the C host (wingflap/fmi/host/fmi2_host.c) for an unpacked FMU.

    The check's sequence: two rounds in one process (never reloaded), FMU-state
    round trips as far as claimed, Real inputs wiggled, then one instance alone
    and two at once.  stop_time: instead of the default experiment's (tests use
    a short run)."""
    return host.spec_text(fmu_dir, md, stop=stop_time, state=None, wiggle=True,
                          rounds=2, instances=1, together=2, reload=False)


_host_binaries: dict = {}    # FMI version -> compiled host


def build_host(workdir: Path, fmi_version: str = "2.0") -> Path:
    """Compile the C host of an FMI version ("2.0": fmi2_host.c, "3.0":
    fmi3_host.c) with the system cc (once per process and version)."""
    version = "3.0" if str(fmi_version).startswith("3") else "2.0"
    binary = _host_binaries.get(version)
    if binary and binary.exists():
        return binary
    if version == "3.0":
        binary = host.compile_host3(workdir, name="check_host3")
    else:
        binary = host.compile_host(workdir, name="check_host")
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
    cache = Path(os.environ.get("VDMCHECK_CACHE")
                 or Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "wingflap")
    cached = cache / f"vdmcheck-{VDMCHECK_VERSION}" / "vdmcheck2.jar"
    if cached.is_file():
        return cached
    if not fetch:
        raise FileNotFoundError(f"no VDMCheck2 jar at {cached}")
    if not VDMCHECK_FETCH.is_file():
        raise FileNotFoundError(f"no VDMCheck2 jar at {cached}; pass --vdmcheck-jar or set VDMCHECK_JAR")
    if not shutil.which("mvn"):
        raise FileNotFoundError(f"no VDMCheck2 jar at {cached} and no mvn to fetch it "
                                f"({VDMCHECK_FETCH.name} needs mvn)")
    p = subprocess.run(["bash", str(VDMCHECK_FETCH)], capture_output=True, text=True, timeout=600)
    if p.returncode or not p.stdout.strip():
        raise FileNotFoundError(f"fetching VDMCheck2 failed: {_tail(p.stderr, 5)}")
    return Path(p.stdout.strip().splitlines()[-1])


def vdmcheck_command(fmu: Path, jar: str | None = None) -> list:
    """The command line of VDMCheck2 on an FMU; FileNotFoundError (no java, no
    jar) says why it cannot run."""
    if not shutil.which("java"):
        raise FileNotFoundError("java is not installed")
    return ["java", "-jar", str(find_vdmcheck(jar)), str(Path(fmu).resolve())]


def vdmcheck_result(returncode: int, output: str) -> Result:
    """The vdmcheck Result of a finished VDMCheck2 run (its stdout + stderr)."""
    out = output.strip()
    if returncode == 0 and "No errors found." in out:
        return Result("vdmcheck", "pass", f"VDMCheck2 {VDMCHECK_VERSION}: no errors found")
    return Result("vdmcheck", "fail", out or f"VDMCheck2 exit status {returncode}")


def check_vdmcheck(fmu: Path, jar: str | None = None) -> Result:
    na = _not_applicable_result("vdmcheck", fmu)
    if na:
        return na
    try:
        cmd = vdmcheck_command(fmu, jar)
    except FileNotFoundError as e:
        return Result("vdmcheck", "skipped", str(e))
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return Result("vdmcheck", "fail", f"VDMCheck2 did not finish in {TIMEOUT_S} s")
    return vdmcheck_result(p.returncode, p.stdout + p.stderr)


def check_host(fmu: Path, workdir: Path, stop_time: float | None = None) -> Result:
    """The C host of the FMU's FMI version (fmi2_host.c, fmi3_host.c) over the
    default experiment (stop_time: a shorter run, s)."""
    na = _not_applicable_result("host", fmu)
    if na:
        return na
    try:
        md = model_description(fmu)
        version = host.fmi_major(md)
        unpacked = host.unzip(fmu, workdir / f"unpacked-{Path(fmu).stem}")
        spec = workdir / f"{Path(fmu).stem}.spec"
        spec.write_text(host_spec(unpacked, md, stop_time))
        env = python_preload_env() if is_pythonfmu(md) else portable_env()
    except (OSError, ValueError, RuntimeError, zipfile.BadZipFile) as e:
        return Result("host", "fail", str(e))
    try:
        binary = build_host(workdir, version)
    except FileNotFoundError as e:  # no cc
        return Result("host", "skipped", str(e))
    except RuntimeError as e:
        return Result("host", "fail", str(e))
    name = f"C host (FMI {version})"
    try:
        r = host.run_spec(binary, spec, env=env, timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return Result("host", "fail", f"the {name} did not finish in {TIMEOUT_S} s (hang?)")
    n = sum(line.startswith("ok ") for line in r.stdout.splitlines())
    if r.ok:
        recipe = " (pythonfmu preload recipe, _Exit at the end)" if is_pythonfmu(md) else ""
        return Result("host", "pass", f"{name}{recipe}: {n} checks passed "
                                      f"({len(r.checks)} of them bit-exact comparisons)")
    free = "fmi3FreeInstance" if version == "3.0" else "fmi2FreeInstance"
    if r.returncode < 0 and r.passed:
        # Every FMI call passed; the crash is in library teardown at exit
        # (seen with pythonfmu: Py_FinalizeEx runs from a static destructor).
        why = (f"every FMI check passed ({n}), then the {name} died at process exit "
               f"with signal {-r.returncode} (in library teardown, after {free})")
    elif r.returncode < 0:
        why = f"the {name} died with signal {-r.returncode}"
    else:
        why = f"the {name} exit status {r.returncode}"
    failed = [c for c, ok in r.checks.items() if not ok]
    if failed:
        why += f"; failed: {', '.join(failed)}"
    last = r.stdout.strip().splitlines()[-1:]   # the host's verdict, or why it could not start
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


def check_cosim(fmu: Path) -> Result:
    na = _not_applicable_result("cosim", fmu)
    if na:
        return na
    try:
        import libcosimpy  # noqa: F401
    except ImportError:
        return Result("cosim", "skipped", "libcosimpy is not installed (pip install libcosimpy)")
    md = model_description(fmu)
    de = md.defaultExperiment
    step = float(de.stepSize) if de and de.stepSize else 1e-3
    # a native FMU must load without the pythonfmu recipe's variables
    env = None if is_pythonfmu(md) else portable_env()
    try:
        p = subprocess.run([sys.executable, "-c", COSIM_CHILD, str(Path(fmu).resolve()), repr(step), "10"],
                           capture_output=True, text=True, timeout=TIMEOUT_S, env=env)
    except subprocess.TimeoutExpired:
        return Result("cosim", "fail", f"libcosimpy did not finish in {TIMEOUT_S} s")
    if p.returncode == 0:
        return Result("cosim", "pass", "libcosimpy: " + p.stdout.strip().splitlines()[-1])
    why = f"signal {-p.returncode}" if p.returncode < 0 else f"exit status {p.returncode}"
    return Result("cosim", "fail", f"libcosimpy run ended with {why}\n{_tail(p.stderr, 15)}")


def _why_not_portable(fmu: Path) -> str:
    """A hint for a failure of a third-party host: pythonfmu FMUs cannot load there."""
    try:
        if is_pythonfmu(model_description(fmu)):
            return ("\n(a pythonfmu FMU: its binary uses libpython without linking it, so a host "
                    "without the preload recipe cannot load it; the native flavour can)")
    except Exception:
        pass
    return ""


def _run_interfaces(check: str, fmu: Path, runs) -> Result:
    """One Result of a tool run per interface of the FMU (Model Exchange
    beside co-simulation where declared): pass only if every run passes; the
    detail's first line names each ("fmuCheck -k cs: ...; -k me: ...").
    runs: [(label, run() -> (ok, summary, what to show on failure))]."""
    if not runs:
        return Result(check, "fail", "the FMU declares neither CoSimulation nor ModelExchange")
    parts, shown, ok_all = [], [], True
    for label, run in runs:
        try:
            ok, summary, said = run()
        except subprocess.TimeoutExpired:
            ok, summary, said = False, f"did not finish in {TIMEOUT_S} s", ""
        except (OSError, ValueError) as e:
            ok, summary, said = False, str(e), ""
        first, _, rest = summary.partition("\n")
        parts.append(f"{label}: {first}")
        if not ok:
            ok_all = False
            shown.append("\n".join(x for x in (f"{label}:", rest, said) if x))
    detail = "; ".join(parts)
    if ok_all:
        return Result(check, "pass", detail)
    return Result(check, "fail", "\n".join([detail, *shown]) + _why_not_portable(fmu))


def _each_interface(name: str, fmu: Path, tool: str | None, run, label) -> Result:
    """Check ``name`` by a tool run per interface the FMU declares (what
    check_fmucheck and check_fmusim share): n/a, skipped when the tool is not
    found, else _run_interfaces.  run(tool path, "cs" | "me") -> (ok, summary,
    what to show on failure); label("cs" | "me") names a run in the detail."""
    na = _not_applicable_result(name, fmu)
    if na:
        return na
    try:
        path = find_tool(name, tool)
    except FileNotFoundError as e:
        return Result(name, "skipped", str(e))
    try:
        kinds = interfaces(model_description(fmu)).names
    except Exception as e:
        return Result(name, "fail", f"cannot read modelDescription.xml: {e}")
    return _run_interfaces(name, fmu, [(label(k) if i == 0 else label(k).split(" ", 1)[1],
                                        lambda k=k: run(path, k)) for i, k in enumerate(kinds)])


def check_fmucheck(fmu: Path, workdir: Path, tool: str | None = None,
                   stop_time: float | None = None) -> Result:
    """The FMU Compliance Checker: XML checks and a run of the default
    experiment at the default step (stop_time: a shorter run, s) of each
    interface, ``-k cs`` and, where the FMU declares Model Exchange, ``-k me``."""
    def run(path, kind):
        r = run_fmucheck(fmu, Path(workdir), path, stop_time, kind=kind)
        return (*fmucheck_verdict(r), _tail(r["log"] + r["stderr"], 20))
    return _each_interface("fmucheck", fmu, tool, run, lambda k: f"fmuCheck -k {k}")


def check_fmusim(fmu: Path, workdir: Path, tool: str | None = None,
                 stop_time: float | None = None) -> Result:
    """fmusim (Modelica Reference-FMUs): a run of the default experiment
    (stop_time: a shorter run, s) of each interface: co-simulation, a row per
    communication step, and, where the FMU declares it, Model Exchange with
    CVODE."""
    def run(path, kind):
        r = run_fmusim(fmu, Path(workdir), path, stop_time, interface=kind)
        return (*fmusim_verdict(r), "")
    labels = {"cs": "fmusim --interface-type cs", "me": "fmusim --interface-type me --solver cvode"}
    return _each_interface("fmusim", fmu, tool, run, labels.get)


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


def check_fmu(fmu: Path, skip=(), cross_check: Path | None = None,
              vdmcheck_jar: str | None = None, workdir: Path | None = None,
              host_stop_time: float | None = None, fmucheck: str | None = None,
              fmusim: str | None = None) -> Report:
    """Run every check that applies to the FMU's FMI version and interfaces
    (the others are n/a) and is not in ``skip`` on one FMU.

    host_stop_time: a shorter run than the default experiment's in the C host,
    fmuCheck and fmusim (tests), s; fmucheck, fmusim: paths of those tools."""
    fmu = Path(fmu)
    report = Report(str(fmu))
    if not fmu.is_file():
        report.results.append(Result("validate", "fail", f"no such file: {fmu}"))
        return report
    try:
        md = model_description(fmu)
        itf = interfaces(md)
        report.model = md.modelName
    except Exception as e:
        report.results.append(Result("validate", "fail", f"cannot read modelDescription.xml: {e}"))
        return report
    report.fmi_version, report.interfaces = itf.fmi_version, itf.names
    own_tmp = workdir is None
    workdir = Path(tempfile.mkdtemp(prefix="wingflap-check-")) if own_tmp else Path(workdir)
    try:
        for name in CHECKS:
            if name == "crosscheck" and cross_check is None:
                continue
            why = not_applicable(name, itf)
            if why:     # before --skip: what the FMU is says more than what was asked
                report.results.append(Result(name, "n/a", why))
                continue
            if name in skip:
                report.results.append(Result(name, "skipped", "--skip " + name))
                continue
            t0 = time.perf_counter()
            n0 = len(report.results)
            if name == "validate":
                report.results.append(check_validate(fmu))
            elif name == "vdmcheck":
                report.results.append(check_vdmcheck(fmu, vdmcheck_jar))
            elif name == "host":
                report.results.append(check_host(fmu, workdir, host_stop_time))
            elif name == "cosim":
                report.results.append(check_cosim(fmu))
            elif name == "fmucheck":
                report.results.append(check_fmucheck(fmu, workdir, fmucheck, host_stop_time))
            elif name == "fmusim":
                report.results.append(check_fmusim(fmu, workdir, fmusim, host_stop_time))
            elif name == "crosscheck":
                report.results.append(check_crosscheck(fmu, Path(cross_check), report.model))
            if len(report.results) > n0:
                report.results[-1].seconds = round(time.perf_counter() - t0, 3)
    finally:
        if own_tmp:
            shutil.rmtree(workdir, ignore_errors=True)
    return report


def format_report(report: Report, skip=()) -> str:
    what = Interfaces(report.fmi_version, "cs" in report.interfaces, "me" in report.interfaces).label() \
        if report.fmi_version else "?"
    head = f"{'PASS' if report.ok(skip) else 'FAIL'}  {report.model or '?'}  ({what})  {report.fmu}"
    lines = [head]
    for r in report.results:
        detail = r.detail.strip().splitlines() or [""]
        lines.append(f"  {r.status:<8} {r.check:<11} {r.seconds:6.1f} s  {detail[0]}")
        lines += [f"  {'':<8} {'':<11} {'':<8}  {d}" for d in detail[1:]]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="wingflap check", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("fmus", nargs="*", type=Path, metavar="FMU")
    ap.add_argument("--json", action="store_true", help="print one JSON document instead of text")
    ap.add_argument("--skip", action="append", default=[], metavar="NAME", choices=CHECKS,
                    help="do not run check NAME (repeatable): " + ", ".join(CHECKS))
    ap.add_argument("--cross-check", type=Path, metavar="DIR", default=None,
                    help="also compare each FMU's cross-check folder under DIR (from build_fmu.py "
                         "--cross-check DIR) with a fresh run; with no FMU given, check every FMU "
                         "found under DIR")
    ap.add_argument("--vdmcheck-jar", default=None, metavar="JAR",
                    help="VDMCheck2 jar (default: $VDMCHECK_JAR, the cache, or fetched with mvn)")
    ap.add_argument("--fmucheck", default=None, metavar="PATH",
                    help=f"the FMU Compliance Checker (default: fmuCheck on PATH, else {SHARED_TOOLS}/fmuCheck)")
    ap.add_argument("--fmusim", default=None, metavar="PATH",
                    help=f"fmusim (default: on PATH, else {SHARED_TOOLS}/fmusim)")
    args = ap.parse_args(argv)
    fmus = list(args.fmus)
    if not fmus and args.cross_check:
        fmus = sorted(Path(args.cross_check).rglob("*.fmu"))
    if not fmus:
        ap.print_usage(sys.stderr)
        print("wingflap check: no FMU given", file=sys.stderr)
        return 2
    skip = tuple(args.skip)
    workdir = Path(tempfile.mkdtemp(prefix="wingflap-check-"))
    try:
        reports = [check_fmu(f, skip, args.cross_check, args.vdmcheck_jar, workdir,
                             fmucheck=args.fmucheck, fmusim=args.fmusim) for f in fmus]
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    ok = all(r.ok(skip) for r in reports)
    if args.json:
        doc = {"ok": ok, "skip": list(skip),
               "fmus": [dict(fmu=r.fmu, model=r.model, fmi_version=r.fmi_version, interfaces=r.interfaces,
                             ok=r.ok(skip), checks=[asdict(x) for x in r.results]) for r in reports]}
        print(json.dumps(doc, indent=2))
    else:
        for r in reports:
            print(format_report(r, skip))
        n_ok = sum(r.ok(skip) for r in reports)
        print(f"{n_ok} of {len(reports)} FMU(s) passed")
    return 0 if ok else 1
