"""The shipped study scenarios/study_digital_map.toml (issue 18) held to the exact
sampled-data eigenvalues of report section 4 (wingflap.report.digital_linear).

The study: the digital LQR (designed in the FMU at each speed, q_disp = 1, r_u = 1e-6),
one controller sample of computational delay, no servo, hit by the blast r = 1; V
0.9..1.2 V_F (12) x ctrl.step T = 1, 2, 4, 5, 10, 20, 25 ms; the scenario's stop at the
master step h = 1 ms.  Its map draws a run as "not decaying" when the tail ratio of alpha
(max |alpha| over the last quarter / its peak) is >= 0.999.

The oracle, per point: rho = spectral radius of the one-period map M of the same loop
(``DL.loop_matrix(p, K, T, delay)``), with p the plant's parameters from the scenario
(Table 1 + V, zeta_beta), K = control.lqr_design(p, **the ctrl FMU's weights from the
scenario).K_state (the FMU's Riccati solve is held to it in tests/test_native_lqr_mbb.py
to 1e-9), and the delay read from the scenario's ctrl.u -> plant.u connection.  The
master step h does not enter: without a servo the plant's u is the held command, and
the master's hold of a connection with no derivative is a zero-order hold over each
h, so T/h exact steps of h compose to the exact zero-order hold over T (checked below).

Decision rule.  Over the run (the scenario's stop, 12 s) the loop's slowest mode changes
by G = rho^N, N = stop / T samples.  A point is decidable when G >= 2 (unstable) or
G <= 1/2 (stable): the mode at least doubles or halves over the run, i.e. |log rho| / T
>= ln 2 / stop (0.058 1/s at 12 s), a margin m_T = 2^(T / stop) - 1 on rho that scales
with the period (0.000058 at 1 ms, 0.0012 at 20 ms).  A point with 1/2 < G < 2 would be
"too close to call": at 12 s there is none (asserted).  At a decidable point the
co-simulation must:
  * G >= 2: grow, i.e. tail ratio >= 0.999 (the map's criterion) or a rising
    envelope over the run's second half (report.signals.growth_rate from stop / 2 > 0);
  * G <= 1/2: decay, i.e. tail ratio <= DECAYS = 0.75 and no rising envelope.  A
    mode at the decidable limit (-ln 2 / 12 s), from the blast's peak at 0.2-0.3 s to
    the last quarter's start at 9 s, falls to <= 0.61 of it; 0.75 leaves room.

What the table shows (docs/studies/README.md has the numbers): all 84 points are
decidable (50 stable, 34 unstable), 83 agree.  The one that does not, KNOWN_MISREAD
(T = 20 ms, V = 1.009 V_F, rho = 1.001378, log(rho)/T = +0.069 1/s, rho^N = 2.28), is
the map's error, not the co-simulation's: the growing mode (20.65 Hz) starts at a few %
of the blast response's peak, behind a 5.91 Hz mode decaying at -0.447 1/s, so the
envelope falls until 11.75 s (to about 5 % of the peak; over 6-12 s at -0.105 1/s) and only
then grows, at the eigenvalue's rate; the tail ratio at 12 s is 0.061, and would reach
0.999 only near a 55 s stop (a 60 s sweep overflows at 1.2 V_F, 10 ms: u = inf at
47.85 s).  test_pinned_point_grows_at_the_eigenvalue_rate_when_run_to_30_s shows the
same co-simulation growing at log(rho)/T.  The test pins it: a new disagreement fails,
and so does a study that draws the point right, which should empty the pin.

History: with stop = 3 s, four other 20 ms points (0.900-0.982 V_F, rho 1.018-1.008)
read as decaying the same way (tail ratio 0.18-0.30); at 12 s they grow at the
eigenvalues' rate (test_20_ms_points_below_V_F_grow_at_the_eigenvalue_rate).
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
import scipy.optimize

from wingflap.cosim import master, sweep
from wingflap.cosim import scenario as S
from wingflap.paths import SCENARIOS
from wingflap.physics import control, model
from wingflap.report import digital_linear as DL
from wingflap.report import signals as SG

SCENARIO = SCENARIOS / "study_digital_map.toml"
GROWTH = 2.0  # decidable: the slowest mode grows or falls by this factor over the run
GROWS = 0.999  # the map's criterion: tail ratio at or above = not decaying
DECAYS = 0.75  # tail ratio at or below = decays (module docstring)
WEIGHTS = ("q_disp", "q_vel", "q_lag", "r_u")
# (V/V_F to 3 digits, T in ms): decidable unstable (rho = 1.001378, +0.069 1/s, rho^N =
# 2.28 at 12 s), drawn as decaying: its growing mode overtakes a slower-decaying 5.91 Hz
# transient only at 11.75 s (module docstring).  A limit of the tail-ratio criterion,
# not of the co-simulation.
KNOWN_MISREAD = {(1.009, 20)}
ROWS_MS = (1, 2, 4, 5, 10, 20, 25)


@pytest.fixture(scope="module")
def study_dist(native_dist):
    from wingflap.fmus.sources import BuildError

    try:
        return native_dist(["WingFlap", "LQR", "Disturbance"])
    except BuildError as e:
        pytest.skip(f"the study's FMUs (WingFlap, LQR, Disturbance) do not build here: {e}")


def _delay(sc) -> int:
    (c,) = [c for c in sc.as_dict()["connections"] if c["from"] == "ctrl.u" and c["to"] == "plant.u"]
    assert c["derivative"] is None  # a held command: the oracle's zero-order hold
    return int(c["delay"])


def _oracle(d: dict, V: float, T: float, delay: int) -> float:
    """rho of the exact loop at the scenario's plant and controller parameters."""
    plant = {k: v for k, v in d["fmus"]["plant"]["parameters"].items() if k != "V"}
    ctrl = d["fmus"]["ctrl"]["parameters"]
    assert ctrl.get("u_max", 0.0) == 0.0 and ctrl["V"] == V  # unbounded law, designed at the plant's speed
    p = dict(model.parameters(**plant), V=V)
    K = control.lqr_design(p, **{k: ctrl[k] for k in WEIGHTS if k in ctrl}).K_state
    return DL.spectral_radius(DL.loop_matrix(p, K, T, delay))


