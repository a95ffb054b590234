"""Result files: a results folder that holds one complete result set or the
previous one, and the files in it (CSV, JSON, summary tables).

* Every file is written into a temporary file beside its name, then renamed
  onto it; it gets the permissions the umask gives (0644 under umask 022),
  like any file the user creates.
* A run or sweep writes into a staging folder beside its target
  (``.NAME.partial-PID``) and :meth:`ResultsFolder.commit` puts it in place in
  one rename (Linux ``renameat2(RENAME_EXCHANGE)`` swaps it with the previous
  folder, which is then deleted; where the file system cannot swap, the old
  folder is renamed aside first).  A reader sees the old set or the new one,
  never a mix, and a rerun with fewer variants leaves no old file behind.
* An interrupted run keeps what finished in ``NAME.incomplete/`` with an
  ``INCOMPLETE.json`` saying how many runs of how many are there; the target
  folder is untouched.

Units (the policy of wingflap.units.display): time-history CSVs and run JSONs
are SI with the unit in every column header; summary tables show each variable
in its display unit, written in the column header.
"""
from __future__ import annotations

import csv
import ctypes
import io
import json
import math
import os
import shutil
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from wingflap import units as _units


class ResultsError(OSError):
    """The results folder cannot be used; the message says why, in one line."""


# ------------------------------------------------------------- atomic files

@contextmanager
def atomic_path(path):
    """Yield a temporary path next to ``path``; on success move it onto ``path``.

    The temporary file is created with mode 0666 minus the umask (as open()
    would), not mkstemp's 0600."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    for k in range(1000):
        tmp = path.parent / f".{path.name}.{os.getpid()}.{k}.tmp"
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            break
        except FileExistsError:
            continue
    else:
        raise ResultsError(f"cannot create a temporary file beside {path}")
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def write_text(path, text: str) -> Path:
    with atomic_path(path) as tmp:
        Path(tmp).write_text(text)
    return Path(path)


def column(name: str, unit: str | None) -> str:
    """A column header with its unit: 'plant.alpha [rad]'."""
    return f"{name} [{_units.unit_label(unit)}]"


def split_column(header: str) -> tuple:
    """'plant.alpha [rad]' -> ('plant.alpha', 'rad'); no unit -> (header, None)."""
    if header.endswith("]") and " [" in header:
        name, _, unit = header[:-1].rpartition(" [")
        return name, (None if unit == "1" else unit)
    return header, None


def write_csv(path, time: np.ndarray, names: list, data: np.ndarray, units: dict | None = None,
              fmt: str = "%.10g") -> Path:
    """Time first, then one column per name; header names quoted, with their SI unit."""
    units = units or {}
    with atomic_path(path) as tmp:
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f, quoting=csv.QUOTE_ALL)
            w.writerow([column("time", "s")] + [column(n, units.get(n)) for n in names])
            block = np.column_stack([time, data])
            np.savetxt(f, block, fmt=fmt, delimiter=",")
    return Path(path)


def read_csv(path):
    """(time, names, data) from write_csv's format (names without their units)."""
    with open(path, newline="") as f:
        header = next(csv.reader(f))
        block = np.loadtxt(f, delimiter=",", ndmin=2)
    return block[:, 0], [split_column(h)[0] for h in header[1:]], block[:, 1:]


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        x = float(x)
        return x if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, Path):
        return str(x)
    return x


def write_json(path, obj) -> Path:
    return write_text(path, json.dumps(_jsonable(obj), indent=2) + "\n")


def write_table(path, rows: list) -> Path:
    """Rows of dicts -> CSV (columns: union of keys, in first-seen order)."""
    cols = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, quoting=csv.QUOTE_NONNUMERIC)
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in cols})
    return write_text(path, buf.getvalue())


# ------------------------------------------------------------ summary rows

METRIC_UNITS = {"peak": "same", "rms": "same", "decay_time": "s", "tail_ratio": "1",
                "t_peak": "s", "final": "same"}
# Summary columns are named as the plots label them: the words of the metric around the
# variable's [plot] label; the CSV header adds " [unit]", Parquet keeps the unit, the
# variable and the metric in the field's metadata (what programs should read).
METRIC_NAMES = {"peak": "peak |{}|", "rms": "rms {}", "decay_time": "decay time of {}",
                "tail_ratio": "tail ratio of {}", "t_peak": "time of peak |{}|", "final": "final |{}|"}
SUMMARY_METRICS = ("peak", "rms", "decay_time", "tail_ratio")


def metric_column(metric: str, label: str) -> str:
    """'peak |h/b|': a summary column as the plots label it (no unit)."""
    return METRIC_NAMES[metric].format(label)


