"""The co-simulation master: fixed-step FMI 2.0 co-simulation of a scenario.

``wingflap run SCENARIO [--out DIR] [--scheduler ADDR] [--set KEY=VALUE] [--stop T] [--no-plot]``

API (stable): ``run(scenario, out_dir=None, plot=True, on_step=None) -> RunResult``
runs ONE concrete scenario (``scenario.variants()`` gives them; a scenario
with cases or a sweep is run by :func:`wingflap.sweep.run_all`).

Step semantics (communication points t_0 < t_1 < ... from the step segments):

* ``gauss-seidel`` (default). The FMUs step one after another from t_k to
  t_k+1; just before an FMU steps, its inputs are set from its senders'
  current outputs. The order makes every receiver see, for its step
  [t_k, t_k+1], the sender's values AT t_k, made consistent through direct
  feedthrough: for a connection S.y -> R.u,
    - if y depends on S's inputs (ModelStructure/Outputs dependencies;
      pythonfmu controllers: a memoryless law u = f(inputs)), S steps before
      R: R then reads y computed from the inputs S was given for this step;
    - otherwise (a state output such as the plant's h, or a function of
      time such as the Disturbance's loads), R steps before S: R reads y(t_k)
      before S advances.
  For the closed loop plant -> controller -> plant this is the sample-and-hold
  loop u(t) = f(y(t_k)) on [t_k, t_k+1]; loads are sampled at the start of
  the step (right-continuous, the value "for the step that starts there").
  Constraints that form a cycle (an algebraic loop through feedthrough) are
  refused before anything runs.
* ``jacobi``: all outputs are read at t_k first, then all inputs set, then
  every FMU steps (any order). A feedthrough chain takes one step per link:
  a controller's u then lags one step (u on [t_k, t_k+1] = f(y(t_k-1))).

Input derivatives: a connection with ``derivative = "src.y_dot"`` also passes
d y/dt (order 1) with fmi2SetRealInputDerivatives, read from the same instant
as the value, so a receiver that interpolates inputs (the WingFlap plant:
first-order hold) follows a piecewise-linear load exactly.

Recording: row 0 is t_0 after initialisation and one exchange; row k+1 is
read after every FMU has stepped to t_k+1 (an input then shows the value
held over (t_k, t_k+1]).

Fast path: FMUs are loaded with fmpy (FMU2Slave); the step loop calls the raw
ctypes functions with value-reference and value arrays prepared once; results
go into a preallocated numpy array.
"""
from __future__ import annotations

import argparse
import atexit
import ctypes
import shutil
import sys
import time as _time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import results as _results
from .results import RunResult
from .scenario import Scenario, ScenarioError, split_name

__all__ = ["run", "RunResult", "RunError", "step_order", "main"]

_FMI_STATUS = ["OK", "Warning", "Discard", "Error", "Fatal", "Pending"]
_UNZIPPED: dict = {}


class RunError(RuntimeError):
    """An FMU call failed during a run; the message names instance, call, time and log."""


def _unzipped(path: Path) -> str:
    """Extract an FMU once per process (per path and modification time)."""
    from fmpy import extract

    key = (str(path), path.stat().st_mtime)
    if key not in _UNZIPPED:
        _UNZIPPED[key] = extract(str(path))
    return _UNZIPPED[key]


@atexit.register
def _cleanup_unzipped():
    for d in _UNZIPPED.values():
        shutil.rmtree(d, ignore_errors=True)
    _UNZIPPED.clear()


# ------------------------------------------------------------------ ordering

def step_order(sc: Scenario) -> list:
    """Instance names in Gauss-Seidel step order (see the module docstring)."""
    names = list(sc.fmus)
    before = {n: set() for n in names}        # before[R] = instances that must step before R
    why = {}
    for c in sc.connections:
        s, y = c.src
        r, _ = c.dst
        ft = sc.fmus[s].model.variables[y].depends_on_inputs
        a, b = (s, r) if ft else (r, s)
        before[b].add(a)
        why[(a, b)] = f"{c.source} -> {c.target} ({'feedthrough' if ft else 'no feedthrough'})"
    order, done = [], set()
    while len(order) < len(names):
        ready = [n for n in names if n not in done and before[n] <= done]
        if not ready:
            left = [n for n in names if n not in done]
            chain = [why[(a, b)] for b in left for a in before[b] if a in left]
            raise ScenarioError(sc.file, "connection",
                                "the connections form an algebraic loop (cannot order the steps): "
                                + "; ".join(chain))
        order.append(ready[0])
        done.add(ready[0])
    return order


