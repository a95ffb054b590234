"""`wingflap check FMU...`: compliance checks of FMI 2.0 and FMI 3.0 FMUs,
co-simulation and Model Exchange (the command line: wingflap.cli.check).

The FMI version and interfaces come from modelDescription.xml (fmiVersion,
<CoSimulation>, <ModelExchange>, <ScheduledExecution>).  Per FMU, each check
passes, fails, is skipped (it applies but did not run: says why; a failure
unless named with --skip), is n/a (does not apply to this FMU: says why, not a
failure) or is "not installed" (an optional tool is absent: says how to get
it; a failure only with --require NAME or --strict):

  validate    fmpy's validation of modelDescription.xml (FMI 2.0 and 3.0)
  vdmcheck    VDMCheck2 (INTO-CPS, FMI 2.0 static semantics; needs Java, and
              mvn the first time to fetch it from Maven Central)
  symbols     every binary exports fmi2* / fmi3* functions only (readelf
              --dyn-syms for ELF; x86_64-w64-mingw32-objdump -p for DLLs)
  host        a plain C importer compiled now with the system cc
              (wingflap/fmi/host/fmi2_host.c, fmi3_host.c): the FMI call
              sequence twice in one process, FMU-state round trips, reset,
              two instances at once, every rerun bit-identical
  negative    calls FMI 2.0 forbids return fmi2Error and do not crash: set a
              constant, set an output (not a continuous state), doStep before
              initialisation, a call on a NULL instance (fmi2_probe.c, each
              call in its own process)
  stepsize    a run at half the communication step agrees with the first at
              the shared points within the model's own accuracy (or the FMU
              refuses that step)
  starttime   fmi2SetupExperiment's startTime is followed: the time the FMU
              reports (fmi2LastSuccessfulTime) runs from it
  memcheck    the C host under valgrind memcheck: no invalid read or write,
              no use of uninitialised values, no memory definitely lost
  host[win64], host[aarch64-linux]
              the C host's sequence on the FMU's Windows / ARM binary, under
              wine / qemu-aarch64 where installed (n/a without such a binary)
  cosim       libcosimpy (libcosim): load, 10 steps (FMI 2.0 CS)
  fmucheck    the FMU Compliance Checker, -k cs and -k me (FMI 1.0/2.0), if
              installed
  fmusim      fmusim of the Reference-FMUs, CS and ME with CVODE, if installed
  crosscheck  with --cross-check DIR: the FMU's cross-check folder agrees

Every program a check starts runs under a time limit (--timeout, s) in its own
process group, killed when the limit is reached; once a run of an interface
timed out, the remaining checks of that interface are skipped (a hanging FMU
costs one limit per interface).  A run makes at most limits.MAX_STEPS steps.
"""

from __future__ import annotations

import shutil
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from wingflap.check import limits
from wingflap.check.applies import CHECKS, INTERFACE_OF, Interfaces, _not_applicable_result, interfaces, not_applicable  # noqa: F401
from wingflap.check.outcome import STATUSES, Policy, Report, Result, format_report  # noqa: F401
from wingflap.check.runs import (  # noqa: F401
    COSIM_CHILD,
    VDMCHECK_FETCH,
    VDMCHECK_VERSION,
    build_host,
    check_cosim,
    check_crosscheck,
    check_fmucheck,
    check_fmusim,
    check_host,
    check_validate,
    check_vdmcheck,
    find_vdmcheck,
    host_spec,
    vdmcheck_command,
    vdmcheck_result,
)
from wingflap.check.tools import (  # noqa: F401  (re-exported: wingflap.check.checks is where users and tests find them)
    NOT_PORTABLE_ENV,
    TIMEOUT_S,
    TOOL_NAMES,
    NotInstalled,
    _tail,
    experiment,
    find_tool,
    fmucheck_verdict,
    fmusim_verdict,
    model_description,
    portable_env,
    read_tool_csv,
    run_fmucheck,
    run_fmusim,
)
from wingflap.fmi.host import is_pythonfmu, python_preload_env  # noqa: F401  (also for tests/test_controllers.py)

LIMIT_S = limits.DEFAULT_TIMEOUT_S  # each program run's time limit by default, s (--timeout)


