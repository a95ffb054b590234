"""Running scenarios for the report and measuring each run (SI; rates in 1/s).

Scenarios come from the shipped files (``wingflap.paths.SCENARIOS``) or are built
in code with ``wingflap.cosim.scenario.from_dict`` (the same checks as a file); no
scenario text is written anywhere.  Runs are found by their exact (case label,
sweep value as written) pair, never by parts of a label.

The growth-rate check: where the linear algebra predicts a run's rate
(:mod:`wingflap.report.linear`), the measured sigma must agree with max Re(lambda)
within ``RATE_TOL_ABS + RATE_TOL_REL |Re lambda|``; a run that does not is flagged,
and a check resting on its rate is not passed (:mod:`wingflap.report.checks`).
For a bounded law the prediction is that of its linear band, and the rate is
measured after the run's last saturated sample.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np

from wingflap.cosim import scenario as S
from ..paths import SCENARIOS
from . import linear, signals

# Tolerance of the growth-rate check (1/s). The estimator recovers a clean damped sine
# to 0.01 1/s (tests/test_report_signals.py); a run holds several modes, and the
# slowest one dominates a signal only once the faster ones have died out: 0.1 1/s
# plus 10 % of the rate covers the runs where the model's slowest mode is well
# excited, and flags the ones where it is not (the signal's envelope then decays
# with a faster mode, and its sigma says nothing about stability).
RATE_TOL_ABS = 0.1
RATE_TOL_REL = 0.1


def rates_agree(measured: float | None, predicted: float | None) -> bool | None:
    """True/False when both are known, else None."""
    if measured is None or predicted is None:
        return None
    return abs(measured - predicted) <= RATE_TOL_ABS + RATE_TOL_REL * abs(predicted)


def scenario_dict(stem: str) -> dict:
    """The dictionary of a shipped scenario file (to vary it in code)."""
    return S.read_file(SCENARIOS / f"{stem}.toml")


def load(stem: str, dist, stop=None, change=None):
    """A shipped scenario, optionally changed by ``change(dict) -> dict`` (validated
    by from_dict with the file's name, so that messages name it)."""
    path = SCENARIOS / f"{stem}.toml"
    data = scenario_dict(stem)
    if change is not None:
        data = change(copy.deepcopy(data))
    probe = S.from_dict(data, file=path, dist=dist)
    if stop is None or stop >= probe.stop:
        return probe
    return S.from_dict(data, file=path, dist=dist, stop=stop)


def run_all(variants: list, workers) -> list:
    """RunResults of concrete scenarios, in order (wingflap.cosim.sweep)."""
    from wingflap.cosim import sweep
    return sweep.run_variants(variants, workers=workers, desc="report")


def key_of(variant) -> tuple:
    """The exact identity of a run: (case label, sweep value as written or None)."""
    return (variant.case_label, variant.sweep_text)


def keyed(variants: list, names: dict, where: str) -> dict:
    """{run name: index} from the figure's table {run name: (case label, sweep text)};
    every run of the scenario must be named, and every name must exist."""
    have = {key_of(v): i for i, v in enumerate(variants)}
    out = {}
    for name, key in names.items():
        key = tuple(key)
        if key not in have:
            raise KeyError(f"{where}: no run with case {key[0]!r} and sweep value {key[1]!r}; "
                           f"the scenario has {sorted(have, key=str)}")
        out[name] = have[key]
    unnamed = set(have) - {tuple(k) for k in names.values()}
    if unnamed:
        raise KeyError(f"{where}: runs not named in the figure's data: {sorted(unnamed, key=str)}")
    return out


def _load_events(variant) -> float:
    """signals.fit_end for the run's Disturbance (none: the run's stop)."""
    loads = linear.by_model(variant, "Disturbance")
    if not loads:
        return variant.stop
    d = loads[0]
    return signals.fit_end(int(linear.param(d, "kind")), linear.param(d, "t_p"), linear.param(d, "r"),
                           linear.param(d, "t_0"), variant.stop)


@dataclass
class Run:
    """One measured run: what a check may read."""

    name: str
    label: str
    V_over_V_F: float | None
    law: str
    bound: float | None
    sigma: dict                 # variable -> sigma (1/s) over fit_range
    peak: dict                  # variable -> max |x| (SI)
    fit_range: tuple            # (t0, t1), s
    predicted: float | None     # max Re(lambda) where the loop is linear (in its band), 1/s
    rate_check: dict = field(default_factory=dict)   # variable -> {"measured", "predicted", "agrees", "from_s"}
    saturation: dict | None = None
    settling_time_alpha: float | None = None
    decayed: dict = field(default_factory=dict)      # variable -> envelope below FLOOR at the end
    stable: bool | None = None  # the sweep criterion on alpha and beta (those recorded)

    def flagged(self, var: str) -> bool:
        """The measured rate of var disagrees with the model's eigenvalue."""
        c = self.rate_check.get(var)
        return bool(c) and c["agrees"] is False

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def measure(name: str, variant, res, variables) -> Run:
    """Measures of one run (module docstring)."""
    t = res.time
    t1 = _load_events(variant)
    plant = linear.plant_of(variant)
    V_ratio = linear.param(plant, "V") / variant.V_F if variant.V_F else None
    law = linear.law_of(variant)
    sat = signals.saturation(t, res["plant.u"], law.bound) if "plant.u" in res.names else None
    predicted = linear.predicted_rate(variant)
    r = Run(name, variant.label, V_ratio, law.kind, law.bound, {}, {}, (signals.FIT_START_S, t1), predicted,
            saturation=sat)
    # after its last saturated sample a bounded law is in its linear band
    band_from = signals.FIT_START_S
    if law.bound is not None and sat is not None and sat["last_s"] is not None:
        band_from = max(band_from, sat["last_s"] + signals.ENVELOPE_WINDOW_S)
    for v in variables:
        if v not in res.names:
            continue
        x = res[v]
        g = signals.growth_rate(t, x, signals.FIT_START_S, t1)
        r.sigma[v] = g["sigma"]
        r.decayed[v] = g["decayed"]
        r.peak[v] = float(np.max(np.abs(x)))
        if predicted is not None:
            gb = g if band_from == signals.FIT_START_S else signals.growth_rate(t, x, band_from, t1)
            if band_from < t1 - 2 * signals.ENVELOPE_WINDOW_S:
                r.rate_check[v] = {"measured": gb["sigma"], "predicted": predicted,
                                   "agrees": rates_agree(gb["sigma"], predicted), "from_s": band_from}
    if "plant.u" in res.names:
        r.peak["plant.u"] = float(np.max(np.abs(res["plant.u"])))
    if "plant.alpha" in res.names:
        ok = signals.is_stable_all(t, [res[v] for v in ("plant.alpha", "plant.beta") if v in res.names])
        r.stable = ok
        r.settling_time_alpha = signals.settling_time(t, res["plant.alpha"]) if ok else None
    return r
