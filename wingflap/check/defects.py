"""The checks of `wingflap check` for defects the other checkers pass (FMI 2.0
says each is wrong): global symbols beyond fmi2*/fmi3*, a communication step
size ignored, fmi2SetupExperiment's startTime ignored, forbidden calls
accepted, memory errors and leaks.  Each returns a Result; every program runs
under limits.run.  Times in s.
"""

from __future__ import annotations

import atexit
import re
import shutil
import tempfile
import threading
import zipfile
from pathlib import Path

import numpy as np

from wingflap.check import limits
from wingflap.check.applies import _not_applicable_result
from wingflap.check.outcome import Result
from wingflap.check.tools import _tail, experiment, model_description, portable_env
from wingflap.fmi import host
from wingflap.fmi.host import is_pythonfmu, python_preload_env

LIMIT_S = limits.DEFAULT_TIMEOUT_S  # each program run's time limit by default, s (--timeout)

PROBE_SOURCE = Path(host.__file__).resolve().with_name("fmi2_probe.c")
# What a linker adds to every shared library's dynamic symbol table (GNU ld, older
# binutils): not the FMU's own
LINKER_SYMBOLS = {"_init", "_fini", "_edata", "_end", "__bss_start", "_DYNAMIC", "_GLOBAL_OFFSET_TABLE_"}
STEPSIZE_STEPS = 200  # steps of the first run of the stepsize check
MEMCHECK_STEPS = 100  # steps of each run under valgrind (~30x slower)

_probe_lock = threading.Lock()
_probe_binary: list = []


def _env(md) -> dict:
    return python_preload_env() if is_pythonfmu(md) else portable_env()


def _unpack(fmu: Path, workdir: Path, tag: str) -> Path:
    return host.unzip(fmu, Path(workdir) / f"{tag}-{Path(fmu).stem}")


# ----------------------------------------------------------------- symbols


def exported_symbols(binary: Path, timeout: float = LIMIT_S) -> list:
    """The global symbols a binary defines: ELF (any architecture) from readelf
    --dyn-syms, a PE DLL from its export table (x86_64-w64-mingw32-objdump -p).
    NotInstalled-style FileNotFoundError when the tool is absent."""
    head = Path(binary).read_bytes()[:4]
    if head == b"\x7fELF":
        if not shutil.which("readelf"):
            raise FileNotFoundError("readelf (binutils) is not installed: apt install binutils")
        p = limits.run(["readelf", "--dyn-syms", "-W", binary], timeout=timeout, what="readelf")
        names = []
        for line in p.stdout.splitlines():
            parts = line.split()
            # Num: Value Size Type Bind Vis Ndx Name
            if (
                len(parts) >= 8
                and parts[0].rstrip(":").isdigit()
                and parts[6] != "UND"
                and parts[4] in ("GLOBAL", "WEAK", "GNU_UNIQUE")
                and parts[3] != "SECTION"
            ):
                names.append(parts[7].split("@")[0])
        return names
    if head[:2] == b"MZ":
        tool = shutil.which("x86_64-w64-mingw32-objdump") or shutil.which("objdump")
        if not tool:
            raise FileNotFoundError(
                "x86_64-w64-mingw32-objdump is not installed: apt install binutils-mingw-w64-x86-64"
            )
        p = limits.run([tool, "-p", binary], timeout=timeout, what="objdump -p")
        table = p.stdout.split("[Ordinal/Name Pointer] Table", 1)
        if len(table) < 2:
            return []
        names = []
        for line in table[1].splitlines()[1:]:
            m = re.match(r"\s*\[\s*\d+\]\s+(\S+)", line)
            if not m:
                break
            names.append(m.group(1))
        return names
    raise ValueError(f"{Path(binary).name}: neither ELF nor PE")


