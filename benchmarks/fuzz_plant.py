"""Fuzz a native FMU's FMI entry points with libFuzzer for a bounded time.

    python benchmarks/fuzz_plant.py [--model WingFlap] [--seconds 300] [--jobs 1] [--fmu X.fmu] [--corpus DIR]

Builds dist/<model>.fmu if needed (default the plant; any native model),
compiles tests/fuzz/fuzz_fmu.c with the sources the FMU carries (clang -O1,
-fsanitize=fuzzer,address,undefined), seeds a corpus (kept in --corpus,
default ~/.cache/wingflap/fuzz-corpus/<model>, so that later runs start where
this one stopped) and prints executions per second, coverage and corpus size.
Exit status: libFuzzer's (non-zero: a crash, leak or timeout was found; the reproducer
is written as crash-*/leak-*/timeout-* in the corpus folder's parent).
"""

from __future__ import annotations

import argparse
import importlib.util
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("fuzzbuild", REPO / "tests" / "fuzz" / "fuzzbuild.py")
fuzzbuild = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fuzzbuild)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=int, default=300, help="total fuzzing time (default 300)")
    ap.add_argument("--jobs", type=int, default=1, help="parallel fuzzing processes (default 1)")
    ap.add_argument("--model", default="WingFlap", help="native model to fuzz (default WingFlap)")
    ap.add_argument("--fmu", type=Path, default=None, help="its FMU (default: build dist/<model>.fmu)")
    ap.add_argument(
        "--corpus",
        type=Path,
        default=None,
        help="corpus folder, kept between runs (default ~/.cache/wingflap/fuzz-corpus/<model>)",
    )
    args = ap.parse_args(argv)
    if args.corpus is None:
        args.corpus = Path.home() / ".cache" / "wingflap" / "fuzz-corpus" / args.model
    if fuzzbuild.find_clang() is None:
        print("clang not found: apt-get install clang", file=sys.stderr)
        return 2
    fmu = args.fmu
    if fmu is None:
        from wingflap.fmus import native as build_native
        from wingflap.paths import dist_dir

        if args.model not in build_native.available_models():
            print(
                f"no native model {args.model!r} (have {', '.join(build_native.available_models())})", file=sys.stderr
            )
            return 2
        fmu = build_native.ensure_built(dist_dir(), models=[args.model])[args.model]
    work = Path(tempfile.mkdtemp(prefix=f"fuzz-{args.model}-"))
    t0 = time.perf_counter()
    target = fuzzbuild.build(fmu, work, kind="libfuzzer")
    print(f"built {target} in {time.perf_counter() - t0:.1f} s")
    args.corpus.mkdir(parents=True, exist_ok=True)
    fuzzbuild.seed_corpus(fmu, args.corpus)
    n0 = len(list(args.corpus.iterdir()))
    cmd = [
        str(target),
        f"-max_total_time={args.seconds}",
        "-timeout=5",
        "-rss_limit_mb=2048",
        "-print_final_stats=1",
        f"-artifact_prefix={args.corpus.parent}/",
        str(args.corpus),
    ]
    if args.jobs > 1:
        cmd[1:1] = [f"-jobs={args.jobs}", f"-workers={args.jobs}"]
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=work)
    log = p.stderr
    (work / "fuzz.log").write_text(log)
    execs = re.findall(r"stat::number_of_executed_units:\s*(\d+)", log)
    speed = re.findall(r"stat::average_exec_per_sec:\s*(\d+)", log)
    cov = re.findall(r"cov: (\d+) ft: (\d+)", log)
    print(f"fuzzed {args.seconds} s: exit status {p.returncode}")
    if execs:
        print(f"executions          {sum(map(int, execs))}")
    if speed:
        print(f"executions per s    {sum(map(int, speed))}")
    if cov:
        print(f"coverage            {cov[-1][0]} edges, {cov[-1][1]} features")
    print(f"corpus              {n0} -> {len(list(args.corpus.iterdir()))} inputs in {args.corpus}")
    print(f"log                 {work / 'fuzz.log'}")
    if p.returncode:
        print(log[-3000:], file=sys.stderr)
    return p.returncode


if __name__ == "__main__":
    sys.exit(main())
