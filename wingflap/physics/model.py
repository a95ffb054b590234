"""The wing-flap typical section as a linear state-space model (SI units).

This is the readable reference implementation of the physics; the C plant
(`fmu_src/WingFlap/model.c`) implements the same equations and the tests hold
the two equal. Equations and every deviation from the paper: ``docs/physics.md``.

Conventions (Theodorsen, NACA Report 496): h plunge (m, positive down), alpha
pitch about the elastic axis (rad, nose up), beta flap about the hinge (rad,
trailing edge down); a = x_EA, hinge at c_T = x_EA + c semichords from mid-chord.

State vector (10): h, alpha, beta, h_dot, alpha_dot, beta_dot, z1, z2, g1, g2
  z_i: Wagner lag states, z_i' = Q - beta_i (V/b) z_i            (m)
  g_i: Kussner lag states, g_i' = w_G - beta_Gi (V/b) g_i        (m)
Inputs (3): u (N.m/m), w_G (m/s), f_b (N/m) -- the declaration's order.
Outputs: the declaration's order (h ... beta_dot, x[1]..x[10], L, M, T).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from wingflap import declarations as _decl

STATE_NAMES = ("h", "alpha", "beta", "h_dot", "alpha_dot", "beta_dot", "z1", "z2", "g1", "g2")
N_STATES = len(STATE_NAMES)
INPUT_NAMES = tuple(_decl.input_names())
OUTPUT_NAMES = tuple(_decl.output_names())
PARAMETER_NAMES = tuple(_decl.parameter_names())


class ParameterError(ValueError):
    """A non-physical parameter set; the message names the parameter."""


def default_parameters() -> dict:
    """Table 1 of the paper in SI, with the declaration's other defaults."""
    return _decl.default_parameters()


def parameters(params: Mapping | None = None, **overrides) -> dict:
    """Defaults updated with ``params`` and keyword overrides; unknown names raise."""
    p = default_parameters()
    for source in (params or {}), overrides:
        for k, v in source.items():
            if k not in p:
                raise ParameterError(f"unknown plant parameter {k!r}")
            p[k] = v
    return p


# ----------------------------------------------------------------- aerodynamics


def theodorsen_constants(c_T: float, a: float) -> dict:
    """Theodorsen's T-functions (NACA Report 496) for hinge c_T and elastic axis a,
    both in semichords from mid-chord (dimensionless)."""
    c = c_T
    s = np.sqrt(max(1.0 - c * c, 0.0))
    phi = np.arccos(np.clip(c, -1.0, 1.0))
    T = {}
    T[1] = -s * (2 + c * c) / 3 + c * phi
    T[3] = -(1 / 8 + c * c) * phi**2 + c * s * phi * (7 + 2 * c * c) / 4 - (1 - c * c) * (5 * c * c + 4) / 8
    T[4] = -phi + c * s
    T[5] = -(1 - c * c) - phi**2 + 2 * c * s * phi
    T[7] = -(1 / 8 + c * c) * phi + c * s * (7 + 2 * c * c) / 8
    T[8] = -s * (1 + 2 * c * c) / 3 + c * phi
    T[9] = (s**3 / 3 + a * T[4]) / 2
    T[10] = s + phi
    T[11] = phi * (1 - 2 * c) + s * (2 - c)
    T[12] = s * (2 + c) - phi * (1 + 2 * c)
    T[13] = (-T[7] - (c - a) * T[1]) / 2
    return T


def wagner(s, p: Mapping | None = None):
    """Wagner's function, the two-term fit Phi(s) (s = V t / b, semichords)."""
    p = parameters(p)
    s = np.asarray(s, dtype=float)
    return (
        1
        - p["wagner_alpha_1"] * np.exp(-p["wagner_beta_1"] * s)
        - p["wagner_alpha_2"] * np.exp(-p["wagner_beta_2"] * s)
    )