def check_symbols(fmu: Path, workdir: Path, timeout: float = LIMIT_S) -> Result:
    """Every binary of the model (binaries/<platform>/<modelIdentifier>.so/.dll)
    exports fmi2* / fmi3* functions only: any other global symbol can clash
    with the importer's own (FMI 2.0 2.1.1; FMI 3.0 2.2.1)."""
    md = model_description(fmu)
    ids = {
        x.modelIdentifier
        for x in (md.coSimulation, md.modelExchange, getattr(md, "scheduledExecution", None))
        if x is not None
    }
    checked, bad, unread = [], [], []
    with zipfile.ZipFile(fmu) as zf, tempfile.TemporaryDirectory(dir=workdir) as tmp:
        for name in zf.namelist():
            parts = name.split("/")
            if len(parts) != 3 or parts[0] != "binaries" or Path(parts[2]).stem not in ids:
                continue
            if Path(parts[2]).suffix not in (".so", ".dll", ".dylib"):
                continue
            if parts[2].endswith(".dylib"):
                unread.append(f"{parts[1]}: no Mach-O reader here")
                continue
            path = Path(zf.extract(name, tmp))
            try:
                names = exported_symbols(path, timeout)
            except FileNotFoundError as e:
                unread.append(f"{parts[1]}: {e}")
                continue
            extra = sorted(n for n in names if not n.startswith(("fmi2", "fmi3")) and n not in LINKER_SYMBOLS)
            checked.append(f"{parts[1]} ({len(names)})")
            if extra:
                shown = ", ".join(extra[:12]) + (f" and {len(extra) - 12} more" if len(extra) > 12 else "")
                bad.append(f"{parts[1]}/{parts[2]} exports {len(extra)} global symbol(s) beyond fmi2*/fmi3*: {shown}")
    if bad:
        return Result(
            "symbols",
            "fail",
            "\n".join(
                bad
                + [
                    "(a host that loads it can get these instead of its own; "
                    "hide them: -fvisibility=hidden, a version script)"
                ]
            ),
        )
    if not checked:
        if unread:
            return Result("symbols", "not installed", "; ".join(unread))
        return Result("symbols", "fail", f"no binary named after the model identifier ({', '.join(sorted(ids))})")
    note = f"; not read: {'; '.join(unread)}" if unread else ""
    return Result("symbols", "pass", f"fmi2*/fmi3* only, in {', '.join(checked)}{note}")


# ---------------------------------------------------------------- negative


def build_probe() -> Path:
    """fmi2_probe.c compiled with the system cc (once per process)."""
    with _probe_lock:
        if _probe_binary and _probe_binary[0].exists():
            return _probe_binary[0]
        folder = Path(tempfile.mkdtemp(prefix="wingflap-probe-"))
        atexit.register(shutil.rmtree, folder, True)
        out = host._compile(PROBE_SOURCE, folder, None, "fmi2_probe")
        _probe_binary[:] = [out]
        return out


def probe_spec(unpacked: Path, md, progress: Path) -> str:
    start, stop, step = experiment(md)
    lib = unpacked / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    if not lib.is_file():
        raise FileNotFoundError(f"no linux64 binary binaries/linux64/{lib.name}")
    lines = [
        f"library {lib}",
        f"guid {md.guid}",
        f"resources {(unpacked / 'resources').as_uri()}/",
        f"time {start!r} {stop!r} {step!r}",
        f"progress {progress}",
    ]
    code = {"Real": "R", "Integer": "I", "Enumeration": "I", "Boolean": "B"}
    # an output that is also a continuous state is left out: the Reference-FMUs
    # (Dahlquist, VanDerPol) accept fmi2SetReal on those, ME and CS sharing the state
    states = {v.derivative.name for v in md.modelVariables if getattr(v, "derivative", None) is not None}
    for v in md.modelVariables:
        t = code.get(v.type)
        if t is None:
            continue
        if v.variability == "constant":
            lines.append(f"var constant {t} {v.valueReference} {v.name}")
        elif v.causality == "output" and v.name not in states:
            lines.append(f"var output {t} {v.valueReference} {v.name}")
    return "\n".join(lines) + "\n"


