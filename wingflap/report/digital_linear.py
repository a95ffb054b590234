"""The exact sampled-data loop of a digital controller: the oracle of the digital-loop
section (numpy/scipy only; no FMU, no master).  SI; rates in 1/s, speeds V/V_F.

The loop. The plant's 8 aeroelastic states (wingflap.physics.model.state_space: the two
Kussner states are driven only by gusts and feed nothing back, so they change no
closed-loop eigenvalue), optionally in series with the flap servo's linear
second-order dynamics (wingflap.physics.actuator, its position and rate limits OFF: a
linear analysis; u'' = omega_n^2 (u_c - u) - 2 zeta omega_n u'), form one
continuous system z' = A z + B u_c.  A controller of period T samples the plant
at t_j = j T and computes u_j = -K x(t_j); the command that acts over
[t_j, t_j+1) is u_(j-d), held (zero-order hold), d = 0, 1, 2 samples of
computational delay.  Over one period, exactly (matrix exponential of the
augmented matrix [[A, B], [0, 0]] T):

    z_(j+1) = Phi z_j + Gamma u_(j-d),     u_j = -K_z z_j,   K_z = [K, 0, 0]

and with the d held commands as extra states w_j = (z_j, u_(j-1), ..., u_(j-d))
the loop is w_(j+1) = M w_j (``loop_matrix``).  It is stable iff the spectral
radius rho(M) < 1; its slowest rate is log(rho)/T (1/s, comparable to the
co-simulation's envelope growth rate).

The co-simulation couples actuator and plant at the master step h (1 ms) with
the plant's first-order hold of the actuator's (u, u') at the step's start
(wingflap.cosim.master: act.u -> plant.u with derivative act.u_dot), which is not the
exact continuous coupling. ``loop_matrix(..., coupled_at=h)`` gives that
discretisation exactly too, so that the difference between the two is a number
(docs/report-digital-notes.md), not a guess.

Laws (``gain``): velocity feedback, the LQR (CARE at the plant's speed, or once
at a design speed), the MBB inside its linear band (u = -(u_max/delta) s, s the
LQR command: the LQR gain times u_max/delta) and a fuzzy PD law's slope about
the origin (k0 sc3 (sc1 y + sc2 y_dot), k0 = control.flc_slope(); the rule base's
same-sign term left out).  The boundary (``boundary``) is the lowest speed in a
range at which rho reaches 1 (scan, then brentq).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.linalg
import scipy.optimize
import threadpoolctl

from wingflap.physics import control, model

N_AERO = 8


def one_blas_thread():
    """A context in which BLAS runs on one thread (threadpoolctl).  The analysis
    makes ~10^5 products and exponentials of 8-13 square matrices; on a loaded
    2-core machine OpenBLAS's threads make each expm 50 times slower (2.3 ms
    against 0.045 ms for a 9 x 9, measured)."""
    return threadpoolctl.threadpool_limits(limits=1, user_api="blas")


@dataclass(frozen=True)
class Servo:
    """The actuator's linear part: natural frequency omega_n (rad/s), damping zeta."""

    omega_n: float
    zeta: float

    @property
    def hz(self) -> float:
        return self.omega_n / (2 * math.pi)


@lru_cache(maxsize=4096)
def _aero(items: tuple):
    pl = model.state_space(dict(items))
    A, B = pl.A[:N_AERO, :N_AERO].copy(), pl.B[:N_AERO, :1].copy()
    A.setflags(write=False)
    B.setflags(write=False)
    return A, B


def aero(params: dict):
    """(A8, B8 (8 x 1)) of the plant's aeroelastic states and u (cached: a boundary
    search visits the same speeds for every sample rate and delay)."""
    return _aero(tuple(sorted(params.items())))


def plant_servo(params: dict, servo: Servo | None):
    """(A, B, n_x) of the plant's 8 aeroelastic states, in series with the servo when
    given (states x8, u, u_dot; input the command u_c), with input u (or u_c)."""
    A8, B8 = aero(params)
    b8 = B8[:, 0]
    if servo is None:
        return A8, b8[:, None], N_AERO
    wn, ze = servo.omega_n, servo.zeta
    A = np.zeros((N_AERO + 2, N_AERO + 2))
    A[:N_AERO, :N_AERO] = A8
    A[:N_AERO, N_AERO] = b8                       # the plant's u is the servo's position
    A[N_AERO, N_AERO + 1] = 1.0
    A[N_AERO + 1, N_AERO:] = (-wn * wn, -2 * ze * wn)
    B = np.zeros((N_AERO + 2, 1))
    B[N_AERO + 1, 0] = wn * wn
    return A, B, N_AERO


