"""Cost of one macro step of every native FMU in the plain C host: set its
inputs, fmi2DoStep, read its outputs (the controller's share of a closed loop).

Prints numbers (not a test). Target (the portable-FMU issue): each native
controller's set inputs + doStep + get outputs <= 0.2 us. Per model, from the C
host's bench mode (wingflap/fmi/host/fmi2_host.c, spec `bench N`):
  doStep          N doSteps of a fixed size
  set+step+get    every Real input in one fmi2SetReal (values alternating between
                  two vectors), fmi2DoStep, every Real output in one fmi2GetReal:
                  what a master pays per macro step
Each is the best of --repeat measures: on a shared machine the least disturbed.
With --callgrind (valgrind installed): also the instructions of one
set+step+get, counted by callgrind over the same loop (the host toggles the
count on around it), a number a loaded machine does not change.

Usage: python benchmarks/bench_fmus.py [--steps N] [--repeat R] [--callgrind] [--models WingFlap LQR ...]
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import shutil
import sys
import tempfile
from pathlib import Path

from wingflap.fmi import host as harness
from wingflap.fmus import native as build_native

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_peers import cpu_model  # noqa: E402

CONTROLLERS = ("VelocityFeedback", "LQR", "MBB", "FLC", "FuzzyPD")
TARGET_NS = 200.0


def instructions_per_step(host: Path, unzipped: Path, tmp: Path, steps: int = 20_000) -> float:
    """Instructions (callgrind's Ir) of one set inputs + doStep + get outputs."""
    out = tmp / f"callgrind.{unzipped.name}.out"
    res = harness.run_host(
        host,
        unzipped,
        stop=1.0,
        step=1e-3,
        bench=steps,
        timeout=900,
        wrapper=["valgrind", "--tool=callgrind", "--collect-atstart=no", f"--callgrind-out-file={out}"],
    )
    if not res.ok:
        raise RuntimeError(f"the C host under callgrind failed: {res.stderr[-500:]}")
    total = re.search(r"^(?:summary|totals):\s+(\d+)", out.read_text(), re.M)
    return int(total.group(1)) / steps


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=500_000, help="steps timed per measure")
    ap.add_argument(
        "--repeat",
        type=int,
        default=5,
        help="measures per model; the best is printed (the least disturbed by other load)",
    )
    ap.add_argument("--callgrind", action="store_true", help="also count instructions (valgrind)")
    ap.add_argument("--models", nargs="*", default=None, help="default: every native model")
    args = ap.parse_args(argv)
    models = args.models or build_native.available_models()
    if args.callgrind and not shutil.which("valgrind"):
        ap.error("--callgrind needs valgrind on PATH")
    print(
        f"machine: {cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
        f"load average {os.getloadavg()[0]:.2f}; best of {args.repeat} measures of {args.steps} steps"
    )
    print(
        f"{'model':<18} {'doStep ns':>10} {'set+step+get ns':>16} {'instructions':>13} "
        f"{'inputs':>7} {'outputs':>8}  target"
    )
    missed = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        host = harness.compile_host(tmp)
        for model in models:
            fmu = build_native.build_fmu(model, tmp / "dist")
            unzipped = harness.unzip(fmu, tmp / model)
            md = harness.model_description(unzipped)
            n_in = sum(v.causality == "input" for v in md.modelVariables)
            n_out = sum(v.causality == "output" for v in md.modelVariables)
            b = {}
            for _ in range(args.repeat):
                res = harness.run_host(host, unzipped, stop=1.0, step=1e-3, bench=args.steps, timeout=900)
                if not res.ok:
                    print(f"{model:<18} the C host failed:\n{res.stdout[-2000:]}{res.stderr[-2000:]}")
                    return 1
                b = {k: min(v, b.get(k, v)) for k, v in res.bench.items()}
            full = b["setInputs_doStep_getAllOutputs_ns"]
            verdict = ""
            if model in CONTROLLERS:
                verdict = "met" if full <= TARGET_NS else "MISSED"
                if full > TARGET_NS:
                    missed.append(model)
            ir = f"{instructions_per_step(host, unzipped, tmp):13.0f}" if args.callgrind else f"{'':13}"
            print(f"{model:<18} {b['doStep_ns']:10.1f} {full:16.1f} {ir} {n_in:7d} {n_out:8d}  {verdict}")
    print(
        f"\ncontrollers' set inputs + doStep + get outputs <= {TARGET_NS:g} ns: "
        + ("met by all" if not missed else f"missed by {', '.join(missed)}")
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
