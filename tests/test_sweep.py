"""Sweeps: identical numbers serial / local processes / a real Dask cluster; summary files."""
from __future__ import annotations

import csv

import numpy as np
import pytest

from wingflap import scenario as S
from wingflap import sweep

TEXT = """
name = "sweep_test"
record = ["plant.h", "plant.alpha", "plant.u"]
[master]
stop = 0.1
step = 0.002
[parameters]
zeta_beta = 0.02
[fmu.plant]
fmu = "WingFlap"
[fmu.ctrl]
fmu = "VelocityFeedback"
parameters = { g_h = 15.0, g_alpha = 15.0 }
[fmu.load]
fmu = "Disturbance"
parameters = { kind = 2, P_m = "1 lbf/ft" }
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
[[case]]
label = "open"
remove = ["ctrl"]
[[case]]
label = "closed"
[sweep]
parameter = "V"
values = ["0.8 V_F", "0.9 V_F", "1.02 V_F"]
"""


@pytest.fixture(scope="module")
def sc(tmp_path_factory, dist):
    p = tmp_path_factory.mktemp("sweep") / "s.toml"
    p.write_text(TEXT)
    return S.load(p, dist=dist)


@pytest.fixture(scope="module")
def serial(sc):
    return sweep.run_all(sc, None, workers=1)


def _same(a, b):
    assert [r.label for r in a.results] == [r.label for r in b.results]
    for x, y in zip(a.results, b.results):
        assert x.names == y.names
        assert np.array_equal(x.time, y.time) and np.array_equal(x.data, y.data), x.label
        assert x.metrics == y.metrics


def test_serial_runs_are_the_variants(serial, sc):
    labels = [r.label for r in serial.results]
    assert labels == [f"{c}, V = {v} V_F" for c in ("open", "closed") for v in ("0.8", "0.9", "1.02")]
    V = [r.scenario["fmus"]["plant"]["parameters"]["V"] / sc.V_F for r in serial.results]
    assert V == pytest.approx([0.8, 0.9, 1.02] * 2)
    # the swept speed changes the response, the control changes it too
    peaks = [r.metrics["variables"]["plant.h"]["peak"] for r in serial.results]
    assert len(set(peaks)) == 6


def test_processes_give_identical_results(sc, serial, tmp_path):
    out = tmp_path / "proc"
    _same(serial, sweep.run_all(sc, out, workers=2))
    rows = list(csv.DictReader(open(out / "summary.csv")))
    assert len(rows) == 6 and rows[0]["label"] == "open, V = 0.8 V_F"
    assert float(rows[0]["plant.h:peak"]) == pytest.approx(serial.results[0].metrics["variables"]["plant.h"]["peak"])
    assert (out / "sweep_test.png").exists() and (out / "sweep_test_sweep.png").exists()
    assert len(list(out.glob("0*_*.csv"))) == 6


def test_dask_cluster_gives_identical_results(sc, serial):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        _same(serial, sweep.run_all(sc, None, scheduler=cluster.scheduler_address))
