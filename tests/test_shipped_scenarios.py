"""Every shipped scenario (one per paper figure) loads and runs (short --stop), and a few
carry the behaviour their figure shows (growth above V_F, who stabilises what)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from wingflap.cli import run as run_cli
from wingflap.cosim import scenario as S
from wingflap.cosim import sweep
from wingflap.paths import SCENARIOS

FILES = sorted(SCENARIOS.glob("*.toml"))


def test_one_scenario_per_figure():
    figs = sorted(int(p.name[3:5]) for p in FILES if p.name.startswith("fig"))
    assert figs == list(range(2, 14))
    assert {"study_gust_clearance.toml", "study_digital_map.toml"} <= {p.name for p in FILES}


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_shipped_scenario_runs(path, dist, tmp_path):
    out = tmp_path / "out"
    # a study's swept sample periods (up to 25 ms) must divide the run: 0.1 s
    stop, workers = ("0.1", "2") if path.name.startswith("study_") else ("0.02", "1")
    rc = run_cli.main([str(path), "--stop", stop, "--out", str(out), "--dist", str(dist), "--workers", workers])
    assert rc == 0
    sc = S.load(path, dist=dist, stop=float(stop))
    if sweep.uses_store(sc):  # a study: the Parquet store, one summary row per run, and its map
        import wingflap

        rows, _ = wingflap.load_results(out, histories=None)
        assert len(rows) == len(sc.variants()) and (out / f"{sc.name}_map.png").exists()
        return
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary["runs"]) == len(sc.variants())
    for run in summary["runs"]:
        assert Path(run["files"]["csv"]).exists()
    if len(sc.variants()) > 1:
        assert (out / f"{sc.name}.png").exists()
    if sc.V_F is not None:  # every speed is a fraction of our computed V_F
        assert 120 < sc.V_F < 140


def _peaks(path, dist, stop, var):
    sc = S.load(SCENARIOS / path, dist=dist, stop=stop)
    res = sweep.run_all(sc, None, workers=1).results
    return {r.label: r.metrics["variables"][var] for r in res}


def test_fig03_open_loop_above_flutter_grows(dist):
    m = _peaks("fig03_step_pulse_open_loop.toml", dist, 3.0, "plant.alpha")[""]
    assert m["tail_ratio"] > 0.99 and m["t_peak"] > 2.5


def test_fig12_mbb_stabilises_where_flc_does_not(dist):
    m = _peaks("fig12_mbb_vs_flc.toml", dist, 3.0, "plant.alpha")
    assert m["FLC"]["tail_ratio"] > 0.99  # still growing at the end
    assert m["MBB"]["tail_ratio"] < 0.5
    assert m["MBB"]["peak"] < m["FLC"]["peak"]


def test_fig11_lqr_above_flutter_decays(dist):
    m = _peaks("fig11_lqr_flutter_speed.toml", dist, 3.0, "plant.alpha")
    assert m["LQR, V = 1.0219 V_F"]["decay_time"] is not None
    assert m["uncontrolled, V = V_F"]["tail_ratio"] > 0.8
