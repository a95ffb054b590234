"""The co-simulation master: fixed-step co-simulation of a scenario (FMI 2.0 and FMI 3.0 FMUs).

API (stable): ``run(scenario, out_dir=None, plot=True, on_step=None, loop=None) -> RunResult``
runs ONE concrete scenario (``scenario.variants()`` gives them; a scenario
with cases or a sweep is run by :func:`wingflap.cosim.sweep.run_all`; files are
written by wingflap.cosim.outputs; the command line is wingflap.cli.run).

Step semantics. Master steps k = 0, 1, ... go from t_k to t_k+1 (the
communication points of the step segments). An FMU's communication step is
the master's unless its ``[fmu.X] step`` says otherwise: ratio r = its step /
the master step (a whole number in every segment); it steps only in master
steps k with k % r == 0 (counted from the segment start: every segment holds a
whole number of its steps), from t_k over r steps (to t_k+r). Its inputs are
set just before it steps; its outputs hold between its steps.

Value on a link. What an FMU S presents to its receivers over one of its
communication periods [t_j, t_j+r) is read at t_j:
  - an output that depends on S's inputs (feedthrough, ModelStructure/Outputs;
    pythonfmu controllers: a memoryless law u = f(inputs)) is read right after
    S stepped from t_j (so from the inputs S was given at t_j);
  - any other output (a state output such as the plant's h, a function of
    time such as the Disturbance's loads) is read at t_j before S steps: its
    value y(t_j).
A receiver stepping at t_k (t_j <= t_k < t_j+r) gets that value (a zero-order
hold of the sender's communication points; with one rate this is "the sender's
current output"). Between a slow sender's points this deliberately differs
from the sender's literal current output, which for a state output would
already be y(t_j+r): a receiver never sees the future.

* ``gauss-seidel`` (default). The FMUs step one after another in an order made
  from the connections: for S.y -> R.u without delay, if y feeds through, S
  steps before R (R then reads y computed from the inputs S was given for this
  step); otherwise R steps before S (R reads y(t_k) before S advances). For
  the closed loop plant -> controller -> plant this is the sample-and-hold loop
  u(t) = f(y(t_k)) on [t_k, t_k+1]; loads are sampled at the start of the step
  (right-continuous, the value "for the step that starts there"). Constraints
  that form a cycle (an algebraic loop through feedthrough) are refused before
  anything runs; a delayed connection imposes no order (its value is from an
  earlier period), so a delay breaks such a loop.
* ``jacobi``: at t_k every due FMU's inputs are set from values all read at
  t_k, before any FMU steps; then the due FMUs step (any order). A feedthrough
  chain takes one communication period per link: a controller's u lags one
  step (u on [t_k, t_k+1] = f(y(t_k-1)) at one rate).

Delays (``[[connection]] delay = N``, a computational delay): the receiver
gets the sender's value as it was N sender communication points earlier (held
between them); until the sender has made N steps, the sender's initial output
(what it outputs after initialisation, before the master set any input).
Digital control at 200 Hz with one sample of delay: u on [t_j, t_j+1) (controller
points) = f(y(t_j-1)), u = f(initial inputs) on the first period.

Input derivatives: a connection with ``derivative = "src.y_dot"`` also passes
d y/dt (order 1) with fmi2SetRealInputDerivatives, read at the same instant as
the value, so a receiver that interpolates inputs (the WingFlap plant:
first-order hold) follows a piecewise-linear load exactly. A receiver with
r > 1 extrapolates that line over its whole step r h. A sender with r > 1
read between its points at t_k > t_j passes its line continued,
y(t_j) + (t_k - t_j) y'(t_j), with the slope y'(t_j) (the first-order hold of
the sender's points, not a second value). A connection cannot have both a
derivative and a delay (the scenario refuses it).

Recording: row 0 is t_0 after initialisation and one exchange; row k+1 is
read after the FMUs due in master step k have stepped (an input then shows the
value held over (t_k, t_k+1]). A variable of an FMU with r > 1 changes only
when that FMU is called: its inputs and feedthrough outputs are re-read in the
master steps it steps in (held over its period), its other outputs when it
reaches a communication point (so row k shows y(t_j) of its latest point
t_j <= t_k: the value its receivers get, exact at its points).

FMI 3.0. A scenario picks the FMI 3.0 build of a model per FMU (``flavour =
"fmi3"``: dist/fmi3/<Model>.fmu) or names any FMI 3.0 co-simulation FMU by
path; FMI 2.0 and 3.0 FMUs mix freely. The master makes the same calls in
FMI 3.0's terms: start and stop go to fmi3EnterInitializationMode (no setup
call), Real values are fmi3GetFloat64/fmi3SetFloat64, Integer parameters
fmi3SetInt32, and an input derivative is set on the receiver's der(<input>)
variable with fmi3SetFloat64 (FMI 3.0 has no fmi2SetRealInputDerivatives);
fmi3DoStep's out arguments are checked (a step that asks to terminate or
returns early stops the run, fmi3Discard with the reason in the log). The
results equal those with the FMI 2.0 build (the same model code: bit for bit,
tests/test_fmi3.py).

Loops. fmpy loads, parameterises and initialises the FMUs (through
wingflap.fmi.adapter); the fixed-step loop then runs either
  - ``native``: wingflap/fmi/host/cosim_loop.c, compiled at first use into the
    cache folder (wingflap.fmi.host.compile_cosim_loop: $CC or cc; the cache is
    $WINGFLAP_CACHE, else ~/.cache/wingflap), called once through ctypes with a
    plan of function pointers, component handles, value-reference arrays and
    buffers (the GIL released: pythonfmu FMUs take it in their own calls);
  - ``python``: the same loop in Python over the FMUs' ctypes entry points.
Both make the same FMI calls with the same values (bit-identical results,
tests/test_master.py). ``loop=None`` means $WINGFLAP_LOOP, else ``auto``: the
native loop, or, when it cannot be compiled or loaded (no C compiler), the
Python loop with one RuntimeWarning per process saying why; ``native`` makes
that a RunError. cosim_loop.c's plan holds FMI 2.0 function pointers: an FMI
3.0 FMU is handed C trampolines of those signatures that forward to its fmi3
functions (wingflap.fmi.adapter.fmi3_trampolines, compiled at first use like
the loop), so both loops run any mix of FMI 2.0 and 3.0 FMUs, bit-identically. RunResult.metrics["loop"] says which ran. Every FMI status
above fmi2Warning stops the run with a RunError naming the instance, the call,
the time and the FMU's last log lines; every instance is terminated and freed.
"""
from __future__ import annotations