def _run_one(name: str, fmu: Path, report: Report, workdir: Path, opts: dict, budget: limits.Budget) -> Result:
    from wingflap.check import defects

    t = budget.timeout
    stop = opts.get("host_stop_time")
    if name == "validate":
        return check_validate(fmu)
    if name == "vdmcheck":
        return check_vdmcheck(fmu, opts.get("vdmcheck_jar"), timeout=t)
    if name == "symbols":
        return defects.check_symbols(fmu, workdir, timeout=t)
    if name == "host":
        return check_host(fmu, workdir, stop, timeout=t)
    if name == "negative":
        return defects.check_negative(fmu, workdir, timeout=t)
    if name == "stepsize":
        return defects.check_stepsize(fmu, workdir, timeout=t)
    if name == "starttime":
        return defects.check_starttime(fmu, workdir, timeout=t)
    if name == "memcheck":
        return defects.check_memcheck(fmu, workdir, timeout=t)
    if name.startswith("host["):
        from wingflap.check.cross import check_platform_host

        return check_platform_host(name, fmu, workdir, timeout=t)
    if name == "cosim":
        return check_cosim(fmu, timeout=t)
    if name == "fmucheck":
        return check_fmucheck(fmu, workdir, opts.get("fmucheck"), stop, timeout=t, budget=budget)
    if name == "fmusim":
        return check_fmusim(fmu, workdir, opts.get("fmusim"), stop, timeout=t, budget=budget)
    if name == "crosscheck":
        return check_crosscheck(fmu, Path(opts["cross_check"]), report.model)
    raise ValueError(f"no check named {name!r}")


def check_fmu(
    fmu: Path,
    skip=(),
    cross_check: Path | None = None,
    vdmcheck_jar: str | None = None,
    workdir: Path | None = None,
    host_stop_time: float | None = None,
    fmucheck: str | None = None,
    fmusim: str | None = None,
    timeout: float = LIMIT_S,
    only=None,
) -> Report:
    """Run every check that applies to the FMU's FMI version and interfaces
    (the others are n/a) and is not in ``skip`` on one FMU.

    host_stop_time: a shorter run than the default experiment's in the C host,
    fmuCheck and fmusim (tests), s; fmucheck, fmusim: paths of those tools;
    timeout: the limit of each program run, s (one per interface for a
    hanging FMU); only: run just these checks (tests)."""
    fmu = Path(fmu)
    report = Report(str(fmu))
    t_fmu = time.perf_counter()
    if not fmu.is_file():
        report.results.append(Result("validate", "fail", f"no such file: {fmu}"))
        return report
    try:
        md = model_description(fmu)
        itf = interfaces(md)
        report.model = md.modelName
        python = is_pythonfmu(md)
    except Exception as e:
        report.results.append(Result("validate", "fail", f"cannot read modelDescription.xml: {e}"))
        return report
    report.fmi_version, report.interfaces = itf.fmi_version, itf.names
    own_tmp = workdir is None
    workdir = Path(tempfile.mkdtemp(prefix="wingflap-check-")) if own_tmp else Path(workdir)
    budget = limits.Budget(float(timeout))
    opts = dict(
        vdmcheck_jar=vdmcheck_jar,
        host_stop_time=host_stop_time,
        fmucheck=fmucheck,
        fmusim=fmusim,
        cross_check=cross_check,
    )
    try:
        for name in CHECKS:
            if (name == "crosscheck" and cross_check is None) or (only is not None and name not in only):
                continue
            why = not_applicable(name, itf, python)
            if why:  # before --skip: what the FMU is says more than what was asked
                report.results.append(Result(name, "n/a", why))
                continue
            if name in skip:
                report.results.append(Result(name, "skipped", "--skip " + name))
                continue
            kind = INTERFACE_OF.get(name)
            blocked = budget.blocked(kind) if kind else None
            if blocked:
                report.results.append(
                    Result(name, "skipped", f"not run: the {kind} interface already hit its time limit, in {blocked}")
                )
                continue
            t0 = time.perf_counter()
            try:
                res = _run_one(name, fmu, report, workdir, opts, budget)
            except limits.Timeout as e:
                if kind:
                    budget.charge(kind, name, e.message())
                res = Result(name, "fail", e.message())
            res.seconds = round(time.perf_counter() - t0, 3)
            report.results.append(res)
    finally:
        if own_tmp:
            shutil.rmtree(workdir, ignore_errors=True)
    report.seconds = round(time.perf_counter() - t_fmu, 3)
    return report


def check_all(fmus: list, jobs: int = 1, workdir: Path | None = None, **kw) -> list:
    """check_fmu of every FMU, ``jobs`` at a time (threads: the checks wait on
    the programs they start); the reports in the order of ``fmus``."""
    own_tmp = workdir is None
    top = Path(tempfile.mkdtemp(prefix="wingflap-check-")) if own_tmp else Path(workdir)
    folders = [top / f"{i:03d}-{Path(f).stem}" for i, f in enumerate(fmus)]
    for folder in folders:
        folder.mkdir(parents=True, exist_ok=True)
    try:
        if jobs <= 1 or len(fmus) <= 1:
            return [check_fmu(f, workdir=w, **kw) for f, w in zip(fmus, folders)]
        with ThreadPoolExecutor(max_workers=jobs) as pool:
            return list(pool.map(lambda fw: check_fmu(fw[0], workdir=fw[1], **kw), zip(fmus, folders)))
    finally:
        if own_tmp:
            shutil.rmtree(top, ignore_errors=True)
