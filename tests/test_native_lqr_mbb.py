"""The native C LQR and MBB FMUs (fmu_src/LQR, fmu_src/MBB): the Riccati and
Lyapunov designs solved inside the FMU, the laws, redesign when V changes,
failures, and a closed loop with the native plant.

Oracles (none shares the C code): scipy.linalg.solve_continuous_are /
solve_continuous_lyapunov on wingflap.physics.model's matrices (control.lqr_design,
lyapunov_design), the same polished by one Newton (defect-correction) step whose
Lyapunov equation scipy solves by Bartels-Stewart, wingflap.physics.control's laws, and
the exact sampled-data loop of wingflap.physics.model.discretize.  Gains are compared in
the norm max_i |K_fmu,i - K_ref,i| / max_i |K_ref,i|.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from raw_fmi import RawSlave, fmi2Error, fmi2OK, status_of

from wingflap.physics import control, model
from wingflap.physics.flutter import flutter_speed

H = 1e-3
PAPER = [f"x[{k}]" for k in range(1, 11)]
GAINS = [f"K[{k}]" for k in range(1, 11)]
WEIGHT_DEFAULTS = {"q_disp": 1.0, "q_vel": 0.0, "q_lag": 0.0, "r_u": 1e-6}
TABLE1 = model.default_parameters()
# Plant parameter sets: Table 1 and three others (elastic axis at 30 % chord,
# a heavier flap, a lower density); flap damping 2 % where an open-loop stable
# plant is needed (Table 1's flap mode is weakly unstable from about 0.76 V_F).
PLANTS = {
    "Table 1": {},
    "x_EA = -0.4": {"x_EA": -0.4},
    "heavy flap": {"S_beta": 3 * TABLE1["S_beta"], "I_beta": 2 * TABLE1["I_beta"]},
    "rho = 0.7": {"rho": 0.7},
}
WEIGHTS = [
    {},
    {"r_u": 1e-8},
    {"r_u": 1e-3},
    {"q_vel": 1e-3},
    {"q_vel": 1e-2, "q_lag": 1.0},
    {"q_disp": 0.0, "q_vel": 1e-3},
]
SPEED_RATIOS = (0.5, 0.7, 0.9, 1.05, 1.3)


class Native:
    """One instance of a native FMU through fmpy's ctypes calls; every logged
    message (errors are always logged by the FMI layer) lands in .log."""

    _alive: list = []  # the logger callbacks must outlive the instances

    def __init__(self, path, name: str, events: bool = False):
        self.rs = RawSlave(str(path), name)
        Native._alive.append(self.rs)
        self.s, self.log = self.rs.fmu, self.rs.log
        self.vr = {v.name: v.valueReference for v in self.rs.md.modelVariables}
        self.types = {v.name: v.type for v in self.rs.md.modelVariables}
        self.s.instantiate(loggingOn=False, callbacks=self.rs.cb)
        if events:
            self.s.setDebugLogging(True, ["logEvents"])
        self.s.setupExperiment(startTime=0.0)
        self.s.enterInitializationMode()

    def set(self, values: dict):
        for k, v in values.items():
            if self.types[k] == "Integer":
                self.s.setInteger([self.vr[k]], [int(v)])
            else:
                self.s.setReal([self.vr[k]], [float(v)])

    def get(self, names) -> np.ndarray:
        return np.array(self.s.getReal([self.vr[n] for n in names]))

    def close(self):
        self.s.freeInstance()


def rel(a, ref) -> float:
    return float(np.max(np.abs(np.asarray(a) - ref)) / np.max(np.abs(ref)))


def polished(d: control.LQRDesign, riccati: bool) -> np.ndarray:
    """K10 of d after one Newton step on d's equation: X += E with
    Ac' E + E Ac = -Res(X), Ac = A - G X (Riccati) or A (Lyapunov), E by scipy's
    Bartels-Stewart solver.  Removes the 1e-10..1e-8 error of scipy's own
    solutions (measured against a 50-digit mpmath solution: docs/models/LQR_MBB.md)."""
    A, b, Q, r, X = d.A8, d.B8, d.Q8, d.R, d.P8
    G = np.outer(b, b) / r if riccati else np.zeros_like(A)
    res = A.T @ X + X @ A - X @ G @ X + Q
    X = X + scipy.linalg.solve_continuous_lyapunov((A - G @ X).T, -res)
    return ((b @ (X + X.T) / 2) / r) @ np.linalg.pinv(d.paper_map)


@pytest.fixture(scope="module")
def speeds() -> dict:
    """Bending-torsion flutter speed V_F (m/s) of each plant set (wingflap.physics.flutter)."""
    return {name: flutter_speed(model.parameters(**extra)) for name, extra in PLANTS.items()}


@pytest.fixture(scope="module")
def lqr(native_fmu):
    return native_fmu("LQR")


@pytest.fixture(scope="module")
def mbb(native_fmu):
    return native_fmu("MBB")


def starts(f: Native) -> dict:
    """The start values of every Real parameter (to undo a case's settings)."""
    md = f.rs.md
    return {v.name: float(v.start) for v in md.modelVariables if v.causality == "parameter" and v.type == "Real"}


def design_values(extra: dict, V: float, weights: dict) -> tuple[dict, dict]:
    w = {**WEIGHT_DEFAULTS, **weights}
    return {**extra, "V": V, **w}, w


# ------------------------------------------------------------- the designs


def test_riccati_gain_equals_scipy_over_speeds_weights_and_plants(lqr, speeds):
    """K[1..10] (designed in the FMU, read with fmi2GetReal) against
    control.lqr_design(...).K10 (scipy's CARE): <= 1e-9 over Table 1 x 5 speeds
    (0.5..1.3 V_F) x 6 weight sets (r_u 1e-8..1e-3) and 3 other plants x 3 speeds
    x 4 weight sets (66 designs; scipy's ~10 ms per design sets the cost); the largest difference,
    9.0e-10 (Table 1, 0.5 V_F, r_u = 1e-3), is scipy's own error.  Against the
    Newton-polished scipy solution: <= 1e-11 (that oracle's own float64 error
    reaches 4e-12 with q_lag > 0; the FMU's K is within 1.4e-13 of a 50-digit
    solution there).  The loop A8 - B8 K closes stable."""
    f = Native(lqr, "care_grid")
    base = starts(f)
    worst_raw = worst_polished = 0.0
    for name, extra in PLANTS.items():
        table1 = name == "Table 1"
        for ratio in SPEED_RATIOS if table1 else (0.5, 0.9, 1.3):
            for weights in WEIGHTS if table1 else [WEIGHTS[i] for i in (0, 1, 2, 4)]:
                values, w = design_values(extra, ratio * speeds[name], weights)
                f.set({**base, **values})
                K = f.get(GAINS)
                d = control.lqr_design(model.parameters(**extra), V=values["V"], **w)
                worst_raw = max(worst_raw, rel(K, d.K10))
                worst_polished = max(worst_polished, rel(K, polished(d, riccati=True)))
                closed = d.A8 - np.outer(d.B8, K @ d.paper_map)
                assert np.max(np.linalg.eigvals(closed).real) < 0, (name, ratio, weights)
    f.close()
    assert worst_raw <= 1e-9
    assert worst_polished <= 1e-11


def test_lyapunov_gain_equals_scipy_where_the_open_loop_is_stable(mbb, speeds):
    """MBB design = 1: K against control.lyapunov_design (scipy's
    solve_continuous_lyapunov) polished by one Newton step: <= 1e-11; against
    the raw scipy solution <= 1e-7 (scipy's own error reaches 1.7e-8 where the
    weakly damped flap mode makes the equation ill-conditioned)."""
    f = Native(mbb, "lyap_grid")
    base = starts(f)
    f.set({"design": 1})
    worst_raw = worst_polished = 0.0
    cases = [("Table 1", {}, (0.5, 0.6, 0.7))] + [
        (name, {**extra, "zeta_beta": 0.02}, (0.5, 0.7, 0.9)) for name, extra in PLANTS.items()
    ]
    for name, extra, ratios in cases:
        for ratio in ratios:
            for weights in WEIGHTS[:5]:
                values, w = design_values(extra, ratio * speeds[name], weights)
                f.set({**base, **values})
                K = f.get(GAINS)
                d = control.lyapunov_design(model.parameters(**extra), V=values["V"], **w)
                worst_raw = max(worst_raw, rel(K, d.K10))
                worst_polished = max(worst_polished, rel(K, polished(d, riccati=False)))
    f.close()
    assert worst_polished <= 1e-11
    assert worst_raw <= 1e-7


def test_mbb_riccati_design_is_the_lqr_gain(lqr, mbb, speeds):
    """design = 0: the MBB's switching gain is the LQR gain (the same code, a
    wiring check), and equals scipy's."""
    V = 1.05 * speeds["Table 1"]
    f, g = Native(lqr, "same_lqr"), Native(mbb, "same_mbb")
    f.set({"V": V})
    g.set({"V": V})
    K = g.get(GAINS)
    assert np.array_equal(K, f.get(GAINS))
    assert rel(K, control.lqr_design(V=V).K10) <= 1e-9
    f.close()
    g.close()


# ------------------------------------------------------------------ the laws


def random_states(n: int, seed: int) -> list:
    rng = np.random.default_rng(seed)
    return [rng.normal(size=10) * 10.0 ** rng.uniform(-4, 0) for _ in range(n)] + [np.zeros(10)]


@pytest.mark.parametrize("u_max", [0.0, 5.0])
def test_lqr_output_is_the_clipped_law_with_its_own_gain(lqr, speeds, u_max):
    """u = control.clipped_command(K, x, control.limit(u_max)) with the FMU's K,
    to 1e-12 of sum |K_i x_i| (exactly where it clips)."""
    f = Native(lqr, f"law_{u_max}")
    f.set({"V": 1.05 * speeds["Table 1"], "u_max": u_max})
    f.s.exitInitializationMode()
    K = control.gain_tuple(f.get(GAINS))
    clipped = 0
    for x in random_states(40, 3):
        f.set(dict(zip(PAPER, x)))
        u = f.get(["u"])[0]
        ref = control.clipped_command(K, list(x), control.limit(u_max))
        scale = float(np.abs(np.array(K) * x).sum())
        if abs(ref) == u_max:
            clipped += 1
            assert u == ref
        else:
            assert abs(u - ref) <= 1e-12 * scale
    assert (clipped > 5) == (u_max > 0)
    f.close()


@pytest.mark.parametrize("mode, delta", [(0, 2.0), (0, 0.0), (1, 2.0)])
def test_mbb_outputs_are_the_switching_signal_and_the_law(mbb, speeds, mode, delta):
    """s = control.dot(K, x) to 1e-12 of sum |K_i x_i|; u = control.mbb_law(s, ...)
    exactly away from the band edges and sign switches (where a rounding of s
    may legitimately move u)."""
    f = Native(mbb, f"mbb_law_{mode}_{delta}")
    f.set({"V": 1.05 * speeds["Table 1"], "u_max": 3.0, "delta": delta, "mode": mode})
    f.s.exitInitializationMode()
    K = control.gain_tuple(f.get(GAINS))
    compared = 0
    for x in random_states(40, 5):
        f.set(dict(zip(PAPER, x)))
        s, u = f.get(["s", "u"])
        ref = control.dot(K, list(x))
        scale = float(np.abs(np.array(K) * x).sum())
        assert abs(s - ref) <= 1e-12 * scale
        assert abs(u) <= 3.0
        tol = 1e-9 * scale
        if scale and (abs(ref) < tol or abs(abs(ref) - delta) < tol):
            continue
        compared += 1
        if mode == 0 and delta > 0 and abs(ref) < delta:
            assert u == pytest.approx(control.mbb_law(ref, 3.0, delta, mode), rel=1e-12)
        else:
            assert u == control.mbb_law(ref, 3.0, delta, mode)
    assert compared >= 35
    f.close()


# ------------------------------------------------------------------ redesign


def test_a_speed_change_between_steps_redesigns(lqr, mbb, speeds):
    """V is tunable: set between steps it redesigns (K and u change, K equals
    the new scipy design); setting the old V back restores the old K exactly;
    an FMU state taken at the old V brings that design back."""
    V1, V2 = 1.05 * speeds["Table 1"], 0.9 * speeds["Table 1"]
    x = list(np.linspace(-0.01, 0.02, 10))
    for path, name in ((lqr, "LQR"), (mbb, "MBB")):
        f = Native(path, f"redesign_{name}", events=True)
        f.set({"V": V1, **dict(zip(PAPER, x))})
        f.s.exitInitializationMode()
        f.s.doStep(0.0, H)
        K1, u1 = f.get(GAINS), f.get(["u"])[0]
        state = f.s.getFMUstate()
        f.set({"V": V2})
        f.s.doStep(H, H)
        K2, u2 = f.get(GAINS), f.get(["u"])[0]
        assert rel(K2, K1) > 1e-3 and u2 != u1
        assert rel(K2, control.lqr_design(V=V2).K10) <= 1e-9
        assert any("design redone" in m for _, m in f.log)
        assert any("Riccati design at V" in m or "LQR design at V" in m for _, m in f.log)
        f.set({"V": V1})
        assert np.array_equal(f.get(GAINS), K1)
        f.set({"V": V2})
        f.s.setFMUstate(state)
        assert np.array_equal(f.get(GAINS), K1) and f.get(["u"])[0] == u1
        f.s.freeFMUstate(state)
        f.close()


def test_a_weight_change_between_steps_redesigns(lqr, mbb, speeds):
    """The weights are tunable: r_u and q_vel set between steps redesign, and
    the new K is scipy's CARE gain for the new weights (an independent solve)."""
    V = 0.9 * speeds["Table 1"]
    for path, name in ((lqr, "LQR"), (mbb, "MBB")):
        f = Native(path, f"reweight_{name}")
        f.set({"V": V})
        f.s.exitInitializationMode()
        f.s.doStep(0.0, H)
        K1 = f.get(GAINS)
        f.set({"r_u": 1e-4, "q_vel": 1e-3})
        f.s.doStep(H, H)
        K2 = f.get(GAINS)
        assert rel(K2, K1) > 1e-2
        assert rel(K2, control.lqr_design(V=V, r_u=1e-4, q_vel=1e-3).K10) <= 1e-9
        assert status_of(lambda: f.s.setReal([f.vr["r_u"]], [0.0])) == fmi2Error  # must be > 0
        assert np.array_equal(f.get(GAINS), K2)  # refused: untouched
        f.close()


# ------------------------------------------------------------------ failures


def failing_exit(path, name: str, values: dict) -> list:
    """Set values in initialisation mode; fmi2ExitInitializationMode must
    return fmi2Error.  The error messages logged."""
    f = Native(path, name)
    f.set(values)
    assert status_of(f.s.exitInitializationMode) == fmi2Error
    errors = [m for st, m in f.log if st == fmi2Error]
    f.close()
    return errors


@pytest.mark.parametrize(
    "values, expected",
    [
        (
            {"q_disp": 0.0},
            "LQR design failed: LQR weights are all zero: nothing to regulate (set q_disp or q_vel > 0) "
            "(parameters set: q_disp=0.0)",
        ),
        # At rest the two Wagner lag states have a mode at 0 that neither u nor
        # the weights reach: no stabilising solution (scipy returns a marginal one).
        (
            {"V": 0.0},
            "LQR design failed: the Riccati equation has no stabilising solution at V = 0.0 m/s: "
            "the Hamiltonian matrix is singular",
        ),
        ({"q_vel": 2.0, "r_u": 1e-300}, "LQR design failed: the Riccati equation has no stabilising solution at V = "),
        ({"m": -1.0}, "parameter m = -1.0 must be > 0"),
        ({"c": 2.0}, "parameter c = 2.0 puts the hinge at x_EA + c = 1.7 semichords"),
        ({"S_alpha": 30.0}, "the structural mass matrix [m S_alpha S_beta; "),
    ],
)
def test_lqr_design_failures_are_fmi2error_naming_the_parameters(lqr, values, expected):
    errors = failing_exit(lqr, "lqr_fail", values)
    assert any(expected in m for m in errors), errors
    if "design failed" in expected:
        assert any(
            "(parameters set: " + ", ".join(f"{k}={v!r}" for k, v in values.items()) + ")" in m for m in errors
        ), errors


def test_mbb_lyapunov_design_refuses_an_unstable_open_loop(mbb, speeds):
    V = 1.05 * speeds["Table 1"]
    errors = failing_exit(mbb, "mbb_fail", {"V": V, "design": 1})
    assert any(
        f"MBB design failed: the open-loop plant is not stable at V = {V!r} m/s: the Lyapunov "
        f"design needs a stable A (use the Riccati design) (parameters set: V={V!r}, design=1)" in m
        for m in errors
    ), errors
    # the Python reference refuses it too
    with pytest.raises(ValueError, match="not stable"):
        control.lyapunov_design(V=V)


@pytest.mark.parametrize("ratio", [0.75, 0.8])
def test_the_lyapunov_stability_test_matches_the_eigenvalues_near_a_crossing(mbb, speeds, ratio):
    """Table 1's flap mode crosses to weak growth near 0.76 V_F (max Re lambda
    -0.0019 1/s at 0.75 V_F, +0.0071 at 0.8 V_F, against |A| ~ 1e4): the FMU's
    inertia test (no eigenvalues) accepts and refuses as numpy's eigenvalues say."""
    V = ratio * speeds["Table 1"]
    stable = np.max(np.linalg.eigvals(model.state_space(V=V).A[:8, :8]).real) < 0
    assert stable == (ratio == 0.75)
    f = Native(mbb, f"lyap_edge_{ratio}")
    f.set({"V": V, "design": 1})
    assert status_of(f.s.exitInitializationMode) == (fmi2OK if stable else fmi2Error)
    if stable:
        d = control.lyapunov_design(V=V)
        assert rel(f.get(GAINS), polished(d, riccati=False)) <= 1e-11
    else:
        assert any("the open-loop plant is not stable" in m for _, m in f.log), f.log
    f.close()


def test_a_failing_redesign_between_steps_is_refused_and_named(lqr):
    f = Native(lqr, "lqr_fail_step")
    f.s.exitInitializationMode()
    f.s.doStep(0.0, H)
    assert status_of(lambda: f.s.setReal([f.vr["V"]], [0.0])) == fmi2Error
    assert any(
        st == fmi2Error
        and "fmi2SetReal: LQR design failed: the Riccati equation has no stabilising solution at V = 0.0 m/s" in m
        and "(parameters set: V=0.0)" in m
        for st, m in f.log
    ), f.log
    f.close()


# --------------------------------------------------------------- closed loop


def envelope_rate(t, y, t_from) -> float:
    """Decay rate (1/s): minus the slope of a least-squares line through the
    logarithms of the peaks of |y| for t >= t_from (parabolic peak refinement)."""
    a = np.abs(y)
    i = np.where((a[1:-1] > a[:-2]) & (a[1:-1] >= a[2:]))[0] + 1
    i = i[t[i] >= t_from]
    assert len(i) >= 6, "too few peaks to fit an envelope"
    y0, y1, y2 = np.log(a[i - 1]), np.log(a[i]), np.log(a[i + 1])
    d = 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)
    return -np.polyfit(t[i] + d * (t[1] - t[0]), y1 - 0.25 * (y0 - y2) * d, 1)[0]


