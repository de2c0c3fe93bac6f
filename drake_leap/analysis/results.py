"""A sweep's results file: rows kept as trials end, so that an interrupted sweep loses nothing.

Each row is appended to a journal beside the table (``results.parquet.journal``, JSON lines, flushed
per row) as it arrives; closing folds the journal into the table (Parquet through pandas and pyarrow,
or CSV for a ``.csv`` name), written whole to a temporary file and renamed into place. A sweep that
dies before closing leaves the journal, which the next ``--resume`` (or ``read_results``) reads too.
"""

import ast
import json
import math
import os
from pathlib import Path

import numpy as np
import pandas as pd


def journal_path(path):
    return Path(f"{path}.journal")


def _python(value):
    """A table cell as plain Python (JSON-ready): NaN and NA as None, numpy scalars and arrays unwrapped."""
    if isinstance(value, np.ndarray):
        return [_python(v) for v in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [_python(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if value is None or value is pd.NA or (isinstance(value, float) and math.isnan(value)):
        return None
    return value


def records(table: pd.DataFrame):
    """The rows of a results table as dicts of plain Python values (None where nothing was measured)."""
    return [{k: _python(v) for k, v in row.items()} for row in table.to_dict("records")]


def _listed(cell):
    """A CSV cell that holds a list (an interval: "[0.03, None]") as the list; any other as it is."""
    if isinstance(cell, str) and cell.startswith("[") and cell.endswith("]"):
        try:
            return ast.literal_eval(cell)
        except (ValueError, SyntaxError):
            return cell
    return cell


def _read_table(path):
    try:
        if str(path).endswith(".csv"):
            table = pd.read_csv(path)
            for column in table:
                if not pd.api.types.is_numeric_dtype(table[column]):
                    table[column] = table[column].map(_listed)
            return table
        return pd.read_parquet(path)
    except FileNotFoundError:
        raise ValueError(f"results {path}: no such file") from None
    except Exception as e:  # pyarrow's and pandas' own errors for a file that is not a table
        raise ValueError(f"results {path}: not a readable results table ({str(e).splitlines()[0]})") from None


def _read_journal(path):
    """Rows of a journal; a last line cut short by a crash is dropped."""
    rows = []
    try:
        lines = journal_path(path).read_text().splitlines()
    except FileNotFoundError:
        return rows
    for number, line in enumerate(lines, start=1):
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            if number < len(lines):
                raise ValueError(f"results journal {journal_path(path)}, line {number}: unreadable") from None
    return rows


LAST_COLUMNS = ("error", "worker", "scenario")  # after the summary's keys, which a failed row lacks


def _frame(rows):
    # A mapping (object_parameters, a model's parameters and intervals) is one cell of JSON text:
    # Parquet has no column type for an open set of keys. A list is of plain Python values, so that a
    # CSV cell reads back (numpy 2 writes a scalar as "np.float64(...)").
    rows = [{k: json.dumps(v, default=_python) if isinstance(v, dict) else _python(v) if isinstance(v, (list, tuple)) else v
             for k, v in row.items()} for row in rows]
    table = pd.DataFrame(rows)
    for column in table:  # a column with no value (stop_reason of trials that all ran out) is NaN, however read
        if table[column].isna().all():
            table[column] = table[column].astype(float)
    if "trial" not in table:
        return table
    table = table[[c for c in table if c not in LAST_COLUMNS] + [c for c in LAST_COLUMNS if c in table]]
    return table.sort_values("trial", kind="stable").reset_index(drop=True)


def read_results(path) -> pd.DataFrame:
    """A results table (Parquet or CSV), with any rows still in its journal; sorted by trial. What is
    not a sweep's results (a folder, a run log, a table without trials) is refused in one line."""
    if Path(path).is_dir():
        raise ValueError(f"results {path}: is a folder, not a results file (drake-leap sweep -o)")
    table = _read_table(path) if Path(path).exists() or not journal_path(path).exists() else pd.DataFrame()
    rows = records(table) + _read_journal(path)
    missing = [c for c in ("trial",) if rows and c not in rows[0]]
    if not rows or missing:
        raise ValueError(f"results {path}: not a sweep's results (drake-leap sweep -o): "
                         + ("no rows" if not rows else f"no '{missing[0]}' column"))
    return _frame(rows)


def _lock(path):
    """An exclusive lock on ``<path>.lock`` (its file descriptor), or a one-line refusal if another
    sweep holds it."""
    import fcntl

    fd = os.open(f"{path}.lock", os.O_CREAT | os.O_RDWR, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise ValueError(f"results {path}: another sweep is writing it (it holds {path}.lock)") from None
    return fd


class Results:
    """The rows of one sweep, on disk as they arrive (or in memory only, without a path).

    Args:
        path: the table to write (``.parquet``, or ``.csv``); None keeps the rows in memory.
        resume: keep the rows already in ``path`` (and its journal).
        overwrite: start afresh, removing them. Without either, an existing file is refused.

    While a sweep holds ``path`` (a lock on ``<path>.lock``) a second one is refused; anything there but a
    regular file (a link, a device, a folder) is never replaced.
    """

    def __init__(self, path=None, resume=False, overwrite=False):
        self.path, self.rows, self._journal, self._lock = path, [], None, None
        if path is None:
            return
        if os.path.islink(path) or (os.path.lexists(path) and not os.path.isfile(path)):
            raise ValueError(f"results {path}: exists and is not a regular file: refusing to replace it")
        if not Path(path).parent.is_dir():
            raise ValueError(f"results {path}: no such directory")
        self._lock = _lock(path)
        try:
            self._open(path, resume, overwrite)
        except BaseException:
            self._unlock()
            raise

    def _open(self, path, resume, overwrite):
        if overwrite and not resume:
            Path(path).unlink(missing_ok=True)
            journal_path(path).unlink(missing_ok=True)
        exists = Path(path).exists() or journal_path(path).exists()
        if exists and not resume:
            raise ValueError(f"{path} exists: --resume to complete it, --overwrite to start again")
        if exists:
            self.rows = records(read_results(path))
        if not Path(path).parent.is_dir():
            raise ValueError(f"results {path}: no such directory")
        self._journal = open(journal_path(path), "a")

    def done(self):
        """{trial number: key} of the rows kept."""
        return {row["trial"]: row["key"] for row in self.rows}

    def add(self, row):
        self.rows.append(row)
        if self._journal is not None:
            self._journal.write(json.dumps(row, default=_python) + "\n")
            self._journal.flush()

    def __del__(self):  # gone without a close, as with a process that died: the lock goes with it
        if getattr(self, "_lock", None) is not None:
            os.close(self._lock)
            self._lock = None

    def _unlock(self):
        if self._lock is not None:
            Path(f"{self.path}.lock").unlink(missing_ok=True)
            os.close(self._lock)
            self._lock = None

    def close(self) -> pd.DataFrame:
        """The table of every row kept, written to ``path`` (the journal folded in and removed)."""
        try:
            return self._close()
        finally:
            self._unlock()

    def _close(self) -> pd.DataFrame:
        table = _frame(self.rows)
        if self._journal is None:
            return table
        self._journal.close()
        self._journal = None
        if not self.rows:  # nothing ran (a scheduler not found, Ctrl-C at once): leave no file behind
            journal_path(self.path).unlink(missing_ok=True)
            return table
        temporary = Path(f"{self.path}.tmp")
        if str(self.path).endswith(".csv"):
            table.to_csv(temporary, index=False)
        else:
            table.to_parquet(temporary, index=False)
        os.replace(temporary, self.path)
        journal_path(self.path).unlink(missing_ok=True)
        return table
