"""wingflap.report.signals: the time-series measures against exact signals
(damped sines with known exponents, ramps, offsets, saturated commands)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wingflap.report import signals


def _damped(sigma, omega=32.8, T=10.0, dt=1e-3, drift=0.0, offset=0.0):
    t = np.arange(0.0, T + dt / 2, dt)
    return t, offset + drift * t + 1e-3 * np.exp(sigma * t) * np.sin(omega * t + 0.3)


@pytest.mark.parametrize("sigma", [-1.5, -0.3, 0.0, 0.4, 1.3])
def test_growth_rate_recovers_the_exponent_of_a_damped_sine(sigma):
    t, x = _damped(sigma)
    assert signals.growth_rate(t, x)["sigma"] == pytest.approx(sigma, abs=0.01)


def test_growth_rate_ignores_a_quasi_static_ramp_and_offset():
    # the paper's pulse f = P_m (1 - t/t_p) gives a quasi-static ramp; a step an offset
    # far larger than the oscillation: the window's line removes both
    t, x = _damped(-0.5, drift=-2e-3, offset=5e-3)
    assert signals.growth_rate(t, x)["sigma"] == pytest.approx(-0.5, abs=0.01)
    tc, amp = signals.envelope(t, x)
    assert amp[-1] < 0.05 * amp[1]


def test_growth_rate_of_a_two_mode_signal_is_the_slowest_decay():
    t = np.arange(0.0, 10.0, 1e-3)
    x = np.exp(-3.0 * t) * np.sin(26 * t) + 0.2 * np.exp(-0.4 * t) * np.sin(33 * t)
    assert signals.growth_rate(t, x, t0=3.0)["sigma"] == pytest.approx(-0.4, abs=0.02)


def test_a_fit_across_a_second_excitation_is_wrong_and_the_fit_end_avoids_it():
    # a blast re-excites the section at its end t_p (a kink of the load): a fit across it
    # mixes two transients (what made Fig. 6's sigma -0.438 against the model's -1.148)
    t, x = _damped(-1.0, T=20.0)
    x = x + np.where(t >= 10.0, 1e-4 * np.exp(-1.0 * (t - 10.0)) * np.sin(32.8 * (t - 10.0)), 0.0)
    across = signals.growth_rate(t, x)["sigma"]
    assert across > -0.7
    t1 = signals.fit_end(kind=1, t_p=10.0, r=1.0, t_0=0.0, stop=20.0)
    assert t1 == 10.0
    assert signals.growth_rate(t, x, t1=t1)["sigma"] == pytest.approx(-1.0, abs=0.02)


def test_fit_end_of_every_load_kind():
    assert signals.fit_end(1, 10.0, 2.0, 0.0, 30.0) == 20.0  # N-wave: its jump at r t_p
    assert signals.fit_end(1, 10.0, 1.5, 1.0, 12.0) == 12.0  # the run ends first
    for kind in (0, 2, 3, 4):  # none, step, gusts
        assert signals.fit_end(kind, 10.0, 1.0, 0.0, 5.0) == 5.0


def test_stability_criterion_and_settling_time():
    t, x = _damped(-1.0, offset=2e-3)
    assert signals.is_stable(t, x)[0]
    ts = signals.settling_time(t, x)
    assert 0.5 < ts < math.log(30.0) + 0.1
    t, x = _damped(+0.2)
    assert signals.is_stable(t, x)[0] is False
    assert signals.settling_time(t, x) is None
    t, x = _damped(0.0)  # neutral: not stable
    assert signals.is_stable(t, x)[0] is False


def test_a_flap_limit_cycle_is_not_stable_even_when_alpha_decays():
    t, a = _damped(-1.0)
    _, b = _damped(0.0, omega=140.0)
    assert signals.is_stable(t, a)[0] and not signals.is_stable_all(t, [a, b])


def test_a_fast_growing_run_is_not_taken_for_a_decayed_one():
    t, x = _damped(+6.0, T=5.0)
    g = signals.growth_rate(t, x, t0=2.5)
    assert g["decayed"] is False and g["sigma"] == pytest.approx(6.0, rel=0.1)
    assert signals.is_stable(t, x)[0] is False
    t, x = _damped(-6.0, T=5.0)
    assert signals.growth_rate(t, x)["decayed"] is True
    assert signals.is_stable(t, x)[0] is True


def test_envelope_refuses_a_run_shorter_than_a_window():
    with pytest.raises(ValueError, match="shorter than one envelope window"):
        signals.envelope(np.arange(0, 0.1, 1e-3), np.zeros(100))


def test_saturation_counts_the_samples_at_the_bound():
    t = np.arange(0.0, 10.0, 1e-3)
    u = np.clip(3.0 * np.exp(-t) * np.sin(30 * t), -1.0, 1.0)
    s = signals.saturation(t, u, 1.0)
    # |3 e^-t sin| >= 1 only while 3 e^-t >= 1 (t < ln 3), for part of each period
    assert 0 < s["fraction"] < math.log(3.0) / 10.0
    assert s["fraction_last_tenth"] == 0.0 and s["last_s"] < math.log(3.0)
    pinned = signals.saturation(t, -np.ones_like(t), 1.0)
    assert pinned["fraction"] == 1.0 and pinned["fraction_last_tenth"] == 1.0
    assert signals.saturation(t, u, None) is None and signals.saturation(t, u, math.inf) is None
