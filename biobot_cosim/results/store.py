"""Results of a run on disk: the time series (written incrementally), metrics and metadata.

Owns the output folder layout: ``timeseries.csv`` (units in the column names, appended in
chunks and flushed, so an interrupted run keeps what it computed), ``metrics.json`` and
``metadata.json`` (scenario text and hash, FMU GUIDs, package versions, wall time, and
``complete`` true/false). Files other than the CSV are written to a temporary name and
renamed, so a crash never leaves a half-written file that looks complete.
"""

from __future__ import annotations

import json
import os
import platform
from fnmatch import fnmatchcase
from importlib import metadata as importlib_metadata
from pathlib import Path

import numpy as np

from ..errors import OutputError


def select_signals(columns: list[str], patterns: list[str]) -> list[int]:
    """Indices of the columns matching any of the glob ``patterns`` (t_s always), in column order."""
    return [i for i, c in enumerate(columns) if c == "t_s" or any(fnmatchcase(c, p) for p in patterns)]


PACKAGES = ("biobot-cosim", "fmpy", "pybullet", "numpy", "scipy", "pandas")


def package_versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def write_json_atomic(path: Path, data: dict) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, default=float))
    os.replace(tmp, path)


def output_dir_problem(path: Path, overwrite: bool) -> str | None:
    """Why results cannot go to ``path`` (without creating anything), or None."""
    if path.exists() and not path.is_dir():
        return f"{path}: output folder cannot be written: a file of that name exists"
    if path.exists() and any(path.iterdir()) and not overwrite:
        return f"{path}: output folder already holds results; use --overwrite to replace them"
    parent = next((p for p in [path, *path.parents] if p.exists()), None)
    if parent is None or not parent.is_dir() or not os.access(parent, os.W_OK):
        return f"{path}: output folder cannot be written (no writable folder above it)"
    return None


def prepare_output_dir(path: Path, overwrite: bool) -> None:
    """Create ``path``; refuse one that already holds results unless ``overwrite``."""
    if path.exists() and any(path.iterdir()) and not overwrite:
        raise OutputError(f"{path}: output folder already holds results; use --overwrite to replace them")
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise OutputError(f"{path}: output folder cannot be written: {exc.strerror}") from exc
    for name in ("timeseries.csv", "metrics.json", "metadata.json"):
        (path / name).unlink(missing_ok=True)


class TimeSeriesWriter:
    """Appends rows to ``timeseries.csv`` in chunks; keeps all rows in memory for the metrics.
    ``keep`` (column indices) limits what goes to the file; the metrics still see every column."""

    def __init__(self, path: Path, columns: list[str], chunk_rows: int = 500, keep: list[int] | None = None):
        self.path = path
        self.columns = columns
        self.keep = list(range(len(columns))) if keep is None else list(keep)
        self.rows: list[np.ndarray] = []
        self._pending = 0
        self.chunk_rows = chunk_rows
        self._fh = path.open("w")
        self._fh.write(",".join(columns[i] for i in self.keep) + "\n")

    def append(self, row: np.ndarray) -> None:
        self.rows.append(np.array(row, dtype=float))
        self._pending += 1
        if self._pending >= self.chunk_rows:
            self.flush()

    def flush(self) -> None:
        if self._pending:
            block = np.array(self.rows[-self._pending :])[:, self.keep]
            np.savetxt(self._fh, block, delimiter=",", fmt="%.9g")
            self._fh.flush()
            self._pending = 0

    def close(self) -> None:
        if not self._fh.closed:
            self.flush()
            self._fh.close()

    def array(self) -> np.ndarray:
        return np.array(self.rows) if self.rows else np.zeros((0, len(self.columns)))