def summary_row(result, variables: list | None = None, shown: dict | None = None,
                swept: list | None = None, labels: dict | None = None,
                metrics: tuple = SUMMARY_METRICS) -> tuple:
    """(row, meta): one flat row of the summary table and its columns' metadata
    ({column: {"unit", "variable", "metric"}}).  Columns: label, case, every swept
    value (SI; swept: [(name, label, SI unit)]), V_F, the metrics of ``variables``
    in display units (``shown``: name -> unit, the scenario's [plot] units; labels:
    name -> its [plot] label), peak |u| and the control energy.  ``headed(row, meta)``
    gives the row with the units in the column names (summary.csv)."""
    s, shown, labels = result.scenario, shown or {}, labels or {}
    row = {"label": result.label, "case": s.get("case", "")}
    meta = {}
    point = (s.get("sweep") or {}).get("point") or {}
    for name, lab, unit in swept or []:
        if name in point:
            row[lab] = point[name]["value"]
            meta[lab] = {"unit": _units.unit_label(unit), "variable": name, "text": point[name]["text"]}
    if s.get("V_F_m_s"):
        row["V_F"] = s["V_F_m_s"]
        meta["V_F"] = {"unit": "m/s"}
    for n in variables or result.names:
        m = result.metrics["variables"].get(n)
        if not m:
            continue
        factor, label = _units.display(result.units.get(n), shown.get(n))
        for k in metrics:
            col = metric_column(k, labels.get(n, n))
            same = METRIC_UNITS[k] == "same"
            row[col] = None if m[k] is None else (factor * m[k] if same else m[k])
            meta[col] = {"unit": label if same else METRIC_UNITS[k], "variable": n, "metric": k}
    c = result.metrics.get("control")
    if c:
        v = c["variable"]
        factor, label = _units.display(result.units.get(v), shown.get(v))
        lab = labels.get(v, split_name_var(v))
        row[f"peak |{lab}|"] = factor * c["peak_u"]
        meta[f"peak |{lab}|"] = {"unit": label, "variable": v, "metric": "peak_u"}
        row[f"control energy of {lab}"] = factor ** 2 * c["control_energy"]
        meta[f"control energy of {lab}"] = {"unit": f"({label})2.s", "variable": v, "metric": "control_energy"}
    return row, meta


def split_name_var(q: str) -> str:
    """'plant.u' -> 'u' (the control's short name in column labels)."""
    return q.partition(".")[2] or q


def headed(row: dict, meta: dict) -> dict:
    """The row with each column's unit in its name: 'peak |h/b| [1]', 'V [m/s]'."""
    return {(f"{k} [{meta[k]['unit']}]" if k in meta and "unit" in meta[k] else k): v for k, v in row.items()}


# ------------------------------------------------------------ results folder

_AT_FDCWD = -100
_RENAME_EXCHANGE = 2


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux renameat2); False where not supported."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        f = libc.renameat2
    except (OSError, AttributeError):
        return False
    f.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    return f(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0


class ResultsFolder:
    """The folder a run or sweep writes into (see the module docstring).

    with ResultsFolder(out) as rf:      # refuses a target that is a file, at once
        ... write files into rf.path ...
        rf.commit()                     # target := the staging folder, in one rename
    Leaving the block without commit() discards the staging folder, unless
    keep_incomplete() kept it.
    """

    def __init__(self, target):
        self.target = Path(target)
        if self.target.exists() and not self.target.is_dir():
            raise ResultsError(f"--out {self.target} is a file, not a folder: give a folder to write the results in")
        self.path = self.target.parent / f".{self.target.name}.partial-{os.getpid()}"
        self.done = False

    def __enter__(self):
        try:
            if self.path.exists():
                shutil.rmtree(self.path)
            self.path.mkdir(parents=True)
        except OSError as e:
            raise ResultsError(f"cannot write results next to {self.target}: {e.strerror}") from None
        return self

    def __exit__(self, *exc):
        if not self.done:
            shutil.rmtree(self.path, ignore_errors=True)
        return False

    def commit(self) -> Path:
        """Put the staging folder in place of the target (the old set is deleted)."""
        if self.target.is_dir():
            if _exchange(self.path, self.target):
                shutil.rmtree(self.path, ignore_errors=True)     # now holds the old set
            else:
                old = self.target.parent / f".{self.target.name}.old-{os.getpid()}"
                os.rename(self.target, old)
                os.rename(self.path, self.target)
                shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(self.path, self.target)
        self.done = True
        return self.target

    def keep_incomplete(self, note: dict) -> Path:
        """Keep what finished in NAME.incomplete/ (replacing an older one), marked with
        INCOMPLETE.json; the target is left as it was."""
        kept = self.target.parent / f"{self.target.name}.incomplete"
        write_json(self.path / "INCOMPLETE.json", note)
        if kept.exists():
            shutil.rmtree(kept)
        os.rename(self.path, kept)
        self.done = True
        return kept
