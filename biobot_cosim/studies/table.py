"""The results of a study on disk, safe against crashes.

``points.jsonl`` holds one line per finished run (a point of the design on one base scenario),
appended and synced as the run finishes, so nothing finished is lost when the process or the
machine dies. ``results.parquet`` holds the same rows as one table (pyarrow), rewritten by rename
every few seconds and at the end; a crash between two rewrites leaves the previous table whole, and
the next start rebuilds it from the journal. A rerun reads the journal to skip what is done.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

import numpy as np
import pandas as pd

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


class StudyTable:
    """The table of one study folder.

    Args:
        folder: the study's output folder (created).
        rewrite_every_s: the shortest time between two rewrites of results.parquet.
    """

    def __init__(self, folder: Path, rewrite_every_s: float = 2.0):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.journal = self.folder / JOURNAL
        self.path = self.folder / TABLE
        self.rewrite_every_s = rewrite_every_s
        self._rows: list[dict] = []
        self._last_write = 0.0
        if self.journal.exists():
            for line in self.journal.read_text().splitlines():
                try:
                    self._rows.append(json.loads(line))
                except json.JSONDecodeError:
                    continue  # the last line of a write that a crash cut off
        self._fh = self.journal.open("a")

    def done(self) -> dict[str, dict]:
        """The finished runs by hash (the latest row of each)."""
        return {r["hash"]: r for r in self._rows if r.get("status") in DONE}

    def append(self, row: dict) -> None:
        """Record one finished run: on disk at once, in the table within ``rewrite_every_s``."""
        row = {k: _clean(v) for k, v in row.items()}
        self._fh.write(json.dumps(row) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self._rows.append(row)
        if time.monotonic() - self._last_write >= self.rewrite_every_s:
            self.write()

    def frame(self) -> pd.DataFrame:
        """Every run's latest row."""
        if not self._rows:
            return pd.DataFrame()
        latest = {}
        for r in self._rows:
            latest[(r.get("point"), r.get("scenario"), r.get("hash"))] = r
        return pd.DataFrame(list(latest.values()))

    def write(self) -> Path:
        """Rewrite results.parquet from the rows (by rename: never half a table)."""
        frame = self.frame()
        tmp = self.path.with_suffix(".parquet.tmp")
        frame.to_parquet(tmp, index=False)
        os.replace(tmp, self.path)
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