def kussner(s, p: Mapping | None = None):
    """Kussner's function, the two-term fit psi(s) (s = V t / b, semichords)."""
    p = parameters(p)
    s = np.asarray(s, dtype=float)
    return (
        1
        - p["kussner_alpha_1"] * np.exp(-p["kussner_beta_1"] * s)
        - p["kussner_alpha_2"] * np.exp(-p["kussner_beta_2"] * s)
    )


# ------------------------------------------------------------------ validation


def check_parameters(p: Mapping) -> None:
    """Raise ParameterError naming the first non-physical parameter.

    The same checks, in the same order, are made by the C plant (`check` in the
    declaration), so both refuse the same sets with the same names.
    """
    for v in _decl.by_causality("parameter"):
        x = p[v.name]
        if not np.isfinite(x):
            raise ParameterError(f"parameter {v.name} = {x} is not finite")
        if v.check == "custom":  # the hinge: x_EA + c on the chord
            c_T = p["x_EA"] + x
            if not -1 < c_T <= 1:
                raise ParameterError(
                    f"parameter c = {x} puts the hinge at x_EA + c = {c_T} semichords "
                    "from mid-chord; it must lie on the chord, in (-1, 1]"
                )
        elif not v.rule.holds(x):  # positive, nonnegative, interval, choices
            raise ParameterError(f"parameter {v.name} = {x} {v.rule.requirement()}")
    b = p["b"]
    Ms = structural_mass(p)
    # Cholesky is the test of positive definiteness: a singular or indefinite
    # mass matrix has no physical meaning (e.g. S_alpha^2 >= m I_alpha).
    try:
        np.linalg.cholesky(Ms)
    except np.linalg.LinAlgError:
        raise ParameterError(
            "the structural mass matrix [m S_alpha S_beta; S_alpha I_alpha I_beta+b c S_beta; "
            "S_beta I_beta+b c S_beta I_beta] is not positive definite "
            f"(m={p['m']}, S_alpha={p['S_alpha']}, S_beta={p['S_beta']}, "
            f"I_alpha={p['I_alpha']}, I_beta={p['I_beta']}, b={b}, c={p['c']})"
        ) from None


# ------------------------------------------------------------------- matrices


def structural_mass(p: Mapping) -> np.ndarray:
    """Structural mass matrix for q = (h, alpha, beta), paper Eq. (3) in physical coordinates."""
    b, c = p["b"], p["c"]
    m, Sa, Sb, Ia, Ib = p["m"], p["S_alpha"], p["S_beta"], p["I_alpha"], p["I_beta"]
    Iab = Ib + b * c * Sb
    return np.array([[m, Sa, Sb], [Sa, Ia, Iab], [Sb, Iab, Ib]], dtype=float)


@dataclass(frozen=True)
class SectionMatrices:
    """Second-order matrices of M q'' + C q' + K q = w_c (Q_eff + Q_G) + e_u u + e_f f_b.

    ``M``, ``C``, ``K`` include the non-circulatory (apparent mass, damping,
    stiffness) terms; ``*_nc`` are those terms alone. Q = c_q . q + c_qd . q'.
    """

    M_s: np.ndarray
    C_s: np.ndarray
    K_s: np.ndarray
    M_nc: np.ndarray
    C_nc: np.ndarray
    K_nc: np.ndarray
    w_c: np.ndarray
    c_q: np.ndarray
    c_qd: np.ndarray
    e_u: np.ndarray
    e_f: np.ndarray
    T: dict