# ------------------------------------------------------------------- slaves

_LOGGERS = []   # keep the ctypes callbacks alive as long as the process


class _Slave:
    """One instantiated FMU with raw ctypes entry points."""

    def __init__(self, inst, start: float, stop: float):
        from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
        from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE
        from fmpy import calloc, free

        self.name = inst.name
        self.info = inst.model
        self.log: list = []
        log = self.log

        def logger(env, instance_name, status, category, message):
            msg = message.decode(errors="replace") if message else ""
            log.append(f"[{_FMI_STATUS[status] if 0 <= status < 6 else status}] {msg}")
            del log[:-50]

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:
            from fmpy.logging import addLoggerProxy
            addLoggerProxy(ctypes.byref(cb))
        except Exception:   # formatting of variadic messages is then left out
            pass
        _LOGGERS.append((cb, logger))
        self.fmu = FMU2Slave(guid=inst.model.guid, unzipDirectory=_unzipped(Path(inst.path)),
                             modelIdentifier=inst.model.model_identifier, instanceName=inst.name)
        self.instantiated = False
        self.fmu.instantiate(visible=False, callbacks=cb, loggingOn=False)
        self.instantiated = True
        f = self.fmu._functions
        self.c = self.fmu.component
        self.get_real = f["fmi2GetReal"]
        self.set_real = f["fmi2SetReal"]
        self.do_step = f["fmi2DoStep"]
        self.set_der = f["fmi2SetRealInputDerivatives"]
        self.call("fmi2SetupExperiment", f["fmi2SetupExperiment"], self.c, 0, 0.0, start, 1, stop)

    def fail(self, what: str, status, t=None) -> RunError:
        when = f" at t = {t:.6g} s" if t is not None else ""
        tail = "\n  ".join(self.log[-8:]) or "(the FMU logged nothing)"
        label = _FMI_STATUS[status] if isinstance(status, int) and 0 <= status < 6 else status
        return RunError(f"{self.name}: {what} returned {label}{when}; FMU log:\n  {tail}")

    def call(self, what, fn, *args, t=None):
        try:
            status = fn(*args)
        except Exception as e:   # fmpy wrappers raise on error status
            raise self.fail(what, getattr(e, "status", str(e)), t) from None
        if status is not None and status > 1:
            raise self.fail(what, status, t)

    def set_parameters(self, params: dict):
        f = self.fmu._functions
        for name, value in params.items():
            v = self.info.variables[name]
            vr = (ctypes.c_uint * 1)(v.value_reference)
            if v.type == "Real":
                self.call(f"fmi2SetReal({name} = {value!r})", f["fmi2SetReal"], self.c, vr, 1,
                          (ctypes.c_double * 1)(value))
            elif v.type in ("Integer", "Enumeration"):
                self.call(f"fmi2SetInteger({name} = {value!r})", f["fmi2SetInteger"], self.c, vr, 1,
                          (ctypes.c_int * 1)(int(value)))
            elif v.type == "Boolean":
                self.call(f"fmi2SetBoolean({name} = {value!r})", f["fmi2SetBoolean"], self.c, vr, 1,
                          (ctypes.c_int * 1)(1 if value else 0))
            else:
                self.call(f"fmi2SetString({name})", f["fmi2SetString"], self.c, vr, 1,
                          (ctypes.c_char_p * 1)(str(value).encode()))

    def initialize(self):
        f = self.fmu._functions
        self.call("fmi2EnterInitializationMode", f["fmi2EnterInitializationMode"], self.c)
        self.call("fmi2ExitInitializationMode", f["fmi2ExitInitializationMode"], self.c)

    def close(self):
        if self.instantiated:
            try:
                self.fmu._functions["fmi2Terminate"](self.c)
            finally:
                self.fmu._functions["fmi2FreeInstance"](self.c)
                self.instantiated = False
        try:
            self.fmu.freeLibrary()
        except Exception:
            pass


