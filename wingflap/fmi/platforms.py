"""The platforms a native FMU carries a binary for, in one place: the folder
name in each FMI version, the cross compiler and its flags, the shared-library
suffix, and how to run a program built for it on this (x86-64 Linux) machine.

=========  ===============  ================  =======================  ======  =========================
platform   FMI 2.0 folder   FMI 3.0 folder    compiler                 suffix  runs here under
=========  ===============  ================  =======================  ======  =========================
linux64    linux64          x86_64-linux      $CC, else cc             .so     itself
win64      win64            x86_64-windows    x86_64-w64-mingw32-gcc   .dll    wine64 (WINEDEBUG=-all)
aarch64    (none)           aarch64-linux     aarch64-linux-gnu-gcc    .so     qemu-aarch64
=========  ===============  ================  =======================  ======  =========================

FMI 2.0 names no ARM platform (its folders are win32, win64, linux32,
linux64, darwin32, darwin64), so only the FMI 3.0 FMUs carry aarch64-linux.

Every compiler gets ``-std=c99 -O2 -Wall -Wextra -Werror -ffp-contract=off``:
no fused multiply-add, so that every platform rounds each product and sum as
the C source writes it (GCC's default in C99 mode, but clang contracts by
default and fmpy compile's CMake sets no -std), which is what makes the win64
and aarch64 binaries bit-identical to linux64.  The DLL links libgcc
statically (``-static-libgcc``): it imports only KERNEL32.dll and msvcrt.dll.

:func:`run_host` runs the package's C host (wingflap/fmi/host/) for a
platform on an unpacked FMU; :func:`compile_host` cross-compiles it.  The hosts
load libraries with dlopen; for Windows a small dlfcn.h in terms of
LoadLibrary/GetProcAddress (and a sys/mman.h whose mmap fails: :data:`WIN_SHIMS`)
is put on the include path, so the hosts' sources are compiled unchanged.

Imports: nothing of wingflap but wingflap.fmi.host (fmi layer).
"""

from __future__ import annotations

import functools
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

COMMON_CFLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off")
# $WINGFLAP_WINE, else wine64 or wine on PATH, else Debian's wine64 (installed off PATH)
WINE = (
    os.environ.get("WINGFLAP_WINE")
    or shutil.which("wine64")
    or (shutil.which("wine") if not Path("/usr/lib/wine/wine64").is_file() else None)
    or "/usr/lib/wine/wine64"
)
AARCH64_SYSROOT = "/usr/aarch64-linux-gnu"


@dataclass(frozen=True)
class Platform:
    """One target of the native FMUs' binaries."""

    name: str  # our name: linux64, win64, aarch64
    fmi2: str | None  # binaries/ folder in FMI 2.0 (None: FMI 2.0 has none)
    fmi3: str  # binaries/ folder in FMI 3.0 (platform tuple)
    cc: str  # the compiler (linux64: $CC overrides it)
    cflags: tuple  # for an FMU binary, after COMMON_CFLAGS
    suffix: str  # shared-library suffix
    machine: str  # what `file`/objdump call the architecture (for messages)
    runner: tuple = ()  # command prefix that runs a program built for it here
    runner_env: dict = field(default_factory=dict)
    host_libs: tuple = ("-ldl", "-lm")  # a C host's link libraries
    exe_suffix: str = ""

    def folder(self, fmi_version: str) -> str | None:
        """The binaries/ folder of this platform in an FMI version ("2.0", "3.0"); None if none."""
        return self.fmi3 if str(fmi_version).startswith("3") else self.fmi2

    def compiler(self) -> str | None:
        """The compiler's path, None when it is not installed."""
        cc = os.environ.get("CC", self.cc) if self.name == "linux64" else self.cc
        return shutil.which(cc)

    def compiler_missing(self) -> str | None:
        """Why this platform's binaries cannot be built here (None: they can): no
        compiler, or one that cannot compile against its C library's headers
        (Debian's gcc-aarch64-linux-gnu without libc6-dev-arm64-cross)."""
        cc = self.compiler()
        if cc is None:
            return f"no {self.cc} on PATH"
        return _probe(cc, self.cflags)

    def runner_missing(self) -> str | None:
        """Why a program built for this platform cannot run here (None: it can)."""
        if not self.runner:
            return None
        exe = self.runner[0]
        if not (Path(exe).is_file() and os.access(exe, os.X_OK)) and not shutil.which(exe):
            return f"{exe} is not installed (needed to run {self.name} binaries)"
        return None

    def env(self, base: dict | None = None) -> dict:
        """The environment to run a program built for this platform in."""
        return {**(os.environ if base is None else base), **self.runner_env}

    def library(self, unpacked: Path, model_identifier: str, fmi_version: str) -> Path:
        """The binary of an unpacked FMU for this platform (it may not exist)."""
        folder = self.folder(fmi_version)
        if folder is None:
            raise ValueError(f"FMI {fmi_version} has no {self.name} platform")
        return Path(unpacked) / "binaries" / folder / f"{model_identifier}{self.suffix}"


