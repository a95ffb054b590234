"""The columnar result store of a sweep (Parquet, written with pyarrow as runs arrive).

Layout inside a results folder (itself a wingflap.results.files.ResultsFolder,
so the whole store appears in one rename):

    summary.parquet             one row per run, in run order: run, label, case, every
                                swept value, V_F, every metric (display units; each
                                column's unit, variable and metric in its field metadata)
    histories.parquet/          a Parquet dataset: part-NNNNN.parquet, one row group per
                                run, columns run, case, the swept values (SI), time, every
                                recorded variable (SI; unit in the field metadata)
    manifest.json               the sweep's identity: its key and every run's key
    summary.csv                 the summary for a person (same columns, units in headers)

While the sweep runs, each part's summary rows sit in ``.summary/part-NNNNN.parquet``
beside the histories part, written after it: a run is stored when its summary
part exists (what --resume trusts).  ``finish()`` merges them into
summary.parquet.  Parts are written once and never rewritten; the client holds at
most ``runs_per_part`` runs' histories.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from wingflap import units as _units
from wingflap.results import files as _files

HISTORIES = "histories.parquet"
SUMMARY = "summary.parquet"
MANIFEST = "manifest.json"
_PARTS = ".summary"


def _meta(d: dict) -> dict:
    return {k.encode(): json.dumps(v).encode() for k, v in d.items() if v is not None}


class StoreWriter:
    """Writes runs into a folder's store (see the module docstring).

    names: every recorded variable of the sweep (a run that lacks one stores NaN);
    units: name -> SI unit; swept: [(column, SI unit)]; runs_per_part: runs
    buffered before a part is written."""

    def __init__(self, folder, names: list, units: dict, swept: list, runs_per_part: int = 64):
        import pyarrow as pa
        self.folder = Path(folder)
        self.names, self.units, self.swept = list(names), dict(units), list(swept)
        self.runs_per_part = max(1, int(runs_per_part))
        (self.folder / HISTORIES).mkdir(parents=True, exist_ok=True)
        (self.folder / _PARTS).mkdir(exist_ok=True)
        fields = [pa.field("run", pa.int32()), pa.field("case", pa.string())]
        fields += [pa.field(c, pa.float64(), metadata=_meta({"unit": _unit(u)})) for c, u in self.swept]
        fields += [pa.field("time", pa.float64(), metadata=_meta({"unit": "s"}))]
        fields += [pa.field(n, pa.float64(), metadata=_meta({"unit": _unit(self.units.get(n))}))
                   for n in self.names]
        self.schema = pa.schema(fields)
        self.buffer, self.col_meta = [], {}
        self.part = len(list((self.folder / _PARTS).glob("part-*.parquet")))
        self.stored = 0

    def add(self, index: int, key: str, result, case: str, point: dict, row: dict, row_meta: dict):
        """One run: its index, key (run hash), RunResult, case label, swept SI values by
        column, summary row and the metadata of its columns ({column: {unit, ...}})."""
        self.buffer.append((index, key, result, case, point, row))
        self.col_meta.update(row_meta)
        if len(self.buffer) >= self.runs_per_part:
            self.flush()

    def flush(self):
        """Write the buffered runs as one part (histories first, then their summary rows)."""
        import pyarrow as pa
        import pyarrow.parquet as pq
        if not self.buffer:
            return
        name = f"part-{self.part:05d}.parquet"
        hist = self.folder / HISTORIES / name
        with _files.atomic_path(hist) as tmp:
            with pq.ParquetWriter(tmp, self.schema, compression="zstd") as w:
                for index, _key, r, case, point, _row in self.buffer:
                    n = len(r.time)
                    cols = [pa.array(np.full(n, index, np.int32)), pa.array([case] * n, pa.string())]
                    cols += [pa.array(np.full(n, float(point.get(c, np.nan)))) for c, _ in self.swept]
                    cols.append(pa.array(r.time))
                    for v in self.names:
                        cols.append(pa.array(r[v] if v in r.names else np.full(n, np.nan)))
                    w.write_table(pa.Table.from_arrays(cols, schema=self.schema))   # one row group per run
        rows = [dict({"run": i, "key": k}, **row) for i, k, _r, _c, _p, row in self.buffer]
        _write_rows(self.folder / _PARTS / name, rows, self.col_meta)
        self.part += 1
        self.stored += len(self.buffer)
        self.buffer = []

    def finish(self, manifest: dict, table=None) -> dict:
        """Flush, merge the summary parts into summary.parquet (run order) and write
        summary.csv and manifest.json; {"summary_parquet": path, ...} (paths in the folder).
        table: summary_table(folder) if the caller read it after the last flush."""
        import shutil
        import pyarrow.parquet as pq
        self.flush()
        table = summary_table(self.folder) if table is None else table
        with _files.atomic_path(self.folder / SUMMARY) as tmp:
            pq.write_table(table, tmp, compression="zstd")
        _write_summary_csv(self.folder / "summary.csv", table)
        _files.write_json(self.folder / MANIFEST, manifest)
        shutil.rmtree(self.folder / _PARTS)
        return {"summary_parquet": self.folder / SUMMARY, "histories_parquet": self.folder / HISTORIES,
                "summary_csv": self.folder / "summary.csv", "manifest": self.folder / MANIFEST}


def _unit(u):
    return _units.unit_label(u)


def _write_rows(path, rows: list, col_meta: dict):
    import pyarrow as pa
    import pyarrow.parquet as pq
    cols = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    arrays, fields = [], []
    for c in cols:
        vals = [r.get(c) for r in rows]
        if any(isinstance(v, str) for v in vals):
            typ = pa.string()           # labels; a metric that is None in every run stays float64 (NaN)
        elif c == "run":
            typ = pa.int32()
        else:
            typ = pa.float64()
            vals = [np.nan if v is None else float(v) for v in vals]
        arrays.append(pa.array(vals, typ))
        fields.append(pa.field(c, typ, metadata=_meta(col_meta.get(c, {})) or None))
    with _files.atomic_path(path) as tmp:
        pq.write_table(pa.Table.from_arrays(arrays, schema=pa.schema(fields)), tmp)


def summary_table(folder):
    """The summary rows of a folder's store as one pyarrow Table in run order (from
    summary.parquet, else from the parts of an unfinished store)."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    folder = Path(folder)
    if (folder / SUMMARY).is_file():
        return pq.read_table(folder / SUMMARY)
    parts = sorted((folder / _PARTS).glob("part-*.parquet"))
    if not parts:
        return pa.table({"run": pa.array([], pa.int32()), "key": pa.array([], pa.string())})
    table = pa.concat_tables([pq.read_table(p) for p in parts], promote_options="default")
    return table.take(pa.compute.sort_indices(table, [("run", "ascending")]))


