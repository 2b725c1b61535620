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

Every row carries the study's stamp (``study_id``: a digest of the study's name and fingerprint, from
the folder's ``study.json``): a line copied in from another study, or from another design of this one,
is not this study's and is never taken as a finished run; a line whose values are not its point's
(``expected``) is not taken either. Such lines stay in the file (nothing is deleted) and are counted.
"""

from __future__ import annotations

import hashlib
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
STAMP = "study_id"  # the column of every row that names the study (and design) that wrote it
META = "study.json"  # = study.META (the study's record, written before any row)


def study_stamp(name: str, fingerprint: dict) -> str:
    """The stamp of the rows of study ``name`` with ``fingerprint`` (its parts: ``study.fingerprint``)."""
    text = json.dumps({"name": name, "fingerprint": fingerprint}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def folder_stamp(folder: Path) -> str | None:
    """The stamp of the study whose record (study.json) is in ``folder`` (None: no usable record)."""
    try:
        meta = json.loads((Path(folder) / META).read_text())
    except (OSError, json.JSONDecodeError):
        return None
    if not isinstance(meta, dict) or not isinstance(meta.get("fingerprint"), dict):
        return None
    return study_stamp(meta.get("name"), meta["fingerprint"])


def foreign_reason(row: dict, stamp: str | None, expected: dict | None = None, stamped: bool = False) -> str | None:
    """Why journal row ``row`` is not this study's (None: it may be). ``stamp``: this study's stamp (a
    row stamped otherwise was written by another study or design). An unstamped row was written by an
    earlier version: taken only before the first row of this study's stamp (``stamped``: one came
    before it), and a rerun checks its scenario hash when it plans its run. ``expected``: {(point, base
    scenario name): {variable: value}} of the design's points, where known: a row of no such point, or
    with other values, is not one of them."""
    theirs = row.get(STAMP)
    if stamp is not None and theirs is not None and theirs != stamp:
        return "written by another study (or another design of it)"
    if stamp is not None and theirs is None and stamped:
        return "no study stamp, after rows that have one (copied in)"
    if expected is not None:
        key = (row.get("point"), row.get("scenario"))
        if key not in expected:
            return f"point {key[0]!r} on {key[1]!r} is not a run of this design"
        values = {k[len("var.") :]: v for k, v in row.items() if k.startswith("var.")}
        want = {k: _clean(v) for k, v in expected[key].items()}
        if values != want:
            return f"its values {values} are not point {key[0]}'s ({want})"
    return None


def split_rows(rows: list[dict], stamp: str | None, expected: dict | None = None) -> tuple[list, list]:
    """(this study's rows, [(row, why), ...] of the others), in journal order (``foreign_reason``)."""
    mine, foreign, stamped = [], [], False
    for r in rows:
        why = foreign_reason(r, stamp, expected, stamped)
        if why is None:
            mine.append(r)
            stamped = stamped or (stamp is not None and r.get(STAMP) == stamp)
        else:
            foreign.append((r, why))
    return mine, foreign


def _clean(value):
    """JSON-safe: non-finite floats become null (strict JSON), NumPy scalars plain numbers."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def read_journal(path: Path, heal: bool = False) -> tuple[list[dict], int]:
    """The rows of a journal and how many of its lines could not be read. A last line without its
    newline (a write cut off by a kill, or one a running study is writing) is no finished run: not
    read, not counted as damaged; with ``heal`` it is cut from the file, so that the next row starts on
    a line of its own."""
    if not path.exists():
        return [], 0
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        keep = data.rfind(b"\n") + 1
        if heal:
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
        expected: {(point, base scenario name): {variable: value}} of the planned runs, where known;
            a row that is none of them is not taken (``foreign``).

    The rows are stamped with the study of the folder's study.json; the journal's lines of another
    study (or another point) are left in the file, not taken, and listed in ``foreign``.
    """

    def __init__(
        self, folder: Path, rewrite_every_s: float = 2.0, retry_failed: bool = False, expected: dict | None = None
    ):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.journal = self.folder / JOURNAL
        self.path = self.folder / TABLE
        self.rewrite_every_s = rewrite_every_s
        self.done_statuses = ("complete",) if retry_failed else DONE
        self.stamp = folder_stamp(self.folder)
        try:
            rows, self.damaged_lines = read_journal(self.journal, heal=True)
            self._fh = self.journal.open("a")
        except OSError as exc:
            raise OutputError(f"{self.journal}: the study's journal cannot be used: {exc.strerror or exc}") from None
        # the rows of this study; the others (row, why it is not this study's) stay in the file, untaken
        self._rows, self.foreign = split_rows(rows, self.stamp, expected)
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
        if self.stamp is not None:
            row[STAMP] = self.stamp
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


def foreign_note(foreign: list[tuple[dict, str]]) -> str:
    """One line on the journal lines that are not this study's ("" when none)."""
    if not foreign:
        return ""
    row, why = foreign[0]
    first = f"point {row.get('point')!r} on {row.get('scenario')!r}: {why}"
    more = f" and {len(foreign) - 1} more" if len(foreign) > 1 else ""
    return f"{len(foreign)} line(s) of {JOURNAL} are not this study's ({first}{more}): not taken"


def read_study_rows(folder: Path, expected: dict | None = None) -> tuple[pd.DataFrame, str]:
    """A study folder's table for reading (``study-report``, ``bc.study``): from the journal, which a
    killed study leaves ahead of results.parquet, else from results.parquet. Lines of another study, or
    of no planned point (``expected``: ``study.planned_in_folder``; None: the stamps alone), are not
    taken. Returns (table, note):
    the note says where the rows came from when that is not the plain table, or what was damaged or
    left out."""
    folder = Path(folder)
    try:
        rows, damaged = read_journal(folder / JOURNAL)
    except OSError as exc:
        raise OutputError(f"{folder / JOURNAL}: the study's journal cannot be read: {exc.strerror or exc}") from None
    rows, foreign = split_rows(rows, folder_stamp(folder), expected)
    notes = [f"{damaged} damaged line(s) of {JOURNAL} skipped"] if damaged else []
    notes += [foreign_note(foreign)] if foreign else []
    note = "; ".join(notes)
    if rows or foreign:
        return rows_frame(rows), note
    parquet = folder / TABLE
    if parquet.exists():
        try:
            return pd.read_parquet(parquet), note
        except Exception as exc:  # noqa: BLE001 - pyarrow raises several types for a damaged file
            return pd.DataFrame(), f"{parquet} cannot be read ({type(exc).__name__}) and {JOURNAL} holds no rows"
    return pd.DataFrame(), note
