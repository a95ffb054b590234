"""--resume: a sweep stopped part-way continues to the result of an uninterrupted one.

Oracle: the same sweep run without interruption into another folder; the stored
runs of the first attempt are not run again (counted), and a changed scenario is refused."""

from __future__ import annotations

import os
import signal

import numpy as np
import pytest

pytest.importorskip("pyarrow")

from sweep_text import text  # noqa: E402

import wingflap  # noqa: E402
from wingflap.cosim import master, outputs, sweep  # noqa: E402
from wingflap.cosim import scenario as S  # noqa: E402


@pytest.fixture(scope="module")
def dist(native_dist):
    return native_dist(["WingFlap", "VelocityFeedback", "Disturbance"])


def _load(tmp_path, dist, body=None):
    p = tmp_path / "s.toml"
    p.write_text(body or text())
    return S.load(p, dist=dist)


def _same_store(a, b):
    sa, ha = wingflap.load_results(a)
    sb, hb = wingflap.load_results(b)
    assert sa.equals(sb)
    assert set(ha.data_vars) == set(hb.data_vars)
    for n in ha.data_vars:
        assert np.array_equal(ha[n].to_numpy(), hb[n].to_numpy(), equal_nan=True), n


def _stopped(sc, out, plot=False):
    """Run the sweep into out, which must be interrupted: -> (the Interrupted, the kept folder)."""
    with pytest.raises(sweep.Interrupted) as e:
        sweep.run_all(sc, out, workers=1, plot=plot)
    assert "--resume" in str(e.value)
    kept = out.parent / f"{out.name}.incomplete"
    assert kept.is_dir() and not out.exists()
    return e.value, kept


def _counted_runs(monkeypatch) -> list:
    """The labels master.run runs from now on."""
    ran = []
    real_run = master.run
    monkeypatch.setattr(master, "run", lambda v, **k: (ran.append(v.label), real_run(v, **k))[1])
    return ran


def test_resume_after_ctrl_c_equals_an_uninterrupted_sweep(tmp_path, dist, monkeypatch):
    sc = _load(tmp_path, dist)
    whole = tmp_path / "whole"
    sweep.run_all(sc, whole, workers=1, plot=False)

    out = tmp_path / "store_test"
    calls = {"n": 0}
    real_row = outputs.store_row

    def stop_at_5(*a, **k):
        calls["n"] += 1
        if calls["n"] == 6:
            raise KeyboardInterrupt
        return real_row(*a, **k)

    monkeypatch.setattr(outputs, "store_row", stop_at_5)
    stop, kept = _stopped(sc, out)
    assert stop.done == 5
    monkeypatch.setattr(outputs, "store_row", real_row)

    ran = _counted_runs(monkeypatch)
    summary = sweep.run_all(sc, out, workers=1, plot=False, resume=True)
    assert len(ran) == 7 and summary.n_runs == 12  # the 5 stored runs were not run again
    assert not kept.exists()
    _same_store(out, whole)


def test_ctrl_c_while_the_figures_are_drawn_keeps_every_run(tmp_path, dist, monkeypatch):
    """Ctrl-C or SIGTERM after the last run, while the sweep's figures are drawn (seconds,
    for a big sweep): every run is kept for --resume, which runs none again and gives the
    store of an uninterrupted sweep (the figures used to be drawn after the parts were
    merged, when an interrupt discarded the whole store)."""
    sc = _load(tmp_path, dist)
    assert sc.sweep is not None and len(sc.sweep.points) > 1  # so the figures are drawn
    whole = tmp_path / "whole"
    sweep.run_all(sc, whole, workers=1, plot=False)

    def interrupt(*a, **k):  # SIGTERM's exception: a KeyboardInterrupt escaping would stop pytest
        raise sweep.Terminated

    out = tmp_path / "store_test"
    with monkeypatch.context() as m:
        m.setattr(outputs, "sweep_figures", interrupt)
        stop, kept = _stopped(sc, out, plot=True)
    assert stop.done == 12

    ran = _counted_runs(monkeypatch)
    summary = sweep.run_all(sc, out, workers=1, plot=True, resume=True)
    assert ran == [] and summary.n_runs == 12 and not kept.exists()
    assert any(str(p).endswith(".png") for p in summary.files.values())
    _same_store(out, whole)