@dataclass
class _Link:
    """All connections from one sender to one receiver, with their buffers."""

    sender: _Slave
    receiver: _Slave
    src_vr: object
    dst_vr: object
    n: int
    buf: object
    d_src_vr: object = None
    d_dst_vr: object = None
    d_n: int = 0
    d_buf: object = None
    d_order: object = None


def _links(sc: Scenario, slaves: dict) -> dict:
    """receiver name -> [_Link], grouped by sender, ctypes arrays prepared once."""
    groups: dict = {}
    for c in sc.connections:
        (s, y), (r, u) = c.src, c.dst
        g = groups.setdefault((s, r), {"v": [], "d": []})
        vy = sc.fmus[s].model.variables[y].value_reference
        vu = sc.fmus[r].model.variables[u].value_reference
        g["v"].append((vy, vu))
        if c.derivative:
            vd = sc.fmus[s].model.variables[c.der[1]].value_reference
            g["d"].append((vd, vu))
    out = {name: [] for name in sc.fmus}
    U, D, I = ctypes.c_uint, ctypes.c_double, ctypes.c_int
    for (s, r), g in groups.items():
        n = len(g["v"])
        link = _Link(slaves[s], slaves[r], (U * n)(*[a for a, _ in g["v"]]),
                     (U * n)(*[b for _, b in g["v"]]), n, (D * n)())
        m = len(g["d"])
        if m:
            link.d_src_vr = (U * m)(*[a for a, _ in g["d"]])
            link.d_dst_vr = (U * m)(*[b for _, b in g["d"]])
            link.d_n, link.d_buf, link.d_order = m, (D * m)(), (I * m)(*([1] * m))
        out[r].append(link)
    return out


def _transfer(link: _Link, t: float):
    s, r = link.sender, link.receiver
    st = s.get_real(s.c, link.src_vr, link.n, link.buf)
    if st > 1:
        raise s.fail("fmi2GetReal", st, t)
    st = r.set_real(r.c, link.dst_vr, link.n, link.buf)
    if st > 1:
        raise r.fail("fmi2SetReal", st, t)
    if link.d_n:
        st = s.get_real(s.c, link.d_src_vr, link.d_n, link.d_buf)
        if st > 1:
            raise s.fail("fmi2GetReal (derivative)", st, t)
        st = r.set_der(r.c, link.d_dst_vr, link.d_n, link.d_order, link.d_buf)
        if st > 1:
            raise r.fail("fmi2SetRealInputDerivatives", st, t)


# --------------------------------------------------------------------- run