def section_matrices(p: Mapping) -> SectionMatrices:
    """Structural and Theodorsen aerodynamic matrices at the speed p['V']."""
    b, a, rho, V = p["b"], p["x_EA"], p["rho"], p["V"]
    c_T = a + p["c"]
    T = theodorsen_constants(c_T, a)
    pi = np.pi
    ca = c_T - a
    M_s = structural_mass(p)
    K_s = np.diag([p["K_h"], p["K_alpha"], p["K_beta"]])
    C_s = np.diag(
        [
            2 * p["zeta_h"] * np.sqrt(p["K_h"] * p["m"]),
            2 * p["zeta_alpha"] * np.sqrt(p["K_alpha"] * p["I_alpha"]),
            2 * p["zeta_beta"] * np.sqrt(p["K_beta"] * p["I_beta"]),
        ]
    )
    r = rho * b * b
    M_nc = r * np.array(
        [
            [pi, -pi * b * a, -T[1] * b],
            [-pi * a * b, pi * b * b * (1 / 8 + a * a), -(T[7] + ca * T[1]) * b * b],
            [-T[1] * b, 2 * T[13] * b * b, -T[3] * b * b / pi],
        ]
    )
    C_nc = r * np.array(
        [
            [0.0, pi * V, -V * T[4]],
            [0.0, pi * (0.5 - a) * V * b, (T[1] - T[8] - ca * T[4] + T[11] / 2) * V * b],
            [0.0, (-2 * T[9] - T[1] + T[4] * (a - 0.5)) * V * b, -T[4] * T[11] * V * b / (2 * pi)],
        ]
    )
    K_nc = r * np.array(
        [[0.0, 0.0, 0.0], [0.0, 0.0, (T[4] + T[10]) * V * V], [0.0, 0.0, (T[5] - T[4] * T[10]) * V * V / pi]]
    )
    w_c = np.array([-2 * pi * rho * V * b, 2 * pi * rho * V * b * b * (a + 0.5), -rho * V * b * b * T[12]])
    c_q = np.array([0.0, V, V * T[10] / pi])
    c_qd = np.array([1.0, b * (0.5 - a), b * T[11] / (2 * pi)])
    e_u = np.array([0.0, 0.0, 1.0])
    if p["f_b_distribution"] == 0:
        e_f = np.array([1.0, 0.0, 0.0])
    else:  # uniform pressure f_b/(2b) over the chord: resultant at mid-chord
        e_f = np.array([1.0, -a * b, b * (1 - c_T) ** 2 / 4])
    return SectionMatrices(M_s, C_s, K_s, M_nc, C_nc, K_nc, w_c, c_q, c_qd, e_u, e_f, T)