def stored_runs(folder) -> dict:
    """{run key: run index} of the runs a (possibly unfinished) store holds."""
    t = summary_table(folder)
    return dict(zip(t.column("key").to_pylist(), t.column("run").to_pylist()))


def adopt(source, folder) -> int:
    """Move the finished parts of an unfinished store (source) into folder (a new
    staging folder): files are renamed, never rewritten.  A histories part whose
    summary part is missing (killed between the two) is dropped.  Returns the parts moved."""
    import os
    source, folder = Path(source), Path(folder)
    (folder / HISTORIES).mkdir(parents=True, exist_ok=True)
    (folder / _PARTS).mkdir(exist_ok=True)
    moved = 0
    for s in sorted((source / _PARTS).glob("part-*.parquet")):
        h = source / HISTORIES / s.name
        if not h.is_file():
            continue
        os.replace(h, folder / HISTORIES / s.name)
        os.replace(s, folder / _PARTS / s.name)
        moved += 1
    return moved


def headed_columns(table, skip=("key",)) -> dict:
    """{column name with its unit in brackets ("V [m/s]"): its values} of a summary
    table (pyarrow, units in the column metadata), the columns in skip left out."""
    out = {}
    for f in table.schema:
        if f.name in skip:
            continue
        unit = json.loads(f.metadata[b"unit"]) if f.metadata and b"unit" in f.metadata else None
        out[f"{f.name} [{unit}]" if unit is not None else f.name] = table.column(f.name).to_pylist()
    return out


