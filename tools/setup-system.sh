#!/usr/bin/env bash
# System tools the tests need beyond the Python packages (idempotent, quick when present):
#  - clang with libFuzzer (Debian's clang brings libclang-rt-*-dev) for the plant's fuzz target;
#  - VDMCheck2 (INTO-CPS FMI 2.0 checker) fetched from Maven Central with mvn, cached.
# gcc, valgrind, mvn and the JDK come with the machine image.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! command -v clang >/dev/null 2>&1; then
    if [ "$(id -u)" = 0 ]; then
        echo "setup-system: installing clang (libFuzzer) from Debian" >&2
        apt-get update -qq >&2
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq clang >&2
    else
        echo "setup-system: clang missing and not root: the fuzz test will be skipped" >&2
    fi
fi

jar=$(bash .ci/vdmcheck.sh)
echo "setup-system: VDMCheck2 at $jar" >&2