def cosim(plant_path, ctrl_path, V: float, ctrl_values: dict, n_steps: int):
    """Native plant + native controller, step H: plant outputs x[1..10] at t ->
    controller -> u held over [t, t + H].  Returns t, alpha (rad), u (N.m/m)."""
    plant = Native(plant_path, "cl_plant")
    ctrl = Native(ctrl_path, "cl_ctrl")
    plant.set({"V": V, "alpha_0": 0.01})
    ctrl.set({"V": V, **ctrl_values})
    plant.s.exitInitializationMode()
    ctrl.s.exitInitializationMode()
    xs, alpha, us = [plant.vr[n] for n in PAPER], np.empty(n_steps + 1), np.empty(n_steps)
    cx, cu, pa, pu = [ctrl.vr[n] for n in PAPER], ctrl.vr["u"], plant.vr["alpha"], plant.vr["u"]
    for k in range(n_steps):
        y = plant.s.getReal(xs + [pa])
        alpha[k] = y[-1]
        ctrl.s.setReal(cx, y[:-1])
        us[k] = ctrl.s.getReal([cu])[0]
        plant.s.setReal([pu], [us[k]])
        plant.s.doStep(k * H, H)
        ctrl.s.doStep(k * H, H)
    alpha[-1] = plant.s.getReal([pa])[0]
    K = ctrl.get(GAINS)
    plant.close()
    ctrl.close()
    return np.arange(n_steps + 1) * H, alpha, us, K


