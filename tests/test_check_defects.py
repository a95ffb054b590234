"""`wingflap check` catches defects the other checkers pass, each in a test
FMU of our own that has exactly that defect (tests/harness/defect_fmu.c), and
passes the same FMU without it; it never hangs (a hanging FMU costs one time
limit); its reports are JUnit XML (valid against the Jenkins schema's
structure, tests/harness/junit.xsd) and GitHub Actions annotations.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pytest

from wingflap.check import checks as check
from wingflap.cli import check as cli

sys.path.insert(0, str(Path(__file__).parent / "harness"))
import defect_fmus  # noqa: E402

pytestmark = pytest.mark.skipif(not shutil.which("cc"), reason="no C compiler: the test FMUs are built here")
HAS_VALGRIND = shutil.which("valgrind") is not None
# what the FMU's binary is run by (the static checks are the model description's)
RUNS = [c for c in check.CHECKS if c not in ("vdmcheck", "crosscheck")]
# each defect and the one check that must fail it (and no other)
CAUGHT = {
    "EXTRA_SYMBOL": "symbols",
    "IGNORE_STEP": "stepsize",
    "IGNORE_START": "starttime",
    "ACCEPT_CONSTANT": "negative",
    "ACCEPT_OUTPUT": "negative",
    "CRASH_NULL": "negative",
    "LEAK": "memcheck",
    "USE_AFTER_FREE": "memcheck",
}
SAID = {
    "EXTRA_SYMBOL": "defect_helper_table_size",
    "IGNORE_STEP": "ignores communicationStepSize",
    "IGNORE_START": "fmi2LastSuccessfulTime = 0.03",
    "ACCEPT_CONSTANT": "on the constant c",
    "ACCEPT_OUTPUT": "on the output x",
    "CRASH_NULL": "crashed (signal 11) in: fmi2GetReal on a NULL instance",
    "LEAK": "definitely lost",
    "USE_AFTER_FREE": "Invalid read",
}


@pytest.fixture(scope="session")
def defect_dir(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("defects")
    for d in (None, *defect_fmus.DEFECTS):
        defect_fmus.build(folder, d)
    return folder


def fmu(folder: Path, defect: str | None) -> Path:
    return folder / ("Defect.fmu" if defect is None else f"Defect-{defect}.fmu")


def statuses(report) -> dict:
    return {r.check: r.status for r in report.results}


def test_the_good_fmu_passes_every_check(defect_dir, tmp_path):
    report = check.check_fmu(fmu(defect_dir, None), workdir=tmp_path, only=RUNS)
    got = statuses(report)
    bad = {r.check: r.detail for r in report.results if r.status not in ("pass", "not installed", "n/a")}
    assert not bad, bad
    assert got["symbols"] == got["negative"] == got["stepsize"] == got["starttime"] == got["host"] == "pass"
    assert got["host[win64]"] == "n/a"  # a Linux binary only
    assert "4 forbidden calls refused" in next(r.detail for r in report.results if r.check == "negative")


@pytest.mark.parametrize("defect", list(CAUGHT))
def test_each_defect_is_caught_by_its_check_alone(defect_dir, tmp_path, defect):
    if CAUGHT[defect] == "memcheck" and not HAS_VALGRIND:
        pytest.skip("valgrind is not installed: memcheck is 'not installed'")
    report = check.check_fmu(fmu(defect_dir, defect), workdir=tmp_path, only=RUNS)
    failed = {r.check: r.detail for r in report.results if r.status == "fail"}
    assert set(failed) == {CAUGHT[defect]}, failed
    assert SAID[defect] in failed[CAUGHT[defect]], failed[CAUGHT[defect]]
    assert not report.ok()


def test_a_hanging_fmu_costs_one_limit_and_says_where(defect_dir, tmp_path):
    report = check.check_fmu(fmu(defect_dir, "HANG_DOSTEP"), workdir=tmp_path, only=RUNS, timeout=3)
    got = {r.check: r for r in report.results}
    assert got["host"].status == "fail", got["host"].detail
    assert got["host"].detail.startswith("no return from fmi2DoStep at t = 0.3 s"), got["host"].detail
    assert "after 3 s" in got["host"].detail
    # every later check of the co-simulation interface is skipped because of it,
    # naming it; the file checks before it ran
    later = RUNS[RUNS.index("host") + 1 :]
    for name in later:
        r = got[name]
        assert r.status in ("skipped", "not installed"), (name, r.status, r.detail)
        if r.status == "skipped":
            assert "already hit its time limit, in host" in r.detail, (name, r.detail)
    assert got["validate"].status == got["symbols"].status == "pass"
    # the limit was hit once: only the host ran into it
    assert sum("after 3 s" in r.detail for r in report.results) == 1


def test_every_check_of_the_hanging_fmu_stops_at_its_limit(defect_dir, tmp_path):
    """Each check on its own (no budget spent before it) ends at the limit, killed."""
    for name in ("stepsize", "memcheck", "negative"):
        if name == "memcheck" and not HAS_VALGRIND:
            continue
        r = check.check_fmu(fmu(defect_dir, "HANG_DOSTEP"), workdir=tmp_path, only=[name], timeout=2).results[0]
        if name == "negative":  # the probes make no step: the hang is not met
            assert r.status == "pass", r.detail
        elif name == "memcheck":  # on a loaded machine valgrind may still be starting at the limit
            assert r.status == "fail" and (
                "no return from fmi2DoStep at t = 0.3 s" in r.detail or "did not finish in 2 s (killed)" in r.detail
            ), r.detail
        else:
            assert r.status == "fail" and "no return from fmi2DoStep at t = 0.3 s" in r.detail, (name, r.detail)


# ------------------------------------------------------------------ reports


@pytest.fixture(scope="module")
def junit_run(defect_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("junit") / "report.xml"
    fmus = [fmu(defect_dir, None), fmu(defect_dir, "EXTRA_SYMBOL")]
    code = cli.main([*map(str, fmus), "--skip", "vdmcheck", "--junit", str(out), "--jobs", "2"])
    return code, out


def test_junit_xml_is_valid_and_says_what_failed(junit_run):
    from lxml import etree

    code, out = junit_run
    assert code == 1
    schema = etree.XMLSchema(etree.parse(str(Path(__file__).parent / "harness" / "junit.xsd")))
    doc = etree.parse(str(out))
    assert schema.validate(doc), schema.error_log
    suites = doc.getroot().findall("testsuite")
    assert len(suites) == 2  # a testsuite per FMU
    good, bad = suites
    assert "Defect.fmu" in good.get("name") and "EXTRA_SYMBOL" in bad.get("name")
    for suite in suites:
        names = [c.get("name") for c in suite.findall("testcase")]
        assert names == [c for c in check.CHECKS if c != "crosscheck"]  # a testcase per check
        assert int(suite.get("tests")) == len(names)
    assert good.get("failures") == "0" and bad.get("failures") == "1"
    failure = bad.find("testcase[@name='symbols']/failure")
    assert failure is not None and "defect_helper_table_size" in failure.text
    # n/a and --skip are skipped, not failures
    assert good.find("testcase[@name='cosim']/skipped") is None  # ran
    assert good.find("testcase[@name='vdmcheck']/skipped").get("message").startswith("skipped: --skip")
    assert doc.getroot().get("failures") == "1"


def test_github_annotations_when_in_github_actions(defect_dir, monkeypatch, capsys):
    monkeypatch.setenv("GITHUB_ACTIONS", "true")
    bad = fmu(defect_dir, "EXTRA_SYMBOL")
    assert cli.main([str(bad), "--skip", "vdmcheck", "--skip", "memcheck"]) == 1
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("::")]
    errors = [ln for ln in lines if ln.startswith("::error ")]
    assert errors == [f"::error file={bad},title=wingflap check symbols%3A fail::" + errors[0].split("::", 2)[2]], lines
    assert "defect_helper_table_size" in errors[0] and "\n" not in errors[0]
    monkeypatch.delenv("GITHUB_ACTIONS")
    cli.main([str(bad), "--skip", "vdmcheck", "--skip", "memcheck"])
    assert not [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("::")]


def test_jobs_give_the_reports_of_one_at_a_time(defect_dir):
    fmus = [fmu(defect_dir, d) for d in (None, "EXTRA_SYMBOL", "IGNORE_START")]
    only = ["validate", "symbols", "host", "starttime"]
    one = [statuses(r) for r in check.check_all(fmus, jobs=1, only=only)]
    three = check.check_all(fmus, jobs=3, only=only)
    assert [statuses(r) for r in three] == one
    assert [r.fmu for r in three] == [str(f) for f in fmus]  # in the order given


# ----------------------------------------------------- optional tools absent


def test_tools_not_installed_do_not_fail_unless_required(defect_dir, monkeypatch, tmp_path, capsys):
    for var in ("WINGFLAP_FMUCHECK", "WINGFLAP_FMUSIM"):
        monkeypatch.delenv(var, raising=False)
    empty = tmp_path / "bin"
    empty.mkdir()
    # a PATH with the compiler but no fmuCheck or fmusim
    monkeypatch.setenv("PATH", f"{empty}:{Path(shutil.which('cc')).parent}")
    if shutil.which("fmuCheck") or shutil.which("fmusim"):
        pytest.skip("fmuCheck or fmusim is in /usr/bin here")
    good = str(fmu(defect_dir, None))
    quick = ["--skip", "vdmcheck", "--skip", "memcheck", "--skip", "cosim", "--json"]
    assert cli.main([good, *quick]) == 0
    import json

    doc = json.loads(capsys.readouterr().out)
    got = {c["check"]: c for c in doc["fmus"][0]["checks"]}
    for name, how in (("fmucheck", "FMUComplianceChecker"), ("fmusim", "Reference-FMUs")):
        assert got[name]["status"] == "not installed" and how in got[name]["detail"], got[name]
    assert cli.main([good, *quick, "--require", "fmusim"]) == 1
    doc = json.loads(capsys.readouterr().out)
    assert doc["ok"] is False and doc["require"] == ["fmusim"]
    assert cli.main([good, *quick, "--strict"]) == 1
    capsys.readouterr()
    help_text = cli.parser().format_help()
    assert "fmi-tools" not in help_text and "../shared" not in help_text  # no default path outside the package


def test_bad_options_are_usage_errors(capsys):
    assert cli.main(["x.fmu", "--timeout", "0"]) == 2
    assert "--timeout" in capsys.readouterr().err
    assert cli.main(["x.fmu", "--jobs", "0"]) == 2
