"""The results of a study on disk, safe against crashes.

``points.jsonl`` holds one line per finished run (a point of the design on one base scenario),
appended and synced as the run finishes, so nothing finished is lost when the process or the
machine dies. ``results.parquet`` holds the same rows as one table (pyarrow), rewritten by rename
every few seconds and at the end; a crash between two rewrites leaves the previous table whole, and
the next start (or ``study-report``) rebuilds it from the journal. A rerun reads the journal to skip
what is done.

A row is identified by its point and base scenario; two rows of one scenario hash (two points that
give the same scenario) share one run but both are in the table. A line cut off by a kill during a
write is cut from the journal when the table is next opened (it was never a finished run).
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import OutputError

JOURNAL = "points.jsonl"
TABLE = "results.parquet"
DONE = ("complete", "failed")  # runs a rerun skips; "lost" (a worker died, the run was cut off) runs again


def _clean(value):
    """JSON-safe: non-finite floats become null (strict JSON), NumPy scalars plain numbers."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def read_journal(path: Path, heal: bool = False) -> tuple[list[dict], int]:
    """The rows of a journal and how many of its lines could not be read. With ``heal``, a last line
    without its newline (a write cut off by a kill) is cut from the file, so that the next row starts
    on a line of its own."""
    if not path.exists():
        return [], 0
    data = path.read_bytes()
    if heal and data and not data.endswith(b"\n"):
        keep = data.rfind(b"\n") + 1
        with path.open("r+b") as fh:
            fh.truncate(keep)
        data = data[:keep]
    rows, damaged = [], 0
    for line in data.decode("utf-8", errors="replace").splitlines():
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            damaged += 1
            continue
        if isinstance(row, dict) and "hash" in row:
            rows.append(row)
        else:
            damaged += 1
    return rows, damaged


def latest_rows(rows: list[dict]) -> list[dict]:
    """Every (point, scenario)'s latest row, in the order of their first appearance."""
    latest: dict = {}
    for r in rows:
        latest[(r.get("point"), r.get("scenario"))] = r
    return list(latest.values())


def rows_frame(rows: list[dict]) -> pd.DataFrame:
    return pd.DataFrame(latest_rows(rows)) if rows else pd.DataFrame()


class StudyTable:
    """The table of one study folder.

    Args:
        folder: the study's output folder (created).
        rewrite_every_s: the shortest time between two rewrites of results.parquet.
        retry_failed: failed runs count as not done (a rerun runs them again).
    """

    def __init__(self, folder: Path, rewrite_every_s: float = 2.0, retry_failed: bool = False):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.journal = self.folder / JOURNAL
        self.path = self.folder / TABLE
        self.rewrite_every_s = rewrite_every_s
        self.done_statuses = ("complete",) if retry_failed else DONE
        try:
            self._rows, self.damaged_lines = read_journal(self.journal, heal=True)
            self._fh = self.journal.open("a")
        except OSError as exc:
            raise OutputError(f"{self.journal}: the study's journal cannot be used: {exc.strerror or exc}") from None
        self._latest = {(r.get("point"), r.get("scenario")): r for r in self._rows}
        self._last_write = 0.0

    def row_of(self, point, scenario: str) -> dict | None:
        """The latest row of ``point`` on base ``scenario`` (None: none yet)."""
        return self._latest.get((point, scenario))

    def done(self) -> dict[str, dict]:
        """The finished runs by scenario hash (the latest row of each)."""
        return {r["hash"]: r for r in self._rows if r.get("status") in self.done_statuses}

    def append(self, row: dict) -> None:
        """Record one finished run: on disk at once, in the table within ``rewrite_every_s``."""
        row = {k: _clean(v) for k, v in row.items()}
        self._fh.write(json.dumps(row) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self._rows.append(row)
        self._latest[(row.get("point"), row.get("scenario"))] = row
        if time.monotonic() - self._last_write >= self.rewrite_every_s:
            self.write()

    def frame(self) -> pd.DataFrame:
        """Every (point, scenario)'s latest row (kept up to date by ``append``: ``latest_rows`` of them)."""
        return pd.DataFrame(list(self._latest.values())) if self._latest else pd.DataFrame()

    def write(self) -> Path:
        """Rewrite results.parquet from the rows (by rename: never half a table)."""
        write_table(self.frame(), self.path)
        self._last_write = time.monotonic()
        return self.path

    def close(self) -> None:
        if not self._fh.closed:
            self.write()
            self._fh.close()

    def __enter__(self) -> StudyTable:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def write_table(frame: pd.DataFrame, path: Path) -> None:
    """The table to ``path`` by rename (never half a table). Raises OutputError if it cannot be written."""
    tmp = path.with_suffix(".parquet.tmp")
    try:
        frame.to_parquet(tmp, index=False)
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise OutputError(f"{path}: the study's table cannot be written: {exc.strerror or exc}") from None


def read_study_rows(folder: Path) -> tuple[pd.DataFrame, str]:
    """A study folder's table for reading (``study-report``): from the journal, which a killed study
    leaves ahead of results.parquet, else from results.parquet. Returns (table, note): the note says
    where the rows came from when that is not the plain table, or what was damaged."""
    folder = Path(folder)
    try:
        rows, damaged = read_journal(folder / JOURNAL)
    except OSError as exc:
        raise OutputError(f"{folder / JOURNAL}: the study's journal cannot be read: {exc.strerror or exc}") from None
    note = f"{damaged} damaged line(s) of {JOURNAL} skipped" if damaged else ""
    if rows:
        return rows_frame(rows), note
    parquet = folder / TABLE
    if parquet.exists():
        try:
            return pd.read_parquet(parquet), note
        except Exception as exc:  # noqa: BLE001 - pyarrow raises several types for a damaged file
            return pd.DataFrame(), f"{parquet} cannot be read ({type(exc).__name__}) and {JOURNAL} holds no rows"
    return pd.DataFrame(), note