def _probe(name: str, fmu: Path, workdir: Path, what: str, timeout: float):
    """Run fmi2_probe.c's probe ``what``: (lines ok, FAIL, NA) or a Result when it cannot run."""
    na = _not_applicable_result(name, fmu)
    if na:
        return na
    md = model_description(fmu)
    try:
        binary = build_probe()
    except FileNotFoundError as e:
        return Result(name, "not installed", f"{e} (apt install gcc): the probe is compiled at check time")
    try:
        unpacked = _unpack(fmu, workdir, f"probe-{what}")
        progress = unpacked / "probe.progress"
        spec = unpacked / "probe.spec"
        spec.write_text(probe_spec(unpacked, md, progress))
        env = _env(md)
    except (OSError, ValueError, RuntimeError, zipfile.BadZipFile) as e:
        return Result(name, "fail", str(e))
    p = limits.run([binary, spec, what], timeout=timeout, env=env, what="fmi2_probe", progress=progress)
    lines = [ln for ln in p.stdout.splitlines() if ln.split(" ", 1)[0] in ("ok", "FAIL", "NA")]
    if p.returncode != 0 and not lines:
        return Result(name, "fail", f"fmi2_probe exit status {p.returncode}\n{_tail(p.stdout + p.stderr, 10)}")
    return lines


def check_negative(fmu: Path, workdir: Path, timeout: float = LIMIT_S) -> Result:
    """Calls FMI 2.0 forbids (set a constant; set an output that is not a
    continuous state; doStep before initialisation; a NULL instance)
    return fmi2Error and do not crash: each in its own process."""
    lines = _probe("negative", fmu, workdir, "negative", timeout)
    if isinstance(lines, Result):
        return lines
    failed = [ln[5:] for ln in lines if ln.startswith("FAIL")]
    passed = [ln.split()[1] for ln in lines if ln.startswith("ok")]
    na = [": ".join(ln[3:].split(" ", 1)) for ln in lines if ln.startswith("NA")]
    tail = ("; not tried: " + "; ".join(na)) if na else ""
    if failed:
        return Result(
            "negative", "fail", "\n".join(failed) + (f"\n(refused as it must: {', '.join(passed)})" if passed else "")
        )
    return Result(
        "negative", "pass", f"{len(passed)} forbidden calls refused with fmi2Error: {', '.join(passed)}{tail}"
    )


def check_starttime(fmu: Path, workdir: Path, timeout: float = LIMIT_S) -> Result:
    """A run from a later startTime: fmi2DoStep accepts its communication
    points and fmi2LastSuccessfulTime follows them (n/a where the FMU does not
    report its time: that status is optional in FMI 2.0)."""
    lines = _probe("starttime", fmu, workdir, "starttime", timeout)
    if isinstance(lines, Result):
        return lines
    if not lines:
        return Result("starttime", "fail", "fmi2_probe printed no result")
    kind, _, rest = lines[0].partition(" ")
    detail = rest.split(" ", 1)[1] if " " in rest else rest
    return Result("starttime", {"ok": "pass", "FAIL": "fail", "NA": "n/a"}[kind], detail)


# ---------------------------------------------------------------- stepsize


def _host_rows(fmu: Path, workdir: Path, md, step: float, stop: float, timeout: float, tag: str):
    """(rows (t, outputs...), host result) of one C-host run at ``step`` with constant inputs."""
    unpacked = _unpack(fmu, workdir, tag)
    start = experiment(md)[0]
    progress = unpacked / "host.progress"
    spec = unpacked / "host.spec"
    spec.write_text(
        host.spec_text(
            unpacked,
            md,
            start=start,
            stop=stop,
            step=step,
            state=False,
            wiggle=False,
            rounds=1,
            instances=1,
            together=0,
            every=1,
        )
        + f"progress {progress}\n"
    )
    from wingflap.check.runs import build_host

    binary = build_host(workdir, host.fmi_major(md))
    p = limits.run(
        [binary, spec], timeout=timeout, env=_env(md), what=f"the C host at h = {step:g} s", progress=progress
    )
    rows, _, failures, _ = host.parse(p.stdout)
    table = rows.get((0, 0, 0))
    if table is None or not len(table):
        return None, failures or [_tail(p.stdout + p.stderr, 5)]
    _, last = np.unique(table[::-1, 0], return_index=True)  # an early end repeats rows: keep the last
    table = table[::-1][last]
    return table, failures


