"""The paper's external loads as functions of time (SI, numpy only).

Pulse loads f_b(t) (N/m per unit span, positive down like h) enter the plant's
input ``f_b``; gusts w_G(t) (m/s, positive up) enter ``w_G``. The Disturbance FMU
(controllers/disturbance.py) evaluates exactly these functions.

Value convention at a jump (tested): every load is RIGHT-continuous, H(0) = 1
(times within TIME_TOL = 1 ns of a jump count as the jump).
The value at a communication point t is the one that holds just after t, i.e.
the value for the step that starts there; with first-order hold a master then
reproduces a piecewise-linear load exactly when its jumps fall on communication
points. Derivatives are the one-sided (right) derivatives of the piecewise-smooth
load; the Dirac parts at the jumps are not represented (they are the jumps).

Public API (stable):
- ``pulse(t, P_m, t_p, r, t_0=0)``: f = P_m (1 - tau/t_p)[H(tau) - H(tau - r t_p)],
  tau = t - t_0; r = 1 explosive blast, r = 2 symmetric sonic boom (N-wave),
  1 < r < 2 asymmetric N-wave (the paper's Eq. for the blast/sonic-boom loads).
- ``step_pulse(t, P_m, t_0=0)``: f = P_m H(tau).
- ``sharp_edged_gust(t, w_0, t_0=0)``: w = w_0 H(tau).
- ``graded_gust(t, w_0, t_g, t_0=0)``: the discrete "1 - cos" gust,
  w = (w_0/2)(1 - cos(2 pi tau/t_g)) for 0 <= tau <= t_g, 0 otherwise; peak w_0 at
  tau = t_g/2. The gust is frozen in the air: its length L_g (m) is crossed in
  t_g = L_g / V (``gust_duration``).
- ``*_rate`` companions: the right derivative (N/(m s), m/s^2).
- ``load(kind, t, **parameters) -> (f_b, f_b_dot, w_G, w_G_dot)``: one dispatcher for
  ``kind`` in KINDS (0 none, 1 pulse, 2 step, 3 sharp-edged gust, 4 graded gust).
- ``load_function(kind, **parameters) -> f``: the same load, parameters checked once,
  ``f(t)`` a tuple of four Python floats for one time (scalar math, no numpy), equal
  to ``load`` bit for bit (same operations in the same order; tested). The
  Disturbance FMU evaluates this once per communication point.
"""

from __future__ import annotations

import math

import numpy as np

KIND_NONE = 0
KIND_PULSE = 1
KIND_STEP = 2
KIND_SHARP_GUST = 3
KIND_GRADED_GUST = 4
KINDS = {
    KIND_NONE: "none",
    KIND_PULSE: "pulse (blast r=1, N-wave 1<r<=2)",
    KIND_STEP: "step pulse",
    KIND_SHARP_GUST: "sharp-edged gust",
    KIND_GRADED_GUST: "graded (1-cos) gust",
}


# Time resolution of the jumps (s): a time within TIME_TOL of a breakpoint counts as
# the breakpoint itself, so that t_0 + k h computed in floating point (e.g. 0.1 + 0.1
# + ... + 0.1) still sees the jump at the communication point it belongs to.
TIME_TOL = 1e-9


def heaviside(tau):
    """H(tau) with H(0) = 1 (right-continuous; tau >= -TIME_TOL counts as >= 0)."""
    return (np.asarray(tau, dtype=float) >= -TIME_TOL).astype(float)


def _window(tau, length):
    """1 on [0, length), 0 elsewhere (right-continuous at both ends, TIME_TOL)."""
    tau = np.asarray(tau, dtype=float)
    return ((tau >= -TIME_TOL) & (tau < length - TIME_TOL)).astype(float)


def check_pulse(P_m: float, t_p: float, r: float) -> None:
    """Raise ValueError naming the bad pulse parameter."""
    if not np.isfinite(P_m):
        raise ValueError(f"pulse peak P_m = {P_m} must be finite")
    if not (np.isfinite(t_p) and t_p > 0):
        raise ValueError(f"pulse length t_p = {t_p} s must be > 0")
    if not (np.isfinite(r) and 1 <= r <= 2):
        raise ValueError(f"pulse shape r = {r} must lie in [1, 2] (1 blast, 2 sonic boom)")