import ctypes
import itertools
import os
import sys
import time as _time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from wingflap.fmi import adapter as _fmi
from wingflap.results import run as _results
from wingflap.results.run import RunResult
from wingflap.cosim.scenario import Scenario, ScenarioError, segment_steps, split_name

__all__ = ["run", "RunResult", "RunError", "step_order", "main", "LOOPS", "native_loop"]

LOOPS = ("auto", "native", "python")
CHUNK = 1 << 16      # master steps per native call: Ctrl-C is seen between calls
_CALL_NAMES = ("fmi2GetReal", "fmi2GetReal (derivative)", "fmi2SetReal", "fmi2SetRealInputDerivatives",
               "fmi2DoStep", "fmi2GetReal (record)")   # cosim_loop.c's CALL_* codes


class RunError(RuntimeError):
    """A run failed: an FMU call (the message names instance, call, time and log),
    or the loop asked for cannot run."""


# ------------------------------------------------------------------ ordering

def step_order(sc: Scenario) -> list:
    """Instance names in Gauss-Seidel step order (see the module docstring)."""
    names = list(sc.fmus)
    before = {n: set() for n in names}        # before[R] = instances that must step before R
    why = {}
    for c in sc.connections:
        if c.delay:          # a value from an earlier period: no constraint
            continue
        s, y = c.src
        r, _ = c.dst
        ft = _feeds_through(sc, s, y)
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
                                + "; ".join(chain) + " (a delay = 1 on one of them breaks it)")
        order.append(ready[0])
        done.add(ready[0])
    return order


