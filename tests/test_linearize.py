"""wingflap.fmi.linearize and `wingflap linearize` (docs/layer/directional_derivatives.md):
any FMU into A, B, C, D at its initialised operating point.

Oracles:
- the plant (FMI 2.0 and 3.0, by its directional derivatives and, forced, by
  central differences): wingflap.physics.model.state_space, the numpy model, to
  1e-9 (differences: the plant is linear, so only rounding, held to 1e-7);
- the Modelica Reference-FMUs (nobody here wrote them), closed-form Jacobians:
  VanDerPol x0' = x1, x1' = mu (1 - x0^2) x1 - x0, so
  A = [[0, 1], [-2 mu x0 x1 - 1, mu (1 - x0^2)]] at any (x0, x1, mu): with its
  directional derivatives (it provides them) and by differences; Dahlquist
  x' = -k x (no directional derivatives: differences; "exact" refused);
  Feedthrough (no state): D = 1 for its continuous input and output.
  Skipped, saying why, without /work/shared/fmi-tools beside the checkout.
- the CLI: exit status 0/1/2, one line per error, JSON that round-trips.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from wingflap.physics import model as pm

pytest.importorskip("fmpy")
from wingflap.fmi.linearize import RELATIVE_STEP, LinearizeError, linearize  # noqa: E402

TOOLS = Path(__file__).resolve().parents[2] / "shared" / "fmi-tools"
REF2 = TOOLS / "reference-fmus"
REF3 = TOOLS / "reference-fmus-multi" / "fmi3"
OTHER = {
    "V": "400 ft/s",
    "x_EA": -0.4,
    "f_b_distribution": 1,
    "kussner_alpha_1": 0.4,
    "kussner_alpha_2": 0.4,
    "alpha_0": "1 deg",
}
OTHER_SI = {
    "V": 400 * 0.3048,
    "x_EA": -0.4,
    "f_b_distribution": 1,
    "kussner_alpha_1": 0.4,
    "kussner_alpha_2": 0.4,
    "alpha_0": np.pi / 180,
}


def reference_fmu(folder: Path, name: str) -> Path:
    path = folder / f"{name}.fmu"
    if not path.is_file():
        pytest.skip(
            f"{path} is not there (the independent FMI tools, /work/shared/fmi-tools: tests/README or its own README)"
        )
    return path


@pytest.fixture(scope="module")
def plant3(tmp_path_factory):
    from wingflap.fmus import fmi3 as build_fmi3

    return build_fmi3.ensure_built(tmp_path_factory.mktemp("fmi3_lin"), models=["WingFlap"])["WingFlap"]


def close(M, ref, rtol):
    np.testing.assert_allclose(M, ref, rtol=rtol, atol=1e-12 * max(np.abs(ref).max(initial=0.0), 1e-300))


@pytest.mark.parametrize("version", ["2.0", "3.0"])
@pytest.mark.parametrize("method,rtol", [("exact", 1e-9), ("differences", 1e-7)])
def test_plant_equals_the_numpy_model(version, method, rtol, plant_fmu, plant3):
    lin = linearize(plant_fmu if version == "2.0" else plant3, values=OTHER, method=method)
    p = pm.state_space(pm.parameters(**OTHER_SI))
    assert lin.method == ("directional derivatives" if method == "exact" else "central differences")
    assert lin.interface == "ModelExchange" and lin.fmi_version == version
    assert lin.states == tuple(f"state.{n}" for n in pm.STATE_NAMES)
    assert lin.inputs == pm.INPUT_NAMES and lin.outputs == pm.OUTPUT_NAMES
    if method == "exact":
        for M, ref in ((lin.A, p.A), (lin.B, p.B), (lin.C, p.C), (lin.D, p.D)):
            close(M, ref, rtol)
    else:
        # the plant is linear: no truncation error, only rounding, eps times the
        # terms that cancel in f(z + h) - f(z - h) over 2 h (rows: x', y; columns: x, w)
        J, ref = np.block([[lin.A, lin.B], [lin.C, lin.D]]), np.block([[p.A, p.B], [p.C, p.D]])
        z = np.concatenate([lin.x, lin.u])
        h = RELATIVE_STEP * np.maximum(np.abs(z), 1.0)
        terms = np.abs(ref) @ (np.abs(z) + h)
        bound = rtol * np.abs(ref) + 64 * np.finfo(float).eps * np.outer(terms, 1 / h)
        assert np.all(np.abs(J - ref) <= bound), np.max(np.abs(J - ref) / bound)
    # the operating point is the initialised FMU: the numpy model's initial state
    np.testing.assert_allclose(lin.x, p.x0, rtol=1e-14, atol=1e-300)
    np.testing.assert_allclose(lin.dx, p.A @ p.x0, rtol=1e-12, atol=1e-12 * np.abs(p.A @ p.x0).max())
    np.testing.assert_allclose(np.sort_complex(lin.eigenvalues()), np.sort_complex(np.linalg.eigvals(p.A)), rtol=1e-9)


def vdp_jacobian(x0, x1, mu):
    return np.array([[0.0, 1.0], [-2 * mu * x0 * x1 - 1, mu * (1 - x0**2)]])


@pytest.mark.parametrize("folder", [REF2, REF3], ids=["fmi2", "fmi3"])
@pytest.mark.parametrize("method", ["auto", "differences"])
def test_van_der_pol_closed_form(folder, method):
    path = reference_fmu(folder, "VanDerPol")
    point = {"x0": 1.5, "x1": 0.7, "mu": 1.3}
    lin = linearize(path, values=point, method=method)
    assert lin.method == ("directional derivatives" if method == "auto" else "central differences")
    assert lin.states == ("x0", "x1") and lin.outputs == ("x0", "x1") and lin.inputs == ()
    np.testing.assert_allclose(lin.x, [1.5, 0.7], rtol=0)
    close(lin.A, vdp_jacobian(**point), 1e-14 if method == "auto" else 1e-8)
    np.testing.assert_array_equal(lin.C, np.eye(2))  # outputs that are the states


def test_dahlquist_by_differences_and_exact_refused():
    path = reference_fmu(REF2, "Dahlquist")
    lin = linearize(path, values={"k": 2.5, "x": 3.0})
    assert lin.method == "central differences"
    close(lin.A, [[-2.5]], 1e-9)
    with pytest.raises(LinearizeError, match="does not provide directional derivatives"):
        linearize(path, method="exact")


def test_feedthrough_has_only_d():
    lin = linearize(reference_fmu(REF2, "Feedthrough"))
    assert lin.states == () and lin.inputs == ("Float64_continuous_input",)
    assert lin.outputs == ("Float64_continuous_output",)
    np.testing.assert_allclose(lin.D, [[1.0]], rtol=1e-9)


def test_velocity_feedback_and_a_cs_only_view(native_fmu):
    lin = linearize(native_fmu("VelocityFeedback"), values={"g_h": 2.0, "g_alpha": 0.5})
    assert lin.A.shape == (0, 0) and lin.D.tolist() == [[-2.0, -0.5]]


def test_bad_requests():
    with pytest.raises(LinearizeError, match="no such file"):
        linearize("/nonexistent/X.fmu")
    with pytest.raises(LinearizeError, match="method must be one of"):
        linearize("/nonexistent/X.fmu", method="secant")


def test_bad_names_and_failing_fmus(plant_fmu):
    with pytest.raises(LinearizeError, match="has no variable 'nope'") as e:
        linearize(plant_fmu, values={"nope": 1})
    assert not e.value.failed
    with pytest.raises(LinearizeError, match="L has causality output: only parameters, inputs"):
        linearize(plant_fmu, values={"L": 1})
    with pytest.raises(LinearizeError, match=r"parameter b = -1.0 must be > 0") as e:
        linearize(plant_fmu, values={"b": -1.0})
    assert e.value.failed


# --------------------------------------------------------------------- CLI


def run_cli(argv, capsys):
    from wingflap.cli import linearize as cli

    rc = cli.main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_cli_json_round_trips(plant_fmu, capsys):
    rc, out, err = run_cli([str(plant_fmu), "--json", "--set", "V=400 ft/s"], capsys)
    assert rc == 0 and err == ""
    d = json.loads(out)
    p = pm.state_space(pm.parameters(V=400 * 0.3048))
    close(np.array(d["A"]), p.A, 1e-9)
    close(np.array(d["D"]), p.D, 1e-9)
    assert d["method"] == "directional derivatives" and d["outputs"] == list(pm.OUTPUT_NAMES)
    assert d["units"]["state.alpha"] == "rad"


def test_cli_text_and_errors(plant_fmu, capsys):
    rc, out, err = run_cli([str(plant_fmu), "--method", "differences"], capsys)
    assert rc == 0 and out.startswith("WingFlap (FMI 2.0, ModelExchange): central differences")
    assert "eigenvalues of A (1/s):" in out
    for argv, want in (
        ([str(plant_fmu), "--set", "b=-1"], 1),
        ([str(plant_fmu), "--set", "nope=1"], 2),
        (["/nonexistent/X.fmu"], 2),
        ([str(plant_fmu), "--set", "novalue"], 2),
        ([], 2),
    ):
        rc, out, err = run_cli(argv, capsys)
        assert rc == want, (argv, err)
        assert (
            out == "" and err.strip() and (len(err.strip().splitlines()) == 1 or not argv or err.startswith("usage:"))
        ), err