def _write_summary_csv(path, table):
    """summary.csv: the summary with each column's unit in its header."""
    data = headed_columns(table)
    rows = [{h: (None if isinstance(v[k], float) and np.isnan(v[k]) else v[k]) for h, v in data.items()}
            for k in range(table.num_rows)]
    _files.write_table(path, rows)


# ------------------------------------------------------------------ reading

def load(folder, histories: str | None = "xarray", variables: list | None = None):
    """(summary DataFrame, histories) of a results folder's store.

    histories: "xarray" -> an xarray Dataset with dims (run, time), one variable per
    recorded name (SI, ``attrs["unit"]``), the case and swept values as coordinates
    along run; "dataframe" -> the long pandas DataFrame (one row per run and time);
    None -> not read.  variables: read only these recorded names."""
    from wingflap import extras

    extras.require("store", "pyarrow", "pandas", *(("xarray",) if histories == "xarray" else ()),
                   what="wingflap.load_results")
    import pyarrow.dataset as ds
    folder = Path(folder)
    if not (folder / HISTORIES).is_dir():
        raise FileNotFoundError(f"{folder} holds no {HISTORIES} (a sweep run with [results] store = "
                                f"\"parquet\" writes one; a small scenario writes a CSV per run)")
    table = summary_table(folder)
    summary = table.to_pandas().set_index("run")
    summary.attrs["units"] = {f.name: json.loads(f.metadata[b"unit"]) for f in table.schema
                              if f.metadata and b"unit" in f.metadata}
    if histories is None:
        return summary, None
    dataset = ds.dataset(folder / HISTORIES, format="parquet")
    schema = dataset.schema
    fixed = {"run", "case", "time"}
    swept = [f.name for f in schema if f.name not in fixed and f.metadata and b"unit" in f.metadata
             and f.name in summary.columns]
    names = [f.name for f in schema if f.name not in fixed and f.name not in swept]
    if variables is not None:
        unknown = [v for v in variables if v not in names]
        if unknown:
            raise KeyError(f"not recorded: {', '.join(unknown)}; recorded: {', '.join(names)}")
        names = list(variables)
    units = {f.name: json.loads(f.metadata[b"unit"]) for f in schema if f.metadata and b"unit" in f.metadata}
    t = dataset.to_table(columns=["run", "case", *swept, "time", *names])
    df = t.to_pandas().sort_values(["run", "time"], kind="stable").reset_index(drop=True)
    df.attrs["units"] = units
    if histories == "dataframe":
        return summary, df
    if histories != "xarray":
        raise ValueError(f"histories: expected 'xarray', 'dataframe' or None, got {histories!r}")
    import xarray as xr
    runs = np.unique(df["run"].to_numpy())
    time = np.unique(df["time"].to_numpy())
    ri = np.searchsorted(runs, df["run"].to_numpy())
    ti = np.searchsorted(time, df["time"].to_numpy())
    data = {}
    for n in names:
        a = np.full((len(runs), len(time)), np.nan)
        a[ri, ti] = df[n].to_numpy()
        data[n] = (("run", "time"), a, {"unit": units.get(n)})
    first = df.groupby("run", sort=True).first()
    coords = {"run": runs, "time": ("time", time, {"unit": "s"}),
              "case": ("run", first["case"].to_numpy())}
    for c in swept:
        coords[c] = ("run", first[c].to_numpy(), {"unit": units.get(c)})
    return summary, xr.Dataset(data, coords=coords)