def test_resume_after_the_client_was_killed(tmp_path, dist):
    """A client killed outright (SIGKILL) leaves its staging folder; --resume takes it."""
    import subprocess
    import sys

    sc_file = tmp_path / "s.toml"
    sc_file.write_text(text().replace("stop = 0.1", "stop = 1.0"))
    out = tmp_path / "store_test"
    code = f"""
import os, signal
from wingflap.cosim import scenario as S, sweep, outputs
sc = S.load({str(sc_file)!r}, dist={str(dist)!r})
real = outputs.store_row
n = [0]
def row(*a, **k):
    n[0] += 1
    if n[0] == 8:
        os.kill(os.getpid(), signal.SIGKILL)
    return real(*a, **k)
outputs.store_row = row
import wingflap.results.store as st
st.StoreWriter.__init__.__defaults__ = (3,)      # parts of 3 runs: two parts stored before the kill
sweep.run_all(sc, {str(out)!r}, workers=1, plot=False)
"""
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert p.returncode == -signal.SIGKILL, p.stderr
    staged = list(tmp_path.glob(".store_test.partial-*"))
    assert len(staged) == 1
    sc = S.load(sc_file, dist=dist)
    summary = sweep.run_all(sc, out, workers=1, plot=False, resume=True)
    assert summary.n_runs == 12 and not staged[0].exists()
    whole = tmp_path / "whole"
    sweep.run_all(sc, whole, workers=1, plot=False)
    _same_store(out, whole)


def test_a_changed_scenario_is_refused(tmp_path, dist, monkeypatch):
    sc = _load(tmp_path, dist)
    out = tmp_path / "store_test"
    real_row = outputs.store_row
    calls = {"n": 0}

    def stop_at_3(*a, **k):
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt
        return real_row(*a, **k)

    monkeypatch.setattr(outputs, "store_row", stop_at_3)
    with pytest.raises(sweep.Interrupted):
        sweep.run_all(sc, out, workers=1, plot=False)
    monkeypatch.setattr(outputs, "store_row", real_row)
    changed = _load(tmp_path, dist, text().replace("g_h = 15.0", "g_h = 16.0"))
    with pytest.raises(S.ScenarioError, match=r"--resume: .*different scenario or FMUs"):
        sweep.run_all(changed, out, workers=1, plot=False, resume=True)
    assert (tmp_path / "store_test.incomplete").is_dir()  # kept, for the right scenario


def test_cli_resume(tmp_path, dist, capsys):
    from wingflap.cli import run as run_cli

    p = tmp_path / "s.toml"
    p.write_text(text())
    out = tmp_path / "o"
    assert (
        run_cli.main([str(p), "--out", str(out), "--dist", str(dist), "--workers", "1", "--no-plot", "--resume"]) == 0
    )
    printed = capsys.readouterr().out
    assert "12 run(s)" in printed and "... and" not in printed.splitlines()[1]


def test_a_lost_dask_worker_is_retried_without_duplicates(tmp_path, dist, monkeypatch):
    distributed = pytest.importorskip("distributed")
    sc = _load(tmp_path, dist, text().replace("stop = 0.1", "stop = 4.0"))
    whole = tmp_path / "whole"
    sweep.run_all(sc, whole, workers=1, plot=False)
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        pids = list(client.run(os.getpid).values())
        real_row = outputs.store_row
        killed = []

        def kill_one(*a, **k):
            if not killed:
                os.kill(pids[0], signal.SIGKILL)  # a worker dies with its batch
                killed.append(pids[0])
            return real_row(*a, **k)

        monkeypatch.setattr(outputs, "store_row", kill_one)
        out = tmp_path / "dask"
        summary = sweep.run_all(sc, out, scheduler=client, plot=False)
    assert killed and summary.n_runs == 12
    s, _ = wingflap.load_results(out, histories=None)
    assert list(s.index) == list(range(12))  # every run once
    _same_store(out, whole)
