"""The digital loop co-simulated: the laws, their scenarios, and the boundary search.

A run is the comparison's (wingflap.report.comparison): the figures' plant, the
free response from h_0 = -P_m/K_h (Figs. 12-13's step pulse about its static
equilibrium), 1 ms master step, with

* the controller at its own communication step T = 1/f_s (``[fmu.ctrl] step``, a
  whole number of master steps: 50 Hz-1 kHz are 20-1 ms), reading the plant at
  t_j and holding its command over [t_j, t_j+1) (wingflap.cosim.master);
* the computational delay as ``delay = d`` on the connection out of the controller
  (ctrl.u -> plant.u, or ctrl.u -> act.u_c): the command of t_j-d;
* optionally the Actuator FMU (act.u -> plant.u with act.u_dot as its derivative),
  zeta 0.7 as actuator.REALISTIC, omega_n varied, its limits OFF (u_max =
  u_dot_max = 0) so that it is the linear servo of the eigenvalue analysis.

Boundary (``search``): every point runs the speeds of a grid in ascending order
until its first unstable one (signals.is_stable_all on alpha and beta: the
comparison's sweep criterion), then bisects between the last stable grid speed
and it.  Runs go in rounds, all points of a round in one sweep
(wingflap.cosim.sweep.run_variants).  The eigenvalues are not used to find a boundary,
only (``overflow_stop``) to cut a run whose linear loop would grow past the range
of doubles before its end (the plant FMU then refuses a non-finite output).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wingflap.physics import actuator, control, model
from wingflap.cosim import scenario as S
from . import comparison, digital_linear as DL, linear, signals

MASTER_STEP = 1e-3                     # s: the plant's (and the servo's) step, as every figure's
SERVO_ZETA = actuator.REALISTIC["zeta"]
GROWTH_LIMIT = 500.0                   # sigma * stop above which a run is cut (e^500 ~ 1e217)
MIN_STOP = 4 * signals.ENVELOPE_WINDOW_S
PERIOD_LCM = 0.02                      # s: every controller period used divides it
LAWS = ("velocity feedback", "LQR", "MBB", "FLC")


@dataclass(frozen=True)
class Setup:
    """One digital implementation: sample rate (Hz), delay (samples), servo f_n (Hz) or None."""

    rate_hz: float
    delay: int
    servo_hz: float | None = None

    @property
    def T(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def servo(self) -> DL.Servo | None:
        return None if self.servo_hz is None else DL.Servo(2 * math.pi * self.servo_hz, SERVO_ZETA)

    def label(self) -> str:
        s = f"{self.rate_hz:g} Hz, delay {self.delay}"
        return s if self.servo_hz is None else s + f", servo {self.servo_hz:g} Hz"


def laws(V_F: float) -> dict:
    """law -> {"fmu", "inputs", "parameters", "setting", "linear" (DL.LinearLaw), "bounded",
    "bound" (N.m/m, bounded laws)}.

    Velocity feedback, LQR and MBB: the comparison's (the figures' settings). FLC:
    the fuzzy PD on pitch whose PD part is the best two-gain pitch law at 1.0219 V_F
    (Fig. 12's speed; linear.best_two_gain_rate), sc3 = Fig. 12's bound: Fig. 12's
    own FLC (ratio sc1/sc2 = 9 1/s) is unstable at every speed the comparison runs,
    so it has no boundary to lose (docs/report-digital-notes.md)."""
    spec = comparison.laws()
    out = {}
    vf = spec["velocity feedback"]
    out["velocity feedback"] = dict(vf, linear=DL.LinearLaw("vf", (vf["parameters"]["g_h"], vf["parameters"]["g_alpha"])),
                                    bounded=False)
    lq = spec["LQR"]
    out["LQR"] = dict(lq, linear=DL.LinearLaw("lqr", (lq["parameters"]["q_disp"], lq["parameters"]["r_u"])), bounded=False)
    mb = spec["MBB"]
    m = mb["parameters"]
    if int(m.get("mode", 0)) != control.MBB_LINEAR_BAND or int(m.get("design", 0)) != 0 or not m["delta"] > 0:
        from .section_figures import ReportError      # the report's "data and scenarios disagree"
        raise ReportError("the digital section needs the MBB with a linear band and the Riccati design "
                          f"(mode 0, design 0, delta > 0); scenarios/fig12_mbb_vs_flc.toml has {m}")
    out["MBB"] = dict(mb, linear=DL.LinearLaw("band", (m["q_disp"], m["r_u"], m["u_max"] / m["delta"])), bounded=True,
                      bound=float(m["u_max"]))
    p0 = model.parameters(zeta_beta=linear.PLANT_ZETA_BETA)
    best = linear.best_two_gain_rate(dict(p0, V=1.0219 * V_F), ("alpha", "alpha_dot"))
    k0 = control.flc_slope()
    sc3 = float(spec["FLC"]["parameters"]["sc3"])
    sc1, sc2 = best["gains"][0] / (k0 * sc3), best["gains"][1] / (k0 * sc3)
    out["FLC"] = {"fmu": "FuzzyPD", "inputs": [("alpha", "y"), ("alpha_dot", "y_dot")],
                  "parameters": {"sc1": sc1, "sc2": sc2, "sc3": sc3},
                  "setting": f"fuzzy PD on alpha, alpha_dot: sc1 = {sc1:.4g} 1/rad, sc2 = {sc2:.4g} s/rad, "
                             f"sc3 = {sc3:g} N.m/m (its PD part is the best two-gain pitch law at 1.0219 V_F, "
                             f"max Re lambda {best['rate']:+.3f} 1/s)",
                  "linear": DL.LinearLaw("pd", (k0 * sc3 * sc1, k0 * sc3 * sc2), signals=("alpha", "alpha_dot")),
                  "bounded": True, "bound": sc3, "best_pd": best}
    return out


def run_stop(stop: float) -> float:
    """The run length (s) rounded down to a whole number of every controller period."""
    return max(MIN_STOP, math.floor(stop / PERIOD_LCM + 1e-9) * PERIOD_LCM)


def overflow_stop(law: dict, setup: Setup, k: float, V_F: float, stop: float) -> float:
    """stop, or shorter where the loop's linear growth rate sigma (unbounded laws:
    the sampled loop's; bounded: the open loop's, which a bounded command cannot
    outgrow) would take sigma * stop past GROWTH_LIMIT."""
    p = dict(model.parameters(zeta_beta=linear.PLANT_ZETA_BETA), V=k * V_F)
    if law["bounded"]:
        r = float(np.max(model.eigenvalues(p).real))
    else:
        r = DL.rate(p, law["linear"].gain(p, V_F), setup.T, setup.delay, setup.servo, MASTER_STEP)
    if r * stop <= GROWTH_LIMIT:
        return stop
    return max(MIN_STOP, math.floor(GROWTH_LIMIT / r / PERIOD_LCM) * PERIOD_LCM)


def scenario_dict(law_name: str, law: dict, setup: Setup, V: float, stop: float) -> dict:
    """The run of one law, setup and speed V (m/s) as a scenario dictionary."""
    d = comparison.scenario_dict(law_name, str(V), stop, {law_name: law})
    d["name"] = "report_digital"
    d["parameters"]["V"] = V
    d["record"] = ["plant.alpha", "plant.beta", "plant.u"]
    ctrl = d["fmu"]["ctrl"]
    ctrl["step"] = setup.T
    out = next(c for c in d["connection"] if c["from"] == "ctrl.u")
    if setup.delay:
        out["delay"] = setup.delay
    if setup.servo is not None:
        out["to"] = "act.u_c"
        d["fmu"]["act"] = {"fmu": "Actuator", "parameters": {"omega_n": setup.servo.omega_n, "zeta": setup.servo.zeta,
                                                               "u_max": 0.0, "u_dot_max": 0.0}}
        d["connection"].append({"from": "act.u", "to": "plant.u", "derivative": "act.u_dot"})
        d["record"].append("act.u_dot")
    return d


def variant(law_name, law, setup, k, V_F, stop, dist):
    st = overflow_stop(law, setup, k, V_F, stop)
    return S.from_dict(scenario_dict(law_name, law, setup, k * V_F, st), dist=dist), st


def classify(res) -> dict:
    """The sweep criterion on alpha and beta, with what it saw."""
    t = res.time
    a, sa = signals.is_stable(t, res["plant.alpha"])
    b, sb = signals.is_stable(t, res["plant.beta"])
    out = {"stable": bool(a and b), "sigma_alpha": sa, "sigma_beta": sb,
           "peak_u": float(np.max(np.abs(res["plant.u"])))}
    if "act.u_dot" in res.names:
        out["peak_u_dot"] = float(np.max(np.abs(res["act.u_dot"])))
    return out


def _run_round(jobs, V_F, stop, dist, workers, spec):
    """jobs: [(point index, (law, setup), k)] -> [(point index, k, run record)]."""
    from wingflap.cosim import sweep
    built = [variant(law, spec[law], setup, k, V_F, stop, dist) for _, (law, setup), k in jobs]
    # a round of a few dozen 10 s runs (~0.04 s each) takes less in this process than
    # spawning workers (~2 s): use them only for big rounds
    n = workers if len(jobs) >= 60 else 1
    res = sweep.run_variants([v for v, _ in built], workers=n, desc="digital loop")
    return [(i, k, dict(classify(r), V_over_V_F=k, stop_s=st)) for (i, _, k), (_, st), r in zip(jobs, built, res)]


def search(points: list, spec: dict, V_F: float, grid, bisections: int, stop: float, dist, workers) -> list:
    """Co-simulated boundary of each (law, Setup) point (module docstring).

    Returns per point {"stable_up_to": V/V_F or None (unstable at the lowest grid
    speed), "first_unstable": V/V_F or None (stable at every grid speed),
    "runs": [{V_over_V_F, stable, sigma_alpha, sigma_beta, peak_u, stop_s}]}."""
    grid = sorted(grid)
    out = [{"stable_up_to": None, "first_unstable": None, "runs": []} for _ in points]
    open_ = set(range(len(points)))            # still climbing the grid
    for k in grid:
        if not open_:
            break
        for i, kk, rec in _run_round([(i, points[i], k) for i in sorted(open_)], V_F, stop, dist, workers, spec):
            out[i]["runs"].append(rec)
            if rec["stable"]:
                out[i]["stable_up_to"] = kk
            else:
                out[i]["first_unstable"] = kk
                open_.discard(i)
    for _ in range(bisections):
        live = [i for i, o in enumerate(out) if o["stable_up_to"] is not None and o["first_unstable"] is not None]
        if not live:
            break
        jobs = [(i, points[i], 0.5 * (out[i]["stable_up_to"] + out[i]["first_unstable"])) for i in live]
        for i, kk, rec in _run_round(jobs, V_F, stop, dist, workers, spec):
            out[i]["runs"].append(rec)
            out[i]["stable_up_to" if rec["stable"] else "first_unstable"] = kk
    for o in out:
        o["runs"].sort(key=lambda r: r["V_over_V_F"])
    return out
