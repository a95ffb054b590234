"""What the model's linear algebra predicts for a run (SI; rates in 1/s).

The verdicts rest on growth rates measured from time series
(:mod:`wingflap.report.signals`); this module gives the independent number they are
checked against: max Re(lambda) of the closed loop A - B K of the 8 aeroelastic
states (wingflap.physics.model, wingflap.physics.control), for

* open loop (K = 0), velocity feedback, the unbounded LQR: linear everywhere;
* the clipped LQR and the MBB's linear band: linear while |u| < u_max (the MBB's
  band u = -(u_max/delta) s is the LQR gain times u_max/delta), so the prediction
  holds for the part of a run after its last saturated sample;
* the FLC and the fuzzy PD: not linear even at small motion (the rule base's
  same-sign term), no prediction.

Also: the flutter boundary of a linear law (``eigen_boundary``), the best that two
feedback gains can do at a speed (``best_two_gain_rate``: Fig. 12's inputs), and the
static response to a constant pulse load (``static_response``: Figs. 6, 7).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wingflap.physics import control, model

PLANT_ZETA_BETA = 0.02       # the figure scenarios' plant (docs/scenarios.md)


def param(inst, name: str) -> float:
    """A parameter of an instance: its set value, else its declared start."""
    if name in inst.parameters:
        return float(inst.parameters[name])
    return float(inst.model.variables[name].start)


def plant_params(inst) -> dict:
    """The wingflap.physics.model parameters of a WingFlap (or LQR/MBB: the plant block) instance."""
    return model.parameters({k: float(v) for k, v in inst.parameters.items() if k in model.PARAMETER_NAMES})


def by_model(variant, name: str) -> list:
    return [i for i in variant.fmus.values() if i.model.model_name == name]


def plant_of(variant):
    return by_model(variant, "WingFlap")[0]


@dataclass
class Law:
    """The control law of a run, as far as the linear algebra can see it.

    kind: "open loop", "velocity feedback", "LQR", "MBB", "FLC", "FuzzyPD";
    bound: |u| limit (N.m/m) or None; K: gain on the plant state (10) where the law
    is linear (inside its bound), else None."""

    kind: str
    bound: float | None
    K: np.ndarray | None


def _riccati_gain(c) -> np.ndarray:
    d = control.lqr_design(plant_params(c), q_disp=param(c, "q_disp"), q_vel=param(c, "q_vel"),
                           q_lag=param(c, "q_lag"), r_u=param(c, "r_u"))
    return d.K_state


def law_of(variant) -> Law:
    """The law driving the plant's u in a concrete scenario (one controller at most)."""
    for name in ("VelocityFeedback", "LQR", "MBB", "FLC", "FuzzyPD"):
        found = by_model(variant, name)
        if not found:
            continue
        c = found[0]
        if name == "VelocityFeedback":
            return Law("velocity feedback", None, control.velocity_feedback_gain(param(c, "g_h"), param(c, "g_alpha")))
        if name == "LQR":
            u_max = param(c, "u_max")
            bound = u_max if 0 < u_max < math.inf else None
            return Law("LQR", bound, _riccati_gain(c))
        if name == "MBB":
            u_max, delta, mode = param(c, "u_max"), param(c, "delta"), int(param(c, "mode"))
            linear = mode == control.MBB_LINEAR_BAND and delta > 0 and int(param(c, "design")) == 0
            return Law("MBB", u_max, _riccati_gain(c) * (u_max / delta) if linear else None)
        return Law(name, param(c, "sc3"), None)
    return Law("open loop", None, np.zeros(model.N_STATES))


def closed_loop_rate(params: dict, K, sampled_h: float | None = None) -> float:
    """max Re(lambda) (1/s) of the loop u = -K x at params: the continuous A - B K, or
    (sampled_h) the sample-and-hold loop Phi - Gamma0 K at that step, as a rate."""
    pl = model.state_space(params)
    K = np.asarray(K, float)[:8]
    if sampled_h is None:
        return float(np.max(np.linalg.eigvals(control.closed_loop_matrix(pl, K)).real))
    Phi, G0, _ = model.discretize(pl.A[:8, :8], pl.B[:8, :1], sampled_h)
    return float(np.log(np.max(np.abs(np.linalg.eigvals(Phi - G0 @ K[None, :])))) / sampled_h)


