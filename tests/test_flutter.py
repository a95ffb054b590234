"""Flutter speeds: the eigenvalue method and the exact-C(k) p-k method against the
physics notes' independent numbers, a classical 2-DOF case, analytic limits, and
the time response itself.

Tolerances: the notes quote ft/s to one decimal (423.6, 421.6, 454.6, 452.1), so
+-0.06 ft/s covers their rounding; "about" values (322, 346, 430 ft/s) get +-1 ft/s;
the Hodges & Pierce ratios are quoted to 4 digits: +-0.5 % as the brief asks, and
+-0.001 for the last digit where we also check it.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from wingflap.cli import flutter as cli_flutter
from wingflap.declarations import ft_per_s
from wingflap.physics import flutter as F
from wingflap.physics import model


def onset(crossings, mode, method):
    found = [c for c in crossings if c.mode == mode and c.method == method and c.direction == "onset"]
    assert found, f"no {mode} onset with {method}: {crossings}"
    return min(found, key=lambda c: c.speed_m_s)


@pytest.fixture(scope="module")
def table1():
    return F.crossings(None, "both")


# ----------------------------------------------------------------- Table 1


def test_table1_bending_torsion_eigen_and_pk(table1):
    e = onset(table1, "pitch", "eigen")
    k = onset(table1, "pitch", "pk")
    assert e.speed_ft_s == pytest.approx(423.6, abs=0.06)
    assert k.speed_ft_s == pytest.approx(421.6, abs=0.06)
    assert k.frequency_rad_s == pytest.approx(32.2, abs=0.06)
    # Jones' fit vs exact C(k): the two methods agree to 1 %
    assert abs(e.speed_m_s / k.speed_m_s - 1) < 0.01
    assert abs(e.frequency_rad_s / k.frequency_rad_s - 1) < 0.03


def test_table1_flap_mode_crossing_has_tiny_damping(table1):
    e = onset(table1, "flap", "eigen")
    k = onset(table1, "flap", "pk")
    assert e.speed_ft_s == pytest.approx(322, abs=1)
    assert k.speed_ft_s == pytest.approx(346, abs=1)
    assert e.frequency_rad_s == pytest.approx(140, abs=2)
    # "tiny": up to the paper's V = 400 ft/s the unstable flap mode's damping ratio
    # stays above -3e-4 (the notes' bound; it reaches -3.5e-4 at V_F = 423.6 ft/s)
    sw = F.eigen_sweep(None, vmax=400 * 0.3048)
    i = sw.labels.index("flap")
    r = sw.roots[:, i]
    zeta = -r.real / np.abs(r)
    assert -3e-4 < zeta.min() < 0
    assert np.all(np.abs(zeta) < 3e-4)


def test_flutter_speed_returns_the_bending_torsion_crossing(table1):
    assert F.flutter_speed() == pytest.approx(onset(table1, "pitch", "eigen").speed_m_s, abs=1e-4)
    assert F.flutter_speed(mode=None) == pytest.approx(onset(table1, "flap", "eigen").speed_m_s, abs=1e-4)
    assert F.flutter_speed(method="pk") == pytest.approx(onset(table1, "pitch", "pk").speed_m_s, abs=1e-4)


def test_flutter_speed_resolves_0_01_ft_s():
    """brentq tolerance: the root changes sign within 0.01 ft/s of the reported speed."""
    p = model.parameters()
    Vf = F.flutter_speed(p)
    dV = 0.005 * 0.3048
    re = [
        max(np.linalg.eigvals(F.state_matrix(p, V)).real[np.abs(np.linalg.eigvals(F.state_matrix(p, V)).imag) < 60])
        for V in (Vf - dV, Vf + dV)
    ]
    assert re[0] < 0 < re[1]


def test_flap_damping_removes_the_flap_crossing():
    cs = F.crossings({"zeta_beta": 0.005}, "both")
    assert not [c for c in cs if c.mode == "flap"]
    # and barely moves the bending-torsion one
    assert onset(cs, "pitch", "eigen").speed_ft_s == pytest.approx(423.6, abs=0.1)


def test_flap_locked():
    """Locking the flap = a hinge spring so stiff the flap mode leaves the picture;
    the speed converges as 1/K_beta (x1e3 and x1e5 agree to 0.01 ft/s)."""
    K = model.default_parameters()["K_beta"]
    v3 = F.flutter_speed({"K_beta": 1e3 * K})
    v5 = F.flutter_speed({"K_beta": 1e5 * K})
    assert abs(ft_per_s(v3 - v5)) < 0.01
    assert ft_per_s(v5) == pytest.approx(430, abs=0.5)


def test_elastic_axis_at_30_percent_chord_hypothesis():
    """The notes' reading of the paper's 457 ft/s: x_EA = -0.4 with the hinge kept at
    c_T = 0.6 (c = 1.0)."""
    cs = F.crossings({"x_EA": -0.4, "c": 1.0}, "both")
    assert onset(cs, "pitch", "eigen").speed_ft_s == pytest.approx(454.6, abs=0.06)
    assert onset(cs, "pitch", "pk").speed_ft_s == pytest.approx(452.1, abs=0.06)


def test_pk_with_the_jones_fit_equals_the_time_domain_eigenvalues():
    """At g = 0 the p-k method is exact; fed the model's rational C(k) it must give the
    time-domain model's crossing: frequency-domain matrices vs state matrix."""
    p = model.parameters()
    v_fit = F.flutter_speed(p, method="eigen")
    cs = F.pk_crossings(p, vmin=100, vmax=140, n=9, C=lambda k: F.jones_fit(k, p))
    assert onset(cs, "pitch", "pk").speed_m_s == pytest.approx(v_fit, abs=1e-4)


