"""`wingflap check` on every built FMU, the checker's own ability to fail, and
the FMI cross-check folders (written by build_fmu.py --cross-check DIR).

Each check runs once per FMU per session (VDMCheck2 ~1 s a call, the C host
with a pythonfmu FMU ~0.2 ms a step).  pythonfmu FMUs run a short experiment
in the C host here; the plant runs its full default experiment.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

from wingflap import check, crosscheck, model
from wingflap.build_controllers import FMUS as CONTROLLER_FMUS

NAMES = ["WingFlap", *CONTROLLER_FMUS]
PYTHONFMU_HOST_STOP = 0.5  # s of simulated time in the C host for pythonfmu FMUs


@pytest.fixture(scope="session")
def fmus(dist) -> dict:
    found = {p.stem: p for p in Path(dist).glob("*.fmu")}
    missing = set(NAMES) - set(found)
    assert not missing, f"build_all did not produce {sorted(missing)}"
    return found


@pytest.fixture(scope="session")
def reports(fmus, tmp_path_factory) -> dict:
    work = tmp_path_factory.mktemp("check")
    out = {}
    for name, path in fmus.items():
        stop = None if name == "WingFlap" else PYTHONFMU_HOST_STOP
        out[name] = check.check_fmu(path, workdir=work, host_stop_time=stop)
    return out


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("which", ["validate", "vdmcheck", "host", "cosim"])
def test_fmu_passes_check(reports, name, which):
    result = next(r for r in reports[name].results if r.check == which)
    assert result.status == "pass", f"{name}: {which} {result.status}:\n{result.detail}"


def test_plant_host_ran_full_experiment_with_state(reports):
    # The plant claims get/set and serialisation: the host must have used them.
    detail = next(r for r in reports["WingFlap"].results if r.check == "host").detail
    n = int(detail.split(":")[1].split()[0])
    assert n >= 25, detail  # 2 rounds x (init, run, state x 7, reset, terminate, free) + 2 instances


# ------------------------------------------------------- the checker can fail

def _rewrite_member(src: Path, dst: Path, member: str, edit) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == member:
                data = edit(data)
                if data is None:
                    continue
            zout.writestr(item, data)
    return dst


def test_validation_catches_broken_model_description(fmus, tmp_path):
    # Output h demoted to a local: ModelStructure/Outputs no longer matches the
    # outputs.  Both fmpy and VDMCheck2 must object, and say where.
    def edit(xml: bytes) -> bytes:
        text = xml.decode()
        i = text.index('name="h"')
        j = text.index('causality="output"', i)
        return (text[:j] + 'causality="local"' + text[j + len('causality="output"'):]).encode()
    bad = _rewrite_member(fmus["WingFlap"], tmp_path / "WingFlap.fmu", "modelDescription.xml", edit)
    fmpy_result = check.check_validate(bad)
    assert fmpy_result.status == "fail" and "Outputs" in fmpy_result.detail, fmpy_result.detail
    vdm = check.check_vdmcheck(bad)
    assert vdm.status == "fail" and "validOutputs" in vdm.detail, vdm.detail


def test_host_catches_missing_binary(fmus, tmp_path):
    bad = _rewrite_member(fmus["WingFlap"], tmp_path / "WingFlap.fmu",
                          "binaries/linux64/WingFlap.so", lambda data: None)
    result = check.check_host(bad, tmp_path)
    assert result.status == "fail" and "linux64" in result.detail


def test_not_an_fmu_fails_cleanly(tmp_path, capsys):
    junk = tmp_path / "junk.fmu"
    junk.write_bytes(b"not a zip")
    assert check.main([str(junk)]) == 1
    assert "FAIL" in capsys.readouterr().out


def test_skip_and_json(fmus, capsys):
    plant = str(fmus["WingFlap"])
    # a missing VDMCheck2 jar is a skip, and an unrequested skip fails the run
    assert check.main([plant, "--json", "--skip", "host", "--skip", "cosim",
                       "--vdmcheck-jar", "/nonexistent/vdmcheck2.jar"]) == 1
    doc = json.loads(capsys.readouterr().out)
    vdm = next(c for c in doc["fmus"][0]["checks"] if c["check"] == "vdmcheck")
    assert vdm["status"] == "skipped" and "does not exist" in vdm["detail"]
    assert doc["ok"] is False
    # skipped on request: passes
    assert check.main([plant, "--json", "--skip", "host", "--skip", "cosim", "--skip", "vdmcheck"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["ok"] and [c["status"] for c in doc["fmus"][0]["checks"]][0] == "pass"


def test_usage_errors(capsys):
    assert check.main([]) == 2
    with pytest.raises(SystemExit):
        check.main(["x.fmu", "--skip", "nosuchcheck"])


# --------------------------------------------------------------- cross-check

@pytest.fixture(scope="session")
def cross_dir(dist, tmp_path_factory) -> Path:
    """build_fmu.py's --cross-check path (FMUs already built: no rebuild)."""
    from wingflap import build
    out = tmp_path_factory.mktemp("crosscheck")
    assert build.main(["--dist", str(dist), "--cross-check", str(out)]) == 0
    return out