def _feeds_through(sc: Scenario, inst: str, var: str) -> bool:
    dep = sc.fmus[inst].model.variables[var].depends_on_inputs
    return dep is None or bool(dep)     # unknown: assume it does (the safe order)


# ------------------------------------------------------------------- slaves

# The FMI 3.0 call behind each FMI 2.0 call name the master reports.
_FMI3_CALLS = (("fmi2GetReal", "fmi3GetFloat64"), ("fmi2SetRealInputDerivatives", "fmi3SetFloat64 (der inputs)"),
               ("fmi2SetReal", "fmi3SetFloat64"), ("fmi2SetInteger", "fmi3SetInt32"),
               ("fmi2SetBoolean", "fmi3SetBoolean"), ("fmi2SetString", "fmi3SetString"),
               ("fmi2DoStep", "fmi3DoStep"), ("fmi2Instantiate", "fmi3InstantiateCoSimulation"),
               ("fmi2SetupExperiment", "fmi3EnterInitializationMode (start, stop)"),
               ("fmi2EnterInitializationMode", "fmi3EnterInitializationMode"),
               ("fmi2ExitInitializationMode", "fmi3ExitInitializationMode"))


class _Slave:
    """One instantiated FMU: status-checked set-up calls, raw entry points for the loops."""

    def __init__(self, inst):
        self.name = inst.name
        self.info = inst.model
        self.fmi3 = inst.model.is_fmi3
        cls = _fmi.Fmu3Slave if self.fmi3 else _fmi.Fmu2Slave
        try:
            self.fmu = cls(inst.path, inst.model.guid, inst.model.model_identifier, inst.name)
        except Exception as e:      # no binary for this platform, a library that does not load
            raise RunError(f"{inst.name}: cannot load {inst.path}: {e}") from None
        self.log = self.fmu.log
        self.get_real = self.fmu.get_real
        self.set_real = self.fmu.set_real
        self.do_step = self.fmu.do_step
        self.set_der = self.fmu.set_real_input_derivatives
        self.c = None

    def start(self, start: float, stop: float):
        try:
            self.fmu.instantiate()
        except RuntimeError as e:
            raise self.fail("fmi2Instantiate", "NULL") from None
        self.c = self.fmu.component
        self.call("fmi2SetupExperiment", self.fmu.setup_experiment, start, stop)

    def fail(self, what: str, status, t=None) -> RunError:
        if self.fmi3:     # the loops name FMI 2.0 calls: say which FMI 3.0 call failed
            for a, b in _FMI3_CALLS:
                what = what.replace(a, b)
            self.fmu.step_note()     # why a step of the compiled loop was discarded, into the log
        when = f" at t = {t:.6g} s" if t is not None else ""
        tail = "\n  ".join(self.log[-8:]) or "(the FMU logged nothing)"
        return RunError(f"{self.name}: {what} returned {_fmi.status_name(status)}{when}; FMU log:\n  {tail}")

    def call(self, what, fn, *args, t=None):
        status = fn(*args)
        if status is not None and status > 1:
            raise self.fail(what, status, t)

    def set_parameters(self, params: dict):
        for name, value in params.items():
            v = self.info.variables[name]
            what = f"fmi2Set{'Integer' if v.type == 'Enumeration' else v.type}({name} = {value!r})"
            self.call(what, self.fmu.set_value, v.value_reference, v.type, value)

    def initialize(self):
        self.call("fmi2EnterInitializationMode", self.fmu.enter_initialization_mode)
        self.call("fmi2ExitInitializationMode", self.fmu.exit_initialization_mode)

    def close(self):
        self.fmu.close()


# --------------------------------------------------------------------- plan

_P64 = ctypes.POINTER(ctypes.c_int64)
_PVR = ctypes.POINTER(ctypes.c_uint)
_PD = ctypes.POINTER(ctypes.c_double)