def test_theodorsen_function_limits():
    C = F.theodorsen(np.array([0.0, 1e-8, 0.1, 1.0, 1e4]))
    assert C[0] == 1 and abs(C[1] - 1) < 1e-6
    assert abs(C[-1] - 0.5) < 1e-4  # C(inf) = 1/2
    # tabulated (Bisplinghoff-Ashley-Halfman Table 5-1): k = 0.1: 0.832 - 0.172 i; k = 1: 0.539 - 0.100 i
    assert C[2] == pytest.approx(0.832 - 0.172j, abs=1.5e-3)
    assert C[3] == pytest.approx(0.539 - 0.100j, abs=1.5e-3)


# ------------------------------------------------------- Hodges & Pierce 2-DOF


def hodges_pierce(b=0.5, rho=1.225, omega_alpha=60.0, wagner=None):
    """mu = 20, a = -0.2, x_alpha = 0.1, r^2 = 0.24, omega_h/omega_alpha = 0.4, set
    through the plant's parameter names in SI. The flap is removed by putting the
    hinge at the trailing edge (c_T = x_EA + c = 1, where every T-function is 0:
    no flap aerodynamics), S_beta = 0 (no inertial coupling to plunge) and a tiny,
    stiff flap (I_beta = 1e-6 I_alpha, omega_beta = 100 omega_alpha), whose only
    trace is I_beta in the pitch-flap mass coupling."""
    mu, a, x_a, r2 = 20.0, -0.2, 0.1, 0.24
    m = mu * math.pi * rho * b * b
    I_a = r2 * m * b * b
    I_b = 1e-6 * I_a
    p = dict(
        b=b,
        rho=rho,
        x_EA=a,
        c=1 - a,
        m=m,
        S_alpha=x_a * m * b,
        I_alpha=I_a,
        K_alpha=I_a * omega_alpha**2,
        K_h=m * (0.4 * omega_alpha) ** 2,
        S_beta=0.0,
        I_beta=I_b,
        K_beta=I_b * (100 * omega_alpha) ** 2,
    )
    p.update(wagner or {})
    return p, b * omega_alpha


R_T_JONES = {"wagner_alpha_1": 0.165, "wagner_beta_1": 0.0455, "wagner_alpha_2": 0.335, "wagner_beta_2": 0.300}


@pytest.mark.parametrize(
    "wagner, method, expected", [(None, "eigen", 2.154), (R_T_JONES, "eigen", 2.170), (None, "pk", 2.184)]
)
def test_hodges_pierce(wagner, method, expected):
    p, ref = hodges_pierce(wagner=wagner)
    ratio = F.flutter_speed(p, method=method) / ref
    assert ratio == pytest.approx(expected, rel=0.005)
    assert ratio == pytest.approx(expected, abs=0.001)  # the quoted last digit


def test_hodges_pierce_is_dimensionless_and_the_flap_does_not_matter():
    p1, r1 = hodges_pierce()
    p2, r2 = hodges_pierce(b=1.3, rho=0.7, omega_alpha=25.0)
    assert F.flutter_speed(p1) / r1 == pytest.approx(F.flutter_speed(p2) / r2, rel=1e-6)
    p3 = dict(p1, I_beta=1e-8 * p1["I_alpha"])
    p3["K_beta"] = p3["I_beta"] * (100 * 60.0) ** 2
    assert F.flutter_speed(p3) == pytest.approx(F.flutter_speed(p1), rel=1e-5)


