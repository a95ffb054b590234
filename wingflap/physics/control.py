"""Control laws for the wing-flap section: design and evaluation (SI, numpy/scipy only).

Every controller FMU in ``controllers/`` evaluates its law with this module (it is
bundled into the FMU), and the master's monolithic reference and the report reuse
it, so a law is written once. Conventions (the plant's): the control is the flap
hinge moment u (N.m/m), positive trailing edge down, acting on the beta equation
only; u = -K x style laws use the plant's state (wingflap.physics.model.STATE_NAMES) or the
paper's Eq. (5) vector x[1]..x[10] (``paper`` below), never anything else.

Public API (stable):

- ``velocity_feedback(h_dot, alpha_dot, g_h, g_alpha) -> u``
  u = -(g_h h_dot + g_alpha alpha_dot); positive gains damp the bending-torsion
  flutter mode near V_F (closed-loop eigenvalues, docs/controllers.md).
- ``velocity_feedback_gain(g_h, g_alpha) -> K (10,)`` on the plant state: u = -K x.
- ``lqr_design(params=None, q_disp=1, q_vel=0, q_lag=0, r_u=1e-6, **overrides) -> LQRDesign``
  CARE on the 8 aeroelastic states; ``.K8`` (plant state, 8), ``.K10`` (paper vector),
  ``.K_state`` (10, plant state incl. Kussner states, zero there), ``.P8`` (Riccati),
  ``.closed_loop_eigenvalues``.
- ``lyapunov_design(params=None, ...)`` same fields, P from A^T P + P A = -Q (A stable).
- ``lqr_command(design, x10, u_max=inf) -> u`` = clip(-K10 x10, -u_max, u_max).
- ``gain_tuple(K)``, ``dot(K, x)``, ``limit(u_max)``, ``clipped_command(K, x, lim)``: the
  scalar arithmetic every ``u = -K x`` law uses (Python floats, math.fsum: the
  correctly rounded sum of the products, the same on every Python and BLAS).
- ``check_mbb(u_max, delta, mode)`` / ``mbb_law(s, ...)``: ``mbb_command`` in two parts
  (the FMU checks once, evaluates per step).
- ``mbb_command(s, u_max, delta, mode) -> u`` modified bang-bang on the switching
  signal s = R^-1 B^T P x = K10 x10 (N.m/m: the unconstrained LQR command):
  mode 0 (``MBB_LINEAR_BAND``): u = -u_max sat(s / delta), delta = 0 -> -u_max sgn(s);
  mode 1 (``MBB_DEAD_ZONE``):   u = -u_max sgn(s) where |s| > delta, else 0.
- ``FuzzyController`` / ``flc_inference(e1, e2) -> z in [-1, 1]`` / ``flc_command``:
  Mamdani min-max, centroid, 5 triangular sets, the rule table ``FLC_RULES``.
- ``fuzzy_pd_command(y, y_dot, sc1, sc2, sc3) -> u``: the same inference on a
  displacement y (rad: alpha or h/b) and its rate (the FuzzyPD FMU).
- ``closed_loop_matrix(plant, K) -> A - B_u K`` for a linear state feedback.
- ``decay_rate(eigs) -> -max Re`` (1/s).
"""

from __future__ import annotations

import math
import operator
import warnings
from collections.abc import Mapping
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from wingflap.physics import model

N_AERO = 8  # h, alpha, beta, their rates, the two Wagner lag states z1, z2

# ------------------------------------------------------------ velocity feedback


def velocity_feedback(h_dot, alpha_dot, g_h: float, g_alpha: float):
    """Hinge moment u (N.m/m) = -(g_h h_dot + g_alpha alpha_dot).

    h_dot plunge velocity (m/s, positive down), alpha_dot pitch rate (rad/s, nose
    up); g_h in N.s/m (N.m/m per m/s), g_alpha in N.m.s/(m.rad) (N.m/m per rad/s).
    The paper's Eq. (22) writes h/b; its text says plunge velocity: we use the
    velocity. Sign: with this sign, positive gains (each alone and combined) move
    the bending-torsion flutter pair to the left near V_F (see docs/controllers.md).
    """
    return -(g_h * h_dot + g_alpha * alpha_dot) + 0.0  # + 0.0: no -0.0


def velocity_feedback_gain(g_h: float, g_alpha: float) -> np.ndarray:
    """Gain row K on the plant state (model.STATE_NAMES) with u = -K x."""
    K = np.zeros(model.N_STATES)
    K[model.STATE_NAMES.index("h_dot")] = g_h
    K[model.STATE_NAMES.index("alpha_dot")] = g_alpha
    return K