@pytest.fixture(scope="module")
def table(study_dist):
    sc = S.load(SCENARIO, dist=study_dist)
    delay = _delay(sc)
    variants = sc.variants()
    assert len(variants) == 84
    t0 = time.perf_counter()
    results = sweep.run_variants(variants, workers=1)  # serial: 84 short runs, ~1 s
    swept = time.perf_counter() - t0
    rows = []
    with DL.one_blas_thread():
        for v, r in zip(variants, results):
            V, T = v.sweep_point["V"][0], v.sweep_point["ctrl.step"][0]
            rho = _oracle(v.as_dict(), V, T, delay)
            G = rho ** ((v.stop - v.start) / T)
            m = r.metrics["variables"]["plant.alpha"]
            late = SG.growth_rate(r.time, r["plant.alpha"], t0=(v.start + v.stop) / 2)
            rising = late["sigma"] is not None and late["sigma"] > 0
            side = "unstable" if G >= GROWTH else "stable" if G <= 1 / GROWTH else "close"
            agree = None
            if side == "unstable":
                agree = m["tail_ratio"] >= GROWS or rising
            elif side == "stable":
                agree = m["tail_ratio"] <= DECAYS and not rising
            text = (v.sweep_point["V"][1], v.sweep_point["ctrl.step"][1])
            rows.append(
                dict(
                    text=text,
                    k=V / sc.V_F,
                    T=T,
                    rho=rho,
                    G=G,
                    sigma=math.log(rho) / T,
                    tail=m["tail_ratio"],
                    late=late["sigma"],
                    side=side,
                    agree=agree,
                )
            )
    print(f"\n{len(variants)} runs of {variants[0].stop:g} s in {swept:.1f} s (serial)")
    print(f"{'V/V_F':>6} {'T ms':>5} {'rho':>9} {'rho^N':>10} {'log(rho)/T':>10} {'tail':>6} {'late':>7}  side")
    for w in rows:
        late = "-" if w["late"] is None else f"{w['late']:.3f}"
        print(
            f"{w['k']:6.3f} {w['T'] * 1e3:5.0f} {w['rho']:9.6f} {w['G']:10.3g} {w['sigma']:10.3f} {w['tail']:6.3f} "
            f"{late:>7}  {w['side']}{'' if w['agree'] in (None, True) else '  DISAGREES'}"
        )
    return {"rows": rows, "V_F": sc.V_F, "delay": delay, "scenario": sc, "stop": variants[0].stop}


def _key(w) -> tuple:
    return (round(w["k"], 3), int(round(w["T"] * 1e3)))


