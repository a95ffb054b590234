"""The Parquet store of a sweep: summary.parquet, histories.parquet, load_results.

Oracle: the same sweep run in memory (wingflap.cosim.sweep.run_all without a folder,
serially): the stored histories must be its arrays bit for bit (every record_interval-th
point: numpy slicing), the summary its metrics; files read back with pyarrow itself."""

from __future__ import annotations

import json

import numpy as np
import pytest

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")

from sweep_text import text  # noqa: E402

import wingflap  # noqa: E402
from wingflap.cosim import scenario as S  # noqa: E402
from wingflap.cosim import sweep  # noqa: E402


@pytest.fixture(scope="module")
def dist(native_dist):
    return native_dist(["WingFlap", "VelocityFeedback", "Disturbance"])


@pytest.fixture(scope="module")
def sc(tmp_path_factory, dist):
    p = tmp_path_factory.mktemp("store") / "s.toml"
    p.write_text(text())
    return S.load(p, dist=dist)


@pytest.fixture(scope="module")
def memory(sc):
    return sweep.run_all(sc, None, workers=1)


@pytest.fixture(scope="module")
def stored(sc, tmp_path_factory):
    out = tmp_path_factory.mktemp("out") / "store_test"
    summary = sweep.run_all(sc, out, workers=2)
    return out, summary


def test_the_folder_is_the_store_and_nothing_else(stored):
    out, summary = stored
    assert sorted(p.name for p in out.iterdir()) == [
        "histories.parquet",
        "manifest.json",
        "store_test_map.png",
        "summary.csv",
        "summary.parquet",
    ]
    assert not list(out.parent.glob(".store_test.partial-*")) and not (out.parent / "store_test.incomplete").exists()
    assert summary.n_runs == 12 and summary.store == out


def test_histories_are_the_runs_bit_for_bit(stored, memory):
    out, _ = stored
    summary, h = wingflap.load_results(out)
    assert h.sizes == {"run": 12, "time": 51}
    for i, r in enumerate(memory.results):
        assert np.array_equal(h["time"].to_numpy(), r.time)
        for n in r.names:
            assert np.array_equal(h[n].isel(run=i).to_numpy(), r[n]), (i, n)
        assert h["case"].values[i] == r.scenario["case"]
    # one row group per run, run id and swept values as columns, units in the field metadata
    files = sorted((out / "histories.parquet").glob("*.parquet"))
    f = pq.ParquetFile(files[0])
    assert f.metadata.num_row_groups == len(f.read(columns=["run"]).column("run").unique())
    schema = f.schema_arrow
    assert {"run", "case", "V", "P_m", "time", "plant.h"} <= set(schema.names)
    assert json.loads(schema.field("plant.alpha").metadata[b"unit"]) == "rad"
    assert json.loads(schema.field("P_m").metadata[b"unit"]) == "N/m"


def test_summary_has_every_swept_value_and_metric(stored, memory, sc):
    out, _ = stored
    t = pq.read_table(out / "summary.parquet")
    assert t.column("run").to_pylist() == list(range(12))
    for i, r in enumerate(memory.results):
        p = r.scenario["fmus"]
        assert t.column("V")[i].as_py() == p["plant"]["parameters"]["V"]
        assert t.column("P_m")[i].as_py() == p["load"]["parameters"]["P_m"]
        for q in ("plant.h", "plant.alpha", "plant.u"):
            m = r.metrics["variables"][q]
            assert t.column(f"peak |{q}|")[i].as_py() == m["peak"]
            assert t.column(f"tail ratio of {q}")[i].as_py() == m["tail_ratio"]
    meta = t.schema.field("peak |plant.alpha|").metadata
    assert json.loads(meta[b"unit"]) == "rad" and json.loads(meta[b"variable"]) == "plant.alpha"
    assert json.loads(meta[b"metric"]) == "peak"
    df, long = wingflap.load_results(out, histories="dataframe")
    assert len(long) == 12 * 51 and list(df.index) == list(range(12))
    assert df.attrs["units"]["V"] == "m/s"


def test_record_interval_keeps_every_nth_point(sc, memory, tmp_path):
    thin = S.load(
        _write(tmp_path, text().replace('store = "parquet"', 'store = "parquet"\nrecord_interval = 5')),
        dist=sc.fmus["plant"].path.parent,
    )
    out = tmp_path / "thin"
    sweep.run_all(thin, out, workers=1, plot=False)
    _, h = wingflap.load_results(out)
    r = memory.results[3]
    assert np.array_equal(h["time"].to_numpy(), r.time[::5])
    assert np.array_equal(h["plant.h"].isel(run=3).to_numpy(), r["plant.h"][::5])
    # the metrics still use every point
    t = pq.read_table(out / "summary.parquet")
    assert t.column("peak |plant.h|")[3].as_py() == r.metrics["variables"]["plant.h"]["peak"]
    # a time: one point per 10 ms of the 2 ms grid
    thin = S.load(
        _write(tmp_path, text().replace('store = "parquet"', 'store = "parquet"\nrecord_interval = "10 ms"')),
        dist=sc.fmus["plant"].path.parent,
    )
    sweep.run_all(thin, out, workers=1, plot=False)
    _, h = wingflap.load_results(out)
    assert np.array_equal(h["time"].to_numpy(), r.time[::5])


def test_a_small_scenario_keeps_its_csv_files(sc, tmp_path):
    small = S.load(
        _write(tmp_path, text().replace('store = "parquet"', 'store = "auto"')), dist=sc.fmus["plant"].path.parent
    )
    out = tmp_path / "small"
    sweep.run_all(small, out, workers=1, plot=False)
    assert len(list(out.glob("*_V_*.csv"))) == 12 and not (out / "histories.parquet").exists()
    with pytest.raises(FileNotFoundError, match="holds no histories.parquet"):
        wingflap.load_results(out)


def _write(tmp_path, body, name="s.toml"):
    p = tmp_path / name
    p.write_text(body)
    return p


def test_three_parameters_give_a_pair_plot_and_the_terminal_no_unit_1(sc, tmp_path, capsys):
    import re

    from wingflap.cli import run as run_cli

    body = text(
        name="pairs",
        sweep="""
[results]
store = "parquet"
[plot]
variables = ["plant.x[4]", "plant.alpha"]
labels = { "plant.x[4]" = "h/b" }
[sweep]
design = "sobol"
samples = 8
[sweep.parameters]
V = { from = "0.8 V_F", to = "1.0 V_F" }
"load.P_m" = { from = "0.5 lbf/ft", to = "1 lbf/ft", label = "P_m" }
zeta_beta = { from = 0.01, to = 0.03 }
""",
    ).replace('record = ["plant.h", "plant.alpha", "plant.u"]', 'record = ["plant.x[4]", "plant.alpha", "plant.u"]')
    p = _write(tmp_path, body, "pairs.toml")
    out = tmp_path / "pairs"
    assert run_cli.main([str(p), "--out", str(out), "--dist", str(sc.fmus["plant"].path.parent), "--workers", "1"]) == 0
    assert (out / "pairs_pairs.png").is_file()
    printed = capsys.readouterr().out
    # a dimensionless value is printed without a unit (issue 19): "peak |h/b| = 0.00248"
    values = re.findall(r"peak \|h/b\| = (\S+)( \S+)?  ", printed)
    assert values and all(u == "" for _, u in values), printed
    cols = pq.read_table(out / "summary.parquet").column_names
    assert {"V", "P_m", "zeta_beta", "peak |h/b|", "tail ratio of h/b"} <= set(cols)
