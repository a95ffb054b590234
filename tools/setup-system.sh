#!/usr/bin/env bash
# System tools the tests need beyond the Python packages; installs only what is
# missing and upgrades nothing (quiet: one line per thing it does):
#  - clang with libFuzzer (Debian's clang + libclang-rt-14-dev) for the fuzz tests;
#  - valgrind (memcheck of the FMUs in their hosts), when the image lacks it;
#  - the cross compilers and the hosts that run their binaries: mingw-w64 and
#    wine64 (the win64 / x86_64-windows binaries), gcc-aarch64-linux-gnu and
#    qemu-user (the aarch64-linux binaries);
#  - libtbb12, which ecospy's engine library (the SSP test's ecos) links;
#  - VDMCheck2 (INTO-CPS FMI 2.0 checker) fetched from Maven Central with mvn, cached.
# gcc, cmake, mvn and the JDK come with the machine image.
#
# "Upgrades nothing": libclang-rt-14-dev needs libc6-i386, which must be the
# same version as the installed libc6; apt would pick the newest one and
# upgrade libc6 with it.  We pin libc6-i386 to the installed libc6's version,
# and refuse (saying so) any plan in which apt would still upgrade a package:
# the tests that need the tool then skip.
set -euo pipefail
cd "$(dirname "$0")/.."

log() { echo "setup-system: $*" >&2; }

missing=()
command -v clang >/dev/null 2>&1 || missing+=(clang)
# libFuzzer's runtime (a clang without it cannot link -fsanitize=fuzzer)
if ! ls /usr/lib/llvm-*/lib/clang/*/lib/linux/libclang_rt.fuzzer-x86_64.a >/dev/null 2>&1; then
    missing+=(libclang-rt-14-dev)
fi
command -v valgrind >/dev/null 2>&1 || missing+=(valgrind)
command -v x86_64-w64-mingw32-gcc >/dev/null 2>&1 || missing+=(gcc-mingw-w64-x86-64)
[ -x /usr/lib/wine/wine64 ] || command -v wine64 >/dev/null 2>&1 || missing+=(wine64)
command -v aarch64-linux-gnu-gcc >/dev/null 2>&1 || missing+=(gcc-aarch64-linux-gnu)
# the cross compiler's C library headers come in a package of their own
[ -f /usr/aarch64-linux-gnu/include/stdio.h ] || missing+=(libc6-dev-arm64-cross)
command -v qemu-aarch64 >/dev/null 2>&1 || missing+=(qemu-user)
ls /usr/lib/x86_64-linux-gnu/libtbb.so.12* >/dev/null 2>&1 || missing+=(libtbb12)

if [ ${#missing[@]} -gt 0 ]; then
    if [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null 2>&1; then
        log "${missing[*]} missing (not root, or no apt): the tests that need them are skipped"
    else
        pins=()
        libc=$(dpkg-query -W -f='${Version}' libc6 2>/dev/null || true)
        if [ -n "$libc" ] && [[ " ${missing[*]} " == *" libclang-rt-14-dev "* ]]; then
            pins+=("libc6-i386=$libc")
        fi
        apt_log=$(mktemp)
        trap 'rm -f "$apt_log"' EXIT
        # package lists only (installs nothing); needed on a fresh image
        if ! apt-get update -qq >"$apt_log" 2>&1; then
            log "apt-get update failed (offline?): ${missing[*]} not installed"; tail -n 3 "$apt_log" >&2
        else
            plan=$(apt-get -s install --no-install-recommends "${missing[@]}" "${pins[@]}" 2>&1 || true)
            upgrades=$(printf '%s\n' "$plan" | sed -n 's/^Inst \([^ ]*\) \[.*/\1/p' | tr '\n' ' ')
            if printf '%s\n' "$plan" | grep -q '^E:'; then
                log "apt cannot install ${missing[*]}: $(printf '%s\n' "$plan" | grep '^E:' | head -n 1)"
            elif [ -n "$upgrades" ]; then
                log "installing ${missing[*]} would upgrade $upgrades- not done; the tests that need them are skipped"
            else
                n=$(printf '%s\n' "$plan" | grep -c '^Inst ' || true)
                log "installing ${missing[*]} from Debian ($n packages, no upgrade)"
                if ! DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
                        "${missing[@]}" "${pins[@]}" >"$apt_log" 2>&1; then
                    log "apt-get install failed:"; tail -n 5 "$apt_log" >&2
                fi
            fi
        fi
    fi
fi

jar=$(bash wingflap/fmi/host/vdmcheck.sh)
log "VDMCheck2 at $jar"