class _CFmu(ctypes.Structure):      # wf_fmu_t in cosim_loop.c
    _fields_ = [("c", ctypes.c_void_p), ("get_real", ctypes.c_void_p), ("set_real", ctypes.c_void_p),
                ("do_step", ctypes.c_void_p), ("set_der", ctypes.c_void_p), ("ratio", _P64),
                ("n_in", ctypes.c_int64), ("in_", _P64), ("n_pre", ctypes.c_int64), ("pre", _P64),
                ("n_post", ctypes.c_int64), ("post", _P64),
                ("next", ctypes.c_int64), ("count", ctypes.c_int64), ("due", ctypes.c_int64)]


class _CLink(ctypes.Structure):     # wf_link_t
    _fields_ = [("sender", ctypes.c_int64), ("receiver", ctypes.c_int64),
                ("n", ctypes.c_int64), ("src_vr", _PVR), ("dst_vr", _PVR),
                ("nd", ctypes.c_int64), ("dsrc_vr", _PVR), ("ddst_vr", _PVR),
                ("dorder", ctypes.POINTER(ctypes.c_int)), ("dvalue", _P64),
                ("delay", ctypes.c_int64), ("width", ctypes.c_int64), ("ring", _PD),
                ("initial", _PD), ("scratch", _PD), ("t_fetch", ctypes.c_double)]


class _CRecord(ctypes.Structure):   # wf_record_t
    _fields_ = [("fmu", ctypes.c_int64), ("n", ctypes.c_int64), ("vr", _PVR), ("col", ctypes.c_int64),
                ("at_point", ctypes.c_int64)]


class _CPlan(ctypes.Structure):     # wf_plan_t
    _fields_ = [("n_fmus", ctypes.c_int64), ("fmus", ctypes.POINTER(_CFmu)),
                ("n_order", ctypes.c_int64), ("order", _P64),
                ("links", ctypes.POINTER(_CLink)),
                ("n_records", ctypes.c_int64), ("records", ctypes.POINTER(_CRecord)),
                ("jacobi", ctypes.c_int64), ("n_steps", ctypes.c_int64), ("grid", _PD),
                ("n_segments", ctypes.c_int64), ("segment_end", _P64), ("segment", ctypes.c_int64),
                ("data", _PD), ("n_cols", ctypes.c_int64),
                ("err_fmu", ctypes.c_int64), ("err_call", ctypes.c_int64),
                ("err_status", ctypes.c_int64), ("err_step", ctypes.c_int64)]


def _ints(values, ctype=ctypes.c_int64):
    values = list(values)
    return (ctype * max(1, len(values)))(*values)


@dataclass
class _Link:
    """The connections from one sender to one receiver read at the same moment
    with the same delay: one fmi2GetReal, one fmi2SetReal (+ derivatives)."""

    sender: int
    receiver: int
    at_start: bool            # read at the start of the master step (else right after the sender steps)
    delay: int
    src: list                 # value references
    dst: list
    d_src: list = field(default_factory=list)
    d_dst: list = field(default_factory=list)
    d_value: list = field(default_factory=list)   # index in src of the value each derivative belongs to

    def allocate(self):
        n, nd = len(self.src), len(self.d_src)
        self.n, self.nd, self.width = n, nd, n + nd
        U, D = ctypes.c_uint, ctypes.c_double
        self.src_vr, self.dst_vr = (U * n)(*self.src), (U * n)(*self.dst)
        self.d_src_vr, self.d_dst_vr = (U * max(1, nd))(*self.d_src), (U * max(1, nd))(*self.d_dst)
        self.d_order = (ctypes.c_int * max(1, nd))(*([1] * nd))
        self.d_value_c = _ints(self.d_value)
        self.ring = (D * ((self.delay + 1) * self.width))()
        size = ctypes.sizeof(D)
        # (values, derivatives) views of every ring slot
        self.slots = [((D * n).from_buffer(self.ring, j * self.width * size),
                       (D * max(1, nd)).from_buffer(self.ring, (j * self.width + n) * size) if nd else None)
                      for j in range(self.delay + 1)]
        self.initial = (D * n)()
        self.scratch = (D * n)()
        self.t_fetch = 0.0


