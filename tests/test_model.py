"""Independent checks of the reference model (wingflap.physics.model).

Each test computes its reference a different way from the model: potential-flow
kinetic energy for the apparent masses, quadrature of the thin-airfoil
weightings for the circulatory T-functions, Glauert's steady thin-airfoil
pressure for the static aeroelastic balance, indicial responses for Wagner and
Kussner, numerical integration of the paper's Eq. (A.19) for its lag states,
and pint for the unit conversion of Table 1.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from wingflap.physics import model

CASES = [(-0.3, 0.7), (-0.4, 0.6), (0.1, 0.35)]  # (a = x_EA, hinge c_T from mid-chord)


def quad(f, lo, hi, **kw):
    return scipy.integrate.quad(f, lo, hi, limit=200, epsabs=1e-13, epsrel=1e-12, **kw)[0]


# ---------------------------------------------------------- Theodorsen loads


def apparent_mass_from_kinetic_energy(a, c_T, b=0.7, rho=1.3, N=1 << 15):
    """Added-mass matrix of a flat plate with hinged flap from the fluid's kinetic
    energy. The plate x = cos(theta) (semichords) maps to the unit circle, where a
    normal plate velocity w(x) becomes v_r = w(cos theta) sin(theta); the exterior
    potential of v_r = sum b_n sin(n theta) gives T = (rho/2) pi b^2 sum b_n^2 / n,
    so M_ij = rho pi b^2 sum_n b_n^(i) b_n^(j) / n.
    DOF shapes (upward velocity per unit rate): h (down): -1; alpha (nose up):
    -b (x - a); beta (trailing edge down): -b (x - c_T) on the flap.
    """
    theta = 2 * np.pi * np.arange(N) / N
    x = np.cos(theta)
    shapes = [-np.ones(N), -b * (x - a), -b * (x - c_T) * (x > c_T)]
    coeffs = []
    for w in shapes:
        F = np.fft.rfft(w * np.sin(theta))
        coeffs.append(-2 * F.imag[1 : N // 2] / N)  # b_n, n = 1 ...
    n = np.arange(1, N // 2)
    return np.array([[rho * np.pi * b * b * np.sum(ci * cj / n) for cj in coeffs] for ci in coeffs])


@pytest.mark.parametrize("a, c_T", CASES)
def test_apparent_mass_equals_potential_flow_kinetic_energy(a, c_T):
    b, rho = 0.7, 1.3
    p = model.parameters(b=b, rho=rho, x_EA=a, c=c_T - a, V=50.0)
    M_nc = model.section_matrices(p).M_nc
    ref = apparent_mass_from_kinetic_energy(a, c_T, b, rho)
    assert np.allclose(M_nc, M_nc.T, rtol=0, atol=1e-14 * np.abs(M_nc).max())
    assert np.allclose(M_nc, ref, rtol=1e-6, atol=1e-8 * np.abs(ref).max())


@pytest.mark.parametrize("a, c_T", CASES)
def test_circulatory_T_functions_by_quadrature(a, c_T):
    """T10, T11: the flap's share of Theodorsen's Q = (1/pi) int w sqrt((1+x)/(1-x)) dx
    (downwash V beta + b beta' (x - c) on the flap); T12: hinge moment of the flat-plate
    circulatory loading 2 sqrt((1-x)/(1+x)) about the hinge."""
    T = model.theodorsen_constants(c_T, a)
    up = lambda x: math.sqrt(1 + x)  # (1-x)^-1/2 is the quadrature weight
    T10 = quad(up, c_T, 1, weight="alg", wvar=(0, -0.5))
    T11 = 2 * quad(lambda x: (x - c_T) * up(x), c_T, 1, weight="alg", wvar=(0, -0.5))
    T12 = 2 * quad(lambda x: (x - c_T) * math.sqrt(1 - x) / math.sqrt(1 + x), c_T, 1)
    assert T[10] == pytest.approx(T10, rel=1e-10)
    assert T[11] == pytest.approx(T11, rel=1e-10)
    assert T[12] == pytest.approx(T12, rel=1e-10)


def test_Q_weighting_of_plunge_and_pitch():
    """The same weighting gives Q's plunge (1) and pitch-rate (1/2 - a) coefficients."""
    a = -0.3
    w = lambda f: quad(lambda x: f(x) * math.sqrt(1 + x), -1, 1, weight="alg", wvar=(0, -0.5)) / math.pi
    assert w(lambda x: 1.0) == pytest.approx(1.0, rel=1e-12)
    assert w(lambda x: x - a) == pytest.approx(0.5 - a, rel=1e-12)


# --------------------------------------------------- steady (Glauert) balance


def glauert_forces(a, c_T, b, rho, V):
    """Generalised steady forces (h, alpha, beta) per unit alpha_eff and per unit beta
    from Glauert's thin-airfoil pressure with a plain flap (x = -cos theta):
    dp/(rho V^2) = 2 [A0 cot(theta/2) + (beta/pi) ln|sin((theta+th)/2)/sin((theta-th)/2)|],
    A0 = alpha_eff + beta (pi - th)/pi, th = arccos(-c_T)."""
    th = math.acos(-c_T)

    def dp(theta, alpha, beta):
        A0 = alpha + beta * (math.pi - th) / math.pi
        log = math.log(abs(math.sin((theta + th) / 2) / math.sin((theta - th) / 2))) if beta else 0.0
        return 2 * rho * V * V * (A0 / math.tan(theta / 2) + beta / math.pi * log)

    cols = []
    for alpha, beta in ((1.0, 0.0), (0.0, 1.0)):
        # x = -cos(theta), dx = sin(theta) d theta; generalised force = int dp * shape * b dx
        f = lambda th_, s: dp(th_, alpha, beta) * s(-math.cos(th_)) * b * math.sin(th_)
        Fh = quad(lambda t: f(t, lambda x: -1.0), 0, math.pi, points=[th])
        Fa = quad(lambda t: f(t, lambda x: -b * (x - a)), 0, math.pi, points=[th])
        Fb = quad(lambda t: f(t, lambda x: -b * (x - c_T)), th, math.pi)
        cols.append([Fh, Fa, Fb])
    return np.array(cols).T  # 3 x 2: columns alpha_eff, beta


def test_glauert_lift_slopes():
    """Self-check of the reference: lift slope 2 pi and flap effectiveness 2 T10."""
    a, c_T, b, rho, V = -0.3, 0.7, 0.3, 1.2, 10.0
    G = glauert_forces(a, c_T, b, rho, V)
    qc = rho * V * V * b  # L = rho V^2 b C_L (chord 2b)
    assert -G[0, 0] / qc == pytest.approx(2 * math.pi, rel=1e-9)
    assert -G[0, 1] / qc == pytest.approx(2 * model.theodorsen_constants(c_T, a)[10], rel=1e-9)


@pytest.mark.parametrize("a, c_T", [(-0.3, 0.7), (-0.4, 0.6)])
def test_steady_gust_response_is_the_static_aeroelastic_balance(a, c_T):
    """A constant gust w_G: the model's steady state (its LTI equilibrium, and a long
    simulation with damping) equals the static solution of
    K_s q = F_Glauert(alpha + w_G/V, beta); its lift output is the quasi-steady
    2 pi rho V b (V alpha + V T10 beta / pi + w_G)."""
    V, wG = 60.0, 0.5
    p = model.parameters(x_EA=a, c=c_T - a, V=V, zeta_h=0.05, zeta_alpha=0.05, zeta_beta=0.05)
    b, rho = p["b"], p["rho"]
    G = glauert_forces(a, c_T, b, rho, V)
    K = np.diag([p["K_h"], p["K_alpha"], p["K_beta"]])
    A_static = K.copy()
    A_static[:, 1] -= G[:, 0]
    A_static[:, 2] -= G[:, 1]
    q_ref = np.linalg.solve(A_static, G[:, 0] * wG / V)

    plant = model.state_space(p)
    x_ss = -np.linalg.solve(plant.A, plant.B[:, 1] * wG)
    assert np.allclose(x_ss[:3], q_ref, rtol=1e-7, atol=0)
    assert np.allclose(x_ss[3:6], 0, atol=1e-12)

    t, X, Y = model.simulate(plant, 0.01, np.tile([0.0, wG, 0.0], (2500, 1)))
    assert np.allclose(X[-1, :3], q_ref, rtol=1e-4)
    T10 = model.theodorsen_constants(c_T, a)[10]
    alpha, beta = q_ref[1], q_ref[2]
    L_qs = 2 * math.pi * rho * V * b * (V * alpha + V * T10 * beta / math.pi + wG)
    assert Y[-1, plant.output_index("L")] == pytest.approx(L_qs, rel=1e-4)


# --------------------------------------------------------- in-vacuo modes


def test_zero_air_density_gives_the_structural_frequencies():
    p = model.parameters(rho=0.0, V=100.0)
    w2 = scipy.linalg.eigh(np.diag([p["K_h"], p["K_alpha"], p["K_beta"]]), model.structural_mass(p), eigvals_only=True)
    lam = model.eigenvalues(p)
    osc = np.sort(np.abs(lam.imag[lam.imag > 0]))
    assert np.allclose(osc, np.sqrt(w2), rtol=1e-10)
    assert np.allclose(lam.real[lam.imag > 0], 0, atol=1e-9)


def test_still_air_frequencies_include_the_apparent_mass():
    """V = 0, rho > 0: only the apparent mass remains: eig(K_s, M_s + M_nc)."""
    p = model.parameters(V=0.0)
    s = model.section_matrices(p)
    w2 = scipy.linalg.eigh(s.K_s, s.M_s + s.M_nc, eigvals_only=True)
    lam = model.eigenvalues(p)
    assert np.allclose(np.sort(lam.imag[lam.imag > 0]), np.sqrt(w2), rtol=1e-10)


# ------------------------------------------------------- Wagner and Kussner


def test_indicial_function_fits_at_zero_and_infinity():
    """Exact Wagner: Phi(0) = 1/2, Phi(inf) = 1; Kussner: psi(0) = 0, psi(inf) = 1."""
    assert model.wagner(0.0) == pytest.approx(0.5, abs=1e-12)
    assert model.wagner(1e5) == pytest.approx(1.0, abs=1e-12)
    assert model.kussner(0.0) == pytest.approx(0.0, abs=1e-12)
    assert model.kussner(1e5) == pytest.approx(1.0, abs=1e-12)


def heavy(**kw):
    """A section 1e8 times heavier than Table 1 with the same springs: it does not
    move within a second (frequencies ~1e-3 rad/s), so the loads are the indicial ones."""
    d = model.default_parameters()
    s = 1e8
    return model.parameters({k: d[k] * s for k in ("m", "S_alpha", "S_beta", "I_alpha", "I_beta")}, **kw)


def test_sharp_edged_gust_lift_is_kussner():
    p = heavy(V=100.0)
    plant = model.state_space(p)
    wG, dt, n = 0.3, 1e-3, 400
    t, X, Y = model.simulate(plant, dt, np.tile([0.0, wG, 0.0], (n, 1)))
    L = Y[1:, plant.output_index("L")]
    s = p["V"] * t[1:] / p["b"]
    ref = 2 * math.pi * p["rho"] * p["V"] * p["b"] * wG * model.kussner(s, p)
    assert np.allclose(L, ref, rtol=1e-5, atol=1e-9 * abs(ref).max())


def test_impulsive_start_lift_is_wagner():
    """Circulation started from zero (lag states z = 0) at a fixed angle: the lift
    builds up as 2 pi rho V^2 b alpha Phi(V t / b)."""
    p = heavy(V=100.0)
    plant = model.state_space(p)
    alpha = 0.01
    x0 = np.zeros(model.N_STATES)
    x0[1] = alpha
    t, X, Y = model.simulate(plant, 1e-3, np.zeros((400, 3)), x0=x0)
    L = Y[:, plant.output_index("L")]
    ref = 2 * math.pi * p["rho"] * p["V"] ** 2 * p["b"] * alpha * model.wagner(p["V"] * t / p["b"], p)
    assert np.allclose(L, ref, rtol=1e-5)


# ---------------------------------------------------- the paper's lag states


def test_paper_lag_states_integrate_Q_dot_as_eq_A19():
    """x[7], x[8] (B1, B2) must solve B_i' = -beta_i (V/b) B_i + Q1' (Eq. A.19) with
    Q1 from Eq. (20) (Phi1 = T10, Phi2 = T11) and B_i(0) = 0; x[9], x[10] the same
    with Q2 = (b/pi) Phi8 Q1, Phi8 = T12 (Eq. 21). Q1' is integrated numerically
    along a simulated trajectory (pitch disturbance + a blast pulse)."""
    V = 90.0
    p = model.parameters(V=V, alpha_0=0.02, zeta_beta=0.01)
    plant = model.state_space(p)
    b, a, c_T = p["b"], p["x_EA"], p["x_EA"] + p["c"]
    T = model.theodorsen_constants(c_T, a)
    dt, n = 2e-4, 10000
    f = np.zeros((n, 3))
    f[:2500, 2] = 400.0 * (1 - np.arange(2500) / 2500)  # triangular blast, N/m
    t, X, Y = model.simulate(plant, dt, f)
    out = {nm: Y[:, plant.output_index(nm)] for nm in plant.output_names}
    Q1 = (
        out["h_dot"]
        + out["alpha_dot"] * (0.5 - a) * b
        + b / (2 * math.pi) * T[11] * out["beta_dot"]
        + V * out["alpha"]
        + V / math.pi * T[10] * out["beta"]
    )
    Q2 = b / math.pi * T[12] * Q1
    dQ1, dQ2 = np.diff(Q1), np.diff(Q2)
    for k, beta_i in enumerate((p["wagner_beta_1"], p["wagner_beta_2"])):
        lam = beta_i * V / b
        e = math.exp(-lam * dt)
        g = (1 - e) / (lam * dt)  # exact for Q piecewise linear in t
        for dQ, name in ((dQ1, f"x[{7 + k}]"), (dQ2, f"x[{9 + k}]")):
            B = np.zeros(n + 1)
            for j in range(n):
                B[j + 1] = e * B[j] + g * dQ[j]
            y = out[name]
            assert abs(y[0]) < 1e-12
            assert np.abs(y - B).max() < 2e-4 * np.abs(y).max(), name


# ---------------------------------------------------------------- Table 1


def test_default_parameters_are_table1_converted():
    """pint's own definitions of ft, slug and lbf, not the declaration's."""
    import pint

    u = pint.UnitRegistry()
    p = model.default_parameters()
    si = lambda x, unit, to: (x * u(unit)).to(to).magnitude
    m = si(1.88181, "slug/ft", "kg/m")
    I_a = si(1.51217, "slug*ft**2/ft", "kg*m")
    I_b = si(0.037804, "slug*ft**2/ft", "kg*m")
    expected = {
        "b": si(1.0, "ft", "m"),
        "x_EA": -0.3,
        "c": 1.0,
        "m": m,
        "S_alpha": si(0.483894, "slug", "kg"),
        "S_beta": si(0.030243, "slug", "kg"),
        "I_alpha": I_a,
        "I_beta": I_b,
        # Table 1: K_h = 500 m, K_alpha = 2000 I_alpha, K_beta = 18000 I_beta (1/s^2 factors)
        "K_h": 500 * m,
        "K_alpha": 2000 * I_a,
        "K_beta": 18000 * I_b,
        "rho": si(0.002378, "slug/ft**3", "kg/m**3"),
        "V": si(400.0, "ft/s", "m/s"),
        "wagner_alpha_1": 0.165,
        "wagner_alpha_2": 0.335,
        "wagner_beta_1": 0.041,
        "wagner_beta_2": 0.32,
        "kussner_alpha_1": 0.5,
        "kussner_alpha_2": 0.5,
        "kussner_beta_1": 0.13,
        "kussner_beta_2": 1.0,
    }
    for k, v in expected.items():
        assert p[k] == pytest.approx(v, rel=1e-6), k
    # and the lbf-based form of the stiffness units: lbf.ft/ft/rad = lbf
    assert p["K_alpha"] == pytest.approx(si(2000 * 1.51217, "lbf", "N"), rel=1e-6)