@functools.cache
def _probe(cc: str, cflags: tuple) -> str | None:
    """Compile and link a shared library using libc and math.h with cc (once per process)."""
    with tempfile.TemporaryDirectory(prefix="wingflap-probe-") as tmp:
        src = Path(tmp) / "probe.c"
        src.write_text(
            "#include <math.h>\n#include <stdlib.h>\n#include <string.h>\n"
            "double wf_probe(double x) { char b[8]; memset(b, 0, sizeof b); "
            "return frexp(x, (int *)malloc(sizeof(int))) + b[0]; }\n"
        )
        r = subprocess.run(
            [cc, *COMMON_CFLAGS, *cflags, str(src), "-o", str(Path(tmp) / "probe")], capture_output=True, text=True
        )
    if r.returncode:
        first = (r.stderr.strip().splitlines() or ["failed"])[0]
        return f"{cc} cannot build a library here ({first})"
    return None


LINUX64 = Platform(
    "linux64", "linux64", "x86_64-linux", "cc", ("-fPIC", "-shared", "-fvisibility=hidden"), ".so", "x86-64"
)
# the host .exe links statically: fmi2_host's clock_gettime is winpthread's
WIN64 = Platform(
    "win64",
    "win64",
    "x86_64-windows",
    "x86_64-w64-mingw32-gcc",
    ("-shared", "-static-libgcc"),
    ".dll",
    "x86-64 PE",
    runner=(WINE,),
    runner_env={"WINEDEBUG": "-all"},
    host_libs=("-static", "-lpthread"),
    exe_suffix=".exe",
)
AARCH64 = Platform(
    "aarch64",
    None,
    "aarch64-linux",
    "aarch64-linux-gnu-gcc",
    ("-fPIC", "-shared", "-fvisibility=hidden"),
    ".so",
    "AArch64",
    runner=("qemu-aarch64",),
    runner_env={"QEMU_LD_PREFIX": AARCH64_SYSROOT},
)
PLATFORMS = (LINUX64, WIN64, AARCH64)
NATIVE = LINUX64  # the build machine's own platform
BY_NAME = {p.name: p for p in PLATFORMS}


def for_fmi(fmi_version: str) -> tuple:
    """The platforms an FMU of that FMI version carries ("2.0": linux64, win64;
    "3.0": all three)."""
    return tuple(p for p in PLATFORMS if p.folder(fmi_version))


def by_folder(folder: str) -> Platform:
    """The platform of a binaries/ folder name (linux64, x86_64-windows, ...)."""
    for p in PLATFORMS:
        if folder in (p.fmi2, p.fmi3):
            return p
    raise KeyError(
        f"unknown binaries folder {folder!r} (known: {', '.join(f for p in PLATFORMS for f in (p.fmi2, p.fmi3) if f)})"
    )


# ------------------------------------------------------------- the C hosts

# For the hosts built for Windows (mingw has no dlfcn.h or sys/mman.h): dlopen
# & co. on LoadLibrary/GetProcAddress, and an mmap that always fails (the
# hosts' optional progress file is then simply not kept).
WIN_SHIMS = {
    "dlfcn.h": r"""/* dlfcn.h for mingw: the calls the wingflap C hosts make (wingflap.fmi.platforms) */
#ifndef WINGFLAP_WIN_DLFCN_H
#define WINGFLAP_WIN_DLFCN_H
#include <stdio.h>
#include <windows.h>
#define RTLD_NOW 2
#define RTLD_LOCAL 0
static inline void *dlopen(const char *path, int mode) { (void)mode; return (void *)LoadLibraryA(path); }
static inline void *dlsym(void *h, const char *name) { return (void *)(INT_PTR)GetProcAddress((HMODULE)h, name); }
static inline int dlclose(void *h) { return FreeLibrary((HMODULE)h) ? 0 : 1; }
static inline char *dlerror(void)
{
    static char buf[64];
    snprintf(buf, sizeof buf, "Windows error %lu", (unsigned long)GetLastError());
    return buf;
}
#endif
""",
    "sys/mman.h": r"""/* sys/mman.h for mingw: mmap always fails (wingflap.fmi.platforms) */
#ifndef WINGFLAP_WIN_MMAN_H
#define WINGFLAP_WIN_MMAN_H
#include <stddef.h>
#include <sys/types.h>
#define PROT_READ 1
#define PROT_WRITE 2
#define MAP_SHARED 1
#define MAP_FAILED ((void *)-1)
static inline void *mmap(void *a, size_t n, int prot, int flags, int fd, long off)
{ (void)a; (void)n; (void)prot; (void)flags; (void)fd; (void)off; return MAP_FAILED; }
static inline int munmap(void *a, size_t n) { (void)a; (void)n; return 0; }
#endif
""",
}


