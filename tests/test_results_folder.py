"""Result folders hold one complete result set or the previous one, whatever
happens: a rerun, fewer variants, Ctrl-C, SIGTERM, a mistake in --out.

The interrupt tests run `wingflap run` in a child process and send it the
signal after the first run files appear (so some runs are done and some not).
"""

from __future__ import annotations

import json
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from wingflap.cosim import scenario, sweep
from wingflap.results import files as result_files

MODELS = ["WingFlap", "VelocityFeedback", "Disturbance"]

SWEEP = """
name = "folder_test"
record = ["plant.h", "plant.alpha", "plant.u"]
[master]
stop = {stop}
step = 0.001
[parameters]
zeta_beta = 0.02
[plot]
variables = ["plant.alpha", "plant.u"]
units = {{ "plant.alpha" = "deg" }}
[fmu.plant]
fmu = "WingFlap"
[fmu.ctrl]
fmu = "VelocityFeedback"
[fmu.load]
fmu = "Disturbance"
parameters = {{ kind = 2, P_m = "1 lbf/ft" }}
[[connection]]
from = "plant.h_dot"
to = "ctrl.h_dot"
[[connection]]
from = "plant.alpha_dot"
to = "ctrl.alpha_dot"
[[connection]]
from = "ctrl.u"
to = "plant.u"
[[connection]]
from = "load.f_b"
to = "plant.f_b"
[sweep]
parameter = "V"
from = "0.8 V_F"
to = "0.95 V_F"
num = {num}
"""


@pytest.fixture(scope="module")
def dist(native_dist):
    return native_dist(MODELS)


def write(tmp_path, num=4, stop=0.05, name="s.toml"):
    p = tmp_path / name
    p.write_text(SWEEP.format(num=num, stop=stop))
    return p


def files_of(folder: Path) -> set:
    return {p.name for p in folder.iterdir()}


def test_rerun_with_fewer_variants_leaves_no_old_file(tmp_path, dist):
    out = tmp_path / "out"
    sweep.run_all(scenario.load(write(tmp_path, num=4), dist=dist), out, workers=1)
    assert sum(p.suffix == ".csv" and p.name[:2].isdigit() for p in out.iterdir()) == 4
    sweep.run_all(scenario.load(write(tmp_path, num=2), dist=dist), out, workers=1)
    runs = sorted(p.name for p in out.iterdir() if p.suffix == ".csv" and p.name[:2].isdigit())
    assert len(runs) == 2, runs
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out.")], "staging left behind"


def test_files_get_the_permissions_the_umask_gives(tmp_path, dist):
    old = os.umask(0o022)
    try:
        out = tmp_path / "out"
        sweep.run_all(scenario.load(write(tmp_path, num=2), dist=dist), out, workers=1)
    finally:
        os.umask(old)
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in out.iterdir()}
    assert set(modes.values()) == {0o644}, modes
    assert stat.S_IMODE(out.stat().st_mode) == 0o755


def test_out_naming_a_file_is_refused_before_running(tmp_path, dist):
    target = tmp_path / "taken"
    target.write_text("mine")
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "wingflap.cli.main",
            "run",
            str(write(tmp_path, num=2, stop=2.0)),
            "--out",
            str(target),
            "--dist",
            str(dist),
            "--workers",
            "1",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 2, p.stderr
    assert "is a file, not a folder" in p.stderr and "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    assert target.read_text() == "mine"
    # refused before running: no staging folder, no kept runs beside the target
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["taken", *[q.name for q in tmp_path.glob("*.toml")]])