def run(scenario: Scenario, out_dir=None, plot: bool = True, on_step=None) -> RunResult:
    """Run one concrete scenario; write CSV + JSON (+ PNG) into out_dir if given.

    on_step(k, t): called after every communication step (progress, tests);
    an exception there aborts the run (no file is written).
    """
    sc = scenario
    if not sc.is_concrete:
        raise ScenarioError(sc.file, "case" if sc.cases else "sweep",
                            f"{len(sc.variants())} runs: use scenario.variants() or wingflap.sweep.run_all")
    order = step_order(sc) if sc.algorithm == "gauss-seidel" else list(sc.fmus)
    grid = sc.time_grid()
    N = len(grid) - 1
    t_wall = _time.perf_counter()
    slaves: dict = {}
    try:
        for name in order:
            inst = sc.fmus[name]
            slaves[name] = sl = _Slave(inst, sc.start, sc.stop)
            sl.set_parameters(inst.parameters)
        for name in order:
            slaves[name].initialize()
        links = _links(sc, slaves)
        # recording: per slave one GetReal into a buffer viewed by numpy
        rec_groups = []
        grouped_names = []
        for name in order:
            vars_ = [split_name(q)[1] for q in sc.record if split_name(q)[0] == name]
            if not vars_:
                continue
            n = len(vars_)
            vr = (ctypes.c_uint * n)(*[sc.fmus[name].model.variables[v].value_reference for v in vars_])
            buf = (ctypes.c_double * n)()
            a = len(grouped_names)
            grouped_names += [f"{name}.{v}" for v in vars_]
            rec_groups.append((slaves[name], vr, n, buf, np.frombuffer(buf, dtype=np.float64), a, a + n))
        data = np.empty((N + 1, len(grouped_names)))

        def record(k, t):
            for sl, vr, n, buf, view, a, b in rec_groups:
                st = sl.get_real(sl.c, vr, n, buf)
                if st > 1:
                    raise sl.fail("fmi2GetReal (record)", st, t)
                data[k, a:b] = view

        all_links = [lk for name in order for lk in links[name]]
        jacobi = sc.algorithm == "jacobi"

        def exchange_jacobi(t):
            for lk in all_links:      # read every output first ...
                s = lk.sender
                st = s.get_real(s.c, lk.src_vr, lk.n, lk.buf)
                if st > 1:
                    raise s.fail("fmi2GetReal", st, t)
                if lk.d_n:
                    st = s.get_real(s.c, lk.d_src_vr, lk.d_n, lk.d_buf)
                    if st > 1:
                        raise s.fail("fmi2GetReal (derivative)", st, t)
            for lk in all_links:      # ... then set every input
                r = lk.receiver
                st = r.set_real(r.c, lk.dst_vr, lk.n, lk.buf)
                if st > 1:
                    raise r.fail("fmi2SetReal", st, t)
                if lk.d_n:
                    st = r.set_der(r.c, lk.d_dst_vr, lk.d_n, lk.d_order, lk.d_buf)
                    if st > 1:
                        raise r.fail("fmi2SetRealInputDerivatives", st, t)

        seq = [(slaves[name], links[name]) for name in order]
        t0 = grid[0]
        if jacobi:
            exchange_jacobi(t0)
        else:
            for sl, lks in seq:
                for lk in lks:
                    _transfer(lk, t0)
        record(0, t0)
        for k in range(N):
            t, h = float(grid[k]), float(grid[k + 1] - grid[k])
            if jacobi:
                if k:
                    exchange_jacobi(t)
                for sl, lks in seq:
                    st = sl.do_step(sl.c, t, h, 1)
                    if st > 1:
                        raise sl.fail("fmi2DoStep", st, t)
            else:
                for sl, lks in seq:
                    for lk in lks:
                        _transfer(lk, t)
                    st = sl.do_step(sl.c, t, h, 1)
                    if st > 1:
                        raise sl.fail("fmi2DoStep", st, t)
            record(k + 1, float(grid[k + 1]))
            if on_step is not None:
                on_step(k, float(grid[k + 1]))
    finally:
        for sl in slaves.values():
            sl.close()
    elapsed = _time.perf_counter() - t_wall
    perm = [grouped_names.index(q) for q in sc.record]
    data = data[:, perm]
    names = list(sc.record)
    if not np.all(np.isfinite(data)):
        bad = names[int(np.nonzero(~np.isfinite(data).all(axis=0))[0][0])]
        raise RunError(f"{sc.name} [{sc.label}]: {bad} became non-finite")
    metrics = _results.run_metrics(grid, names, data, sc.metrics.get("control"),
                                   sc.metrics.get("decay_fraction", 0.1))
    metrics["steps"] = N
    res = RunResult(sc.name, sc.label, grid, names, data, metrics, sc.as_dict(), {}, elapsed)
    if out_dir is not None:
        write_run(res, sc, Path(out_dir), plot=plot)
    return res


def run_stem(sc_or_label) -> str:
    """File stem of a run: its label made file-safe ('run' for an unlabeled run)."""
    label = sc_or_label if isinstance(sc_or_label, str) else sc_or_label.label
    safe = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in label).strip("_")
    while "__" in safe:
        safe = safe.replace("__", "_")
    return safe or "run"