def test_every_point_is_decidable_and_agrees_with_the_eigenvalues_but_the_pinned_one(table):
    rows = table["rows"]
    dec = [w for w in rows if w["side"] != "close"]
    close = [w for w in rows if w["side"] == "close"]
    bad = {_key(w): w for w in dec if not w["agree"]}
    print(
        f"decidable {len(dec)} of {len(rows)} ({sum(w['side'] == 'stable' for w in rows)} stable), "
        f"agree {len(dec) - len(bad)}"
    )
    # not a test that passes on either outcome: both sides are decided, and agree, somewhere
    assert sum(w["side"] == "stable" and w["agree"] for w in rows) >= 10
    assert sum(w["side"] == "unstable" and w["agree"] for w in rows) >= 10
    assert not close, "every point should be decidable (rho^N >= 2 or <= 1/2) at the scenario's stop: " + ", ".join(
        f"{_key(w)}: rho {w['rho']:.6f}, rho^N {w['G']:.3g}" for w in close
    )
    new = {k: w for k, w in bad.items() if k not in KNOWN_MISREAD}
    assert not new, "decidable points where the co-simulated map and the eigenvalues disagree: " + "; ".join(
        f"{k}: rho {w['rho']:.6f}, rho^N {w['G']:.3g}, tail {w['tail']:.3f}" for k, w in new.items()
    )
    fixed = KNOWN_MISREAD - set(bad)
    assert not fixed, (
        f"pinned as misread but now agreeing with the eigenvalues: {sorted(fixed)}; "
        "empty KNOWN_MISREAD (and update the module docstring and docs/studies/README.md)"
    )


def _row(rows, T):
    return sorted((w for w in rows if abs(w["T"] - T) < 1e-12), key=lambda w: w["k"])


def _crossings(sc, delay, T, lo, hi, n=61):
    """V/V_F in [lo, hi] where rho = 1 (scan on n speeds, then brentq)."""
    d = sc.variants()[0].as_dict()

    def f(k):
        V = k * sc.V_F
        dd = {
            "fmus": {
                "plant": {"parameters": dict(d["fmus"]["plant"]["parameters"], V=V)},
                "ctrl": {"parameters": dict(d["fmus"]["ctrl"]["parameters"], V=V)},
            }
        }
        return _oracle(dd, V, T, delay) - 1.0

    ks = np.linspace(lo, hi, n)
    vals = [f(k) for k in ks]
    return [
        float(scipy.optimize.brentq(f, a, b, xtol=1e-6))
        for a, b, fa, fb in zip(ks[:-1], ks[1:], vals[:-1], vals[1:])
        if (fa < 0) != (fb < 0)
    ]


def _cells(rows, xs):
    """Neighbouring grid speeds (V/V_F to 3 digits) around each x."""
    ks = [w["k"] for w in rows]
    out = []
    for x in xs:
        (i,) = [i for i in range(len(ks) - 1) if ks[i] < x < ks[i + 1]]
        out.append((round(ks[i], 3), round(ks[i + 1], 3)))
    return out


def _flips(rows):
    """Neighbouring grid speeds between which the map's verdict (tail ratio >= 0.999) changes."""
    return [
        (round(a["k"], 3), round(b["k"], 3))
        for a, b in zip(rows[:-1], rows[1:])
        if (a["tail"] >= GROWS) != (b["tail"] >= GROWS)
    ]


@pytest.mark.parametrize("T_ms", ROWS_MS)
def test_the_maps_boundary_per_row_against_the_eigenvalue_crossings(table, T_ms):
    """Per row, the rho = 1 crossings in 0.9-1.2 V_F against the map's verdict flips: one
    to one, each between the same neighbouring grid speeds, except at 20 ms, where the
    lower crossing (1.014 V_F, between 1.009 and 1.036) is drawn one cell low (between
    0.982 and 1.009) because the pinned point 1.009 V_F reads as decaying."""
    T = T_ms * 1e-3
    rows = _row(table["rows"], T)
    with DL.one_blas_thread():
        cross = _crossings(table["scenario"], table["delay"], T, rows[0]["k"], rows[-1]["k"], n=34)
    cells, flips = _cells(rows, cross), _flips(rows)
    print(
        f"T = {T_ms} ms: rho = 1 at V/V_F = {', '.join(f'{c:.4f}' for c in cross) or 'none'} "
        f"(cells {cells}); map flips {flips}"
    )
    if T_ms != 20:
        assert flips == cells
        assert not any(_key(w) in KNOWN_MISREAD for w in rows)
        return
    assert len(cross) == 2
    assert cross[0] == pytest.approx(1.014, abs=5e-4) and cross[1] == pytest.approx(1.075, abs=5e-4)
    assert cells == [(1.009, 1.036), (1.064, 1.091)]
    assert flips == [(0.982, 1.009), (1.064, 1.091)]
    # the one cell of difference is exactly the pinned point: unstable, drawn decaying
    (w,) = [w for w in rows if _key(w) in KNOWN_MISREAD]
    assert _key(w) == (1.009, 20) and w["rho"] > 1 and w["tail"] < GROWS


