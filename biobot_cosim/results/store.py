"""Results of a run on disk: the time series (written incrementally), metrics and metadata.

Owns the output folder layout: ``timeseries.csv`` (units in the column names, appended in
chunks and flushed, so an interrupted run keeps what it computed), ``metrics.json`` and
``metadata.json`` (scenario text and hash, FMU GUIDs, package versions, wall time, and
``complete`` true/false). Files other than the CSV are written to a temporary name and
renamed, so a crash never leaves a half-written file that looks complete.
"""

from __future__ import annotations

import fcntl
import functools
import json
import math
import os
import platform
import time
from fnmatch import fnmatchcase
from importlib import metadata as importlib_metadata
from pathlib import Path

import numpy as np

from ..errors import OutputError
from ..paths import HolderLock, LockHeld, writable_dir_problem
from ..words import CLI_WORDS, Words


def read_timeseries(path: Path):
    """A run's ``timeseries.csv`` as a DataFrame of numbers, and how many damaged rows were dropped
    (a line cut off by a killed run, a cell that is not a number). A column that is NaN throughout (a
    cell model without that output) is kept; a row with any other NaN is dropped.

    An empty file (a run killed before its first line reached the disk) is a table without rows.

    Raises:
        OSError, ValueError: the file cannot be read as a table at all, or is not a time series (its
            first column is not ``t_s``).
    """
    import pandas as pd

    if Path(path).stat().st_size == 0:  # a run killed before its header reached the disk: no rows
        return pd.DataFrame({"t_s": []}, dtype=float), 0
    try:
        df = pd.read_csv(path, dtype=str, keep_default_na=False, on_bad_lines="skip")
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a table: {exc}") from None
    if not len(df.columns) or df.columns[0] != "t_s":  # every time series starts with the time
        first = str(df.columns[0])[:40] if len(df.columns) else ""
        raise ValueError(f"{path}: not a run's time series (its first column is {first!r}, not 't_s')")
    raw = len(df)
    df = df.apply(lambda column: pd.to_numeric(column.replace({"": "nan"}), errors="coerce"))
    empty_columns = df.columns[df.isna().all()]
    bad = df.drop(columns=empty_columns).isna().any(axis=1)
    df = df[~bad].reset_index(drop=True)
    return df, raw - len(df)


def select_signals(columns: list[str], patterns: list[str]) -> list[int]:
    """Indices of the columns matching any of the glob ``patterns`` (t_s always), in column order."""
    return [i for i, c in enumerate(columns) if c == "t_s" or any(fnmatchcase(c, p) for p in patterns)]


PACKAGES = ("biobot-cosim", "fmpy", "pybullet", "numpy", "scipy", "pandas")


def package_versions() -> dict[str, str]:
    """The versions of Python and of ``PACKAGES`` (each run's metadata records them)."""
    return dict(_package_versions())


@functools.lru_cache(maxsize=1)
def _package_versions() -> tuple:
    """Read once a process (about 8 ms: importlib.metadata scans the installed distributions)."""
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            out[name] = "not installed"
    return tuple(out.items())