def predicted_rate(variant) -> float | None:
    """max Re(lambda) (1/s) of the run's loop where it is linear (see the module
    docstring; for bounded laws: inside the bound), else None."""
    law = law_of(variant)
    if law.K is None:
        return None
    return closed_loop_rate(plant_params(plant_of(variant)), law.K)


def eigen_boundary(K_of_V, V_F: float, lo=0.5, hi=2.5, n=201, sampled_h: float | None = None,
                   zeta_beta: float = PLANT_ZETA_BETA):
    """Lowest V/V_F in [lo, hi] where the loop u = -K(V) x goes unstable (continuous,
    or sampled at sampled_h); None if stable throughout; lo if unstable already at lo."""
    import scipy.optimize
    p0 = model.parameters(zeta_beta=zeta_beta)

    def rate(k):
        return closed_loop_rate(dict(p0, V=k * V_F), K_of_V(k * V_F), sampled_h)

    ks = np.linspace(lo, hi, n)
    r = [rate(k) for k in ks]
    if r[0] >= 0:
        return lo
    for j in range(1, n):
        if r[j] >= 0:
            return float(scipy.optimize.brentq(rate, ks[j - 1], ks[j], xtol=1e-5))
    return None


def two_gain_K(names, gains) -> np.ndarray:
    """u = -(g1 x_a + g2 x_b) on two plant states (wingflap.physics.model.STATE_NAMES)."""
    K = np.zeros(model.N_STATES)
    for n, g in zip(names, gains):
        K[model.STATE_NAMES.index(n)] += g
    return K


def best_two_gain_rate(params: dict, names, starts=None) -> dict:
    """The most negative max Re(lambda) (1/s) that u = -(g1 x_a + g2 x_b) reaches at
    params, over both gains of either sign: a log grid (1e-2..1e4 in the plant's SI
    gain units, both signs, and 0) refined by Nelder-Mead from its best point.
    Returns {"rate", "gains"}."""
    import scipy.optimize

    def span(n):
        hi = np.logspace(-2, 4, 25)
        return np.concatenate([-hi[::-1], [0.0], hi])

    pl = model.state_space(params)

    def eig(g):
        return np.linalg.eigvals(control.closed_loop_matrix(pl, two_gain_K(names, g)[:8]))

    def rate(g):
        return float(np.max(eig(g).real))

    best = (math.inf, None)
    for g1 in span(names[0]):
        for g2 in span(names[1]):
            r = rate((g1, g2))
            if r < best[0]:
                best = (r, (g1, g2))
    res = scipy.optimize.minimize(rate, best[1], method="Nelder-Mead",
                                  options={"xatol": 1e-6, "fatol": 1e-9, "maxiter": 4000})
    if res.fun < best[0]:
        best = (float(res.fun), tuple(float(x) for x in res.x))
    ev = eig(best[1])
    return {"rate": float(best[0]), "gains": [float(x) for x in best[1]],
            "omega_rad_s": float(abs(ev[int(np.argmax(ev.real))].imag))}


def pd_rate_over_gain(params: dict, y: str, ratio: float, kd_values, omega: bool = False) -> list:
    """max Re(lambda) (1/s) of the PD law u = -kd (ratio y + y_dot) for each kd
    (y a plant state, its rate y + '_dot'; ratio in 1/s); omega: also |Im| (rad/s)
    of that rightmost eigenvalue, as pairs."""
    pl = model.state_space(params)
    out = []
    for kd in kd_values:
        K = two_gain_K((y, y + "_dot"), (ratio * kd, kd))[:8]
        ev = np.linalg.eigvals(control.closed_loop_matrix(pl, K))
        j = int(np.argmax(ev.real))
        out.append((float(ev[j].real), float(abs(ev[j].imag))) if omega else float(ev[j].real))
    return out


def static_response(params: dict, f_b: float) -> dict:
    """The static deflection under a constant pulse load f_b (N/m, positive down),
    open loop: x = -A^-1 B_f f_b on the 8 aeroelastic states. Returns h (m), h/b,
    alpha and beta (rad)."""
    pl = model.state_space(params)
    j = model.INPUT_NAMES.index("f_b")
    x = -np.linalg.solve(pl.A[:8, :8], pl.B[:8, j] * f_b)
    h = float(x[model.STATE_NAMES.index("h")])
    return {"h": h, "h_over_b": h / params["b"], "alpha": float(x[model.STATE_NAMES.index("alpha")]),
            "beta": float(x[model.STATE_NAMES.index("beta")])}