@pytest.mark.parametrize("T, expect", [(0.005, "stable"), (0.010, "unstable")])
def test_rows_without_a_boundary_in_the_map(table, T, expect):
    """At 5 ms the loop is stable over the whole row (rho = 1 first at ~1.53 V_F) and the
    map shows every run decaying; at 10 ms it is unstable over the whole row (and
    already at 0.5 V_F) and every run reaches the map's criterion."""
    rows = _row(table["rows"], T)
    with DL.one_blas_thread():
        if expect == "stable":
            b = DL.boundary(DL.LinearLaw("lqr", (1.0, 1e-6)), table["V_F"], T, table["delay"], zeta_beta=0.02)
            print(f"T = {T * 1e3:g} ms: rho = 1 first at {b:.4f} V_F")
            assert b > rows[-1]["k"]
    assert all(w["side"] == expect and w["agree"] for w in rows)


def test_20_ms_points_below_V_F_grow_at_the_eigenvalue_rate(table):
    """The four points the 3 s study misread (unstable, drawn decaying): in the study's
    own runs their envelope over the second half grows at log(rho)/T (to 0.02 1/s; the
    data: 0.008) and the map draws them not decaying."""
    low = [w for w in _row(table["rows"], 0.020) if w["k"] < 1.0]
    assert [_key(w) for w in low] == [(0.9, 20), (0.927, 20), (0.955, 20), (0.982, 20)]
    for w in low:
        print(
            f"{w['k']:.3f} V_F, 20 ms: log(rho)/T {w['sigma']:.3f} 1/s, co-simulated {w['late']:.3f} 1/s "
            f"over the second half, tail {w['tail']:.3f}"
        )
        assert w["rho"] > 1
        assert w["late"] == pytest.approx(w["sigma"], abs=0.02)
        assert w["tail"] >= GROWS


def test_pinned_point_grows_at_the_eigenvalue_rate_when_run_to_30_s(table, study_dist):
    """The oracle for the pinned point: the same co-simulation, alone and continued to
    30 s, grows over 15-30 s at log(rho)/T (+0.069 1/s, to 0.005 1/s).  The map's reading
    is wrong there, not the co-simulation."""
    ((k, T_ms),) = KNOWN_MISREAD
    (w,) = [w for w in table["rows"] if _key(w) == (k, T_ms)]
    raw = S.read_file(SCENARIO)
    raw["master"]["stop"] = 30.0
    for key in ("sweep", "results", "plot"):
        raw.pop(key)
    raw["record"] = ["plant.alpha"]
    raw["parameters"]["V"], raw["fmu"]["ctrl"]["step"] = w["text"]
    res = master.run(S.from_dict(raw, dist=study_dist), plot=False)
    g = SG.growth_rate(res.time, res["plant.alpha"], t0=15.0)
    tc, amp = SG.envelope(res.time, res["plant.alpha"])
    j = int(np.argmin(np.where(tc > 1.0, amp, np.inf)))
    tail = res.metrics["variables"]["plant.alpha"]["tail_ratio"]
    print(
        f"{w['k']:.3f} V_F, {T_ms} ms: log(rho)/T {w['sigma']:.4f} 1/s, co-simulated {g['sigma']:.4f} 1/s over "
        f"15-30 s; envelope lowest at {tc[j]:.2f} s ({amp[j] / amp.max():.3f} of its peak); tail ratio "
        f"{w['tail']:.3f} at {table['stop']:g} s, {tail:.3f} at 30 s"
    )
    assert w["sigma"] > 0
    assert g["sigma"] == pytest.approx(w["sigma"], abs=0.005)


def test_the_master_step_does_not_enter_the_loop_without_a_servo():
    """The oracle's assumption, not the master: T/h exact zero-order-hold steps of h = 1 ms
    by the plant model's own discretization (model.discretize, no input derivative) compose
    to the oracle's hold over T (DL.zoh, one matrix exponential of the augmented system), so
    the sampled-data map needs no h.  The co-simulation itself is held to the map by the
    tests above."""
    p = dict(model.parameters(zeta_beta=0.02), V=125.0)
    A, B = DL.aero(p)
    Ph, G0, _ = model.discretize(A, B, 1e-3)
    Phi, Gam = np.eye(len(A)), np.zeros_like(B)
    for _ in range(20):
        Phi, Gam = Ph @ Phi, Ph @ Gam + G0
    PT, GT = DL.zoh(A, B, 0.020)
    assert np.allclose(Phi, PT, rtol=0, atol=1e-11 * np.abs(PT).max())
    assert np.allclose(Gam, GT, rtol=0, atol=1e-11 * np.abs(GT).max())