def test_native_lqr_stabilises_the_native_plant_at_the_sampled_loop_rate(lqr, plant_fmu, speeds):
    """1.05 V_F, alpha_0 = 0.01 rad, 3 s: the measured decay rate of alpha equals
    -max log|z| / H over the eigenvalues z of the exact sampled-data loop
    Phi - Gamma0 K8 (wingflap.physics.model.discretize, K8 = K10 P with the FMU's K)."""
    V = 1.05 * speeds["Table 1"]
    t, a, u, K10 = cosim(plant_fmu, lqr, V, {}, 3000)
    plant = model.state_space(V=V)
    assert -control.decay_rate(np.linalg.eigvals(plant.A[:8, :8])) > 2.0  # open loop: flutter
    K8 = K10 @ model.paper_state_matrix(plant.params)[:, :8]
    Phi, G0, _ = model.discretize(plant.A[:8, :8], plant.B[:8, :1], H)
    rate = -np.max(np.log(np.abs(np.linalg.eigvals(Phi - G0 @ K8[None, :])))) / H
    assert rate > 2.0
    assert envelope_rate(t, a, 1.0) == pytest.approx(rate, rel=1e-3)  # measured: 3.0823 vs 3.0824 1/s
    assert abs(a[-1]) < 1e-3 * abs(a[0])


