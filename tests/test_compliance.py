"""`wingflap check` as a command, the checker's own ability to fail, the
pythonfmu flavour, and the FMI cross-check folders (written by build_fmu.py
--cross-check DIR).

Every native FMU's passes of each check one by one (fmpy validate,
VDMCheck2, the C host, libcosimpy, fmuCheck, fmusim, and FMI4j) are in
tests/test_hosts.py; here the plant goes through `wingflap check` end to end
(every check, its report and exit status), and the pythonfmu flavour
(dist/pythonfmu/, built here) through every check that it passes with the
preload recipe -- and through fmuCheck and fmusim, which must fail it: its
binary needs libpython, which a portable host does not provide.  pythonfmu
FMUs run a short experiment in the C host (~0.2 ms a step).
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

from wingflap.check import checks as check
from wingflap.cli import check as cli
from wingflap.fmi import crosscheck
from wingflap.fmus import native as build_native
from wingflap.fmus.pythonfmu import FMUS as PYTHONFMU_NAMES
from wingflap.physics import model

NATIVE = build_native.available_models()
PYTHONFMU_HOST_STOP = 0.5  # s of simulated time in the C host for pythonfmu FMUs
TOOLS = Path(__file__).resolve().parents[2] / "shared" / "fmi-tools"  # tests/conftest.py passes them on
needs_tools = pytest.mark.skipif(not TOOLS.is_dir(), reason=f"no {TOOLS}")


@pytest.fixture(scope="session")
def fmus(native_fmu) -> dict:
    """The native FMUs, each built alone (a model that does not compile fails here)."""
    try:
        return {name: native_fmu(name) for name in NATIVE}
    except build_native.BuildError as e:
        pytest.fail(str(e), pytrace=False)


@pytest.fixture(scope="session")
def pythonfmus(tmp_path_factory) -> dict:
    from wingflap.fmus import pythonfmu as build_controllers

    return build_controllers.ensure_built(tmp_path_factory.mktemp("pythonfmu"))


@pytest.fixture(scope="session")
def plant_report(fmus, tmp_path_factory):
    return check.check_fmu(fmus["WingFlap"], workdir=tmp_path_factory.mktemp("check"))


@pytest.fixture(scope="session")
def pythonfmu_reports(pythonfmus, tmp_path_factory) -> dict:
    work = tmp_path_factory.mktemp("check_pythonfmu")
    return {
        name: check.check_fmu(path, workdir=work, host_stop_time=PYTHONFMU_HOST_STOP)
        for name, path in pythonfmus.items()
    }


def result(report, which):
    return next(r for r in report.results if r.check == which)


@pytest.mark.parametrize("which", [c for c in check.CHECKS if c != "crosscheck"])
def test_plant_passes_every_check(plant_report, which):
    r = result(plant_report, which)
    if r.status == "not installed":  # fmuCheck, fmusim, valgrind, wine: optional
        pytest.skip(r.detail)
    if which == "host[aarch64-linux]":  # FMI 2.0 has no ARM platform
        assert r.status == "n/a" and "FMI 2.0 names no aarch64" in r.detail, r.detail
        return
    assert r.status == "pass", f"WingFlap: {which} {r.status}:\n{r.detail}"


def test_plant_host_ran_full_experiment_with_state(plant_report):
    # The plant claims get/set and serialisation: the host must have used them.
    detail = result(plant_report, "host").detail
    n = int(detail.split(":")[1].split()[0])
    assert n >= 25, detail  # 2 rounds x (init, run, state x 7, reset, terminate, free) + 2 instances


@pytest.mark.parametrize("name", list(PYTHONFMU_NAMES))
@pytest.mark.parametrize("which", ["validate", "vdmcheck", "host", "cosim"])
def test_pythonfmu_passes_check(pythonfmu_reports, name, which):
    r = result(pythonfmu_reports[name], which)
    assert r.status == "pass", f"pythonfmu {name}: {which} {r.status}:\n{r.detail}"


@needs_tools
@pytest.mark.parametrize("name", list(PYTHONFMU_NAMES))
@pytest.mark.parametrize("which", ["fmucheck", "fmusim"])
def test_pythonfmu_is_not_portable(pythonfmu_reports, name, which):
    """Without the preload recipe the binary does not load (it uses libpython
    without linking it): the third-party hosts fail it, and say why."""
    r = result(pythonfmu_reports[name], which)
    assert r.status == "fail", r.detail
    assert "pythonfmu" in r.detail and "libpython" in r.detail, r.detail
    if which == "fmucheck":
        assert "_Py_NoneStruct" in r.detail, r.detail  # FMI Library's dlopen message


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
        return (text[:j] + 'causality="local"' + text[j + len('causality="output"') :]).encode()

    bad = _rewrite_member(fmus["WingFlap"], tmp_path / "WingFlap.fmu", "modelDescription.xml", edit)
    fmpy_result = check.check_validate(bad)
    assert fmpy_result.status == "fail" and "Outputs" in fmpy_result.detail, fmpy_result.detail
    vdm = check.check_vdmcheck(bad)
    assert vdm.status == "fail" and "validOutputs" in vdm.detail, vdm.detail


def test_host_catches_missing_binary(fmus, tmp_path):
    bad = _rewrite_member(
        fmus["WingFlap"], tmp_path / "WingFlap.fmu", "binaries/linux64/WingFlap.so", lambda data: None
    )
    result = check.check_host(bad, tmp_path)
    assert result.status == "fail" and "linux64" in result.detail


@needs_tools
def test_fmucheck_and_fmusim_catch_an_fmu_that_refuses_to_instantiate(fmus, tmp_path):
    # The GUID in modelDescription.xml no longer matches the binary's: both
    # tools must fail, with the FMU's own message.
    def edit(xml: bytes) -> bytes:
        return xml.replace(b'guid="{5b6c', b'guid="{0000', 1)

    bad = _rewrite_member(fmus["WingFlap"], tmp_path / "WingFlap.fmu", "modelDescription.xml", edit)
    for r in (check.check_fmucheck(bad, tmp_path), check.check_fmusim(bad, tmp_path)):
        assert r.status == "fail" and "wrong GUID" in r.detail, (r.check, r.detail)


def test_missing_tool_is_a_skip_that_fails(fmus, tmp_path, capsys):
    plant = str(fmus["WingFlap"])
    others = [a for c in ("validate", "vdmcheck", "host", "cosim") for a in ("--skip", c)]
    assert (
        cli.main(
            [
                plant,
                *others,
                "--fmucheck",
                str(tmp_path / "nofmuCheck"),
                "--fmusim",
                str(tmp_path / "nofmusim"),
                "--json",
            ]
        )
        == 1
    )
    doc = json.loads(capsys.readouterr().out)
    got = {c["check"]: c for c in doc["fmus"][0]["checks"]}
    for name in ("fmucheck", "fmusim"):
        assert got[name]["status"] == "skipped" and "does not exist" in got[name]["detail"], got[name]


def test_not_an_fmu_fails_cleanly(tmp_path, capsys):
    junk = tmp_path / "junk.fmu"
    junk.write_bytes(b"not a zip")
    assert cli.main([str(junk)]) == 1
    assert "FAIL" in capsys.readouterr().out


def test_skip_and_json(fmus, capsys):
    plant = str(fmus["WingFlap"])
    # a missing VDMCheck2 jar is a skip, and an unrequested skip fails the run
    quick = ["--skip", "host", "--skip", "cosim", "--skip", "fmucheck", "--skip", "fmusim"]
    assert cli.main([plant, "--json", *quick, "--vdmcheck-jar", "/nonexistent/vdmcheck2.jar"]) == 1
    doc = json.loads(capsys.readouterr().out)
    vdm = next(c for c in doc["fmus"][0]["checks"] if c["check"] == "vdmcheck")
    assert vdm["status"] == "skipped" and "does not exist" in vdm["detail"]
    assert doc["ok"] is False
    # skipped on request: passes
    assert cli.main([plant, "--json", *quick, "--skip", "vdmcheck"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["ok"] and [c["status"] for c in doc["fmus"][0]["checks"]][0] == "pass"


def test_usage_errors(capsys):
    assert cli.main([]) == 2
    with pytest.raises(SystemExit):
        cli.main(["x.fmu", "--skip", "nosuchcheck"])


# --------------------------------------------------------------- cross-check


@pytest.fixture(scope="session")
def cross_dir(fmus, tmp_path_factory) -> Path:
    """What build_fmu.py --cross-check writes (wingflap.fmi.crosscheck.write_all
    of the native FMUs), from the FMUs built alone."""
    out = tmp_path_factory.mktemp("crosscheck")
    crosscheck.write_all(fmus, out)
    return out


@pytest.mark.parametrize("name", NATIVE)
def test_cross_check_folder_agrees_with_fresh_run(cross_dir, fmus, name):
    folder = crosscheck.find_folder(cross_dir, name)
    assert folder.parent.parent.parent.name == "linux64"  # fmus/2.0/cs/linux64/<tool>/<ver>/<Model>
    for f in (f"{name}.fmu", f"{name}_ref.opt", f"{name}_ref.csv", "README.md"):
        assert (folder / f).is_file(), f
    has_inputs = bool(crosscheck.real_inputs(check.model_description(fmus[name])))
    assert (folder / f"{name}_in.csv").is_file() == has_inputs
    assert crosscheck.check_folder(folder, fmus[name]) == []


def test_plant_reference_matches_numpy_model(cross_dir):
    """Independent method: wingflap.physics.model.simulate from the same _in.csv."""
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
    ref[len(ref) // 2 :, j] *= 1.01
    crosscheck.write_csv(folder / "WingFlap_ref.csv", names, ref)
    problems = crosscheck.check_folder(folder, fmus["WingFlap"])
    assert any("alpha" in p for p in problems), problems


def test_check_command_reads_cross_check_dir(cross_dir, capsys):
    skip = [a for c in check.CHECKS if c != "crosscheck" for a in ("--skip", c)]
    code = cli.main(["--cross-check", str(cross_dir), *skip])
    out = capsys.readouterr().out
    assert code == 0, out
    assert len(re.findall(r"^  pass +crosscheck ", out, re.M)) == len(NATIVE), out


@pytest.mark.parametrize(
    "flaw, caught, said",
    [
        ("", {"together[0]", "together[1]"}, None),  # instances share a global
        ("-DBAD_RESET", {"reset-rerun[0,0]", "together[0]", "together[1]"}, None),
        ("-DBAD_STATE", {"state-restore[0,0]", "serialize-restore[0,0]", "together[0]", "together[1]"}, None),
        # a discard that asks to terminate is a legal end (the round is made again to
        # there); what is caught is still the shared global, which the first, cut
        # run now leaves behind for the rerun after fmi2Reset too
        ("-DEND_EARLY", {"reset-rerun[0,0]", "together[0]", "together[1]"}, "ends the run at t = 0.5"),
        # ... a discard that does not ask to terminate is a step the FMU cannot make
        ("-DBAD_DISCARD", set(), "does not ask to terminate"),
    ],
)
def test_host_catches_a_broken_fmu(tmp_path, flaw, caught, said):
    """The C host's comparisons can fail: a tiny native FMU with one global
    state for all instances (and, in turn, a reset or state restore that does
    nothing, an early end, a discarded step) fails exactly the comparisons it
    should, and no others."""
    from wingflap.fmi import host

    if not shutil.which("cc"):
        pytest.skip("no C compiler")
    lib = tmp_path / "Bad.so"
    src = Path(__file__).parent / "harness" / "broken_fmu.c"
    subprocess.run(
        ["cc", "-shared", "-fPIC", f"-I{host.fmi_headers()}", *filter(None, [flaw]), str(src), "-o", str(lib)],
        check=True,
    )
    spec = tmp_path / "bad.spec"
    spec.write_text(
        f"library {lib}\nguid {{bad}}\nresources {tmp_path.as_uri()}/\ntime 0 1 0.01\n"
        "state 1 1\nrounds 1\ntogether 2\ninput R 1 0.5 0.01 u\noutput R 0 x\n"
    )
    r = host.run_spec(host.compile_host(tmp_path), spec)
    assert not r.ok and r.returncode == 1, r.stdout
    assert {name for name, ok in r.checks.items() if not ok} == caught, r.stdout
    if said:
        assert said in r.stdout, r.stdout
    if flaw == "-DBAD_DISCARD":
        assert len(r.failures) == 1 and "fmi2Discard" in r.failures[0], r.failures


REFERENCE_FMUS = Path(__file__).resolve().parents[2] / "shared" / "fmi-tools" / "reference-fmus"


@pytest.mark.skipif(not REFERENCE_FMUS.is_dir(), reason="../shared/fmi-tools/reference-fmus is absent")
def test_check_passes_every_reference_fmu(capsys):
    """The Modelica Reference-FMUs are FMUs nobody here wrote: a checker for users'
    CI must pass them all, including Stair, which ends the run at 9 s with a legal
    fmi2Discard + fmi2Terminated, and Feedthrough, whose outputs include a String."""
    fmus = sorted(REFERENCE_FMUS.glob("*.fmu"))
    assert len(fmus) == 6
    code = cli.main([*map(str, fmus), "--json"])
    doc = json.loads(capsys.readouterr().out)
    failed = {f["model"]: [c for c in f["checks"] if c["status"] != "pass"] for f in doc["fmus"] if not f["ok"]}
    assert code == 0 and not failed, failed
    stair = next(f for f in doc["fmus"] if f["fmu"].endswith("Stair.fmu"))
    said = {c["check"]: c["detail"] for c in stair["checks"]}
    assert "where the FMU ended the run" in said["fmucheck"] and "where the FMU ended the run" in said["fmusim"]


REFERENCE_MULTI = TOOLS / "reference-fmus-multi"


@pytest.mark.skipif(not REFERENCE_MULTI.is_dir(), reason=f"{REFERENCE_MULTI} is absent")
def test_check_passes_every_reference_fmu_fmi2_and_fmi3(capsys):
    """The Reference-FMUs v0.0.41 for FMI 2.0 and 3.0, with Linux, Windows and
    ARM binaries: every one passes (2 at a time, VDMCheck2 left out here: the
    FMI 2.0 ones pass it in test_check_passes_every_reference_fmu).  FMI 3.0
    Stair's terminate request that survives fmi3Reset is a legal end, Clocks
    (Scheduled Execution only) is n/a for what needs CS or ME, and Roberts'
    1e8 s default experiment is cut to 10^4 steps."""
    from wingflap.check import limits

    fmus = sorted(REFERENCE_MULTI.glob("fmi[23]/*.fmu"))
    assert len(fmus) == 15
    code = cli.main([*map(str, fmus), "--json", "--jobs", "2", "--skip", "vdmcheck"])
    doc = json.loads(capsys.readouterr().out)
    failed = {
        f["fmu"]: [
            (c["check"], c["status"], c["detail"])
            for c in f["checks"]
            if c["status"] not in ("pass", "n/a", "not installed") and c["check"] != "vdmcheck"
        ]
        for f in doc["fmus"]
        if not f["ok"]
    }
    assert code == 0 and not failed, failed

    def checks(path_end):
        entry = next(f for f in doc["fmus"] if f["fmu"].endswith(path_end))
        return {c["check"]: c for c in entry["checks"]}

    stair = checks("fmi3/Stair.fmu")
    assert stair["host"]["status"] == "pass", stair["host"]
    clocks = checks("fmi3/Clocks.fmu")
    assert clocks["validate"]["status"] == clocks["symbols"]["status"] == "pass"
    for name in ("host", "stepsize", "memcheck", "fmusim"):
        assert clocks[name]["status"] == "n/a" and "Scheduled Execution" in clocks[name]["detail"], clocks[name]
    roberts = checks("fmi3/Roberts.fmu")
    if roberts["fmusim"]["status"] == "pass":
        assert f"{limits.MAX_STEPS + 1} rows" in roberts["fmusim"]["detail"], roberts["fmusim"]
    # every platform binary this machine can run was run
    for f in doc["fmus"]:
        got = {c["check"]: c for c in f["checks"]}
        assert got["symbols"]["status"] == "pass", (f["fmu"], got["symbols"])
        if f["fmi_version"] == "3.0" and f["interfaces"] != ["se"]:
            arm = got["host[aarch64-linux]"]
            assert arm["status"] in ("pass", "not installed"), (f["fmu"], arm)
        if f["interfaces"] != ["se"]:
            assert got["host[win64]"]["status"] in ("pass", "not installed"), (f["fmu"], got["host[win64]"])