@dataclass
class _Record:
    fmu: int
    names: list               # "inst.var"
    vr: list
    col: int
    at_point: bool            # refreshed at the FMU's communication points (else when it steps)


class _Plan:
    """Everything both loops need, built once from the scenario and the slaves."""

    def __init__(self, sc: Scenario, slaves: dict, order: list):
        self.sc = sc
        self.jacobi = sc.algorithm == "jacobi"
        self.names = list(sc.fmus)
        self.index = {n: i for i, n in enumerate(self.names)}
        self.slaves = [slaves[n] for n in self.names]
        self.order = [self.index[n] for n in order]
        self.grid = np.ascontiguousarray(sc.time_grid(), dtype=np.float64)
        self.N = len(self.grid) - 1
        self.segment_end = list(itertools.accumulate(segment_steps(sc.start, sc.segments)))
        self.ratios = [[sc.fmus[n].ratio(h) for _, h in sc.segments] for n in self.names]
        for n, rs in zip(self.names, self.ratios):
            if any(r < 1 for r in rs):
                raise ScenarioError(sc.file, f"fmu.{n}.step", f"ratio {rs} to the master step is not >= 1")
        self._links(sc)
        self._records(sc)

    # ---------------------------------------------------------------- links
    def _links(self, sc):
        groups: dict = {}
        for c in sc.connections:
            (s, y), (r, u) = c.src, c.dst
            if c.derivative and c.delay:
                raise ScenarioError(sc.file, "connection", f"{c.source} -> {c.target}: a delayed connection "
                                    "cannot also pass a derivative")
            at_start = self.jacobi or not _feeds_through(sc, s, y)
            key = (s, r, at_start, int(c.delay))
            lk = groups.get(key)
            if lk is None:
                lk = groups[key] = _Link(self.index[s], self.index[r], at_start, int(c.delay), [], [])
            lk.src.append(sc.fmus[s].model.variables[y].value_reference)
            lk.dst.append(sc.fmus[r].model.variables[u].value_reference)
            if c.derivative:
                lk.d_src.append(sc.fmus[s].model.variables[c.der[1]].value_reference)
                receiver = sc.fmus[r].model
                # FMI 2.0: the input's own reference (fmi2SetRealInputDerivatives, order 1);
                # FMI 3.0: the variable der(u) that holds its derivative
                lk.d_dst.append(receiver.input_derivative_vrs[u] if receiver.is_fmi3 else lk.dst[-1])
                lk.d_value.append(len(lk.src) - 1)
        self.links = list(groups.values())
        for lk in self.links:
            lk.allocate()
        n = len(self.names)
        self.inputs = [[j for j, lk in enumerate(self.links) if lk.receiver == i] for i in range(n)]
        self.pre = [[j for j, lk in enumerate(self.links) if lk.sender == i and lk.at_start] for i in range(n)]
        self.post = [[j for j, lk in enumerate(self.links) if lk.sender == i and not lk.at_start]
                     for i in range(n)]

    def read_initial_outputs(self):
        """The senders' outputs after initialisation, for delayed links (before any exchange)."""
        for lk in self.links:
            if lk.delay:
                s = self.slaves[lk.sender]
                st = s.get_real(s.c, lk.src_vr, lk.n, lk.initial)
                if st > 1:
                    raise s.fail("fmi2GetReal (initial output)", st, float(self.grid[0]))

    # -------------------------------------------------------------- records
    def _records(self, sc):
        self.records = []
        col = 0
        for i in self.order:
            name = self.names[i]
            vars_ = [split_name(q)[1] for q in sc.record if split_name(q)[0] == name]
            if not vars_:
                continue
            info = sc.fmus[name].model.variables
            if any(r > 1 for r in self.ratios[i]):
                state = [v for v in vars_ if info[v].causality == "output" and not _feeds_through(sc, name, v)]
                parts = [([v for v in vars_ if v not in state], False), (state, True)]
            else:
                parts = [(vars_, False)]
            for vs, at_point in parts:
                if vs:
                    self.records.append(_Record(i, [f"{name}.{v}" for v in vs],
                                                [info[v].value_reference for v in vs], col, at_point))
                    col += len(vs)
        self.columns = [q for rec in self.records for q in rec.names]
        self.data = np.empty((self.N + 1, col))
        for rec in self.records:
            n = len(rec.vr)
            rec.vr_c = (ctypes.c_uint * n)(*rec.vr)
            rec.buf = (ctypes.c_double * n)()
            rec.view = np.frombuffer(rec.buf, dtype=np.float64)

    def fail(self, fmu: int, call: str, status, step: int) -> RunError:
        return self.slaves[fmu].fail(call, status, float(self.grid[step]))

    # --------------------------------------------------------------- native
    def c_plan(self):
        """The plan as cosim_loop.c's structures (kept alive by self)."""
        keep = self._keep = []

        def arr(values, ctype=ctypes.c_int64):
            a = _ints(values, ctype)
            keep.append(a)
            return ctypes.cast(a, ctypes.POINTER(ctype))

        fmus = (_CFmu * len(self.slaves))()
        for i, s in enumerate(self.slaves):
            f = fmus[i]
            f.c = s.fmu.handle
            f.get_real = s.fmu.address("fmi2GetReal")
            f.set_real = s.fmu.address("fmi2SetReal")
            f.do_step = s.fmu.address("fmi2DoStep")
            f.set_der = s.fmu.address("fmi2SetRealInputDerivatives")
            f.ratio = arr(self.ratios[i])
            f.n_in, f.in_ = len(self.inputs[i]), arr(self.inputs[i])
            f.n_pre, f.pre = len(self.pre[i]), arr(self.pre[i])
            f.n_post, f.post = len(self.post[i]), arr(self.post[i])
        links = (_CLink * max(1, len(self.links)))()
        for j, lk in enumerate(self.links):
            L = links[j]
            L.sender, L.receiver, L.n, L.nd = lk.sender, lk.receiver, lk.n, lk.nd
            L.src_vr, L.dst_vr = ctypes.cast(lk.src_vr, _PVR), ctypes.cast(lk.dst_vr, _PVR)
            L.dsrc_vr, L.ddst_vr = ctypes.cast(lk.d_src_vr, _PVR), ctypes.cast(lk.d_dst_vr, _PVR)
            L.dorder = ctypes.cast(lk.d_order, ctypes.POINTER(ctypes.c_int))
            L.dvalue = ctypes.cast(lk.d_value_c, _P64)
            L.delay, L.width = lk.delay, lk.width
            L.ring, L.initial, L.scratch = (ctypes.cast(a, _PD) for a in (lk.ring, lk.initial, lk.scratch))
            L.t_fetch = 0.0
        records = (_CRecord * max(1, len(self.records)))()
        for g, rec in enumerate(self.records):
            R = records[g]
            R.fmu, R.n, R.vr, R.col, R.at_point = rec.fmu, len(rec.vr), ctypes.cast(rec.vr_c, _PVR), rec.col, \
                int(rec.at_point)
        keep += [fmus, links, records]
        p = _CPlan()
        p.n_fmus, p.fmus = len(self.slaves), fmus
        p.n_order, p.order = len(self.order), arr(self.order)
        p.links = links
        p.n_records, p.records = len(self.records), records
        p.jacobi = int(self.jacobi)
        p.n_steps, p.grid = self.N, self.grid.ctypes.data_as(_PD)
        p.n_segments, p.segment_end = len(self.segment_end), arr(self.segment_end)
        p.data, p.n_cols = self.data.ctypes.data_as(_PD), self.data.shape[1]
        return p