def test_summary_and_terminal_show_display_units(tmp_path, dist, capsys):
    from wingflap.cli import run as run_cli

    out = tmp_path / "out"
    assert (
        run_cli.main(
            [str(write(tmp_path, num=2)), "--out", str(out), "--dist", str(dist), "--workers", "1", "--no-plot"]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "peak |plant.alpha| = " in printed and " deg" in printed and " N.m/m" in printed
    header = (out / "summary.csv").read_text().splitlines()[0]
    # columns named as the plots label them, the unit in brackets (issue 19)
    assert '"peak |plant.alpha| [deg]"' in header and '"V [m/s]"' in header
    csv_header = (out / "00_V_0.8_V_F.csv").read_text().splitlines()[0]
    assert csv_header.startswith('"time [s]","plant.h [m]","plant.alpha [rad]"')
    # the summary's deg are the SI peak converted, not a second computation
    doc = json.loads((out / "summary.json").read_text())
    row, run = doc["rows"][0], doc["runs"][0]
    import math

    assert row["peak |plant.alpha| [deg]"] == pytest.approx(
        math.degrees(run["metrics"]["variables"]["plant.alpha"]["peak"]), rel=1e-15
    )


def test_ctrl_c_while_a_run_is_written_keeps_whole_runs_only(tmp_path, dist, monkeypatch):
    """CI caught a kept folder with 3 CSVs and runs_done = 2: Ctrl-C came between a
    run's CSV and its JSON. That run's files go; the note and the files agree."""
    from wingflap.cosim import outputs
    from wingflap.results import files as result_files

    real, calls = result_files.write_json, []

    def interrupted_at_the_second_run(path, doc):
        calls.append(path)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(path, doc)

    monkeypatch.setattr(outputs._files, "write_json", interrupted_at_the_second_run)
    out = tmp_path / "out"
    with pytest.raises(sweep.Interrupted) as e:
        sweep.run_all(scenario.load(write(tmp_path, num=3), dist=dist), out, workers=1, plot=False)
    assert e.value.done == 1
    kept = tmp_path / "out.incomplete"
    assert files_of(kept) == {"00_V_0.8_V_F.csv", "00_V_0.8_V_F.json", "INCOMPLETE.json"}
    note = json.loads((kept / "INCOMPLETE.json").read_text())
    assert note["runs_done"] == 1 and note["done"] == ["00_V_0.8_V_F"] and not out.exists()


def test_workers_are_born_ignoring_ctrl_c():
    """A worker still importing when Ctrl-C reaches the process group must not print a
    traceback (CI caught one): the SIGINT disposition is SIG_IGN from the spawn on."""
    from wingflap.cosim import sweep
    from wingflap.cosim.pool import WorkerPool

    # pytest started in the background (`make test &`, nohup) inherits SIGINT
    # ignored: give this process the terminal's disposition for the test
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with sweep._children_ignore_sigint():
            pool = WorkerPool(1, signal.getsignal)  # the sweep's own pool (wingflap.cosim.pool)
        got, todo = [], [([0], signal.SIGINT)]
        try:
            pool.run(lambda: todo.pop() if todo else None, lambda runs, out: got.append(out))
        finally:
            pool.terminate()
        assert got == [signal.SIG_IGN]
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored here
    finally:
        signal.signal(signal.SIGINT, before)


def _default_sigint():
    """preexec_fn of a child that must see Ctrl-C as a terminal's job does,
    however pytest was started (SIGINT ignored on entry under `&` or nohup)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupt_keeps_the_old_results_and_the_finished_runs(tmp_path, dist, sig, code):
    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("previous result set")
    # runs of 10 s at 1 ms: each takes the client ~0.1 s to write, so the signal below
    # comes while runs are still arriving (with 1 s runs a whole sweep could be in first)
    text = write(tmp_path, num=12, stop=10.0)
    child = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "wingflap.cli.main",
            "run",
            str(text),
            "--out",
            str(out),
            "--dist",
            str(dist),
            "--workers",
            "2",
            "--no-plot",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, like a terminal's job
        preexec_fn=_default_sigint,
    )
    staging = None
    deadline = time.time() + 240
    while time.time() < deadline and child.poll() is None:
        staging = next(tmp_path.glob(".out.partial-*"), None)
        if staging is not None and any(p.suffix == ".json" for p in staging.iterdir()):
            break
        time.sleep(0.05)
    assert child.poll() is None, child.communicate()
    os.killpg(child.pid, sig) if sig == signal.SIGINT else child.send_signal(sig)
    # stopping promptly is what the runs_done < 12 below shows (no timed assert: a
    # loaded machine may take long to tear the pool down, which is not a failure)
    _, err = child.communicate(timeout=300)
    assert child.returncode == code, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert "interrupted:" in err and "of 12 runs done" in err
    assert files_of(out) == {"old.txt"}  # untouched
    kept = tmp_path / "out.incomplete"
    note = json.loads((kept / "INCOMPLETE.json").read_text())
    assert note["runs_total"] == 12 and 0 < note["runs_done"] < 12
    assert note["interrupted_by"] == signal.Signals(sig).name
    assert len([p for p in kept.iterdir() if p.suffix == ".csv"]) == note["runs_done"]
    assert not list(tmp_path.glob(".out.partial-*"))


def test_ctrl_c_while_the_summary_is_written_keeps_every_run(tmp_path, dist, monkeypatch):
    """Ctrl-C after the last run but before the summary is complete: every run is kept
    (whole, in out.incomplete/, the summary's partial files left out), the old set stays,
    and the error counts all of them done."""
    from wingflap.cosim import outputs

    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("previous result set")

    def half_written(sc, results, folder, **kw):
        (folder / "summary.csv").write_text("label,")  # cut short by the Ctrl-C
        raise KeyboardInterrupt

    monkeypatch.setattr(outputs, "write_summary", half_written)
    with pytest.raises(sweep.Interrupted, match="interrupted: 3 of 3 runs done") as e:
        sweep.run_all(scenario.load(write(tmp_path, num=3), dist=dist), out, workers=1)
    assert files_of(out) == {"old.txt"}
    kept = e.value.kept
    note = json.loads((kept / "INCOMPLETE.json").read_text())
    assert note["runs_done"] == note["runs_total"] == 3 and note["missing"] == []
    assert sorted(p.suffix for p in kept.iterdir()) == [".csv"] * 3 + [".json"] * 4  # 3 runs + the note
    assert not (kept / "summary.csv").exists()


def test_exchange_falls_back_to_rename_aside(tmp_path, monkeypatch):
    """Where renameat2 cannot swap, the old folder is renamed aside, then the new one in."""
    monkeypatch.setattr(result_files, "_exchange", lambda a, b: False)
    target = tmp_path / "out"
    target.mkdir()
    (target / "a").write_text("old")
    with result_files.ResultsFolder(target) as rf:
        (rf.path / "b").write_text("new")
        rf.commit()
    assert files_of(target) == {"b"} and files_of(tmp_path) == {"out"}