# ------------------------------------------------------------------ linear tools


def closed_loop_matrix(plant: model.Plant, K) -> np.ndarray:
    """A - B_u K for u = -K x (K on the plant state, length 10 or 8)."""
    K = np.asarray(K, dtype=float).ravel()
    n = K.size
    A = plant.A[:n, :n]
    b = plant.B[:n, 0]
    return A - np.outer(b, K)


def decay_rate(eigs) -> float:
    """Slowest decay rate -max Re(lambda) (1/s); negative means growth."""
    return float(-np.max(np.real(eigs)))


# ----------------------------------------------------------------- LQR and MBB


@dataclass(frozen=True)
class LQRDesign:
    """A quadratic design on the 8 aeroelastic states (SI).

    K8: gain on (h, alpha, beta, h_dot, alpha_dot, beta_dot, z1, z2), u = -K8 x8.
    K10: the same gain on the paper's vector x[1]..x[10], K10 = K8 pinv(P), exact on
    the range of P (where the paper's vector lives: A_i = (b/pi) T12 B_i).
    K_state: K8 padded with zeros for the Kussner states (plant state, 10).
    P8: Riccati (or Lyapunov) solution; Q8 = P^T Q10 P; R = r_u.
    """

    K8: np.ndarray
    K10: np.ndarray
    K_state: np.ndarray
    P8: np.ndarray
    Q8: np.ndarray
    Q10: np.ndarray
    R: float
    paper_map: np.ndarray
    A8: np.ndarray
    B8: np.ndarray
    params: dict
    method: str

    @property
    def closed_loop_eigenvalues(self) -> np.ndarray:
        return np.linalg.eigvals(self.A8 - np.outer(self.B8, self.K8))

    def switching_signal(self, x10) -> float:
        """s = R^-1 B^T P x = K10 x10 (N.m/m) from the paper's vector (``dot``)."""
        return dot(gain_tuple(self.K10), [float(v) for v in x10])


def paper_weights(q_disp: float, q_vel: float, q_lag: float = 0.0) -> np.ndarray:
    """Q10 = diag on the paper's Eq. (5) vector (h'/b, a', b', h/b, a, b, B1, B2, A1, A2).

    q_disp weights x[4..6] = (h/b, alpha, beta) (1/rad^2 per unit cost rate);
    q_vel weights x[1..3] = (h'/b, alpha', beta') (s^2 relative to q_disp);
    q_lag weights the lag states x[7..10] (default 0: they are not motion).
    The cost is J = int (x10' Q10 x10 + r_u u^2) dt.
    """
    for name, v in (("q_disp", q_disp), ("q_vel", q_vel), ("q_lag", q_lag)):
        if not (np.isfinite(v) and v >= 0):
            raise ValueError(f"LQR weight {name} = {v} must be finite and >= 0")
    return np.diag([q_vel] * 3 + [q_disp] * 3 + [q_lag] * 4).astype(float)


def _aero_design_inputs(params, q_disp, q_vel, q_lag, r_u, overrides):
    if not (np.isfinite(r_u) and r_u > 0):
        raise ValueError(f"LQR weight r_u = {r_u} must be finite and > 0")
    plant = model.state_space(params, **overrides)  # raises ParameterError naming it
    p = plant.params
    P = model.paper_state_matrix(p)[:, :N_AERO]
    Q10 = paper_weights(q_disp, q_vel, q_lag)
    Q8 = P.T @ Q10 @ P
    A8 = plant.A[:N_AERO, :N_AERO]
    B8 = plant.B[:N_AERO, 0]
    return plant, p, P, Q10, Q8, A8, B8


def _finish(K8, X, Q8, Q10, r_u, P, A8, B8, p, method) -> LQRDesign:
    K10 = K8 @ np.linalg.pinv(P)
    K_state = np.zeros(model.N_STATES)
    K_state[:N_AERO] = K8
    return LQRDesign(K8, K10, K_state, X, Q8, Q10, float(r_u), P, A8, B8, dict(p), method)


