"""`wingflap check`'s host[win64] and host[aarch64-linux]: the C host's
sequence on the FMU's Windows and ARM binaries, cross-compiled
(wingflap.fmi.platforms) and run under wine and qemu-aarch64 where they are
installed ("not installed" where not; n/a where the FMU carries no such
binary).  Runs are PLATFORM_STEPS steps long (an emulated step costs 5-50x a
native one).  Times in s.
"""

from __future__ import annotations

import atexit
import shutil
import tempfile
import threading
import zipfile
from pathlib import Path

from wingflap.check import limits
from wingflap.check.outcome import Result
from wingflap.check.tools import _tail, experiment, model_description, portable_env
from wingflap.fmi import host

LIMIT_S = limits.DEFAULT_TIMEOUT_S  # each program run's time limit by default, s (--timeout)

PLATFORM_CHECKS = {"host[win64]": "win64", "host[aarch64-linux]": "aarch64"}
PLATFORM_STEPS = 200
_lock = threading.Lock()
_hosts: dict = {}


def _platform(name: str):
    from wingflap.fmi import platforms

    return platforms.BY_NAME[PLATFORM_CHECKS[name]]


def not_applicable(name: str, fmu: Path) -> str | None:
    """n/a when the FMU has no binary of that platform (or is not CS FMI 2.0/3.0)."""
    try:
        md = model_description(fmu)
        version = host.fmi_major(md)
    except (ValueError, OSError, zipfile.BadZipFile) as e:
        return str(e)
    if md.coSimulation is None:
        return "the C hosts run co-simulation, and this FMU has none"
    if host.is_pythonfmu(md):
        return "a pythonfmu FMU carries its own platform's binary only"
    p = _platform(name)
    folder = p.folder(version)
    if folder is None:
        return f"FMI {version} names no {p.name} platform"
    with zipfile.ZipFile(fmu) as zf:
        if f"binaries/{folder}/{md.coSimulation.modelIdentifier}{p.suffix}" not in zf.namelist():
            return f"the FMU carries no binaries/{folder}/ binary"
    return None


def _host_binary(p, version: str) -> Path:
    from wingflap.fmi import platforms

    with _lock:
        key = (p.name, version)
        if key not in _hosts or not _hosts[key].exists():
            folder = Path(tempfile.mkdtemp(prefix=f"wingflap-host-{p.name}-"))
            atexit.register(shutil.rmtree, folder, True)
            _hosts[key] = platforms.compile_host(p, version, folder)
        return _hosts[key]


def check_platform_host(name: str, fmu: Path, workdir: Path, timeout: float = LIMIT_S) -> Result:
    from wingflap.fmi import platforms

    why = not_applicable(name, fmu)
    if why:
        return Result(name, "n/a", why)
    p = _platform(name)
    missing = p.runner_missing() or p.compiler_missing()
    if missing:
        return Result(name, "not installed", missing)
    md = model_description(fmu)
    version = host.fmi_major(md)
    start, stop, step = experiment(md)
    stop = min(stop, start + PLATFORM_STEPS * step)
    try:
        unpacked = host.unzip(fmu, Path(workdir) / f"{p.name}-{Path(fmu).stem}")
        spec = host.spec_text(
            unpacked, md, start=start, stop=stop, step=step, state=None, wiggle=True, rounds=2, instances=1, together=2
        )
        progress = unpacked / "host.progress"
        text = platforms.platform_spec(spec, unpacked, p)
        if p is not platforms.WIN64:  # the Windows host keeps no progress file
            text += f"progress {progress}\n"
        spec_file = unpacked / "host.spec"
        spec_file.write_text(text)
        binary = _host_binary(p, version)
    except FileNotFoundError as e:
        return Result(name, "not installed" if "compiler" in str(e) else "fail", str(e))
    except (OSError, ValueError, RuntimeError, zipfile.BadZipFile) as e:
        return Result(name, "fail", str(e))
    r = limits.run(
        [*p.runner, binary, platforms.host_path(spec_file, p)],
        timeout=timeout,
        env=p.env(portable_env()),
        what=f"the {p.name} C host under {Path(p.runner[0]).name}",
        progress=progress,
    )
    out = r.stdout.replace("\r\n", "\n")
    _, checks, failures, _ = host.parse(out)
    n = sum(line.startswith("ok ") for line in out.splitlines())
    lines = out.strip().splitlines()
    if r.returncode == 0 and lines and lines[-1].startswith("PASS"):
        return Result(
            name,
            "pass",
            f"C host (FMI {version}) for {p.name} under {Path(p.runner[0]).name}: "
            f"{n} checks passed ({len(checks)} bit-exact comparisons), "
            f"{int(round((stop - start) / step))} steps a run",
        )
    how = f"signal {-r.returncode}" if r.returncode < 0 else f"exit status {r.returncode}"
    return Result(
        name, "fail", "\n".join([f"the {p.name} C host: {how}", *failures[:10], *lines[-1:], _tail(r.stderr, 8)])
    )
