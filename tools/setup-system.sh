#!/usr/bin/env bash
# System tools the tests need beyond the Python packages (idempotent, quick when present):
#  - clang with libFuzzer (Debian's clang brings libclang-rt-*-dev) for the plant's fuzz target;
#  - valgrind (memcheck of the C plant in its host), when the image lacks it;
#  - VDMCheck2 (INTO-CPS FMI 2.0 checker) fetched from Maven Central with mvn, cached.
# gcc, mvn and the JDK come with the machine image.
set -euo pipefail
cd "$(dirname "$0")/.."

missing=()
command -v clang >/dev/null 2>&1 || missing+=(clang)
command -v valgrind >/dev/null 2>&1 || missing+=(valgrind)
if [ ${#missing[@]} -gt 0 ]; then
    if [ "$(id -u)" = 0 ]; then
        echo "setup-system: installing ${missing[*]} from Debian" >&2
        apt-get update -qq >&2
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >&2
    else
        echo "setup-system: ${missing[*]} missing and not root: the tests that need them are skipped" >&2
    fi
fi

jar=$(bash wingflap/host/vdmcheck.sh)
echo "setup-system: VDMCheck2 at $jar" >&2