# ------------------------------------------------------------------ loops

def _python_loop(plan: _Plan, on_step):
    """The step loop in Python: cosim_loop.c's twin, call for call."""
    slaves, links, grid, data = plan.slaves, plan.links, plan.grid, plan.data
    order, inputs, pre, post = plan.order, plan.inputs, plan.pre, plan.post
    ratios, seg_end, records, jacobi = plan.ratios, plan.segment_end, plan.records, plan.jacobi
    n = len(slaves)
    nxt, count, due = [0] * n, [0] * n, [False] * n
    segment = [0]

    def fetch(lk, k):
        s = slaves[lk.sender]
        vals, ders = lk.slots[(count[lk.sender] - 1) % (lk.delay + 1)]
        st = s.get_real(s.c, lk.src_vr, lk.n, vals)
        if st > 1:
            raise plan.fail(lk.sender, "fmi2GetReal", st, k)
        if lk.nd:
            st = s.get_real(s.c, lk.d_src_vr, lk.nd, ders)
            if st > 1:
                raise plan.fail(lk.sender, "fmi2GetReal (derivative)", st, k)
            lk.t_fetch = float(grid[k])

    def set_inputs(r, k):
        R = slaves[r]
        t = float(grid[k])
        for j in inputs[r]:
            lk = links[j]
            if lk.delay:
                i = count[lk.sender] - 1 - lk.delay
                vals, ders = (lk.initial, None) if i < 0 else lk.slots[i % (lk.delay + 1)]
            else:
                vals, ders = lk.slots[0]
            if lk.nd and t != lk.t_fetch:
                ctypes.memmove(lk.scratch, vals, ctypes.sizeof(vals))
                dt = t - lk.t_fetch
                for m, a in enumerate(lk.d_value):
                    lk.scratch[a] = vals[a] + ders[m] * dt
                vals = lk.scratch
            st = R.set_real(R.c, lk.dst_vr, lk.n, vals)
            if st > 1:
                raise plan.fail(r, "fmi2SetReal", st, k)
            if lk.nd:
                st = R.set_der(R.c, lk.d_dst_vr, lk.nd, lk.d_order, ders)
                if st > 1:
                    raise plan.fail(r, "fmi2SetRealInputDerivatives", st, k)

    def begin_step(k):
        while segment[0] < len(seg_end) - 1 and k >= seg_end[segment[0]]:
            segment[0] += 1
        for i in range(n):
            due[i] = nxt[i] == k
            if due[i]:
                count[i] += 1
        for i in range(n):
            if due[i]:
                for j in pre[i]:
                    fetch(links[j], k)

    def step(i, k):
        s = slaves[i]
        k2 = k + ratios[i][segment[0]]
        st = s.do_step(s.c, float(grid[k]), float(grid[k2] - grid[k]), 1)
        if st > 1:
            raise plan.fail(i, "fmi2DoStep", st, k)
        nxt[i] = k2

    def record(row):
        for rec in records:
            s = slaves[rec.fmu]
            b = rec.col + len(rec.vr)
            if (nxt[rec.fmu] == row) if rec.at_point else due[rec.fmu]:
                st = s.get_real(s.c, rec.vr_c, len(rec.vr), rec.buf)
                if st > 1:
                    raise plan.fail(rec.fmu, "fmi2GetReal (record)", st, row)
                data[row, rec.col:b] = rec.view
            else:
                data[row, rec.col:b] = data[row - 1, rec.col:b]

    begin_step(0)
    for i in order:
        set_inputs(i, 0)
        for j in post[i]:
            if links[j].delay == 0:
                fetch(links[j], 0)
    record(0)
    for k in range(plan.N):
        if jacobi:
            if k:
                begin_step(k)
                for i in order:
                    if due[i]:
                        set_inputs(i, k)
            for i in order:
                if due[i]:
                    step(i, k)
        else:
            if k:
                begin_step(k)
            for i in order:
                if due[i]:
                    set_inputs(i, k)
                    step(i, k)
                    for j in post[i]:
                        fetch(links[j], k)
        record(k + 1)
        if on_step is not None:
            on_step(k, float(grid[k + 1]))