@dataclass(frozen=True)
class Plant:
    """Continuous LTI model x' = A x + B w, y = C x + D w (SI).

    w = (u, w_G, f_b); x, y in STATE_NAMES / OUTPUT_NAMES order.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    params: dict
    x0: np.ndarray

    state_names = STATE_NAMES
    input_names = INPUT_NAMES
    output_names = OUTPUT_NAMES

    def output_index(self, name: str) -> int:
        return OUTPUT_NAMES.index(name)


def state_space(params: Mapping | None = None, check: bool = True, **overrides) -> Plant:
    """The plant's state-space model for a parameter set (SI; defaults: Table 1).

    Finite but extreme parameters (e.g. I_alpha = 1e300) can overflow the
    matrices: that is refused with ParameterError naming the parameters away
    from their defaults, instead of a RuntimeWarning and non-finite matrices."""
    p = parameters(params, **overrides)
    if check:
        check_parameters(p)
    with np.errstate(over="ignore", invalid="ignore"):
        plant = _state_space(p)
    if not all(np.all(np.isfinite(m)) for m in (plant.A, plant.B, plant.C, plant.D, plant.x0)):
        changed = ", ".join(f"{k}={v!r}" for k, v in p.items() if v != default_parameters()[k]) or "none"
        raise ParameterError(
            "the parameters give a state space that is not finite (overflow); "
            f"parameters away from their defaults: {changed}"
        )
    return plant


def _state_space(p: dict) -> Plant:
    s = section_matrices(p)
    b, V = p["b"], p["V"]
    A1, A2 = p["wagner_alpha_1"], p["wagner_alpha_2"]
    b1, b2 = p["wagner_beta_1"] * V / b, p["wagner_beta_2"] * V / b
    G1, G2 = p["kussner_alpha_1"], p["kussner_alpha_2"]
    g1, g2 = p["kussner_beta_1"] * V / b, p["kussner_beta_2"] * V / b
    phi0 = 1 - A1 - A2  # Phi(0): the immediate share of a change of Q
    psi0 = 1 - G1 - G2  # psi(0): zero for the paper's Kussner fit

    M = s.M_s + s.M_nc
    # Generalised force = F_x @ x + F_w @ w  (rows h, alpha, beta)
    F_x = np.zeros((3, N_STATES))
    F_x[:, 0:3] = -(s.K_s + s.K_nc) + phi0 * np.outer(s.w_c, s.c_q)
    F_x[:, 3:6] = -(s.C_s + s.C_nc) + phi0 * np.outer(s.w_c, s.c_qd)
    F_x[:, 6] = s.w_c * A1 * b1
    F_x[:, 7] = s.w_c * A2 * b2
    F_x[:, 8] = s.w_c * G1 * g1
    F_x[:, 9] = s.w_c * G2 * g2
    F_w = np.column_stack([s.e_u, psi0 * s.w_c, s.e_f])
    try:
        acc_x = np.linalg.solve(M, F_x)
        acc_w = np.linalg.solve(M, F_w)
    except np.linalg.LinAlgError:
        raise ParameterError("the total (structural + apparent) mass matrix is singular") from None

    A = np.zeros((N_STATES, N_STATES))
    B = np.zeros((N_STATES, 3))
    A[0:3, 3:6] = np.eye(3)
    A[3:6] = acc_x
    B[3:6] = acc_w
    for i, rate in ((6, b1), (7, b2)):
        A[i, 0:3] = s.c_q
        A[i, 3:6] = s.c_qd
        A[i, i] = -rate
    A[8, 8], A[9, 9] = -g1, -g2
    B[8, 1] = B[9, 1] = 1.0

    # Outputs
    ny = len(OUTPUT_NAMES)
    C = np.zeros((ny, N_STATES))
    D = np.zeros((ny, 3))
    row = {n: i for i, n in enumerate(OUTPUT_NAMES)}
    for i, n in enumerate(STATE_NAMES[:6]):
        C[row[n], i] = 1.0
    paper = paper_state_matrix(p, s)
    for k in range(10):
        C[row[f"x[{k + 1}]"]] = paper[k]
    # Aerodynamic generalised force, motion-induced + gust:
    #   F_aero = -M_nc q'' - C_nc q' - K_nc q + w_c (Q_eff + Q_G)
    F_aero_x = F_x.copy()
    F_aero_x[:, 0:3] += s.K_s
    F_aero_x[:, 3:6] += s.C_s
    F_aero_x -= s.M_nc @ acc_x
    F_aero_w = psi0 * np.outer(s.w_c, [0, 1, 0]) - s.M_nc @ acc_w
    for k, n in enumerate(("L", "M", "T")):  # paper's Eq. (1): forces -L, -M, -T
        C[row[n]] = -F_aero_x[k]
        D[row[n]] = -F_aero_w[k]
    return Plant(A, B, C, D, p, initial_state(p, s))


def paper_state_matrix(p: Mapping, s: SectionMatrices | None = None) -> np.ndarray:
    """10 x N_STATES matrix mapping our state to the paper's Eq. (5) vector
    (h'/b, alpha', beta', h/b, alpha, beta, B1, B2, A1, A2).

    B_i = Q - beta_i (V/b) z_i integrates Q' (Eq. A.19) and A_i = (b/pi) T12 B_i,
    since the paper's Q2 = (b/pi) Phi_8 Q1 with Phi_8 = T12 (Eq. 21).
    """
    s = s or section_matrices(p)
    b, V = p["b"], p["V"]
    P = np.zeros((10, N_STATES))
    P[0, 3] = 1 / b
    P[1, 4] = P[2, 5] = 1.0
    P[3, 0] = 1 / b
    P[4, 1] = P[5, 2] = 1.0
    for k, (beta_i, z) in enumerate(((p["wagner_beta_1"], 6), (p["wagner_beta_2"], 7))):
        P[6 + k, 0:3] = s.c_q
        P[6 + k, 3:6] = s.c_qd
        P[6 + k, z] = -beta_i * V / b
        P[8 + k] = (b / np.pi) * s.T[12] * P[6 + k]
    return P


def initial_state(p: Mapping, s: SectionMatrices | None = None) -> np.ndarray:
    """Initial state: the given displacements and rates, the paper's lag states
    B_i = A_i = 0 (circulation fully developed for the initial state, Eq. A.19 from
    rest), i.e. z_i = Q(0) b / (beta_i V); no gust before t = 0 (g_i = 0)."""
    s = s or section_matrices(p)
    x = np.zeros(N_STATES)
    x[0:6] = [p["h_0"], p["alpha_0"], p["beta_0"], p["h_dot_0"], p["alpha_dot_0"], p["beta_dot_0"]]
    if p["V"] > 0:
        Q0 = s.c_q @ x[0:3] + s.c_qd @ x[3:6]
        x[6] = Q0 * p["b"] / (p["wagner_beta_1"] * p["V"])
        x[7] = Q0 * p["b"] / (p["wagner_beta_2"] * p["V"])
    return x


# ------------------------------------------------------------- time stepping


def discretize(A: np.ndarray, B: np.ndarray, dt: float):
    """Exact discretisation over a step dt (s) with first-order-hold inputs.

    Returns (Phi, Gamma0, Gamma1): x(t+dt) = Phi x + Gamma0 w + Gamma1 w', for
    an input w + w' (t' - t) over the step (w' = 0 is the zero-order hold).
    From one matrix exponential of [[A, B, 0], [0, 0, I], [0, 0, 0]] dt.
    """
    n, m = B.shape
    E = np.zeros((n + 2 * m, n + 2 * m))
    E[:n, :n] = A
    E[:n, n : n + m] = B
    E[n : n + m, n + m :] = np.eye(m)
    F = scipy.linalg.expm(E * dt)
    return F[:n, :n], F[:n, n : n + m], F[:n, n + m :]


def simulate(plant: Plant, dt, inputs, input_derivatives=None, x0=None):
    """Step the plant exactly as the FMU does, one communication step at a time.

    dt: step size (s), a scalar or one per step; inputs: (N, 3) values of
    (u, w_G, f_b) set before each step; input_derivatives: (N, 3) or None (hold).
    Returns (t, X, Y): times (N+1), states (N+1, 10) and outputs (N+1, ny).
    Y[0] uses inputs[0]; Y[k+1] is read right after step k, with the inputs of
    step k extrapolated to its end (what the FMU reports before new inputs).
    """
    w = np.atleast_2d(np.asarray(inputs, dtype=float))
    N = w.shape[0]
    wd = np.zeros_like(w) if input_derivatives is None else np.asarray(input_derivatives, float)
    steps = np.broadcast_to(np.asarray(dt, dtype=float), (N,))
    x = plant.x0.copy() if x0 is None else np.asarray(x0, float).copy()
    X = np.empty((N + 1, N_STATES))
    Y = np.empty((N + 1, plant.C.shape[0]))
    t = np.concatenate([[0.0], np.cumsum(steps)])
    X[0] = x
    Y[0] = plant.C @ x + plant.D @ w[0]
    cache = {}
    for k in range(N):
        h = float(steps[k])
        if h not in cache:
            cache[h] = discretize(plant.A, plant.B, h)
        Phi, G0, G1 = cache[h]
        x = Phi @ x + G0 @ w[k] + G1 @ wd[k]
        X[k + 1] = x
        Y[k + 1] = plant.C @ x + plant.D @ (w[k] + h * wd[k])
    return t, X, Y


def eigenvalues(params: Mapping | None = None, gust_states: bool = False, **overrides) -> np.ndarray:
    """Eigenvalues (1/s) of the open-loop plant; the Kussner states (always
    stable, -beta_Gi V/b) are left out unless asked for."""
    A = state_space(params, **overrides).A
    n = N_STATES if gust_states else 8
    return np.linalg.eigvals(A[:n, :n])