def test_native_mbb_loop_follows_the_sampled_data_model(mbb, plant_fmu, speeds):
    """MBB (linear band, u_max = delta = 20 N.m/m, saturating at first) with the
    native plant at 1.05 V_F equals the Python sampled-data loop
    x+ = Phi x + Gamma0 u, u = control.mbb_law(K x10, ...) with the FMU's K, to
    1e-10 of max |alpha| (measured 1e-13); it saturates and settles."""
    V, n = 1.05 * speeds["Table 1"], 2000
    t, a, u, K10 = cosim(plant_fmu, mbb, V, {"u_max": 20.0, "delta": 20.0}, n)
    plant = model.state_space(V=V, alpha_0=0.01)
    Pmap = model.paper_state_matrix(plant.params)
    Phi, G0, _ = model.discretize(plant.A, plant.B, H)
    K, x = control.gain_tuple(K10), plant.x0.copy()
    a_ref, u_ref = np.empty(n + 1), np.empty(n)
    for k in range(n):
        a_ref[k] = x[1]
        u_ref[k] = control.mbb_law(control.dot(K, list(Pmap @ x)), 20.0, 20.0, 0)
        x = Phi @ x + G0[:, 0] * u_ref[k]
    a_ref[-1] = x[1]
    assert np.max(np.abs(u)) == pytest.approx(20.0)  # it saturated
    assert np.max(np.abs(a - a_ref)) <= 1e-10 * np.max(np.abs(a_ref))
    assert np.max(np.abs(u - u_ref)) <= 1e-10 * 20.0
    assert np.max(np.abs(a[-300:])) < 0.02 * 0.01


@pytest.mark.parametrize("name", ["LQR", "MBB"])
def test_fmpy_validates_the_native_fmus(native_fmu, name):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(native_fmu(name))) == []