def test_hodges_pierce_divergence_is_the_analytic_one():
    """2-DOF static divergence: K_alpha = 2 pi rho V^2 b^2 (a + 1/2) (lift slope 2 pi
    at the quarter chord), an independent closed form."""
    p, _ = hodges_pierce()
    V_D = math.sqrt(p["K_alpha"] / (2 * math.pi * p["rho"] * p["b"] ** 2 * (p["x_EA"] + 0.5)))
    assert F.flutter_speed(p, mode="divergence") == pytest.approx(V_D, rel=1e-6)


# ------------------------------------------------------------ time response


@pytest.mark.parametrize("factor", [0.95, 1.05])
def test_open_loop_envelope_grows_at_the_eigenvalue_rate(factor):
    """Simulate from a pitch disturbance at 0.95 and 1.05 V_F and fit the late
    envelope of alpha: its exponential rate must match Re(lambda) of the critical
    (bending-torsion, ~32 rad/s) mode, in sign and value (5 %). 5 % flap damping
    keeps the flap mode (~140 rad/s, weakly unstable without it) out of alpha's
    envelope; V_F is computed for the same parameters."""
    base = {"zeta_beta": 0.05}
    Vf = F.flutter_speed(base)
    p = model.parameters(base, V=factor * Vf, alpha_0=math.radians(1.0))
    plant = model.state_space(p)
    lam = np.linalg.eigvals(plant.A[:8, :8])
    band = lam[(lam.imag > 20) & (lam.imag < 60)]  # plunge and pitch branches
    crit = band[np.argmax(band.real)]
    dt, T = 0.004, 16.0
    t, X, Y = model.simulate(plant, dt, np.zeros((int(T / dt), 3)))
    alpha = X[:, 1]
    late = t > 6.0  # the other branch decays >= 0.8/s faster: < 1 % left by then
    a, tt = alpha[late], t[late]
    peaks = np.nonzero((a[1:-1] > a[:-2]) & (a[1:-1] >= a[2:]) & (a[1:-1] > 0))[0] + 1
    rate = np.polyfit(tt[peaks], np.log(a[peaks]), 1)[0]
    assert np.sign(rate) == np.sign(crit.real) == (1 if factor > 1 else -1)
    assert rate == pytest.approx(crit.real, rel=0.05)


# ---------------------------------------------------------------------- CLI


def test_cli_json(capsys):
    assert cli_flutter.main(["--json", "--method", "eigen"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert {d["mode"] for d in data} >= {"pitch", "flap"}
    pitch = [d for d in data if d["mode"] == "pitch"][0]
    assert set(pitch) == {"mode", "speed_m_s", "speed_ft_s", "frequency_rad_s", "method", "direction"}
    assert pitch["speed_ft_s"] == pytest.approx(pitch["speed_m_s"] / 0.3048)
    assert pitch["method"] == "eigen" and pitch["direction"] == "onset"


def test_cli_set_changes_the_result(capsys):
    assert cli_flutter.main(["--json", "--method", "eigen", "--set", "zeta_beta=0.005"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert "flap" not in {d["mode"] for d in data}


def test_cli_bad_name_is_named(capsys):
    assert cli_flutter.main(["--set", "K_bta=1"]) == 2
    err = capsys.readouterr().err
    assert "K_bta" in err and "K_beta" in err


def test_cli_bad_value_is_named(capsys):
    assert cli_flutter.main(["--set", "m=-1"]) == 2
    assert "m" in capsys.readouterr().err


def test_cli_through_wingflap_command(capsys, tmp_path):
    from wingflap.cli import main as cli

    png = tmp_path / "vg.png"
    assert cli.main(["flutter", "--method", "eigen", "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    assert "pitch" in out and "423.6" in out
    assert png.stat().st_size > 1000 and png.read_bytes()[:4] == b"\x89PNG"


def test_cli_refuses_set_V_and_a_plot_into_a_missing_folder(tmp_path, capsys):
    assert cli_flutter.main(["--set", "V=100"]) == 2
    err = capsys.readouterr().err
    assert "--set V" in err and "--vmin/--vmax" in err and len(err.strip().splitlines()) == 1
    assert cli_flutter.main(["--plot", str(tmp_path / "missing" / "vg.png")]) == 2
    err = capsys.readouterr().err
    assert "does not exist" in err and len(err.strip().splitlines()) == 1


def test_cli_plot_says_where_it_wrote(tmp_path, capsys):
    out = tmp_path / "vg.png"
    assert cli_flutter.main(["--method", "eigen", "--plot", str(out)]) == 0
    assert f"to {out}" in capsys.readouterr().out and out.stat().st_size > 10_000