def pulse(t, P_m: float, t_p: float, r: float, t_0: float = 0.0):
    """Blast / sonic-boom load (N/m): P_m (1 - tau/t_p) on [0, r t_p), else 0.

    At tau = r t_p the load jumps from P_m (1 - r) to 0 (no jump for r = 1);
    at tau = 0 from 0 to P_m. Right-continuous."""
    check_pulse(P_m, t_p, r)
    tau = np.asarray(t, dtype=float) - t_0
    return P_m * (1.0 - tau / t_p) * _window(tau, r * t_p) + 0.0  # + 0.0: no -0.0


def pulse_rate(t, P_m: float, t_p: float, r: float, t_0: float = 0.0):
    """Right derivative of ``pulse`` (N/(m s)): -P_m/t_p on [0, r t_p), else 0."""
    check_pulse(P_m, t_p, r)
    tau = np.asarray(t, dtype=float) - t_0
    return -(P_m / t_p) * _window(tau, r * t_p) + 0.0


def step_pulse(t, P_m: float, t_0: float = 0.0):
    """Step pressure pulse (N/m): P_m H(t - t_0)."""
    if not np.isfinite(P_m):
        raise ValueError(f"step pulse P_m = {P_m} must be finite")
    return P_m * heaviside(np.asarray(t, dtype=float) - t_0)


def sharp_edged_gust(t, w_0: float, t_0: float = 0.0):
    """Sharp-edged gust (m/s): w_0 H(t - t_0) at the leading edge; the plant's
    Kussner states model its penetration of the chord."""
    if not np.isfinite(w_0):
        raise ValueError(f"gust amplitude w_0 = {w_0} must be finite")
    return w_0 * heaviside(np.asarray(t, dtype=float) - t_0)


def gust_duration(L_g: float, V: float) -> float:
    """Time (s) to fly through a frozen gust of length L_g (m) at speed V (m/s)."""
    if not (np.isfinite(L_g) and L_g > 0):
        raise ValueError(f"gust length L_g = {L_g} m must be > 0")
    if not (np.isfinite(V) and V > 0):
        raise ValueError(f"flight speed V = {V} m/s must be > 0 to cross a graded gust")
    return L_g / V


def _check_graded(w_0, t_g):
    if not np.isfinite(w_0):
        raise ValueError(f"gust amplitude w_0 = {w_0} must be finite")
    if not (np.isfinite(t_g) and t_g > 0):
        raise ValueError(f"graded gust duration t_g = {t_g} s must be > 0")


def graded_gust(t, w_0: float, t_g: float, t_0: float = 0.0):
    """1-cos gust (m/s): (w_0/2)(1 - cos(2 pi tau/t_g)) on [0, t_g], else 0 (continuous)."""
    _check_graded(w_0, t_g)
    tau = np.asarray(t, dtype=float) - t_0
    return 0.5 * w_0 * (1.0 - np.cos(2 * np.pi * tau / t_g)) * _window(tau, t_g) + 0.0


def graded_gust_rate(t, w_0: float, t_g: float, t_0: float = 0.0):
    """d/dt of ``graded_gust`` (m/s^2): (pi w_0/t_g) sin(2 pi tau/t_g) on [0, t_g)."""
    _check_graded(w_0, t_g)
    tau = np.asarray(t, dtype=float) - t_0
    return (np.pi * w_0 / t_g) * np.sin(2 * np.pi * tau / t_g) * _window(tau, t_g) + 0.0


