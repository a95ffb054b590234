#!/usr/bin/env bash
# Fetch VDMCheck2 (the INTO-CPS VDM-SL checker of FMI 2.0 modelDescription.xml)
# from Maven Central into a cache folder, once, and print the path of its jar.
#
#   jar=$(bash wingflap/fmi/host/vdmcheck.sh) && java -jar "$jar" some.fmu
# (installed as package data; `wingflap check` runs it itself when no jar is found)
#
# The plain vdmcheck2 jar on Maven Central is only the front end: it runs VDMJ
# on the FMI 2.0 rule model found *beside the jar*. The complete tool is the
# distribution zip (classifier distribution-rules), so that is what we fetch.
#
# Environment:
#   VDMCHECK_VERSION  (default 1.1.3, the only release on Maven Central)
#   VDMCHECK_CACHE    (default ${XDG_CACHE_HOME:-$HOME/.cache}/wingflap)
# Needs: mvn, java (17 works), unzip or python3.
set -euo pipefail

version="${VDMCHECK_VERSION:-1.1.3}"
cache="${VDMCHECK_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/wingflap}"
dest="$cache/vdmcheck-$version"
jar="$dest/vdmcheck2.jar"

if [[ -f "$jar" && -d "$dest/fmi2-rule-model" ]]; then
    echo "$jar"
    exit 0
fi

command -v mvn >/dev/null || { echo "vdmcheck.sh: mvn is not installed" >&2; exit 2; }
mkdir -p "$cache"
artifact="org.into-cps.vdmcheck.fmi2:vdmcheck2:$version:zip:distribution-rules"
zip="$cache/vdmcheck2-$version-distribution-rules.zip"
if [[ ! -f "$zip" ]]; then
    # dependency:copy needs no project; mvn's own output goes to stderr so that
    # stdout carries the jar path only.
    mvn -B -q -Dstyle.color=never dependency:copy -Dartifact="$artifact" -DoutputDirectory="$cache" \
        -Dmdep.useBaseVersion=true >&2 \
        || { echo "vdmcheck.sh: mvn could not fetch $artifact" >&2; exit 2; }
fi

tmp="$(mktemp -d "$cache/unpack.XXXXXX")"
trap 'rm -rf "$tmp"' EXIT
if command -v unzip >/dev/null; then
    unzip -q "$zip" -d "$tmp"
else
    python3 -m zipfile -e "$zip" "$tmp"
fi
# The zip holds one folder, vdmcheck-<version>/; move it into place atomically
# so that a concurrent run never sees half a tool.
inner="$(find "$tmp" -mindepth 1 -maxdepth 1 -type d | head -n 1)"
[[ -f "$inner/vdmcheck2.jar" ]] || { echo "vdmcheck.sh: $zip holds no vdmcheck2.jar" >&2; exit 2; }
rm -rf "$dest.new" && mv "$inner" "$dest.new" && rm -rf "$dest" && mv "$dest.new" "$dest"
echo "$jar"