@pytest.mark.parametrize("name", NAMES)
def test_cross_check_folder_agrees_with_fresh_run(cross_dir, fmus, name):
    folder = crosscheck.find_folder(cross_dir, name)
    assert folder.parent.parent.parent.name == "linux64"  # fmus/2.0/cs/linux64/<tool>/<ver>/<Model>
    for f in (f"{name}.fmu", f"{name}_ref.opt", f"{name}_ref.csv", "README.md"):
        assert (folder / f).is_file(), f
    has_inputs = bool(crosscheck.real_inputs(check.model_description(fmus[name])))
    assert (folder / f"{name}_in.csv").is_file() == has_inputs
    assert crosscheck.check_folder(folder, fmus[name]) == []


def test_plant_reference_matches_numpy_model(cross_dir):
    """Independent method: wingflap.model.simulate from the same _in.csv."""
    folder = crosscheck.find_folder(cross_dir, "WingFlap")
    opt = crosscheck.read_opt(folder / "WingFlap_ref.opt")
    names_in, table_in = crosscheck.read_csv(folder / "WingFlap_in.csv")
    names, ref = crosscheck.read_csv(folder / "WingFlap_ref.csv")
    h, n = opt["StepSize"], crosscheck.n_steps(opt)
    t = opt["StartTime"] + np.arange(n) * h
    w = np.column_stack([np.interp(t, table_in[:, 0], table_in[:, j]) for j in range(1, table_in.shape[1])])
    assert names_in[1:] == list(model.INPUT_NAMES)
    _, _, Y = model.simulate(model.state_space(), h, w)
    k = int(round((ref[1, 0] - ref[0, 0]) / h))
    rows = np.rint((ref[:, 0] - opt["StartTime"]) / h).astype(int)
    assert k > 1 and rows[-1] == n
    expected = Y[rows]
    for j, name in enumerate(names[1:]):
        assert name == model.OUTPUT_NAMES[j]
        scale = max(np.max(np.abs(expected[1:, j])), 1e-300)
        err = np.max(np.abs(ref[1:, j + 1] - expected[1:, j])) / scale
        assert err < 1e-9, f"{name}: FMU reference and numpy model differ by {err:.2e} of max |y|"
    assert np.max(np.abs(ref[1:, 1:])) > 0  # the inputs moved the section


def test_cross_check_detects_tampering(cross_dir, fmus, tmp_path):
    src = crosscheck.find_folder(cross_dir, "WingFlap")
    folder = tmp_path / "WingFlap"
    shutil.copytree(src, folder)
    names, ref = crosscheck.read_csv(folder / "WingFlap_ref.csv")
    j = names.index("alpha")
    ref[len(ref) // 2:, j] *= 1.01
    crosscheck.write_csv(folder / "WingFlap_ref.csv", names, ref)
    problems = crosscheck.check_folder(folder, fmus["WingFlap"])
    assert any("alpha" in p for p in problems), problems


def test_check_command_reads_cross_check_dir(cross_dir, capsys):
    code = check.main(["--cross-check", str(cross_dir), "--skip", "validate", "--skip", "vdmcheck",
                       "--skip", "host", "--skip", "cosim"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert out.count("pass     crosscheck") == len(NAMES)


@pytest.mark.parametrize("flaw, caught", [
    ("", {"together[0]", "together[1]"}),                       # instances share a global
    ("-DBAD_RESET", {"reset-rerun[0,0]", "together[0]", "together[1]"}),
    ("-DBAD_STATE", {"state-restore[0,0]", "serialize-restore[0,0]", "together[0]", "together[1]"}),
])
def test_host_catches_a_broken_fmu(tmp_path, flaw, caught):
    """The C host's comparisons can fail: a tiny native FMU with one global
    state for all instances (and, in turn, a reset or state restore that does
    nothing) fails exactly the comparisons it should, and no others."""
    from wingflap import host
    if not shutil.which("cc"):
        pytest.skip("no C compiler")
    lib = tmp_path / "Bad.so"
    src = Path(__file__).parent / "harness" / "broken_fmu.c"
    subprocess.run(["cc", "-shared", "-fPIC", f"-I{host.fmi_headers()}", *filter(None, [flaw]),
                    str(src), "-o", str(lib)], check=True)
    spec = tmp_path / "bad.spec"
    spec.write_text(f"library {lib}\nguid {{bad}}\nresources {tmp_path.as_uri()}/\ntime 0 1 0.01\n"
                    "state 1 1\nrounds 1\ntogether 2\ninput R 1 0.5 0.01 u\noutput R 0 x\n")
    r = host.run_spec(host.compile_host(tmp_path), spec)
    assert not r.ok and r.returncode == 1, r.stdout
    assert {name for name, ok in r.checks.items() if not ok} == caught, r.stdout