def check_stepsize(fmu: Path, workdir: Path, timeout: float = LIMIT_S) -> Result:
    """Runs of STEPSIZE_STEPS steps at h, then at h/2 and h/4 (constant
    inputs): at the shared points the h/2 run must agree with the h run within
    the model's own accuracy -- to 1e-6 of each output's range, or converging
    (|y_h/2 - y_h/4| <= 0.75 |y_h - y_h/2|: halving the step shrinks the
    difference, as any consistent method's).  An FMU that ignores
    communicationStepSize and makes its own step each call fails; one that
    refuses h/2 (an error at fmi2DoStep) passes, saying so."""
    na = _not_applicable_result("stepsize", fmu)
    if na:
        return na
    md = model_description(fmu)
    start, stop, h = experiment(md)
    stop = min(stop, start + STEPSIZE_STEPS * h)
    try:
        runs = [_host_rows(fmu, workdir, md, h / 2**k, stop, timeout, f"step{k}") for k in range(3)]
    except FileNotFoundError as e:
        return Result("stepsize", "not installed", f"{e} (apt install gcc)")
    except (OSError, ValueError, RuntimeError, zipfile.BadZipFile) as e:
        return Result("stepsize", "fail", str(e))
    if runs[0][0] is None:
        return Result("stepsize", "fail", "the run at the default step failed: " + "; ".join(runs[0][1][:3]))
    if runs[1][0] is None:
        return Result("stepsize", "pass", f"the FMU refuses h/2 = {h / 2:g} s: " + "; ".join(runs[1][1][:2]))
    a, b = runs[0][0], runs[1][0]
    c = runs[2][0]
    span = min(a[-1, 0], b[-1, 0]) if c is None else min(a[-1, 0], b[-1, 0], c[-1, 0])
    ta = a[a[:, 0] <= span + 1e-9 * h, 0]

    def at(table, t):
        idx = np.searchsorted(table[:, 0], t - 1e-9 * h)
        ok = (idx < len(table)) & (np.abs(table[np.minimum(idx, len(table) - 1), 0] - t) <= 1e-6 * h)
        return table[np.minimum(idx, len(table) - 1), 1:], ok

    ya, _ = at(a, ta)
    yb, okb = at(b, ta)
    if not okb.all():
        return Result(
            "stepsize",
            "fail",
            f"the run at h/2 = {h / 2:g} s has no output at some of the points of the run at h = {h:g} s",
        )
    scale = np.maximum(np.nanmax(np.abs(ya), axis=0), 1e-300)
    e1 = np.nanmax(np.abs(ya - yb), axis=0)
    if c is not None:
        yc, okc = at(c, ta)
        e2 = np.nanmax(np.abs(yb - yc), axis=0) if okc.all() else np.full_like(e1, np.inf)
    else:
        e2 = np.full_like(e1, np.inf)
    fmi3 = host.fmi_major(md) == "3.0"
    names = [v.name for v in md.modelVariables if v.causality == "output" and host._type_code(v, fmi3)]
    bad = [j for j in range(len(e1)) if not (e1[j] <= 1e-6 * scale[j] or e2[j] <= 0.75 * e1[j])]
    n = len(ta)
    if bad:
        j = bad[0]
        k = int(np.nanargmax(np.abs(ya[:, j] - yb[:, j])))
        return Result(
            "stepsize",
            "fail",
            f"{len(bad)} output(s) depend on the communication step beyond the model's accuracy: "
            f"{names[j] if j < len(names) else j} = {ya[k, j]:.6g} at t = {ta[k]:g} s with h = {h:g} s, "
            f"{yb[k, j]:.6g} with h/2 (difference {e1[j]:.3g}, {e1[j] / scale[j]:.2g} of its range; "
            f"h/2 to h/4: {e2[j]:.3g}): fmi2DoStep ignores communicationStepSize?",
        )
    worst = float(np.max(e1 / scale)) if len(e1) else 0.0
    return Result(
        "stepsize",
        "pass",
        f"{n} shared points to t = {span:g} s: h and h/2 agree to {worst:.2g} of "
        f"each output's range (or converge with h/4)",
    )