_NATIVE: dict = {}


def native_loop():
    """The compiled loop (ctypes.CDLL), compiled and loaded once per process.

    Raises what wingflap.fmi.host.compile_cosim_loop raises (FileNotFoundError: no
    compiler; RuntimeError: it did not compile) or OSError (it did not load)."""
    if "lib" in _NATIVE:
        return _NATIVE["lib"]
    if "error" in _NATIVE:
        raise _NATIVE["error"]
    from wingflap.fmi import host
    try:
        lib = ctypes.CDLL(str(host.compile_cosim_loop()))
        lib.wf_loop_layout.restype = ctypes.c_int64
        lib.wf_loop_layout.argtypes = [ctypes.c_int64]
        for which, (name, t) in enumerate((("wf_fmu_t", _CFmu), ("wf_link_t", _CLink),
                                           ("wf_record_t", _CRecord), ("wf_plan_t", _CPlan))):
            size = lib.wf_loop_layout(which)
            if size != ctypes.sizeof(t):
                raise RuntimeError(f"cosim_loop.c's {name} has {size} bytes, master.py's mirror "
                                   f"{ctypes.sizeof(t)}: the two layouts differ")
        for fn, args in (("wf_loop_start", [ctypes.POINTER(_CPlan)]),
                         ("wf_loop_run", [ctypes.POINTER(_CPlan), ctypes.c_int64, ctypes.c_int64])):
            getattr(lib, fn).argtypes = args
            getattr(lib, fn).restype = ctypes.c_int
    except (OSError, RuntimeError) as e:
        _NATIVE["error"] = e
        raise
    _NATIVE["lib"] = lib
    return lib


