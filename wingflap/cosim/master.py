"""The co-simulation master: fixed-step co-simulation of a scenario (FMI 2.0 and FMI 3.0 FMUs).

API (stable): ``run(scenario, out_dir=None, plot=True, on_step=None, loop=None) -> RunResult``
runs ONE concrete scenario (``scenario.variants()`` gives them; a scenario with cases
or a sweep is run by :func:`wingflap.cosim.sweep.run_all`; files are written by
wingflap.cosim.outputs; the command line is wingflap.cli.run). Gauss-Seidel (default)
or Jacobi over fmpy-loaded FMUs, multi-rate FMUs, computational delays and input
derivatives; every FMI status above fmi2Warning stops the run with a RunError naming
the instance, the call, the time and the FMU's last log lines. The set-up is
:mod:`wingflap.cosim.plan`, the step loops (compiled and Python, bit-identical)
:mod:`wingflap.cosim.loops`. The specification (step semantics, the value on a link,
delays, input derivatives, recording, FMI 3.0, loops): docs/master.md.
"""

from __future__ import annotations

import time as _time
from pathlib import Path

import numpy as np

from wingflap.cosim.loops import LOOPS, _choose_loop, _native_run, _python_loop, native_loop
from wingflap.cosim.plan import RunError, _Plan, _Slave, step_order
from wingflap.cosim.scenario import Scenario, ScenarioError
from wingflap.results import run as _results
from wingflap.results.run import RunResult

# the public API (RunError and step_order are defined in plan, native_loop in loops)
__all__ = ["run", "RunResult", "RunError", "step_order", "LOOPS", "native_loop"]


def run(scenario: Scenario, out_dir=None, plot: bool = True, on_step=None, loop: str | None = None) -> RunResult:
    """Run one concrete scenario; write CSV + JSON (+ PNG) into out_dir if given.

    on_step(k, t): called after every communication step (progress, tests);
    an exception there aborts the run (no file is written).
    loop: "native", "python" or "auto" (None: $WINGFLAP_LOOP, else auto; see
    docs/master.md, "Loops").
    """
    sc = scenario
    if not sc.is_concrete:
        raise ScenarioError(
            sc.file,
            "case" if sc.cases else "sweep",
            f"{len(sc.variants())} runs: use scenario.variants() or wingflap.cosim.sweep.run_all",
        )
    order = step_order(sc) if sc.algorithm == "gauss-seidel" else list(sc.fmus)
    kind, lib = _choose_loop(loop, [n for n, i in sc.fmus.items() if i.model.is_fmi3])
    t_wall = _time.perf_counter()
    slaves: dict = {}
    try:
        for name in order:
            inst = sc.fmus[name]
            slaves[name] = sl = _Slave(inst)
            sl.start(sc.start, sc.stop)
            sl.set_parameters(inst.parameters)
        for name in order:
            slaves[name].initialize()
        plan = _Plan(sc, slaves, order)
        plan.read_initial_outputs()
        if kind == "native":
            _native_run(lib, plan, on_step)
        else:
            _python_loop(plan, on_step)
    finally:
        for sl in slaves.values():
            sl.close()
    elapsed = _time.perf_counter() - t_wall
    grid = plan.grid
    perm = [plan.columns.index(q) for q in sc.record]
    data = plan.data[:, perm]
    names = list(sc.record)
    if not np.all(np.isfinite(data)):
        bad = names[int(np.nonzero(~np.isfinite(data).all(axis=0))[0][0])]
        raise RunError(f"{sc.name} [{sc.label}]: {bad} became non-finite")
    metrics = _results.run_metrics(grid, names, data, sc.metrics.get("control"), sc.metrics.get("decay_fraction", 0.1))
    metrics["steps"] = plan.N
    metrics["loop"] = kind
    from wingflap.cosim import outputs as _outputs

    res = RunResult(
        sc.name, sc.label, grid, names, data, metrics, sc.as_dict(), {}, elapsed, units=_outputs.units_of(sc)
    )
    if out_dir is not None:
        _outputs.write_run(res, sc, Path(out_dir), plot=plot)
    return res