def unit_of(sc: Scenario) -> dict:
    return {q: sc.fmus[split_name(q)[0]].model.variables[split_name(q)[1]].unit
            for q in sc.record if split_name(q)[0] in sc.fmus}


def write_run(res: RunResult, sc: Scenario, out: Path, plot: bool = True, stem: str | None = None):
    """CSV + JSON (+ PNG) of one run; every file written atomically."""
    stem = stem or run_stem(res.label)
    files = {"csv": out / f"{stem}.csv", "json": out / f"{stem}.json"}
    _results.write_csv(files["csv"], res.time, res.names, res.data)
    if plot:
        files["png"] = out / f"{stem}.png"
        _results.plot_runs(files["png"], [res], sc.plot["variables"], sc.plot["units"], unit_of(sc),
                           title=f"{sc.name} {res.label}".strip(), labels=sc.plot.get("labels"))
    res.files = {k: str(v) for k, v in files.items()}
    summary = {"scenario": res.scenario, "metrics": res.metrics, "elapsed_s": res.elapsed_s,
               "files": res.files,
               "metric_definitions": "see wingflap/results.py; control_energy = sum u_k^2 h_k "
                                     "(u held over each step), rms over the run (trapezoidal)"}
    _results.write_json(files["json"], summary)
    return files


# --------------------------------------------------------------------- CLI

def _parse_set(items) -> dict:
    import tomllib

    out = {}
    for item in items or []:
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise SystemExit(f"wingflap run: --set expects KEY=VALUE, got {item!r}")
        value = value.strip()
        try:
            out[key.strip()] = tomllib.loads(f"v = {value}")["v"]
        except tomllib.TOMLDecodeError:
            out[key.strip()] = value        # a bare string such as 1.02 V_F or 457 ft/s
    return out


def main(argv=None) -> int:
    from . import sweep as _sweep

    ap = argparse.ArgumentParser(prog="wingflap run", description="Run a scenario file (every case and sweep point).")
    ap.add_argument("scenario", type=Path)
    ap.add_argument("--out", type=Path, default=None, help="output folder (default: results/<name>/)")
    ap.add_argument("--scheduler", default=None, help="Dask scheduler address (tcp://host:port) for the runs")
    ap.add_argument("--set", action="append", metavar="KEY=VALUE",
                    help="override a parameter: V=\"1.02 V_F\", plant.zeta_beta=0.005, master.step=0.002")
    ap.add_argument("--stop", type=float, default=None, help="stop time (s), overrides the file")
    ap.add_argument("--no-plot", action="store_true", help="write no PNG files")
    ap.add_argument("--workers", type=int, default=None, help="processes (default: all cores; 1 = serial)")
    ap.add_argument("--dist", type=Path, default=None, help="folder of built FMUs (default: dist/)")
    args = ap.parse_args(argv)
    try:
        sc = __import__("wingflap.scenario", fromlist=["load"]).load(
            args.scenario, dist=args.dist, overrides=_parse_set(args.set), stop=args.stop)
        out = args.out or Path("results") / sc.name
        t0 = _time.perf_counter()
        summary = _sweep.run_all(sc, out, workers=args.workers, scheduler=args.scheduler,
                                 plot=not args.no_plot)
    except (ScenarioError, RunError) as e:
        print(f"wingflap run: {e}", file=sys.stderr)
        return 1
    print(f"{sc.name}: {len(summary.results)} run(s) in {_time.perf_counter() - t0:.1f} s -> {out}")
    for r in summary.results:
        m = r.metrics["variables"]
        parts = [f"{r.label or 'run'}:"]
        for q in sc.plot["variables"][:3]:
            if q in m:
                parts.append(f"peak|{q}| = {m[q]['peak']:.4g}")
        if "control" in r.metrics and r.metrics["control"]["variable"] not in sc.plot["variables"][:3]:
            parts.append(f"peak|u| = {r.metrics['control']['peak_u']:.4g}")
        print("  " + "  ".join(parts))
    return 0