def _native_run(lib, plan: _Plan, on_step):
    p = plan.c_plan()
    ref = ctypes.byref(p)

    def check(rc):
        if rc:
            raise plan.fail(p.err_fmu, _CALL_NAMES[p.err_call], int(p.err_status), p.err_step)

    check(lib.wf_loop_start(ref))
    chunk = 1 if on_step is not None else CHUNK
    k = 0
    while k < plan.N:
        k1 = min(plan.N, k + chunk)
        check(lib.wf_loop_run(ref, k, k1))
        if on_step is not None:
            on_step(k, float(plan.grid[k1]))
        k = k1


def _choose_loop(loop, fmi3=()):
    """('native', lib) or ('python', None) for run(loop=...); fmi3: the instances
    that are FMI 3.0 FMUs (the compiled loop needs the FMI 3.0 trampolines too)."""
    choice = loop or os.environ.get("WINGFLAP_LOOP") or "auto"
    if choice not in LOOPS:
        src = "loop" if loop else "WINGFLAP_LOOP"
        raise RunError(f"{src} = {choice!r}: expected one of {', '.join(LOOPS)}")
    if choice == "python":
        return "python", None
    try:
        if fmi3:
            _fmi.fmi3_trampolines()
        return "native", native_loop()
    except (OSError, RuntimeError) as e:
        if choice == "native":
            raise RunError(f"the compiled step loop is unavailable: {e}") from None
        if not _NATIVE.get("warned"):
            _NATIVE["warned"] = True
            warnings.warn(f"wingflap.cosim.master: the compiled step loop is unavailable ({e}); "
                          "running the Python loop (same results, slower)", RuntimeWarning, stacklevel=3)
        return "python", None


# --------------------------------------------------------------------- run

def run(scenario: Scenario, out_dir=None, plot: bool = True, on_step=None, loop: str | None = None) -> RunResult:
    """Run one concrete scenario; write CSV + JSON (+ PNG) into out_dir if given.

    on_step(k, t): called after every communication step (progress, tests);
    an exception there aborts the run (no file is written).
    loop: "native", "python" or "auto" (None: $WINGFLAP_LOOP, else auto; see
    the module docstring).
    """
    sc = scenario
    if not sc.is_concrete:
        raise ScenarioError(sc.file, "case" if sc.cases else "sweep",
                            f"{len(sc.variants())} runs: use scenario.variants() or wingflap.cosim.sweep.run_all")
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
    metrics = _results.run_metrics(grid, names, data, sc.metrics.get("control"),
                                   sc.metrics.get("decay_fraction", 0.1))
    metrics["steps"] = plan.N
    metrics["loop"] = kind
    from wingflap.cosim import outputs as _outputs
    res = RunResult(sc.name, sc.label, grid, names, data, metrics, sc.as_dict(), {}, elapsed,
                    units=_outputs.units_of(sc))
    if out_dir is not None:
        _outputs.write_run(res, sc, Path(out_dir), plot=plot)
    return res
