"""Thresholds of the digital loop, bisected: the sample rates (or servo natural
frequencies) at which a law's boundary property changes, found as sets of
intervals rather than read off the tables' grid.  Hz; speeds V/V_F.

Two properties of the exact sampled-data loop (wingflap.report.digital_linear),
each a yes/no function of the rate f_s at a fixed delay (or of the servo's f_n at
a fixed rate and delay):

* ``dead``: unstable already at the range's lowest speed (rho(M) >= 1 at
  0.5 V_F: worse than no control);
* ``keeps``: the boundary keeps at least KEEP (90 %) of the continuous law's
  margin above V_F (digital_study.keeps: the boundary found by the same scan and
  brentq as the tables').

The set where a property holds need not be one interval (the LQR with two samples
of delay is stable at 0.5 V_F in a window near 55-73 Hz, unstable on both sides),
so ``intervals`` samples it on N log-spaced points over the range and bisects
every change between neighbours to XTOL_HZ: an edge is the midpoint of a bracket
no wider than XTOL_HZ (error <= XTOL_HZ / 2).  A window narrower than the
sampling (ratio 1.05 between points: 2.5 Hz at 50 Hz) would be missed; at 241
points every law's sets had the same intervals, edges within 0.005 Hz (checked
once, docs/report-digital-notes.md).
"""
from __future__ import annotations

import numpy as np

from wingflap.physics import model

from . import digital_linear as DL
from . import digital_runs as R
from .linear import PLANT_ZETA_BETA

XTOL_HZ = 0.01          # Hz: width of the final bisection bracket of every edge
N_FULL, N_QUICK = 61, 21


def intervals(pred, lo: float, hi: float, n: int, xtol: float = XTOL_HZ) -> list:
    """[(a, b)] over [lo, hi] where pred(x) is True: pred sampled on n
    log-spaced points, each change between neighbours bisected to xtol (the
    midpoint of the final bracket); lo / hi themselves where pred holds there."""
    xs = np.geomspace(lo, hi, n)
    vals = [bool(pred(float(x))) for x in xs]

    def edge(a, b, va):
        while b - a > xtol:
            m = 0.5 * (a + b)
            if bool(pred(m)) == va:
                a = m
            else:
                b = m
        return 0.5 * (a + b)

    out, start = [], (float(lo) if vals[0] else None)
    for i in range(1, n):
        if vals[i] == vals[i - 1]:
            continue
        e = edge(float(xs[i - 1]), float(xs[i]), vals[i - 1])
        if vals[i]:
            start = e
        else:
            out.append((start, e))
            start = None
    if start is not None:
        out.append((start, float(hi)))
    return out


def _predicates(lin, V_F: float, setup_of, keep_V: float | None, scan: int, span: tuple):
    p0 = model.parameters(zeta_beta=PLANT_ZETA_BETA)
    lo, hi = span

    def dead(x):
        s = setup_of(x)
        p = dict(p0, V=lo * V_F)
        return DL.spectral_radius(DL.loop_matrix(p, lin.gain(p, V_F), s.T, s.delay, s.servo)) >= 1.0

    def keeps(x):
        s = setup_of(x)
        V = DL.boundary(lin, V_F, s.T, s.delay, s.servo, PLANT_ZETA_BETA, lo, hi, scan)
        return V is None or (V > lo and V >= keep_V)
    return dead, keeps


def keep_speed(boundary, keep: float, span: tuple) -> float | None:
    """The lowest boundary V/V_F that keeps `keep` of `boundary`'s margin above
    V_F (None, i.e. '> hi', counts as hi); None where there is no margin."""
    lo, hi = span
    ref = (hi if boundary is None else max(lo, boundary)) - 1.0
    return 1.0 + keep * ref if ref > 0 else None


def _thresholds(lin, V_F, setup_of, ref_boundary, keep, scan, quick, span, lo_hz, hi_hz) -> dict:
    kV = keep_speed(ref_boundary, keep, span)
    dead, keeps = _predicates(lin, V_F, setup_of, kV, scan, span)
    n = N_QUICK if quick else N_FULL
    return {"dead": intervals(dead, lo_hz, hi_hz, n),
            "keeps": None if kV is None else intervals(keeps, lo_hz, hi_hz, n),
            "keep_V": kV, "range_hz": [lo_hz, hi_hz], "xtol_hz": XTOL_HZ, "points": n}


def rate_thresholds(lin, V_F: float, continuous, delay: int, keep: float, scan: int, quick: bool = False,
                    span: tuple = (0.5, 2.5), lo_hz: float = 50.0, hi_hz: float = 1000.0) -> dict:
    """Over sample rates lo_hz-hi_hz at one delay (no servo): {"dead": [(a, b)]
    Hz where unstable at span[0] V_F, "keeps": [(a, b)] Hz where the boundary
    keeps `keep` of the continuous boundary's margin (None: no margin to keep),
    "keep_V": that boundary (V/V_F), ...}."""
    return _thresholds(lin, V_F, lambda f: R.Setup(f, delay), continuous, keep, scan, quick, span, lo_hz, hi_hz)


def servo_thresholds(lin, V_F: float, rate_hz: float, delay: int, no_servo, keep: float, scan: int,
                     quick: bool = False, span: tuple = (0.5, 2.5), lo_hz: float = 4.0,
                     hi_hz: float = 200.0) -> dict:
    """As rate_thresholds over the servo's f_n (Hz) at one rate and delay; the
    margin to keep is the loop's without a servo (boundary no_servo)."""
    return _thresholds(lin, V_F, lambda fn: R.Setup(rate_hz, delay, fn), no_servo, keep, scan, quick, span,
                       lo_hz, hi_hz)


def fmt_hz(x: float) -> str:
    return f"{x:.1f}".rstrip("0").rstrip(".") if abs(x - round(x)) < 1e-9 else f"{x:.1f}"


def fmt_set(iv: list, lo: float, hi: float, what: str = "rate") -> str:
    """Intervals as words: 'from 83.2 Hz', 'at 50-55.3 Hz and 73.1-223.6 Hz',
    'at every {what} from 50 Hz', 'at no {what} in 50-1000 Hz'."""
    if not iv:
        return f"at no {what} in {fmt_hz(lo)}-{fmt_hz(hi)} Hz"
    if len(iv) == 1 and iv[0][1] >= hi:
        a = iv[0][0]
        return f"at every {what} from {fmt_hz(lo)} Hz" if a <= lo else f"from {fmt_hz(a)} Hz"
    if len(iv) == 1 and iv[0][0] <= lo:
        return f"up to {fmt_hz(iv[0][1])} Hz"
    parts = [f"{fmt_hz(a)}-{fmt_hz(b)} Hz" if b < hi else f"from {fmt_hz(a)} Hz" for a, b in iv]
    return "at " + " and ".join(parts)