def lqr_design(
    params: Mapping | None = None,
    q_disp: float = 1.0,
    q_vel: float = 0.0,
    q_lag: float = 0.0,
    r_u: float = 1e-6,
    **overrides,
) -> LQRDesign:
    """Infinite-horizon LQR for the plant at params (+ overrides, e.g. V=...).

    Solves A8' X + X A8 - X B8 R^-1 B8' X + Q8 = 0 (scipy solve_continuous_are) on
    the 8 aeroelastic states (the Kussner states are uncontrollable by u and
    stable; the paper's 10-vector is not minimal). u = -K8 x8, K8 = R^-1 B8' X.
    Units: u in N.m/m; r_u in 1/(N.m/m)^2 relative to the Q10 weights.
    """
    plant, p, P, Q10, Q8, A8, B8 = _aero_design_inputs(params, q_disp, q_vel, q_lag, r_u, overrides)
    if not np.any(Q8):
        raise ValueError("LQR weights are all zero: nothing to regulate (set q_disp or q_vel > 0)")
    try:
        with _numerical_trouble_is_an_error():
            X = scipy.linalg.solve_continuous_are(A8, B8[:, None], Q8, np.array([[r_u]]))
            if not np.all(np.isfinite(X)):
                raise ValueError("the solution is not finite")
    except (np.linalg.LinAlgError, ValueError, RuntimeWarning, scipy.linalg.LinAlgWarning) as e:
        raise ValueError(f"the Riccati equation has no stabilising solution at V = {p['V']} m/s: {e}") from None
    K8 = (B8 @ X) / r_u
    return _finish(K8, X, Q8, Q10, r_u, P, A8, B8, p, "care")


def lyapunov_design(
    params: Mapping | None = None,
    q_disp: float = 1.0,
    q_vel: float = 0.0,
    q_lag: float = 0.0,
    r_u: float = 1e-6,
    **overrides,
) -> LQRDesign:
    """P from A8' P + P A8 = -Q8 (needs A8 stable: below every flutter speed).

    K8 = R^-1 B8' P is then only the switching direction of bang-bang control
    (it is not an optimal gain)."""
    plant, p, P, Q10, Q8, A8, B8 = _aero_design_inputs(params, q_disp, q_vel, q_lag, r_u, overrides)
    if np.max(np.linalg.eigvals(A8).real) >= 0:
        raise ValueError(
            f"the open-loop plant is not stable at V = {p['V']} m/s: "
            "the Lyapunov design needs a stable A (use the Riccati design)"
        )
    try:
        with _numerical_trouble_is_an_error():
            X = scipy.linalg.solve_continuous_lyapunov(A8.T, -Q8)
            if not np.all(np.isfinite(X)):
                raise ValueError("the solution is not finite")
    except (np.linalg.LinAlgError, ValueError, RuntimeWarning, scipy.linalg.LinAlgWarning) as e:
        raise ValueError(f"the Lyapunov equation has no solution at V = {p['V']} m/s: {e}") from None
    K8 = (B8 @ X) / r_u
    return _finish(K8, X, Q8, Q10, r_u, P, A8, B8, p, "lyapunov")