def load(
    kind: int,
    t,
    P_m: float = 0.0,
    t_p: float = 1.0,
    r: float = 1.0,
    w_0: float = 0.0,
    L_g: float = 1.0,
    V: float = 1.0,
    t_0: float = 0.0,
):
    """(f_b, f_b_dot, w_G, w_G_dot) at time(s) t for the load ``kind`` (see KINDS).

    Units: P_m N/m, t_p s, r -, w_0 m/s, L_g m, V m/s, t_0 s. Loads not selected
    by ``kind`` are zero; parameters not used by ``kind`` are not checked.
    """
    t = np.asarray(t, dtype=float)
    zero = np.zeros_like(t)
    if not np.isfinite(t_0):
        raise ValueError(f"onset time t_0 = {t_0} s must be finite")
    if kind == KIND_NONE:
        return zero, zero, zero, zero
    if kind == KIND_PULSE:
        return pulse(t, P_m, t_p, r, t_0), pulse_rate(t, P_m, t_p, r, t_0), zero, zero
    if kind == KIND_STEP:
        return step_pulse(t, P_m, t_0), zero, zero, zero
    if kind == KIND_SHARP_GUST:
        return zero, zero, sharp_edged_gust(t, w_0, t_0), zero
    if kind == KIND_GRADED_GUST:
        t_g = gust_duration(L_g, V)
        return zero, zero, graded_gust(t, w_0, t_g, t_0), graded_gust_rate(t, w_0, t_g, t_0)
    raise ValueError(f"disturbance kind = {kind} is not one of {sorted(KINDS)} ({KINDS})")


def check_load(
    kind: int,
    P_m: float = 0.0,
    t_p: float = 1.0,
    r: float = 1.0,
    w_0: float = 0.0,
    L_g: float = 1.0,
    V: float = 1.0,
    t_0: float = 0.0,
) -> None:
    """The checks of ``load`` (ValueError naming the bad parameter), without a time."""
    load(kind, 0.0, P_m=P_m, t_p=t_p, r=r, w_0=w_0, L_g=L_g, V=V, t_0=t_0)


def load_function(
    kind: int,
    P_m: float = 0.0,
    t_p: float = 1.0,
    r: float = 1.0,
    w_0: float = 0.0,
    L_g: float = 1.0,
    V: float = 1.0,
    t_0: float = 0.0,
):
    """f(t) -> (f_b, f_b_dot, w_G, w_G_dot) (Python floats) for one time t (s).

    Parameters as for ``load``, checked here once. Each branch repeats the
    vectorised formula's operations in its order, so that f(t) == load(kind, t)
    exactly (window factors 1 or 0 give the same bits as the products by them).
    """
    check_load(kind, P_m, t_p, r, w_0, L_g, V, t_0)
    P_m, t_p, r, w_0, t_0 = float(P_m), float(t_p), float(r), float(w_0), float(t_0)
    zero = (0.0, 0.0, 0.0, 0.0)
    lo = -TIME_TOL
    if kind == KIND_NONE:
        return lambda t: zero
    if kind == KIND_PULSE:
        hi = r * t_p - TIME_TOL
        rate = -(P_m / t_p) + 0.0

        def pulse_at(t):
            tau = t - t_0
            if lo <= tau < hi:
                return (P_m * (1.0 - tau / t_p) + 0.0, rate, 0.0, 0.0)
            return zero

        return pulse_at
    if kind == KIND_STEP:
        return lambda t: (P_m * 1.0, 0.0, 0.0, 0.0) if t - t_0 >= lo else (P_m * 0.0, 0.0, 0.0, 0.0)
    if kind == KIND_SHARP_GUST:
        return lambda t: (0.0, 0.0, w_0 * 1.0, 0.0) if t - t_0 >= lo else (0.0, 0.0, w_0 * 0.0, 0.0)
    t_g = gust_duration(L_g, V)
    hi = t_g - TIME_TOL
    amp, slope, omega = 0.5 * w_0, np.pi * w_0 / t_g, 2 * np.pi

    def graded_at(t):
        tau = t - t_0
        if lo <= tau < hi:
            arg = omega * tau / t_g
            return (0.0, 0.0, amp * (1.0 - math.cos(arg)) + 0.0, slope * math.sin(arg) + 0.0)
        return zero

    return graded_at