# ---------------------------------------------------------------- memcheck


def _valgrind_errors(log: str) -> list:
    """Each error of a valgrind log as its block of lines (what, then where),
    the PID prefixes dropped; the heap and leak summaries left out."""
    blocks, cur = [], []
    for line in log.splitlines():
        text = re.sub(r"^==\d+==\s?", "", line)
        if not text.strip():
            if cur:
                blocks.append("\n".join(cur))
            cur = []
        elif cur or re.match(
            r"(Invalid |Conditional jump|Use of uninitialised|Mismatched free|"
            r"Syscall param|Source and destination|[\d,]+ (\([\d,]+ direct, [\d,]+ indirect\) )?"
            r"bytes in [\d,]+ blocks are definitely lost)",
            text,
        ):
            cur.append(text.rstrip())
    if cur:
        blocks.append("\n".join(cur))
    return [b for b in blocks if not b.startswith(("HEAP SUMMARY", "LEAK SUMMARY", "ERROR SUMMARY"))]


def check_memcheck(fmu: Path, workdir: Path, timeout: float = LIMIT_S) -> Result:
    """The C host's sequence (MEMCHECK_STEPS steps a run, the FMU-state round
    trips as claimed, two instances at once) under valgrind memcheck: no
    invalid access, no uninitialised value used, no memory definitely lost."""
    na = _not_applicable_result("memcheck", fmu)
    if na:
        return na
    valgrind = shutil.which("valgrind")
    if not valgrind:
        return Result("memcheck", "not installed", "valgrind is not installed (apt install valgrind)")
    md = model_description(fmu)
    start, stop, h = experiment(md)
    stop = min(stop, start + MEMCHECK_STEPS * h)
    try:
        unpacked = _unpack(fmu, workdir, "memcheck")
        progress, spec, log = unpacked / "host.progress", unpacked / "host.spec", unpacked / "valgrind.log"
        spec.write_text(
            host.spec_text(
                unpacked, md, start=start, stop=stop, step=h, state=None, wiggle=True, rounds=1, instances=1, together=2
            )
            + f"progress {progress}\n"
        )
        from wingflap.check.runs import build_host

        binary = build_host(workdir, host.fmi_major(md))
    except FileNotFoundError as e:
        return Result("memcheck", "fail" if "binary" in str(e) else "not installed", str(e))
    except (OSError, ValueError, RuntimeError, zipfile.BadZipFile) as e:
        return Result("memcheck", "fail", str(e))
    cmd = [
        valgrind,
        "--tool=memcheck",
        "--error-exitcode=99",
        "--leak-check=full",
        "--show-leak-kinds=definite",
        "--errors-for-leak-kinds=definite",
        "--num-callers=12",
        f"--log-file={log}",
        binary,
        spec,
    ]
    p = limits.run(cmd, timeout=timeout, env=_env(md), what="the C host under valgrind", progress=progress)
    text = log.read_text(errors="replace") if log.is_file() else ""
    summary = re.search(r"ERROR SUMMARY: (\d+) errors", text)
    lost = re.search(r"definitely lost: ([\d,]+) bytes in ([\d,]+) blocks", text)
    if p.returncode == 99 or (summary and summary.group(1) != "0"):
        return Result(
            "memcheck",
            "fail",
            f"valgrind memcheck: {summary.group(1) if summary else '?'} error(s)"
            + (f", definitely lost {lost.group(1)} bytes in {lost.group(2)} blocks" if lost else "")
            + "\n"
            + "\n".join("\n".join(b.splitlines()[:8]) for b in _valgrind_errors(text)[:2]),
        )
    if p.returncode != 0:
        return Result(
            "memcheck",
            "fail",
            f"the C host under valgrind: exit status {p.returncode}\n{_tail(p.stdout, 5)}\n{_tail(text, 10)}",
        )
    return Result(
        "memcheck",
        "pass",
        f"valgrind memcheck: 0 errors, nothing definitely lost "
        f"({MEMCHECK_STEPS} steps a run, rounds with state and reset, 2 instances)",
    )