def zoh(A, B, T):
    """(Phi, Gamma) of x' = A x + B u over T with u held."""
    n, m = B.shape
    E = np.zeros((n + m, n + m))
    E[:n, :n], E[:n, n:] = A, B
    F = scipy.linalg.expm(E * T)
    return F[:n, :n], F[:n, n:]


def _coupled(params, servo: Servo, T: float, h: float):
    """(Phi, Gamma) over T of plant and servo coupled as the master does at step h:
    each h the plant gets the servo's (u, u') at the step's start, first-order hold
    (wingflap.physics.model.discretize), the servo the held command."""
    r = T / h
    if abs(r - round(r)) > 1e-9 * max(1.0, r) or round(r) < 1:
        raise ValueError(f"the controller period {T} s is not a whole multiple of the master step {h} s")
    A8, B8 = aero(params)
    Pp, G0, G1 = model.discretize(A8, B8, h)
    _, Bs, _ = plant_servo(params, servo)
    As = np.array([[0.0, 1.0], [-servo.omega_n ** 2, -2 * servo.zeta * servo.omega_n]])
    Ps, Gs = zoh(As, Bs[N_AERO:], h)
    step = np.zeros((N_AERO + 2, N_AERO + 2))
    step[:N_AERO, :N_AERO] = Pp
    step[:N_AERO, N_AERO] = G0[:, 0]
    step[:N_AERO, N_AERO + 1] = G1[:, 0]
    step[N_AERO:, N_AERO:] = Ps
    g = np.zeros((N_AERO + 2, 1))
    g[N_AERO:] = Gs
    Phi, Gam = np.eye(N_AERO + 2), np.zeros((N_AERO + 2, 1))
    for _ in range(int(round(r))):
        Phi, Gam = step @ Phi, step @ Gam + g
    return Phi, Gam


def closed_loop(Phi, Gam, K, delay: int = 0) -> np.ndarray:
    """The one-period map of z_(j+1) = Phi z_j + Gam u_(j-d), u_j = -K z_j (K padded
    with zeros to z), on (z_j, u_(j-1), ..., u_(j-d)): any discrete plant."""
    if not (isinstance(delay, (int, np.integer)) and delay >= 0):
        raise ValueError(f"delay = {delay} must be a whole number of samples >= 0")
    Phi = np.atleast_2d(np.asarray(Phi, float))
    Gam = np.asarray(Gam, float).reshape(-1, 1)
    n = Phi.shape[0]
    Kz = np.zeros(n)
    k = np.asarray(K, float).ravel()[:n]
    Kz[:k.size] = k
    if delay == 0:
        return Phi - Gam @ Kz[None, :]
    M = np.zeros((n + delay, n + delay))
    M[:n, :n] = Phi
    M[:n, n + delay - 1] = Gam[:, 0]           # the oldest held command acts now
    M[n, :n] = -Kz                             # the command computed at t_j
    for i in range(1, delay):
        M[n + i, n + i - 1] = 1.0              # the register shifts
    return M


def loop_matrix(params: dict, K, T: float, delay: int = 0, servo: Servo | None = None,
                coupled_at: float | None = None) -> np.ndarray:
    """The one-period map M of the sampled-data loop (module docstring): state
    (z_j, u_(j-1), ..., u_(j-d)); K: gain on the plant state (8 or 10 entries, u = -K x).
    coupled_at: with a servo, couple it to the plant at that step as the master does."""
    if not (T > 0 and math.isfinite(T)):
        raise ValueError(f"controller period T = {T} s must be finite and > 0")
    A, B, nx = plant_servo(params, servo)
    if servo is not None and coupled_at is not None:
        Phi, Gam = _coupled(params, servo, T, coupled_at)
    else:
        Phi, Gam = zoh(A, B, T)
    return closed_loop(Phi, Gam, np.asarray(K, float).ravel()[:nx], delay)


def spectral_radius(M) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def rate(params: dict, K, T: float, delay: int = 0, servo: Servo | None = None,
         coupled_at: float | None = None) -> float:
    """The loop's slowest rate log(rho)/T (1/s); >= 0 unstable."""
    rho = spectral_radius(loop_matrix(params, K, T, delay, servo, coupled_at))
    return math.log(rho) / T if rho > 0 else -math.inf


# ------------------------------------------------------------------ the laws

