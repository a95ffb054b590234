"""Cost of the plant FMU's doStep: in the plain C host and through fmpy.

Prints numbers (not a test). Usage:  python benchmarks/bench_plant.py [--steps N]

- C host (wingflap/fmi/host/fmi2_host.c, spec `bench N`): N doSteps of a fixed size (step
  cache hit), N doSteps each followed by reading all 19 outputs, and steps
  whose size changes every time (cache miss: one 16 x 16 matrix exponential).
- fmpy FMU2Slave.doStep (ctypes): the same fixed-size stepping.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave

from wingflap.fmi import host as harness
from wingflap.fmus import native as build_native


def bench_fmpy(unzipdir: Path, steps: int, h: float = 1e-3) -> dict:
    md = read_model_description(str(unzipdir))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(unzipdir), modelIdentifier="WingFlap", instanceName="bench")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    out = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    t = 0.0
    fmu.doStep(t, h)
    t += h
    t0 = time.perf_counter()
    for _ in range(steps):
        fmu.doStep(t, h)
        t += h
    step_ns = (time.perf_counter() - t0) / steps * 1e9
    t0 = time.perf_counter()
    for _ in range(steps):
        fmu.doStep(t, h)
        t += h
        fmu.getReal(out)
    io_ns = (time.perf_counter() - t0) / steps * 1e9
    fmu.freeInstance()
    return {"fmpy_doStep_ns": step_ns, "fmpy_doStep_getAllOutputs_ns": io_ns}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=1_000_000, help="steps timed in C (fmpy: steps/20)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        fmu = build_native.build_fmu("WingFlap", tmp / "dist")
        unzipdir = harness.unzip(fmu, tmp / "fmu")
        host = harness.compile_host(tmp)
        res = harness.run_host(host, unzipdir, stop=1.0, step=1e-3, bench=args.steps, timeout=600)
        if not res.ok:
            print(res.stdout, res.stderr)
            return 1
        numbers = dict(res.bench)
        numbers.update(bench_fmpy(unzipdir, max(args.steps // 20, 1000)))
    for name, value in numbers.items():
        print(f"{name:<34} {value:12.1f} ns")
    return 0


if __name__ == "__main__":
    sys.exit(main())
