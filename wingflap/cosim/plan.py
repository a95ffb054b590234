"""Setting up one run of the master: the step order, the loaded FMUs and the plan the loops follow.

``step_order`` orders Gauss-Seidel steps from the connections (feedthrough), refusing
an algebraic loop; ``_Slave`` is one instantiated FMU with status-checked set-up
calls; ``_Plan`` is everything the step loops (:mod:`wingflap.cosim.loops`) read and
write: links with their delays and derivatives, records, the time grid and the
result buffer, also as the C structures of wingflap/fmi/host/cosim_loop.c. The
semantics they implement: docs/master.md.
"""

from __future__ import annotations

import ctypes
import itertools
from dataclasses import dataclass, field

import numpy as np

from wingflap.cosim.scenario import Scenario, ScenarioError, segment_steps, split_name
from wingflap.fmi import adapter as _fmi
from wingflap.fmi.adapter_fmi3 import Fmu3Slave


class RunError(RuntimeError):
    """A run failed: an FMU call (the message names instance, call, time and log),
    or the loop asked for cannot run."""


# ------------------------------------------------------------------ ordering


def step_order(sc: Scenario) -> list:
    """Instance names in Gauss-Seidel step order (docs/master.md)."""
    names = list(sc.fmus)
    before = {n: set() for n in names}  # before[R] = instances that must step before R
    why = {}
    for c in sc.connections:
        if c.delay:  # a value from an earlier period: no constraint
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
            raise ScenarioError(
                sc.file,
                "connection",
                "the connections form an algebraic loop (cannot order the steps): "
                + "; ".join(chain)
                + " (a delay = 1 on one of them breaks it)",
            )
        order.append(ready[0])
        done.add(ready[0])
    return order


def _feeds_through(sc: Scenario, inst: str, var: str) -> bool:
    dep = sc.fmus[inst].model.variables[var].depends_on_inputs
    return dep is None or bool(dep)  # unknown: assume it does (the safe order)


# ------------------------------------------------------------------- slaves

# The FMI 3.0 call behind each FMI 2.0 call name the master reports.
_FMI3_CALLS = (
    ("fmi2GetReal", "fmi3GetFloat64"),
    ("fmi2SetRealInputDerivatives", "fmi3SetFloat64 (der inputs)"),
    ("fmi2SetReal", "fmi3SetFloat64"),
    ("fmi2SetInteger", "fmi3SetInt32"),
    ("fmi2SetBoolean", "fmi3SetBoolean"),
    ("fmi2SetString", "fmi3SetString"),
    ("fmi2DoStep", "fmi3DoStep"),
    ("fmi2Instantiate", "fmi3InstantiateCoSimulation"),
    ("fmi2SetupExperiment", "fmi3EnterInitializationMode (start, stop)"),
    ("fmi2EnterInitializationMode", "fmi3EnterInitializationMode"),
    ("fmi2ExitInitializationMode", "fmi3ExitInitializationMode"),
)


class _Slave:
    """One instantiated FMU: status-checked set-up calls, raw entry points for the loops."""

    def __init__(self, inst):
        self.name = inst.name
        self.info = inst.model
        self.fmi3 = inst.model.is_fmi3
        cls = Fmu3Slave if self.fmi3 else _fmi.Fmu2Slave
        try:
            self.fmu = cls(inst.path, inst.model.guid, inst.model.model_identifier, inst.name)
        except Exception as e:  # no binary for this platform, a library that does not load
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
        except RuntimeError:
            raise self.fail("fmi2Instantiate", "NULL") from None
        self.c = self.fmu.component
        self.call("fmi2SetupExperiment", self.fmu.setup_experiment, start, stop)

    def fail(self, what: str, status, t=None) -> RunError:
        if self.fmi3:  # the loops name FMI 2.0 calls: say which FMI 3.0 call failed
            for a, b in _FMI3_CALLS:
                what = what.replace(a, b)
            self.fmu.step_note()  # why a step of the compiled loop was discarded, into the log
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