@dataclass(frozen=True)
class LinearLaw:
    """A law's gain on the plant state as the loop sees it at small motion.

    kind: "vf" (g_h, g_alpha), "lqr" (q_disp, r_u; design_V_over_V_F None = at each
    speed), "band" (the MBB's band: the LQR gain times u_max/delta), "pd" (a fuzzy PD
    on the plant states y, y_dot with gains kp, kd)."""

    kind: str
    values: tuple
    design_V_over_V_F: float | None = None
    signals: tuple = ()

    def gain(self, params: dict, V_F: float) -> np.ndarray:
        """K (10,) on the plant state at the speed params['V'] (m/s) (cached: the
        Riccati design at one speed serves every sample rate, delay and servo)."""
        return _gain(self, tuple(sorted(params.items())), float(V_F))

    def _gain(self, params: dict, V_F: float) -> np.ndarray:
        if self.kind == "vf":
            return control.velocity_feedback_gain(*self.values)
        if self.kind in ("lqr", "band"):
            q_disp, r_u = self.values[:2]
            design = params if self.design_V_over_V_F is None else dict(params, V=self.design_V_over_V_F * V_F)
            K = control.lqr_design(design, q_disp=q_disp, r_u=r_u).K_state
            return K * (self.values[2] if self.kind == "band" else 1.0)
        if self.kind == "pd":
            K = np.zeros(model.N_STATES)
            for name, g in zip(self.signals, self.values):
                K[model.STATE_NAMES.index(name)] += g
            return K
        raise ValueError(f"unknown law kind {self.kind!r}")


@lru_cache(maxsize=8192)
def _gain(law: LinearLaw, items: tuple, V_F: float) -> np.ndarray:
    K = law._gain(dict(items), V_F)
    K.setflags(write=False)
    return K


def boundary(law: LinearLaw, V_F: float, T: float, delay: int = 0, servo: Servo | None = None,
             zeta_beta: float = 0.02, lo: float = 0.5, hi: float = 2.5, n: int = 41,
             xtol: float = 1e-5, target: float = 0.0, coupled_at: float | None = None):
    """Lowest V/V_F in [lo, hi] at which the loop's rate log(rho)/T reaches target
    (1/s; 0: the stability boundary rho = 1). None: below target throughout; lo:
    at or above target already at lo.  Scan on n speeds, then brentq to xtol."""
    return boundary_info(law, V_F, T, delay, servo, zeta_beta, lo, hi, n, xtol, target, coupled_at)["V"]


def boundary_info(law: LinearLaw, V_F: float, T: float, delay: int = 0, servo: Servo | None = None,
                  zeta_beta: float = 0.02, lo: float = 0.5, hi: float = 2.5, n: int = 41,
                  xtol: float = 1e-5, target: float = 0.0, coupled_at: float | None = None) -> dict:
    """``boundary`` with what the scan saw: {"V": as boundary, "stable_again": the
    lowest scan speed above V where the rate is below target again (a stable
    window above the boundary) or None}."""
    p0 = model.parameters(zeta_beta=zeta_beta)

    def f(k):
        p = dict(p0, V=float(k) * V_F)
        return rate(p, law.gain(p, V_F), T, delay, servo, coupled_at) - target

    ks = np.linspace(lo, hi, n)
    vals = [f(k) for k in ks]
    up = [j for j, v in enumerate(vals) if v >= 0]
    if not up:
        return {"V": None, "stable_again": None}
    j = up[0]
    V = float(lo) if j == 0 else float(scipy.optimize.brentq(f, ks[j - 1], ks[j], xtol=xtol))
    again = next((float(ks[i]) for i in range(j + 1, n) if vals[i] < 0), None)
    return {"V": V, "stable_again": again}


def continuous_boundary(law: LinearLaw, V_F: float, zeta_beta: float = 0.02, lo=0.5, hi=2.5, n=41,
                        xtol=1e-5):
    """The continuous loop's boundary (max Re lambda of A - B K reaches 0), V/V_F."""
    p0 = model.parameters(zeta_beta=zeta_beta)

    def f(k):
        p = dict(p0, V=k * V_F)
        pl = model.state_space(p)
        return float(np.max(np.linalg.eigvals(control.closed_loop_matrix(pl, law.gain(p, V_F)[:N_AERO])).real))

    ks = np.linspace(lo, hi, n)
    if f(ks[0]) >= 0:
        return lo
    for a, b in zip(ks[:-1], ks[1:]):
        if f(b) >= 0:
            return float(scipy.optimize.brentq(f, a, b, xtol=xtol))
    return None