def strict_json(value):
    """``value`` with every non-finite float turned into None: JSON without NaN or Infinity."""
    if isinstance(value, dict):
        return {k: strict_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [strict_json(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json_atomic(path: Path, data: dict) -> None:
    """Strict JSON (no NaN: null) to a temporary name, then renamed: never half a file."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(strict_json(data), indent=2, allow_nan=False))
    os.replace(tmp, path)


def read_json_object(path: Path) -> tuple[dict | None, str | None]:
    """(the JSON object in ``path``, None), (None, None) where there is no such file, or (None, why it
    cannot be used): not readable, not JSON, or JSON that is not an object (a list, a string)."""
    try:
        text = Path(path).read_text()
    except FileNotFoundError:
        return None, None
    except (OSError, UnicodeDecodeError) as exc:
        return None, f"cannot be read ({getattr(exc, 'strerror', None) or exc})"
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        return None, f"is not JSON ({exc})"
    if not isinstance(data, dict):
        return None, f"is not a JSON object (it holds a {type(data).__name__})"
    return data, None


RESULT_FILES = ("timeseries.csv", "metrics.json", "metadata.json")
LOCK = ".lock"


def lock_holder(path: Path) -> str | None:
    """Who holds the lock of result folder ``path`` (a running run), or None."""
    lock = path / LOCK
    if not lock.exists():
        return None
    try:
        with lock.open("r") as fh:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                return fh.read().strip() or "another process"
            fcntl.flock(fh, fcntl.LOCK_UN)
    except OSError:
        return None
    return None


def folder_state(path: Path) -> str:
    """What a result folder holds: empty, complete, incomplete (stopped or failed: metadata says why),
    killed (a run started and never finished: no process holds it), running, no metadata, or
    unreadable metadata (a metadata.json that is not a JSON object: ``read_json_object`` says why)."""
    if not path.exists() or not any(p.name in RESULT_FILES for p in path.iterdir()):
        return "empty"
    if lock_holder(path):
        return "running"
    data, why = read_json_object(path / "metadata.json")
    if why:
        return "unreadable metadata"
    if data is None:
        return "no metadata"
    if data.get("status") == "running":
        return "killed"
    return "complete" if data.get("complete") else "incomplete"


def output_dir_problem(path: Path, overwrite: bool, words: Words | None = None) -> str | None:
    """Why results cannot go to ``path`` (without creating anything), or None; ``words``: ``CLI_WORDS``
    (the default) or ``API_WORDS``."""
    words = words or CLI_WORDS
    why = writable_dir_problem(path)
    if why:
        return f"{path}: output folder cannot be written: {why}"
    holder = lock_holder(path) if path.is_dir() else None
    if holder:
        return f"{path}: output folder is in use by a running run ({holder}); wait for it or {words.other}"
    holds_a_run = path.is_dir() and any((path / name).exists() for name in RESULT_FILES)
    others = foreign_entries(path) if path.is_dir() and not holds_a_run else []
    if others:  # a run's files among a user's would be a mix (a run's own folder may hold its figures too)
        shown = ", ".join(others[:3]) + (f" and {len(others) - 3} more" if len(others) > 3 else "")
        return (
            f"{path}: output folder holds files that are not a run's ({shown}): a run goes into a new or empty "
            f"folder, or its own; {words.other}"
        )
    state = folder_state(path) if path.is_dir() else "empty"
    if state != "empty" and not overwrite:
        what = {
            "complete": "results",
            "incomplete": "the results of an incomplete run",
            "killed": "the results of a run that was killed before it finished",
            "no metadata": "results without metadata (a crashed run?)",
            "unreadable metadata": f"results whose metadata.json {read_json_object(path / 'metadata.json')[1]}",
        }[state]
        return f"{path}: output folder already holds {what}; {words.overwrite}"
    return None


# what a run's folder may hold besides RESULT_FILES: its lock, its film (animate's default), a file
# being renamed into place
RUN_FOLDER_EXTRAS = (LOCK, "film.mp4", "film.gif")


def foreign_entries(path: Path) -> list[str]:
    """The names in folder ``path`` that no run writes (a user's notes, another tool's output), sorted."""
    own = set(RESULT_FILES) | set(RUN_FOLDER_EXTRAS)
    return sorted(
        p.name
        for p in path.iterdir()
        if p.name not in own and not p.name.endswith(".tmp") and ".partial." not in p.name
    )


class FolderLock:
    """An exclusive lock on a folder (``.lock``, flock) that names its holder to a second taker.

    Raises:
        OutputError: another process holds it (named), or the folder cannot be written.
    """

    def __init__(
        self,
        path: Path,
        holder: str = "",
        what: str = "output folder",
        user: str = "a running run",
        words: Words | None = None,
    ):
        self.path = Path(path)
        words = words or CLI_WORDS
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            self._lock = HolderLock(
                self.path / LOCK, f"pid {os.getpid()} on {platform.node()}: {holder or 'biobot-cosim'}", remove=True
            )
        except OSError as exc:
            raise OutputError(f"{self.path}: {what} cannot be written: {exc.strerror}") from exc
        except LockHeld as held:
            raise OutputError(
                f"{self.path}: {what} is in use by {user} ({held.who}); wait for it or {words.other}"
            ) from None

    def close(self) -> None:
        self._lock.close()

    def __enter__(self) -> FolderLock:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class RunFolder:
    """The result folder of one run, locked while the run writes it.

    Args:
        path: the folder (created).
        overwrite: replace results already there (never while another run holds the folder).
        holder: who locks it (shown to a second writer), e.g. the command line.
        words: how its messages say to go on (``CLI_WORDS``, ``API_WORDS``).

    Raises:
        OutputError: the folder holds results and not ``overwrite``, is locked, or cannot be written.
    """

    def __init__(self, path: Path, overwrite: bool, holder: str = "", words: Words | None = None):
        self.path = Path(path)
        problem = output_dir_problem(self.path, overwrite, words)
        if problem:
            raise OutputError(problem)
        self._lock = FolderLock(self.path, holder, "output folder", words=words)
        for name in RESULT_FILES:
            (self.path / name).unlink(missing_ok=True)

    def close(self) -> None:
        self._lock.close()

    def __enter__(self) -> RunFolder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def prepare_output_dir(path: Path, overwrite: bool) -> None:
    """Check that results can go to ``path`` and create it (without locking it: ``RunFolder`` does)."""
    RunFolder(path, overwrite).close()


class RowBlocks:
    """Rows of a fixed width, kept in blocks of ``block_rows`` (no per-row object): a run's rows in memory."""

    def __init__(self, width: int, block_rows: int = 1024):
        self.width = width
        self._blocks: list[np.ndarray] = []
        self._n = block_rows  # rows used in the last block (full: a new block is needed)
        self.block_rows = block_rows

    def append(self, row: np.ndarray) -> None:
        if self._n == self.block_rows:
            self._blocks.append(np.empty((self.block_rows, self.width)))
            self._n = 0
        self._blocks[-1][self._n] = row
        self._n += 1

    def __len__(self) -> int:
        return 0 if not self._blocks else (len(self._blocks) - 1) * self.block_rows + self._n

    def clear(self) -> None:
        self._blocks, self._n = [], self.block_rows

    def array(self) -> np.ndarray:
        if not self._blocks:
            return np.zeros((0, self.width))
        return np.concatenate([*self._blocks[:-1], self._blocks[-1][: self._n]])


class TimeSeriesWriter:
    """Appends rows to ``timeseries.csv`` in chunks (flushed), holding no more than one chunk in memory:
    the pending rows go to the disk when they are ``chunk_rows`` or a row comes ``flush_every_s`` of wall
    time or more after the last write, whichever comes first, so that a killed run loses at most the rows
    recorded in the last ``flush_every_s`` (the header is on the disk before the first row). ``keep``
    (column indices) limits what goes to the file."""

    def __init__(
        self,
        path: Path,
        columns: list[str],
        chunk_rows: int = 500,
        keep: list[int] | None = None,
        flush_every_s: float = 2.0,
    ):
        self.path = path
        self.columns = columns
        self.keep = list(range(len(columns))) if keep is None else list(keep)
        self._pending = RowBlocks(len(columns), block_rows=chunk_rows)
        self.rows_written = 0
        self.chunk_rows = chunk_rows
        self.flush_every_s = flush_every_s
        self._fh = path.open("w")
        self._fh.write(",".join(columns[i] for i in self.keep) + "\n")
        self._fh.flush()
        self._flushed_at = time.monotonic()  # the wall time of the last write to the disk

    def append(self, row: np.ndarray) -> None:
        self._pending.append(row)
        if len(self._pending) >= self.chunk_rows or time.monotonic() - self._flushed_at >= self.flush_every_s:
            self.flush()

    def flush(self) -> None:
        if len(self._pending):
            block = self._pending.array()[:, self.keep]
            np.savetxt(self._fh, block, delimiter=",", fmt="%.9g")
            self._fh.flush()
            self._flushed_at = time.monotonic()
            self.rows_written += len(block)
            self._pending.clear()

    def close(self) -> None:
        if not self._fh.closed:
            self.flush()
            self._fh.close()
