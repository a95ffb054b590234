"""The flap servo (actuator) between a controller's command and the plant's hinge
moment: the Python reference of the native Actuator FMU (fmu_src/Actuator/).

Dynamics (SI; u, u_c in N.m/m per unit span, trailing edge down):

    u'' = omega_n^2 (u_c - u) - 2 zeta omega_n u'        ("free" acceleration a_free)

with a position limit |u| <= u_max and a rate limit |u'| <= u_dot_max (0 or inf: no
limit, the project's convention for u_max). Hybrid semantics (docs/models/Actuator.md):

- FREE: the linear motion above, inside both limits.
- RATE_UP / RATE_DOWN: u' = +-u_dot_max, u moves linearly. Entered when the free
  motion reaches the rate limit; left when the free acceleration would pull the
  rate back inside (s a_free < 0, s = +-1, a_free evaluated at u' = s u_dot_max).
- POS_UP / POS_DOWN: u = +-u_max, u' = 0. Entered when the free or rate-limited
  motion reaches the position limit (the rate is stopped there); left when the
  free acceleration points inward, i.e. the command is back inside (s u_c < u_max).

Stepping over [t, t + h] with the command linear in time (first-order hold,
u_c(t + s) = u_c + u_c_dot s): the free mode by the matrix exponential of the
augmented system [[A, B, 0], [0, 0, 1], [0, 0, 0]] (scipy.linalg.expm), a limit
crossing located by scipy.optimize.brentq on the exact solution (the zeros of the
acceleration, which split a step into parts where u' is monotone, in closed form;
the zeros of u' by brentq), the limited modes in closed form. Its own
implementation: the FMU uses a closed form and bisection for the same things.

Public API:
- ``FREE, RATE_UP, RATE_DOWN, POS_UP, POS_DOWN``: the modes (the FMU's numbers).
- ``check_parameters(omega_n, zeta, u_max, u_dot_max)``: ValueError naming the bad one.
- ``Actuator(**parameters)``: ``.u``, ``.u_dot``, ``.mode``, ``.events`` (list of
  (time, old mode, new mode)); ``.step(u_c, u_c_dot, h) -> (u, u_dot)``.
- ``simulate(t, u_c, u_c_dot, **parameters) -> (u, u_dot, mode)``: at every t[k],
  the command u_c[k] + u_c_dot[k] (t - t[k]) over [t[k], t[k + 1]].
- ``DEFAULTS`` (the declaration's starts) and ``REALISTIC`` (a flutter-suppression
  servo for this section, docs/models/Actuator.md).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm
from scipy.optimize import brentq

from wingflap import declarations as decl

FREE, RATE_UP, RATE_DOWN, POS_UP, POS_DOWN = 0, 1, -1, 2, -2
MODE_NAMES = {
    FREE: "free",
    RATE_UP: "rate limit +",
    RATE_DOWN: "rate limit -",
    POS_UP: "position limit +",
    POS_DOWN: "position limit -",
}

# A limit counts as hit when the free motion passes it by more than this fraction
# of the limit (the FMU's SERVO_EVENT_RTOL): roundoff on a limit the state stands
# on is not an event.
EVENT_RTOL = 1e-14
MAX_EVENTS = 64  # per step: a safeguard, the dynamics allow a few

DEFAULTS = decl.default_parameters("Actuator")
# A flutter-suppression flap servo for this section (flutter near 33 rad/s):
# bandwidth ~4.8 x the flutter frequency, damping 0.7, torque limit 20 N.m/m,
# torque-rate limit 1000 N.m/m/s (reasoning and sources: docs/models/Actuator.md).
REALISTIC = {"omega_n": 2 * math.pi * 25.0, "zeta": 0.7, "u_max": 20.0, "u_dot_max": 1000.0}

_XTOL = 1e-30  # brentq: converge to its relative floor (4 eps)


def limit(x: float) -> float:
    """The limit a parameter sets: 0 or inf mean none (inf)."""
    return math.inf if x == 0 or x == math.inf else float(x)


def check_parameters(omega_n: float, zeta: float, u_max: float, u_dot_max: float) -> None:
    """Raise ValueError naming the bad parameter (the FMU's checks)."""
    if not (math.isfinite(omega_n) and omega_n > 0):
        raise ValueError(f"parameter omega_n = {omega_n} must be > 0 (rad/s)")
    if not (math.isfinite(zeta) and zeta > 0):
        raise ValueError(f"parameter zeta = {zeta} must be > 0")
    for name, x in (("u_max", u_max), ("u_dot_max", u_dot_max)):
        if not (x >= 0):  # nan refused; inf means no limit
            raise ValueError(f"parameter {name} = {x} must be >= 0 (0 or inf: no limit)")
    if not math.isfinite(omega_n * omega_n):
        raise ValueError(f"omega_n = {omega_n} rad/s is too large (omega_n^2 overflows)")
    if not (math.isfinite(2 * zeta * omega_n) and math.isfinite(zeta * zeta)):
        raise ValueError(f"zeta = {zeta} with omega_n = {omega_n} rad/s is too large")


class Actuator:
    """The servo's state (u N.m/m, u_dot N.m/m/s, mode) and its exact step."""

    def __init__(
        self,
        omega_n: float = DEFAULTS["omega_n"],
        zeta: float = DEFAULTS["zeta"],
        u_max: float = DEFAULTS["u_max"],
        u_dot_max: float = DEFAULTS["u_dot_max"],
    ):
        check_parameters(omega_n, zeta, u_max, u_dot_max)
        self.wn, self.zeta = float(omega_n), float(zeta)
        self.U, self.R = limit(u_max), limit(u_dot_max)
        self.alpha = self.zeta * self.wn
        self.A = np.array([[0.0, 1.0], [-(self.wn**2), -2 * self.alpha]])
        self.B = np.array([0.0, self.wn**2])
        self.u, self.u_dot, self.mode = 0.0, 0.0, FREE
        self.time = 0.0
        self.events: list = []
        self._cache: dict = {}

    # ------------------------------------------------------------ free mode
    def _discretize(self, s: float):
        """(Phi, Gamma0, Gamma1) of x' = A x + B (c0 + c1 t) over s: one expm."""
        if s in self._cache:
            return self._cache[s]
        M = np.zeros((4, 4))
        M[:2, :2], M[:2, 2], M[2, 3] = self.A, self.B, 1.0
        E = expm(M * s)
        out = (E[:2, :2], E[:2, 2], E[:2, 3])
        if len(self._cache) > 8:
            self._cache.clear()
        self._cache[s] = out
        return out

    def _free(self, z0, c0, c1, s):
        """(u, u_dot) of the free motion s after (u, u_dot) = z0."""
        if s == 0:
            return float(z0[0]), float(z0[1])
        Phi, G0, G1 = self._discretize(s)
        z = Phi @ z0 + G0 * c0 + G1 * c1
        return float(z[0]), float(z[1])

    def _acc_zeros(self, a0, j0, L):
        """Zeros in (0, L) of the free acceleration, a homogeneous solution of
        y'' + 2 alpha y' + wn^2 y = 0 with y(0) = a0, y'(0) = j0 (closed form)."""
        wn, al = self.wn, self.alpha
        if a0 == 0 and j0 == 0:
            return []
        if self.zeta < 1:
            w = wn * math.sqrt(1 - self.zeta**2)
            phi = math.atan2((j0 + al * a0) / w, a0)  # a ~ cos(w s - phi)
            k0 = math.floor((-phi - math.pi / 2) / math.pi)
            out, k = [], k0
            while True:
                s = (phi + math.pi / 2 + k * math.pi) / w
                if s >= L:
                    break
                if s > 0:
                    out.append(s)
                k += 1
            return out
        if self.zeta == 1:
            d = j0 + wn * a0  # a = (a0 + d s) e^{-wn s}
            s = -a0 / d if d != 0 else -1.0
            return [s] if 0 < s < L else []
        r = math.sqrt(self.zeta**2 - 1)
        l1, l2 = -wn / (self.zeta + r), -al - wn * r  # l1 = wn (r - zeta) without cancellation
        c1 = (j0 - l2 * a0) / (l1 - l2)
        c2 = a0 - c1
        if c1 == 0 or -c2 / c1 <= 0:
            return []
        s = math.log(-c2 / c1) / (l1 - l2)
        return [s] if 0 < s < L else []

    def _free_event(self, z0, c0, c1, L):
        """First limit event of the free motion on [0, L]: (time, new mode) or None."""
        u0, v0 = float(z0[0]), float(z0[1])
        a0 = self.wn**2 * (c0 - u0) - 2 * self.alpha * v0
        j0 = self.wn**2 * (c1 - v0) - 2 * self.alpha * a0
        at = lambda s: self._free(z0, c0, c1, s)  # noqa: E731
        # parts where u' is monotone (acceleration zeros), then u (rate zeros)
        cuts = [0.0] + self._acc_zeros(a0, j0, L) + [L]
        pts = [(u0, v0)] + [at(s) for s in cuts[1:]]
        parts = []
        for (p, P), (q, Q) in zip(zip(cuts, pts), zip(cuts[1:], pts[1:])):
            if P[1] * Q[1] < 0:
                r = brentq(lambda s: at(s)[1], p, q, xtol=_XTOL)
                M = at(r)
                parts += [(p, P, r, M), (r, M, q, Q)]
            else:
                parts.append((p, P, q, Q))
        limits = [
            (POS_UP, self.U, lambda z: z[0] - self.U),
            (POS_DOWN, self.U, lambda z: -z[0] - self.U),
            (RATE_UP, self.R, lambda z: z[1] - self.R),
            (RATE_DOWN, self.R, lambda z: -z[1] - self.R),
        ]
        for p, P, q, Q in parts:
            best = None
            for mode, lim, g in limits:
                if lim == math.inf or not g(Q) > EVENT_RTOL * lim:
                    continue
                s = p if g(P) >= 0 else brentq(lambda s: g(at(s)), p, q, xtol=_XTOL)
                if best is None or s < best[0]:
                    best = (s, mode)
            if best is not None:
                return best
        return None

    # ------------------------------------------------------------- stepping
    def step(self, u_c: float, u_c_dot: float, h: float) -> tuple:
        """Advance over [t, t + h] with u_c(t + s) = u_c + u_c_dot s; (u, u_dot) at t + h."""
        if not (h > 0 and math.isfinite(h)):
            raise ValueError(f"step h = {h} s must be finite and > 0")
        c0, c1 = float(u_c), float(u_c_dot)
        U, R = self.U, self.R
        clip = lambda x, lim: min(max(x, -lim), lim)  # noqa: E731
        if U == math.inf and R == math.inf:
            self.u, self.u_dot = self._free(np.array([self.u, self.u_dot]), c0, c1, h)
            self.time += h
            return self.u, self.u_dot
        tau, n = 0.0, 0
        while tau < h:
            L, cs, old = h - tau, c0 + c1 * tau, self.mode
            if self.mode == FREE:
                z0 = np.array([self.u, self.u_dot])
                ev = self._free_event(z0, cs, c1, L)
                if ev is None:
                    u, v = self._free(z0, cs, c1, L)
                    self.u, self.u_dot = clip(u, U), clip(v, R)
                    break
                s, new = ev
                if abs(new) == 2:
                    self.u, self.u_dot = math.copysign(U, new), 0.0
                else:
                    self.u = clip(self._free(z0, cs, c1, s)[0], U)
                    self.u_dot = math.copysign(R, new)
            elif abs(self.mode) == 1:
                sg = math.copysign(1.0, self.mode)
                # exit: sg * a_free(s) < 0, linear in s
                g0 = sg * (self.wn**2 * (cs - self.u) - 2 * self.alpha * sg * R)
                g1 = sg * self.wn**2 * (c1 - sg * R)
                s_exit = _linear_exit(g0, g1)
                s_pos = max((U - sg * self.u) / R, 0.0) if U < math.inf else math.inf
                if s_pos <= s_exit and s_pos <= L:
                    s, new = s_pos, 2 * int(sg)
                    self.u, self.u_dot = sg * U, 0.0
                elif s_exit <= L:
                    s, new = s_exit, FREE
                    self.u = clip(self.u + sg * R * s, U)
                else:
                    self.u = clip(self.u + sg * R * L, U)
                    break
            else:
                sg = math.copysign(1.0, self.mode)
                s = _linear_exit(sg * cs - U, sg * c1)
                if s > L:
                    break
                new = FREE
            self.mode = new
            self.events.append((self.time + tau + s, old, new))
            n += 1
            if n > MAX_EVENTS:
                raise RuntimeError(f"more than {MAX_EVENTS} limit events in one step of {h} s")
            if s >= L:
                break
            tau += s
        self.time += h
        return self.u, self.u_dot


def _linear_exit(g0: float, g1: float) -> float:
    """First s >= 0 where g0 + g1 s turns negative (inf: never)."""
    if g0 < 0:
        return 0.0
    if g1 < 0:
        return 0.0 if g0 == 0 else -g0 / g1
    return math.inf


def simulate(t, u_c, u_c_dot, **parameters) -> tuple:
    """(u, u_dot, mode) arrays at the times t (s), from rest at t[0]; over
    [t[k], t[k+1]] the command is u_c[k] + u_c_dot[k] (t - t[k])."""
    act = Actuator(**parameters)
    t = np.asarray(t, dtype=float)
    u, v, mode = np.zeros(len(t)), np.zeros(len(t)), np.zeros(len(t), dtype=int)
    act.time = float(t[0])
    for k in range(len(t) - 1):
        u[k + 1], v[k + 1] = act.step(u_c[k], u_c_dot[k], t[k + 1] - t[k])
        mode[k + 1] = act.mode
    return u, v, mode
