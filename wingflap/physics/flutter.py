"""Flutter speeds of every mode: eigenvalue method (time-domain model) and p-k method.

Two independent methods, built from the same section matrices
(:func:`wingflap.physics.model.section_matrices`):

* ``"eigen"``: the eigenvalues of the 8 aeroelastic states of the time-domain
  model (``model.state_space(...).A[:8, :8]``; the Kussner gust states are
  always stable, -beta_Gi V/b, and left out). Wagner's function is the model's
  two-term fit (default: the paper's Jones constants).
* ``"pk"``: the p-k method with the EXACT Theodorsen function
  C(k) = H1(k) / (H1(k) + i H0(k)) (Hankel functions of the second kind).
  The frequency-domain generalised aerodynamic force on q = (h, alpha, beta) is
      F(p) q = [-(M_nc p^2 + C_nc p + K_nc) + C(k) w_c (c_q + c_qd p)^T] q,
  k = omega b / V, and each mode's p = (g + i) omega is iterated to convergence.

Modes are tracked over V by continuity (an assignment between the eigenvalues
of neighbouring speeds, with the step halved where the match is ambiguous),
every crossing of Re(p) = 0 is found in both directions and refined by brentq.

Mode labels ("plunge", "pitch", "flap") come from the dominant degree of
freedom of each mode's eigenvector at the lowest speed of the sweep, measured
by its share of kinetic energy M_s[i, i] |q_i|^2; the two real aerodynamic lag
roots of the eigen method are labelled "lag-1", "lag-2"; a real root crossing
zero is reported as mode "divergence" (static divergence, frequency 0).

``flutter_speed(params)`` -- what other modules call "V_F" -- is the
BENDING-TORSION flutter speed: the lowest speed at which a mode that is not the
flap mode (nor an aerodynamic lag root) becomes unstable (an "onset" crossing,
Re(p) going from negative to positive). ``mode=None`` gives the lowest onset
crossing of any mode (at Table 1 that is the weakly unstable flap mode near
322 ft/s); ``mode="flap"`` etc. picks a mode by label.

All speeds are m/s (SI) unless a name says ft/s; frequencies rad/s.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np
import scipy.optimize
import scipy.special

from wingflap.declarations import ft_per_s
from wingflap.physics import model

N_AERO = 8  # h, alpha, beta, rates, z1, z2 (no Kussner states)
DOF_NAMES = ("plunge", "pitch", "flap")
BENDING_TORSION = "bending-torsion"
XTOL_M_S = 1e-5  # brentq tolerance on V (m/s) = 3.3e-5 ft/s << 0.01 ft/s


class FlutterError(ValueError):
    """No crossing of the requested kind in the speed range (the message says which)."""


@dataclass(frozen=True)
class Crossing:
    """One crossing of the stability boundary Re(p) = 0 by one mode."""

    mode: str
    speed_m_s: float
    speed_ft_s: float
    frequency_rad_s: float
    direction: str  # "onset" (becomes unstable) or "recovery" (becomes stable)
    method: str  # "eigen" or "pk"

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class Sweep:
    """Tracked roots over speed: ``roots[j, i]`` is mode ``labels[i]`` at ``speeds[j]``."""

    speeds: np.ndarray
    roots: np.ndarray
    labels: list
    method: str


# ------------------------------------------------------------------ helpers


def _checked(params: Mapping | None) -> dict:
    p = model.parameters(params)
    model.check_parameters(p)
    return p


def default_speed_range(params: Mapping | None = None) -> tuple[float, float]:
    """Default sweep (vmin, vmax) in m/s.

    Flutter speeds of a typical section scale as sqrt(mu) b omega_alpha, with
    mu = m / (pi rho b^2) (Table 1: mu = 252, V_F ~ 0.6 sqrt(mu) b omega_alpha;
    Hodges & Pierce: mu = 20, V_F = 0.49 sqrt(mu) b omega_alpha). The default
    vmax = 2 sqrt(mu) b omega_alpha covers both with a wide margin;
    vmin = vmax / 200 (modes are labelled there, close to their in-vacuo shape).
    """
    p = _checked(params)
    if p["rho"] <= 0:
        raise FlutterError("rho = 0: no aerodynamic forces, no flutter; nothing to sweep")
    omega_alpha = math.sqrt(p["K_alpha"] / p["I_alpha"])
    if omega_alpha <= 0:
        raise FlutterError("K_alpha = 0: give the speed range explicitly (vmin, vmax)")
    mu = p["m"] / (math.pi * p["rho"] * p["b"] ** 2)
    vmax = 2.0 * math.sqrt(mu) * p["b"] * omega_alpha
    return vmax / 200.0, vmax


def state_matrix(params: Mapping, V: float) -> np.ndarray:
    """The 8 x 8 aeroelastic state matrix (1/s) of the time-domain model at speed V (m/s)."""
    return model.state_space(params, check=False, V=V).A[:N_AERO, :N_AERO]


def _label(vectors: np.ndarray, roots: np.ndarray, M_s: np.ndarray) -> list:
    """Label modes by the DOF holding most of their kinetic energy; real roots are lags."""
    labels = []
    lag = 0
    for i in range(len(roots)):
        if abs(roots[i].imag) <= 1e-9 * max(1.0, abs(roots[i])):
            lag += 1
            labels.append(f"lag-{lag}")
            continue
        q = vectors[:3, i]
        energy = np.abs(q) ** 2 * np.diag(M_s)
        labels.append(DOF_NAMES[int(np.argmax(energy))])
    # Conjugate pairs share a label; distinct modes with the same dominant DOF
    # (possible for strongly coupled sections) get a suffix.
    seen: dict = {}
    order = np.argsort(-roots.imag)  # upper half plane first
    out = list(labels)
    for i in order:
        if roots[i].imag < -1e-9 * max(1.0, abs(roots[i])) or labels[i].startswith("lag"):
            continue
        n = seen.get(labels[i], 0) + 1
        seen[labels[i]] = n
        if n > 1:
            out[i] = f"{labels[i]}-{n}"
    for i in order:  # lower-half partners take the upper label
        if roots[i].imag < -1e-9 * max(1.0, abs(roots[i])):
            j = int(np.argmin(np.abs(roots - np.conj(roots[i]))))
            out[i] = out[j]
    return out


def _match(prev: np.ndarray, predicted: np.ndarray, new: np.ndarray):
    """Assign ``new`` roots to the tracked ones; return (permutation, unambiguous).

    Unambiguous: every root moved less than half its distance to any other
    new root -- a tracking step small enough that no two modes can swap.
    """
    cost = np.abs(predicted[:, None] - new[None, :])
    rows, cols = scipy.optimize.linear_sum_assignment(cost)
    perm = np.empty_like(cols)
    perm[rows] = cols
    moved = cost[np.arange(len(prev)), perm]
    d_new = np.abs(new[:, None] - new[None, :])
    np.fill_diagonal(d_new, np.inf)
    # a conjugate pair of real roots (coalescence on the real axis) is not ambiguous
    # in its real part, which is what the crossings need
    nearest = d_new[perm].min(axis=1)
    ok = bool(np.all(moved <= 0.5 * nearest + 1e-12 * (1 + np.abs(new[perm]))))
    return perm, ok


def _track(roots_at, speeds: Sequence[float], stop=None, max_halvings: int = 12):
    """Track roots over increasing speeds by continuity.

    ``roots_at(V, guess)`` returns the roots at V (array). Between neighbouring
    speeds the step is halved until the assignment is unambiguous.
    ``stop(V_list, R_list)`` may end the sweep early (returns True).
    Returns (speeds, roots) arrays with the refined grid.
    """
    speeds = [float(v) for v in speeds]
    V_out = [speeds[0]]
    R_out = [np.asarray(roots_at(speeds[0], None))]
    for V_next in speeds[1:]:
        target = V_next
        while V_out[-1] < target:
            V0 = V_out[-1]
            step = target - V0
            for _ in range(max_halvings + 1):
                V1 = V0 + step
                if len(V_out) >= 2:
                    slope = (R_out[-1] - R_out[-2]) / (V_out[-1] - V_out[-2])
                    predicted = R_out[-1] + slope * step
                else:
                    predicted = R_out[-1]
                new = np.asarray(roots_at(V1, predicted))
                perm, ok = _match(R_out[-1], predicted, new)
                if ok:
                    break
                step /= 2
            V_out.append(V1)
            R_out.append(new[perm])
            if stop is not None and stop(V_out, R_out):
                return np.array(V_out), np.array(R_out)
    return np.array(V_out), np.array(R_out)


def _crossings_of(sweep: Sweep, refine, only=None) -> list:
    """Every sign change of Re(root) along the tracked sweep, refined by brentq.

    ``refine(i, Va, Vb, ra, rb)`` returns the root function on [Va, Vb] for mode i.
    """
    out = []
    re = sweep.roots.real
    for i, label in enumerate(sweep.labels):
        if only is not None and i not in only:
            continue
        for j in np.nonzero(np.sign(re[:-1, i]) * np.sign(re[1:, i]) < 0)[0]:
            Va, Vb = sweep.speeds[j], sweep.speeds[j + 1]
            f = refine(i, Va, Vb, sweep.roots[j, i], sweep.roots[j + 1, i])
            Vc = scipy.optimize.brentq(lambda V: f(V).real, Va, Vb, xtol=XTOL_M_S, rtol=1e-14)
            root = f(Vc)
            # a real (lag) root through zero is a static divergence, not a flutter mode
            name = "divergence" if label.startswith("lag") else label
            out.append(
                Crossing(
                    name,
                    float(Vc),
                    float(ft_per_s(Vc)),
                    float(abs(root.imag)),
                    "onset" if re[j, i] < 0 else "recovery",
                    sweep.method,
                )
            )
    # a mode whose pair coalesced on the real axis appears twice; keep one of each
    unique = {}
    for c in out:
        unique.setdefault((c.mode, round(c.speed_m_s, 6), c.direction), c)
    return sorted(unique.values(), key=lambda c: c.speed_m_s)


def _upper(roots: np.ndarray, labels: list) -> list:
    """Indices of the upper-half-plane (and real) roots: one per physical mode."""
    return [i for i, r in enumerate(roots) if r.imag >= -1e-9 * max(1.0, abs(r))]


# ---------------------------------------------------------------- eigen method


def _eigen_roots(p):
    def roots_at(V, guess):
        return np.linalg.eigvals(state_matrix(p, V))

    return roots_at


def _speed_grid(p, vmin, vmax, n):
    lo, hi = default_speed_range(p) if (vmin is None or vmax is None) else (vmin, vmax)
    lo = lo if vmin is None else float(vmin)
    hi = hi if vmax is None else float(vmax)
    if not 0 < lo < hi:
        raise FlutterError(f"speed range must satisfy 0 < vmin < vmax (got vmin={lo}, vmax={hi} m/s)")
    return np.linspace(lo, hi, n)


def eigen_sweep(params: Mapping | None = None, vmin=None, vmax=None, n: int = 60, stop=None) -> Sweep:
    """Track the 8 eigenvalues of the time-domain model over V in [vmin, vmax] (m/s)."""
    p = _checked(params)
    grid = _speed_grid(p, vmin, vmax, n)
    V, R = _track(_eigen_roots(p), grid, stop=stop)
    w, vec = np.linalg.eig(state_matrix(p, V[0]))
    # order the first eigen-decomposition like the tracked roots
    idx = [int(np.argmin(np.abs(w - r))) for r in R[0]]
    labels = _label(vec[:, idx], R[0], model.structural_mass(p))
    return Sweep(V, R, labels, "eigen")


def _eigen_refiner(p):
    def refine(i, Va, Vb, ra, rb):
        def f(V):
            guess = ra + (rb - ra) * (V - Va) / (Vb - Va)
            w = np.linalg.eigvals(state_matrix(p, V))
            return w[int(np.argmin(np.abs(w - guess)))]

        return f

    return refine


def eigen_crossings(params: Mapping | None = None, vmin=None, vmax=None, n: int = 60) -> list:
    """Every Re(lambda) = 0 crossing of the time-domain model in [vmin, vmax] (m/s)."""
    p = _checked(params)
    sweep = eigen_sweep(p, vmin, vmax, n)
    return _crossings_of(sweep, _eigen_refiner(p), only=_upper(sweep.roots[0], sweep.labels))


# ------------------------------------------------------------------ p-k method


def theodorsen(k):
    """Theodorsen's function C(k) = H1(k) / (H1(k) + i H0(k)), H = Hankel 2nd kind.

    C(0) = 1 (the quasi-steady limit). k = omega b / V (dimensionless).
    """
    k = np.asarray(k, dtype=float)
    with np.errstate(all="ignore"):
        h1 = scipy.special.hankel2(1, k)
        h0 = scipy.special.hankel2(0, k)
        C = h1 / (h1 + 1j * h0)
    return np.where(k > 0, C, 1.0 + 0j)


def jones_fit(k, p: Mapping):
    """The model's two-term Wagner fit in the frequency domain (for cross-checks):
    C(k) = 1 - A1 i k / (i k + b1) - A2 i k / (i k + b2)."""
    ik = 1j * np.asarray(k, dtype=float)
    return (
        1 - p["wagner_alpha_1"] * ik / (ik + p["wagner_beta_1"]) - p["wagner_alpha_2"] * ik / (ik + p["wagner_beta_2"])
    )


def flutter_matrices(params: Mapping, V: float, Ck: complex):
    """(M, C1, K1) of the p-k eigenproblem (M p^2 + C1 p + K1) q = 0 at V, C(k) = Ck."""
    s = model.section_matrices(model.parameters(params, V=V))
    M = s.M_s + s.M_nc
    C1 = s.C_s + s.C_nc - Ck * np.outer(s.w_c, s.c_qd)
    K1 = s.K_s + s.K_nc - Ck * np.outer(s.w_c, s.c_q)
    return M, C1, K1


def _pk_all_roots(params, V, Ck):
    M, C1, K1 = flutter_matrices(params, V, Ck)
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-Minv @ K1, -Minv @ C1]])
    return np.linalg.eigvals(A)


def pk_root(
    params: Mapping, V: float, guess: complex, C=theodorsen, tol: float = 1e-12, max_iter: int = 200
) -> complex:
    """The p-k root p (1/s, Im p > 0) near ``guess`` at speed V (m/s).

    Fixed point: k = Im(p) b / V, solve the quadratic eigenproblem with C(k),
    take the root nearest the previous p; repeat until |dp| < tol |p|.
    """
    b = params["b"]
    p_ = complex(guess)
    last_step = math.inf
    for _ in range(max_iter):
        k = abs(p_.imag) * b / V
        w = _pk_all_roots(params, V, complex(C(k)))
        # the upper half plane, real roots included (a mode whose frequency
        # has gone to zero, e.g. beyond divergence, has k = 0 and C = 1)
        w = w[w.imag >= -1e-9 * np.maximum(np.abs(w), 1.0)]
        new = complex(w[int(np.argmin(np.abs(w - p_)))])
        if abs(new - p_) <= tol * max(abs(new), 1.0):
            return new
        last_step, p_ = abs(new - p_), new
    # Near k = 0 (a mode whose frequency has collapsed, e.g. past divergence)
    # the log singularity of C(k) makes the fixed point creep; a heavily damped
    # root far from Re p = 0 cannot make a crossing, so it is accepted as is.
    if last_step <= 1e-6 * max(abs(p_), 1.0) or p_.real < -0.05 * abs(p_):
        return p_
    raise FlutterError(f"p-k iteration did not converge at V = {V} m/s (last p = {p_})")


def pk_sweep(params: Mapping | None = None, vmin=None, vmax=None, n: int = 60, C=theodorsen) -> Sweep:
    """Track the oscillatory modes' p-k roots over V (m/s). Labels as the eigen method's."""
    p = _checked(params)
    grid = _speed_grid(p, vmin, vmax, n)
    start = eigen_sweep(p, grid[0], grid[1], n=2)
    keep = [i for i, r in enumerate(start.roots[0]) if r.imag > 1e-9 * max(1.0, abs(r))]
    labels = [start.labels[i] for i in keep]
    first = start.roots[0][keep]

    def roots_at(V, guess):
        guess = first if guess is None else guess
        return np.array([pk_root(p, V, g, C) for g in guess])

    V, R = _track(roots_at, grid)
    return Sweep(V, R, labels, "pk")


def _pk_refiner(p, C):
    def refine(i, Va, Vb, ra, rb):
        def f(V):
            return pk_root(p, V, ra + (rb - ra) * (V - Va) / (Vb - Va), C)

        return f

    return refine


def pk_crossings(params: Mapping | None = None, vmin=None, vmax=None, n: int = 60, C=theodorsen) -> list:
    """Every g = 0 crossing of the p-k method (exact Theodorsen by default)."""
    p = _checked(params)
    sweep = pk_sweep(p, vmin, vmax, n, C)
    return _crossings_of(sweep, _pk_refiner(p, C))


def crossings(params: Mapping | None = None, method: str = "eigen", vmin=None, vmax=None, n: int = 60) -> list:
    """Every crossing, for method "eigen", "pk" or "both" (eigen first)."""
    if method == "eigen":
        return eigen_crossings(params, vmin, vmax, n)
    if method == "pk":
        return pk_crossings(params, vmin, vmax, n)
    if method == "both":
        return eigen_crossings(params, vmin, vmax, n) + pk_crossings(params, vmin, vmax, n)
    raise ValueError(f"unknown flutter method {method!r}: use 'eigen', 'pk' or 'both'")


def _wanted(label: str, mode: str | None) -> bool:
    if mode is None:
        return True
    if mode == BENDING_TORSION:
        return not (label.startswith(("flap", "lag", "divergence")))
    if mode == "divergence":
        return label.startswith("lag") or label == "divergence"
    return label == mode


def flutter_speed(
    params: Mapping | None = None,
    method: str = "eigen",
    mode: str | None = BENDING_TORSION,
    vmin=None,
    vmax=None,
    n: int = 40,
) -> float:
    """The flutter speed (m/s), to better than 0.01 ft/s.

    ``mode="bending-torsion"`` (default): the lowest ONSET crossing (Re p from
    negative to positive) of a mode that is not the flap mode and not an
    aerodynamic lag root -- at Table 1 the pitch mode at 423.6 ft/s
    (129.1 m/s, ~32.5 rad/s). ``mode=None``: the lowest onset crossing of any
    mode. ``mode="flap"``, ``"pitch"``, ...: that mode's lowest onset.
    method "eigen" (time-domain model, default) or "pk" (exact C(k)).
    Raises FlutterError if there is none in [vmin, vmax] (default
    :func:`default_speed_range`).
    """
    p = _checked(params)
    if method == "pk":
        found = [c for c in pk_crossings(p, vmin, vmax, n) if c.direction == "onset" and _wanted(c.mode, mode)]
    elif method == "eigen":
        # The sweep stops at the first grid interval in which a wanted mode goes
        # unstable; labels need the first point only.
        grid = _speed_grid(p, vmin, vmax, n)
        w0, vec0 = np.linalg.eig(state_matrix(p, grid[0]))
        labels = _label(vec0, w0, model.structural_mass(p))
        wanted = [i for i in _upper(w0, labels) if _wanted(labels[i], mode)]

        def stop(V_list, R_list):
            a, b = R_list[-2][wanted].real, R_list[-1][wanted].real
            return bool(np.any((a < 0) & (b >= 0)))

        roots_at = _eigen_roots(p)

        def roots_at_ordered(V, guess):
            return w0 if guess is None else roots_at(V, guess)

        V, R = _track(roots_at_ordered, grid, stop=stop)
        sweep = Sweep(V, R, labels, "eigen")
        found = [c for c in _crossings_of(sweep, _eigen_refiner(p), only=wanted) if c.direction == "onset"]
    else:
        raise ValueError(f"unknown flutter method {method!r}: use 'eigen' or 'pk'")
    if not found:
        lo, hi = _speed_grid(p, vmin, vmax, 2)
        raise FlutterError(f"no {mode or 'any-mode'} flutter onset ({method}) between {lo:.4g} and {hi:.4g} m/s")
    return min(found, key=lambda c: c.speed_m_s).speed_m_s