@contextmanager
def _numerical_trouble_is_an_error():
    """scipy's overflow / QZ-failure warnings mean the design cannot be trusted:
    raise them (the caller turns them into one ValueError naming the speed)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        warnings.simplefilter("error", scipy.linalg.LinAlgWarning)
        yield


def gain_tuple(K) -> tuple:
    """A gain row as a tuple of Python floats (for ``dot``)."""
    return tuple(float(k) for k in np.ravel(np.asarray(K, dtype=float)))


def dot(K: tuple, x) -> float:
    """sum_i K_i x_i (Python floats): math.fsum of the rounded products, i.e. the
    correctly rounded sum; deterministic, unlike numpy's BLAS dot (FMA or not,
    depending on the machine) or ``sum`` (compensated from Python 3.12 on).
    A non-finite or overflowing sum gives nan (callers check the result)."""
    try:
        return math.fsum(map(operator.mul, K, x))
    except (ValueError, OverflowError):  # inf - inf, or partials beyond 1.8e308
        return math.nan


def limit(u_max: float) -> float:
    """The clip level of u_max (N.m/m): 0 or inf mean unbounded (inf)."""
    if not (u_max >= 0):
        raise ValueError(f"u_max = {u_max} must be >= 0 (0 or inf: unbounded)")
    return math.inf if u_max == 0 else float(u_max)


def clipped_command(K: tuple, x, lim: float) -> float:
    """u = clip(-K x, -lim, lim) (N.m/m) with ``dot``; nan stays nan (min/max would
    silently clip it, so it is passed through for the caller's finiteness check)."""
    u = -dot(K, x)
    if u != u:
        return u
    return max(-lim, min(lim, u))


def lqr_command(design: LQRDesign, x10, u_max: float = np.inf) -> float:
    """u = -K10 x10, clipped to [-u_max, u_max] (u_max 0 or inf: no clipping)."""
    return clipped_command(gain_tuple(design.K10), [float(v) for v in x10], limit(u_max))


MBB_LINEAR_BAND = 0
MBB_DEAD_ZONE = 1


def mbb_command(s: float, u_max: float, delta: float = 0.0, mode: int = MBB_LINEAR_BAND) -> float:
    """Modified bang-bang hinge moment (N.m/m) from the switching signal s (N.m/m).

    s = R^-1 B' P x: with the Riccati P this is the LQR command's magnitude, so
    delta is "the LQR command at which the flap moment saturates".
    mode 0: u = -u_max sat(s/delta)   (delta = 0: u = -u_max sgn(s), sgn(0) = 0)
    mode 1: u = -u_max sgn(s) for |s| > delta, 0 inside the dead zone.
    |u| <= u_max always.
    """
    check_mbb(u_max, delta, mode)
    return mbb_law(float(s), float(u_max), float(delta), mode)


def check_mbb(u_max: float, delta: float, mode: int) -> None:
    """Raise ValueError naming the bad MBB parameter."""
    if not (math.isfinite(u_max) and u_max > 0):
        raise ValueError(f"MBB u_max = {u_max} must be finite and > 0")
    if not (math.isfinite(delta) and delta >= 0):
        raise ValueError(f"MBB delta = {delta} must be finite and >= 0")
    if mode not in (MBB_LINEAR_BAND, MBB_DEAD_ZONE):
        raise ValueError(f"MBB mode = {mode} must be 0 (linear band) or 1 (dead zone)")


def _sign(s: float) -> float:
    """sgn(s) with sgn(+-0) = +0 (as np.sign; nan -> nan)."""
    return 1.0 if s > 0 else -1.0 if s < 0 else s * 0.0 + 0.0


def mbb_law(s: float, u_max: float, delta: float, mode: int) -> float:
    """``mbb_command`` for checked parameters (Python floats, no checks)."""
    if mode == MBB_LINEAR_BAND:
        if delta == 0:
            return -u_max * _sign(s)
        return -u_max * max(-1.0, min(1.0, s / delta))
    return -u_max * _sign(s) if abs(s) > delta else 0.0


# --------------------------------------------------------------- fuzzy control

FLC_SETS = ("NB", "NS", "ZE", "PS", "PB")
FLC_CENTRES = np.array([-1.0, -0.5, 0.0, 0.5, 1.0])  # triangle peaks; half-width 0.5
FLC_HALF_WIDTH = 0.5
# Rule table: row = set of e1, column = set of e2, entry = output set index.
# The diagonal ("PD") table: output = sat(i + j), i, j in -2..2. Both inputs act in
# the same direction, so z is non-decreasing in e1 and in e2 (tested on a grid).
FLC_RULES = np.clip(np.add.outer(np.arange(-2, 3), np.arange(-2, 3)), -2, 2) + 2
# Output universe: the outer output sets are whole triangles (NB on [-1.5, -0.5]),
# so a clipped NB or PB keeps its centroid at -1 or 1 and z reaches +-1 exactly.
FLC_UNIVERSE = np.linspace(-1.5, 1.5, 601)


def triangular(x, centre: float, half_width: float = FLC_HALF_WIDTH):
    """Triangular membership: 1 at centre, 0 at centre +- half_width.

    Input sets: NB peaks at -1 and is 0 from -0.5 on (inputs are clipped to [-1, 1]
    first, so every input fires one or two sets with strengths summing to 1)."""
    return np.maximum(0.0, 1.0 - np.abs(np.asarray(x, dtype=float) - centre) / half_width)


def flc_inference(e1, e2, universe: np.ndarray = FLC_UNIVERSE) -> np.ndarray:
    """Mamdani min-max inference with centroid defuzzification.

    e1, e2: scaled inputs (clipped to [-1, 1]); scalar or arrays of one shape.
    Firing strength of rule (i, j) = min(mu_i(e1), mu_j(e2)); each output set is
    clipped (min) at its strength, the clipped sets aggregated with max, and the
    centroid of the aggregate over ``universe`` (trapezoid rule) is z in [-1, 1].

    Properties (tested): z is odd, symmetric in (e1, e2), has the sign of e1 + e2,
    is monotone along the axes and the diagonal, and is non-decreasing in each input
    up to 0.002 (an artefact of min-max/centroid where a set's strength dips between
    two rules concluding the same set).
    """
    e1 = np.clip(np.asarray(e1, dtype=float), -1, 1)
    e2 = np.clip(np.asarray(e2, dtype=float), -1, 1)
    shape = np.broadcast(e1, e2).shape
    e1, e2 = np.broadcast_to(e1, shape).ravel(), np.broadcast_to(e2, shape).ravel()
    mu1 = triangular(e1[:, None], FLC_CENTRES[None, :])  # (n, 5)
    mu2 = triangular(e2[:, None], FLC_CENTRES[None, :])
    w = np.minimum(mu1[:, :, None], mu2[:, None, :])  # (n, 5, 5)
    # strength of each output set: max over the rules that conclude it
    strength = np.zeros((e1.size, len(FLC_SETS)))
    for k in range(len(FLC_SETS)):
        strength[:, k] = np.max(np.where(FLC_RULES == k, w, 0.0), axis=(1, 2))
    out_mu = triangular(universe[None, :], FLC_CENTRES[:, None])  # (5, m)
    agg = np.max(np.minimum(strength[:, :, None], out_mu[None, :, :]), axis=1)  # (n, m)
    area = np.trapezoid(agg, universe, axis=1)
    moment = np.trapezoid(agg * universe[None, :], universe, axis=1)
    # area > 0 always: clipped inputs fire at least one rule with strength >= 0.5
    return (moment / area).reshape(shape)


@dataclass(frozen=True)
class FuzzyController:
    """u = -sc3 z(sc1 y1, sc2 y2) with y1 = h_dot (m/s), y2 = alpha_dot (rad/s).

    sc1 (s/m) and sc2 (s/rad) scale the inputs into [-1, 1] (then clipped); sc3
    (N.m/m) scales the output; |u| <= sc3. Near the origin the law is not
    differentiable: to first order z = k0 (e1 + e2) where e1 and e2 have opposite
    signs (and along the axes), z = k0 (e1 + e2) + k1 sgn(e1) min(|e1|, |e2|) where
    they have the same sign (k0 = ``flc_slope()`` = 1.4947, k1 = 0.9995: measured on
    the native FMU, docs/controllers.md). So the FLC acts as combined velocity
    feedback with gains k0 sc3 sc1, k0 sc3 sc2 plus a same-sign term, up to 1.33 times
    the axis slope on the diagonal, saturating at large motion. The minus sign makes
    positive scalings damp the flutter mode, as for ``velocity_feedback``.
    """

    sc1: float
    sc2: float
    sc3: float

    def __post_init__(self):
        for name in ("sc1", "sc2", "sc3"):
            v = getattr(self, name)
            if not np.isfinite(v):
                raise ValueError(f"FLC scaling {name} = {v} must be finite")
        if not self.sc3 >= 0:
            raise ValueError(f"FLC output scaling sc3 = {self.sc3} must be >= 0")

    def __call__(self, y1, y2):
        return -self.sc3 * flc_inference(self.sc1 * np.asarray(y1, float), self.sc2 * np.asarray(y2, float))


def flc_command(y1, y2, sc1: float, sc2: float, sc3: float):
    """Hinge moment (N.m/m) of the fuzzy controller for h_dot = y1, alpha_dot = y2."""
    return FuzzyController(sc1, sc2, sc3)(y1, y2)


def flc_slope(eps: float = 1e-4) -> float:
    """dz/de1 at the origin (equal to dz/de2 by the table's symmetry)."""
    return float((flc_inference(eps, 0.0) - flc_inference(-eps, 0.0)) / (2 * eps))


def fuzzy_pd_command(y, y_dot, sc1: float, sc2: float, sc3: float):
    """Hinge moment (N.m/m) of the fuzzy PD law u = -sc3 z(sc1 y, sc2 y_dot).

    The FLC's rule base (``flc_inference``) fed a displacement and its rate, the
    inputs of its phase-plane table: y in rad (the pitch alpha, or h/b), y_dot in
    rad/s; sc1 in 1/rad, sc2 in s/rad, sc3 in N.m/m (|u| <= sc3). To first order
    it is the PD law u = -k0 sc3 (sc1 y + sc2 y_dot) (k0 = ``flc_slope()``) plus the
    same-sign term of ``FuzzyController``. Evaluated by ``FuzzyController`` (same
    checks, same arithmetic); the FuzzyPD FMU computes it in C (FLC/fuzzy.c).
    """
    return FuzzyController(sc1, sc2, sc3)(y, y_dot)