class _CFmu(ctypes.Structure):  # wf_fmu_t in cosim_loop.c
    _fields_ = [
        ("c", ctypes.c_void_p),
        ("get_real", ctypes.c_void_p),
        ("set_real", ctypes.c_void_p),
        ("do_step", ctypes.c_void_p),
        ("set_der", ctypes.c_void_p),
        ("ratio", _P64),
        ("n_in", ctypes.c_int64),
        ("in_", _P64),
        ("n_pre", ctypes.c_int64),
        ("pre", _P64),
        ("n_post", ctypes.c_int64),
        ("post", _P64),
        ("next", ctypes.c_int64),
        ("count", ctypes.c_int64),
        ("due", ctypes.c_int64),
    ]


class _CLink(ctypes.Structure):  # wf_link_t
    _fields_ = [
        ("sender", ctypes.c_int64),
        ("receiver", ctypes.c_int64),
        ("n", ctypes.c_int64),
        ("src_vr", _PVR),
        ("dst_vr", _PVR),
        ("nd", ctypes.c_int64),
        ("dsrc_vr", _PVR),
        ("ddst_vr", _PVR),
        ("dorder", ctypes.POINTER(ctypes.c_int)),
        ("dvalue", _P64),
        ("delay", ctypes.c_int64),
        ("width", ctypes.c_int64),
        ("ring", _PD),
        ("initial", _PD),
        ("scratch", _PD),
        ("t_fetch", ctypes.c_double),
    ]


class _CRecord(ctypes.Structure):  # wf_record_t
    _fields_ = [
        ("fmu", ctypes.c_int64),
        ("n", ctypes.c_int64),
        ("vr", _PVR),
        ("col", ctypes.c_int64),
        ("at_point", ctypes.c_int64),
    ]


class _CPlan(ctypes.Structure):  # wf_plan_t
    _fields_ = [
        ("n_fmus", ctypes.c_int64),
        ("fmus", ctypes.POINTER(_CFmu)),
        ("n_order", ctypes.c_int64),
        ("order", _P64),
        ("links", ctypes.POINTER(_CLink)),
        ("n_records", ctypes.c_int64),
        ("records", ctypes.POINTER(_CRecord)),
        ("jacobi", ctypes.c_int64),
        ("n_steps", ctypes.c_int64),
        ("grid", _PD),
        ("n_segments", ctypes.c_int64),
        ("segment_end", _P64),
        ("segment", ctypes.c_int64),
        ("data", _PD),
        ("n_cols", ctypes.c_int64),
        ("err_fmu", ctypes.c_int64),
        ("err_call", ctypes.c_int64),
        ("err_status", ctypes.c_int64),
        ("err_step", ctypes.c_int64),
    ]


def _ints(values, ctype=ctypes.c_int64):
    values = list(values)
    return (ctype * max(1, len(values)))(*values)


@dataclass
class _Link:
    """The connections from one sender to one receiver read at the same moment
    with the same delay: one fmi2GetReal, one fmi2SetReal (+ derivatives)."""

    sender: int
    receiver: int
    at_start: bool  # read at the start of the master step (else right after the sender steps)
    delay: int
    src: list  # value references
    dst: list
    d_src: list = field(default_factory=list)
    d_dst: list = field(default_factory=list)
    d_value: list = field(default_factory=list)  # index in src of the value each derivative belongs to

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
        self.slots = [
            (
                (D * n).from_buffer(self.ring, j * self.width * size),
                (D * max(1, nd)).from_buffer(self.ring, (j * self.width + n) * size) if nd else None,
            )
            for j in range(self.delay + 1)
        ]
        self.initial = (D * n)()
        self.scratch = (D * n)()
        self.t_fetch = 0.0


@dataclass
class _Record:
    fmu: int
    names: list  # "inst.var"
    vr: list
    col: int
    at_point: bool  # refreshed at the FMU's communication points (else when it steps)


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
                raise ScenarioError(
                    sc.file,
                    "connection",
                    f"{c.source} -> {c.target}: a delayed connection cannot also pass a derivative",
                )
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
        self.post = [[j for j, lk in enumerate(self.links) if lk.sender == i and not lk.at_start] for i in range(n)]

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
                    self.records.append(
                        _Record(i, [f"{name}.{v}" for v in vs], [info[v].value_reference for v in vs], col, at_point)
                    )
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
            R.fmu, R.n, R.vr, R.col, R.at_point = (
                rec.fmu,
                len(rec.vr),
                ctypes.cast(rec.vr_c, _PVR),
                rec.col,
                int(rec.at_point),
            )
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
