"""Per-call cost of pythonfmu 0.7.0 FMUs through the raw ctypes entry points (what
wingflap.cosim.master calls): a trivial pythonfmu FMU (10 Real inputs, 1 output, do_step
returns True: pythonfmu's own floor), our LQR and Disturbance FMUs (the floor plus
our Python), and the C plant (ctypes + C: the host's own floor).

Usage: python bench_pythonfmu_floor.py [--calls 20000] [--repeat 5]
Prints microseconds per call, best of --repeat loops of --calls calls.
"""

from __future__ import annotations

import argparse
import ctypes
import tempfile
import textwrap
import time
from pathlib import Path

TRIVIAL = textwrap.dedent("""
    from pythonfmu import Fmi2Causality, Fmi2Slave, Real

    class Trivial(Fmi2Slave):
        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            for k in range(10):
                setattr(self, f"x{k}", 0.0)
                self.register_variable(Real(f"x{k}", causality=Fmi2Causality.input))
            self.y = 0.0
            self.register_variable(Real("y", causality=Fmi2Causality.output))

        def do_step(self, current_time, step_size):
            return True
""")


def open_fmu(path: Path, params=None):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU2Slave(
        guid=md.guid,
        unzipDirectory=extract(str(path)),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName=path.stem,
    )
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    for k, v in (params or {}).items():
        s.setReal([vr[k]], [v])
    s.exitInitializationMode()
    return s, vr


def per_call(fn, calls: int, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, time.perf_counter() - t)
    return best / calls * 1e6


def measure(s, vr, ins, out, calls, repeat, step=True):
    f, c = s._functions, s.component
    U, D = ctypes.c_uint, ctypes.c_double
    n = len(ins)
    rows = {}
    if n:
        vin, buf = (U * n)(*[vr[k] for k in ins]), (D * n)(*[1e-3 * (k + 1) for k in range(n)])
        v1, b1 = (U * 1)(vr[ins[0]]), (D * 1)(1e-3)
        rows["fmi2SetReal, 1 value"] = per_call(lambda: f["fmi2SetReal"](c, v1, 1, b1), calls, repeat)
        rows[f"fmi2SetReal, {n} values"] = per_call(lambda: f["fmi2SetReal"](c, vin, n, buf), calls, repeat)
    vo, bo = (U * 1)(vr[out]), (D * 1)()
    rows[f"fmi2GetReal, 1 value ({out})"] = per_call(lambda: f["fmi2GetReal"](c, vo, 1, bo), calls, repeat)
    if n:  # what a Gauss-Seidel master does per step for a feedthrough controller

        def set_get():
            f["fmi2SetReal"](c, vin, n, buf)
            f["fmi2GetReal"](c, vo, 1, bo)

        rows[f"fmi2SetReal({n}) + fmi2GetReal({out})"] = per_call(set_get, calls, repeat)
    if step:
        t = [0.0]

        def do_step():
            f["fmi2DoStep"](c, t[0], 1e-6, 1)
            t[0] += 1e-6

        rows["fmi2DoStep"] = per_call(do_step, calls, repeat)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--calls", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    from pythonfmu import FmuBuilder

    from wingflap.fmus import build

    with tempfile.TemporaryDirectory() as td:
        td = Path(td)
        (td / "trivial.py").write_text(TRIVIAL)
        trivial = FmuBuilder.build_FMU(td / "trivial.py", dest=td)
        dist = td / "dist"
        fmus = build.build_all(dist)
        cases = [
            ("trivial pythonfmu FMU", trivial, {}, [f"x{k}" for k in range(10)], "y"),
            ("LQR (ours)", fmus["LQR"], {}, [f"x[{k}]" for k in range(1, 11)], "u"),
            ("Disturbance (ours), kind 1", fmus["Disturbance"], {"t_p": 1e9}, [], "f_b"),
            ("WingFlap plant (C)", fmus["WingFlap"], {}, ["u", "w_G", "f_b"], "alpha"),
        ]
        print(f"us per call, best of {args.repeat} x {args.calls} calls (raw ctypes, as wingflap.cosim.master)")
        for label, path, params, ins, out in cases:
            s, vr = open_fmu(Path(path), params)
            for what, us in measure(s, vr, ins, out, args.calls, args.repeat).items():
                print(f"  {label:<28} {what:<36} {us:7.2f}")
            s.terminate()
            s.freeInstance()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