def compile_host(platform: Platform, fmi_version: str, out_dir: Path) -> Path:
    """Compile the package's C host of an FMI version (fmi2_host.c / fmi3_host.c
    with host_common.h) for ``platform`` into out_dir; its path.

    FileNotFoundError naming the compiler when it is not installed;
    RuntimeError with the compiler's messages when compiling fails."""
    from wingflap.fmi import host

    cc = platform.compiler()
    if cc is None:
        raise FileNotFoundError(f"no {platform.name} compiler {platform.cc!r} on PATH")
    fmi3 = str(fmi_version).startswith("3")
    source = host.HOST3_SOURCE if fmi3 else host.HOST_SOURCE
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    out = (out_dir / f"{source.stem}-{platform.name}{platform.exe_suffix}").resolve()
    inc = []
    if platform is WIN64:
        shim = out_dir / "win-include"
        for name, text in WIN_SHIMS.items():
            (shim / name).parent.mkdir(parents=True, exist_ok=True)
            (shim / name).write_text(text)
        inc = [f"-I{shim}"]
    cmd = [cc, *COMMON_CFLAGS, *inc, f"-I{host.fmi_headers()}", str(source), "-o", str(out), *platform.host_libs]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode:
        raise RuntimeError(f"compiling the {platform.name} C host failed: {' '.join(cmd)}\n{r.stderr}")
    return out


def host_path(path: Path, platform: Platform) -> str:
    """A file name as a program built for the platform sees it (wine: drive Z: is /)."""
    path = Path(path).resolve()
    return "Z:" + str(path).replace("/", "\\") if platform is WIN64 else str(path)


def platform_spec(spec: str, unpacked: Path, platform: Platform) -> str:
    """A host spec (wingflap.fmi.host.spec_text, written for linux64) pointed at
    the platform's binary of the same unpacked FMU."""
    lines = spec.splitlines()
    lib = next(i for i, l in enumerate(lines) if l.startswith("library "))
    linux = Path(lines[lib].split(" ", 1)[1])
    version = "3.0" if linux.parent.name == LINUX64.fmi3 else "2.0"
    binary = platform.library(unpacked, linux.stem, version)
    if not binary.is_file():
        raise FileNotFoundError(f"the FMU has no {platform.name} binary {binary.relative_to(Path(unpacked))}")
    lines[lib] = f"library {host_path(binary, platform)}"
    res = next((i for i, l in enumerate(lines) if l.startswith("resources ")), None)
    if res is not None and platform is WIN64 and not lines[res].split(" ", 1)[1].startswith("file:"):
        lines[res] = f"resources {host_path(Path(lines[res].split(' ', 1)[1]), platform)}\\"  # FMI 3.0: a path
    return "\n".join(lines) + "\n"


def run_host(
    platform: Platform | str,
    unpacked: Path,
    spec: str,
    host_binary: Path | None = None,
    *,
    timeout: float = 600,
    workdir: Path | None = None,
):
    """Run the package's C host built for ``platform`` on the unpacked FMU
    ``unpacked`` with the host spec ``spec`` (the text wingflap.fmi.host.spec_text
    or wingflap.check.checks.host_spec makes for linux64: it is pointed at the
    platform's binary here); the parsed wingflap.fmi.host.HostResult.

    host_binary: a host already built for the platform and the FMU's FMI
    version (default: compiled into workdir, or a temporary folder).  Raises
    FileNotFoundError naming what is missing (compiler, wine/qemu, the
    platform's binary in the FMU)."""
    from wingflap.fmi import host

    platform = BY_NAME[platform] if isinstance(platform, str) else platform
    unpacked = Path(unpacked)
    why = platform.runner_missing()
    if why:
        raise FileNotFoundError(why)
    version = host.fmi_major(host.model_description(unpacked))
    text = platform_spec(spec, unpacked, platform)
    with tempfile.TemporaryDirectory(prefix=f"wingflap-{platform.name}-") as tmp:
        if host_binary is None:
            host_binary = compile_host(platform, version, Path(workdir or tmp))
        spec_file = Path(tmp) / "host.spec"
        spec_file.write_text(text)
        names = [l.split()[3] for l in text.splitlines() if l.startswith("output ")]
        r = subprocess.run(
            [*platform.runner, str(host_binary), host_path(spec_file, platform)],
            capture_output=True,
            text=True,
            timeout=timeout,
            env=platform.env(),
        )
    rows, checks, failures, bench = host.parse(r.stdout)
    return host.HostResult(r.returncode, r.stdout, r.stderr, names, rows, checks, failures, bench)
