"""`wingflap check` on FMI 3.0 FMUs and on the Model Exchange of FMI 2.0 FMUs.

- every native model's FMI 3.0 FMU (wingflap.fmus.fmi3) passes `wingflap
  check` with exit status 0: validate, the FMI 3.0 C host
  (wingflap/fmi/host/fmi3_host.c) and fmusim (co-simulation and Model Exchange)
  pass; vdmcheck, fmucheck and cosim are n/a, saying why;
- n/a is not a failure, an un-asked skip still is; the JSON carries both;
- the n/a reasons hold: fmuCheck refuses an FMI 3.0 FMU, libcosimpy cannot
  run one;
- an FMI 2.0 FMU with Model Exchange is checked in both interfaces by
  fmuCheck (-k cs, -k me) and fmusim (cs, me with CVODE); the check fails when
  only Model Exchange fails, and a co-simulation-only FMU runs only -k cs;
- the FMI 3.0 host catches real faults of the plant layer's FMI 3.0 glue,
  compiled from the FMU's own sources/ with one patch each: an
  fmi3SetFMUState that leaves the model state as it is (the state round
  trips fail, nothing else), one instance shared by every
  fmi3InstantiateCoSimulation (the two-instance stage fails); the unpatched
  route passes, and an FMU that asks to terminate early
  (terminateSimulation) is a legal end, not a failure.

Tests that run fmuCheck or fmusim skip where ../shared/fmi-tools is absent.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from wingflap.check import checks as check
from wingflap.cli import check as cli
from wingflap.fmi import host
from wingflap.fmus import fmi3 as build_fmi3
from wingflap.fmus import native as build_native

MODELS = build_native.available_models()
TOOLS = Path(__file__).resolve().parents[2] / "shared" / "fmi-tools"  # tests/conftest.py passes them on
HAVE_TOOLS = TOOLS.is_dir()
needs_tools = pytest.mark.skipif(not HAVE_TOOLS, reason=f"no {TOOLS}")
STOP = 0.2  # s: the short runs (host_stop_time) of the single checks
NOT_APPLICABLE = {
    "vdmcheck": "FMI 2.0 static semantics only",
    "fmucheck": "reads FMI 1.0/2.0 only",
    "cosim": "loads FMI 1.0/2.0 only",
}


@pytest.fixture(scope="session")
def fmi3_dist(tmp_path_factory) -> dict:
    """{model: FMI 3.0 FMU} of every native model, built on two threads (the
    compiler runs outside the GIL)."""
    folder = tmp_path_factory.mktemp("fmi3_dist")
    with ThreadPoolExecutor(max_workers=2) as pool:
        jobs = {m: pool.submit(build_fmi3.ensure_built, folder, models=[m]) for m in MODELS}
        try:
            return {m: j.result()[m] for m, j in jobs.items()}
        except build_native.BuildError as e:
            pytest.fail(str(e), pytrace=False)


@pytest.fixture(scope="session")
def fmi3_check(fmi3_dist):
    """(exit status, JSON document) of `wingflap check --json` on every FMI 3.0
    FMU, the default experiments in full (fmusim skipped on request where
    the tools are absent)."""
    import contextlib
    import io

    args = [*map(str, fmi3_dist.values()), "--json"] + ([] if HAVE_TOOLS else ["--skip", "fmusim"])
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = cli.main(args)
    return code, json.loads(out.getvalue())


def checks_of(doc, model) -> dict:
    entry = next(f for f in doc["fmus"] if f["model"] == model)
    return {c["check"]: c for c in entry["checks"]}


def _rewrite_member(src: Path, dst: Path, member: str, edit) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == member:
                data = edit(data)
            zout.writestr(item, data)
    return dst


# --------------------------------------------------------------- FMI 3.0


def test_every_fmi3_model_passes_check_with_exit_0(fmi3_check):
    code, doc = fmi3_check
    assert code == 0 and doc["ok"], [
        (f["model"], c["check"], c["status"], c["detail"])
        for f in doc["fmus"]
        for c in f["checks"]
        if c["status"] not in ("pass", "n/a")
    ]
    assert sorted(f["model"] for f in doc["fmus"]) == sorted(MODELS)
    assert {f["fmi_version"] for f in doc["fmus"]} == {"3.0"}


@pytest.mark.parametrize("model", MODELS)
def test_fmi3_model_checks(fmi3_check, fmi3_dist, model):
    """validate, host and fmusim pass (fmusim in every interface the FMU
    declares); vdmcheck, fmucheck and cosim are n/a with their reason."""
    _, doc = fmi3_check
    got = checks_of(doc, model)
    md = check.model_description(fmi3_dist[model])
    entry = next(f for f in doc["fmus"] if f["model"] == model)
    assert entry["interfaces"] == (["cs", "me"] if md.modelExchange else ["cs"])
    assert got["validate"]["status"] == "pass", got["validate"]
    assert got["host"]["status"] == "pass" and "C host (FMI 3.0)" in got["host"]["detail"], got["host"]
    n = int(re.search(r": (\d+) checks passed", got["host"]["detail"]).group(1))
    assert n >= 30, got["host"]  # 2 rounds x (init, run, state x 7, reset, terminate, free) + 2 instances
    for name, why in NOT_APPLICABLE.items():
        assert got[name]["status"] == "n/a" and why in got[name]["detail"], got[name]
    assert "crosscheck" not in got  # only with --cross-check
    if not HAVE_TOOLS:
        pytest.skip(f"no {TOOLS}: fmusim not run")
    fmusim = got["fmusim"]
    assert fmusim["status"] == "pass", fmusim
    assert "--interface-type cs:" in fmusim["detail"]
    assert ("--interface-type me --solver cvode:" in fmusim["detail"]) == (md.modelExchange is not None)


def test_not_applicable_is_not_a_failure_but_an_unasked_skip_is(fmi3_dist, tmp_path, capsys):
    fmu = str(fmi3_dist["Actuator"])
    # fmusim not found: skipped, which fails; the n/a checks do not
    assert cli.main([fmu, "--json", "--fmusim", str(tmp_path / "nofmusim")]) == 1
    doc = json.loads(capsys.readouterr().out)
    got = checks_of(doc, "Actuator")
    assert got["fmusim"]["status"] == "skipped" and not doc["ok"]
    assert {c: got[c]["status"] for c in NOT_APPLICABLE} == {c: "n/a" for c in NOT_APPLICABLE}
    # skipped on request: exit 0 with the n/a checks still n/a; --skip does not hide n/a
    assert cli.main([fmu, "--json", "--skip", "fmusim", "--skip", "cosim"]) == 0
    doc = json.loads(capsys.readouterr().out)
    got = checks_of(doc, "Actuator")
    assert doc["ok"] and got["fmusim"]["status"] == "skipped" and got["cosim"]["status"] == "n/a"
    # the text report says n/a and why
    assert cli.main([fmu, "--skip", "fmusim"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"n/a\s+fmucheck .*reads FMI 1.0/2.0 only", out), out
    assert "(FMI 3.0 CS+ME)" in out


def test_fmi3_cross_check_is_not_applicable(fmi3_dist, tmp_path):
    r = check.check_fmu(
        fmi3_dist["Actuator"],
        skip=[c for c in check.CHECKS if c != "crosscheck"],
        cross_check=tmp_path,
        workdir=tmp_path,
    )
    got = {x.check: x for x in r.results}
    assert got["crosscheck"].status == "n/a" and "FMI 2.0 co-simulation only" in got["crosscheck"].detail
    assert r.ok(skip=check.CHECKS)


def test_fmi3_host_catches_missing_binary(fmi3_dist, tmp_path):
    bad = tmp_path / "Actuator.fmu"
    with zipfile.ZipFile(fmi3_dist["Actuator"]) as zin, zipfile.ZipFile(bad, "w") as zout:
        for item in zin.infolist():
            if not item.filename.startswith("binaries/"):
                zout.writestr(item, zin.read(item.filename))
    r = check.check_host(bad, tmp_path)
    assert r.status == "fail" and "x86_64-linux" in r.detail, r.detail


@needs_tools
def test_fmucheck_refuses_fmi3(fmi3_dist, tmp_path):
    """The n/a reason holds: fmuCheck (FMI Library 2.0.3) cannot read FMI 3.0."""
    r = check.run_fmucheck(fmi3_dist["Actuator"], tmp_path, check.find_tool("fmucheck"), stop_time=STOP)
    ok, _ = check.fmucheck_verdict(r)
    assert not ok and "not supported (fmiVersion=3.0)" in r["log"] + r["stderr"], r["log"]


def test_libcosimpy_cannot_run_fmi3(fmi3_dist):
    """The n/a reason holds: libcosimpy (libcosim on FMI Library 2) does not run
    an FMI 3.0 FMU (libcosimpy 0.0.6 dies with SIGSEGV).  Should a release
    run it, this fails: then cosim applies to FMI 3.0."""
    pytest.importorskip("libcosimpy")
    p = subprocess.run(
        [sys.executable, "-c", check.COSIM_CHILD, str(fmi3_dist["Actuator"]), "0.001", "10"],
        capture_output=True,
        text=True,
        timeout=120,
        env=check.portable_env(),
    )
    assert p.returncode != 0, p.stdout


# ------------------------------------------------- FMI 2.0 Model Exchange


@needs_tools
@pytest.mark.parametrize("model", ["WingFlap", "Actuator"])
def test_fmi2_model_exchange_is_checked(native_fmu, model, tmp_path):
    """An FMI 2.0 FMU that declares ModelExchange: fmuCheck runs -k cs and
    -k me, fmusim cs and me (CVODE); each check passes, naming both."""
    fmu = native_fmu(model)
    assert check.model_description(fmu).modelExchange is not None
    fc = check.check_fmucheck(fmu, tmp_path, stop_time=STOP)
    assert fc.status == "pass", fc.detail
    assert re.match(r"fmuCheck -k cs: 0 Error\(s\).*; -k me: 0 Error\(s\)", fc.detail), fc.detail
    log = (tmp_path / f"{fmu.stem}.me.fmucheck.log").read_text()  # the ME run's own log
    assert "Version returned from ME FMU: '2.0'" in log and "Simulation finished successfully at time 0.2" in log
    assert log.strip().splitlines()[-1].strip() == "0 Error(s)"
    fs = check.check_fmusim(fmu, tmp_path, stop_time=STOP)
    assert fs.status == "pass", fs.detail
    assert "fmusim --interface-type cs:" in fs.detail and "; --interface-type me --solver cvode:" in fs.detail


def _without_model_exchange(xml: bytes) -> bytes:
    text, n = re.subn(r"<ModelExchange\b.*?</ModelExchange>\s*", "", xml.decode(), flags=re.S)
    assert n == 1
    return text.encode()


@needs_tools
def test_fmi2_co_simulation_only_runs_cs_only(native_fmu, tmp_path):
    """Without <ModelExchange> the checks are as before: -k cs, cs only."""
    fmu = _rewrite_member(
        native_fmu("Actuator"), tmp_path / "Actuator.fmu", "modelDescription.xml", _without_model_exchange
    )
    assert check.interfaces(check.model_description(fmu)).names == ["cs"]
    fc = check.check_fmucheck(fmu, tmp_path, stop_time=STOP)
    fs = check.check_fmusim(fmu, tmp_path, stop_time=STOP)
    assert fc.status == "pass" and fc.detail.startswith("fmuCheck -k cs:") and "-k me" not in fc.detail, fc.detail
    assert fs.status == "pass" and "--interface-type me" not in fs.detail, fs.detail
    assert not (tmp_path / "Actuator.me.fmucheck.log").exists()


@needs_tools
def test_fmi2_check_fails_when_only_model_exchange_fails(native_fmu, tmp_path):
    """ModelExchange names a binary that is not there: co-simulation still
    passes in both tools, Model Exchange fails, so both checks fail and say
    which interface did."""

    def edit(xml: bytes) -> bytes:
        out, n = re.subn(
            rb'<ModelExchange modelIdentifier="Actuator"', b'<ModelExchange modelIdentifier="Missing"', xml
        )
        assert n == 1
        return out

    fmu = _rewrite_member(native_fmu("Actuator"), tmp_path / "Actuator.fmu", "modelDescription.xml", edit)
    for r in (check.check_fmucheck(fmu, tmp_path, stop_time=STOP), check.check_fmusim(fmu, tmp_path, stop_time=STOP)):
        first = r.detail.splitlines()[0]
        assert r.status == "fail", (r.check, r.detail)
        cs, me = re.split(r"; (?=-k me:|--interface-type me)", first)
        assert "cs:" in cs and "me" in me, first
        if r.check == "fmucheck":
            assert "0 Error(s)" in cs and "0 Error(s)" not in me, first
        else:
            assert "rows" in cs and "exit status" in me, first


# ---------------------------------------------- the FMI 3.0 host can fail

# Patches of the FMU's own sources/fmi3_glue.c: (what is replaced, by what).
FAULTS = {
    # fmi3SetFMUState (and the deserialised state, set the same way) restores
    # time, parameters and inputs but leaves the model state where it is
    "state": (
        "    inst->core = *k;\n",
        "    { double keep[sizeof inst->core.x / sizeof inst->core.x[0]];\n"
        "      memcpy(keep, inst->core.x, sizeof keep); inst->core = *k;\n"
        "      memcpy(inst->core.x, keep, sizeof keep); }\n",
    ),
    # every instance is one static instance (a global shared between instances)
    "global": (
        "    inst = (instance_t *)calloc(1, sizeof(instance_t));\n",
        "    { static instance_t *the_one;\n"
        "      if (!the_one) the_one = (instance_t *)calloc(1, sizeof(instance_t));\n"
        "      inst = the_one;\n"
        "      if (inst) memset(inst, 0, sizeof *inst); }\n",
    ),
    # legal: the FMU asks to end the run at t = 0.1 s (terminateSimulation)
    "end": (
        "    inst->core.last_step_status = fmi3OK;\n    *lastSuccessfulTime = inst->core.time;\n",
        "    inst->core.last_step_status = fmi3OK;\n    *lastSuccessfulTime = inst->core.time;\n"
        "    if (inst->core.time >= 0.1 - 1e-9) *terminateSimulation = true;\n",
    ),
    "none": None,
}
FREE_ONE = "    free(inst->name);\n    free(inst);\n"  # the shared instance must not be freed


@pytest.fixture(scope="session")
def broken_actuator(fmi3_dist, tmp_path_factory):
    """broken_actuator(fault) -> the Actuator's FMI 3.0 FMU rebuilt from its
    sources/ with FAULTS[fault] applied to the glue (the project's compiler
    flags; once per session and fault); every patch must apply exactly once."""
    built: dict = {}

    def get(fault: str) -> Path:
        if fault not in built:
            fmu = fmi3_dist["Actuator"]
            work = tmp_path_factory.mktemp(f"broken_{fault}")
            folder = host.unzip(fmu, work / "src")
            glue = folder / "sources" / "fmi3_glue.c"
            text = glue.read_text()
            if FAULTS[fault]:
                old, new = FAULTS[fault]
                assert text.count(old) == 1, f"{fault}: the FMI 3.0 glue changed; update the patch"
                text = text.replace(old, new)
                if fault == "global":
                    assert text.count(FREE_ONE) == 1, "the FMI 3.0 glue changed; update the patch"
                    text = text.replace(FREE_ONE, "")
                glue.write_text(text)
            build_native.compile_binary(
                "Actuator", folder / "sources", folder / "binaries" / build_fmi3.PLATFORM / "Actuator.so"
            )
            built[fault] = work / fmu.name
            build_native.zip_folder(folder, built[fault])
        return built[fault]

    return get


@pytest.mark.parametrize("fault", list(FAULTS))
def test_fmi3_host_catches_a_broken_fmu(broken_actuator, fault, tmp_path):
    """The Actuator (a servo: its state matters) with one fault in its FMI 3.0
    glue: the host check fails on the comparisons or the stage the fault
    breaks, and on no other; unpatched, or ending the run early, it passes."""
    r = check.check_host(broken_actuator(fault), tmp_path, stop_time=STOP)
    first = r.detail.splitlines()[0]
    if fault in ("none", "end"):
        assert r.status == "pass", r.detail
        return
    assert r.status == "fail", r.detail
    if fault == "state":
        # state-restore and serialize-restore of both rounds, nothing else
        assert first.endswith(
            "; failed: state-restore[0,0], serialize-restore[0,0], state-restore[1,0], serialize-restore[1,0]"
        ), r.detail
        assert "FAIL state-restore[0,0] re-run from fmi3SetFMUState" in r.detail
        assert "call[" not in r.detail
    else:
        # both rounds pass alone; the second of two live instances is the first one
        assert "; failed:" not in first, r.detail
        assert re.search(r"FAIL call\[together,1\] fmi3DoStep\(t=0, h=0\.001\) returned status 3", r.detail), r.detail


def test_fmi3_host_reports_the_early_end(broken_actuator, tmp_path):
    """terminateSimulation = true at t = 0.1 s: every run of the sequence stops
    there and every comparison passes."""
    fmu = broken_actuator("end")
    folder = host.unzip(fmu, tmp_path / "run")
    spec = tmp_path / "end.spec"
    spec.write_text(check.host_spec(folder, check.model_description(fmu), STOP))
    r = host.run_spec(check.build_host(tmp_path, "3.0"), spec, env=check.portable_env())
    assert r.ok, r.stdout[-3000:]
    assert re.search(
        r"^ok end the FMU ends the run at t = 0\.1\d*: fmi3DoStep returned status 0 "
        r"with terminateSimulation = true",
        r.stdout,
        re.M,
    ), r.stdout[-3000:]
    assert r.stdout.count("100 steps of 0.001 s to t=0.1,") >= 5, r.stdout[-3000:]
    compared = {f"{c}[{k},0]" for k in (0, 1) for c in ("state-restore", "serialize-restore", "reset-rerun")}
    assert set(r.checks) == compared | {"together[0]", "together[1]", "end"} and all(r.checks.values()), r.checks
