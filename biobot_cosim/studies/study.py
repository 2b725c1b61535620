"""One study, from its file to its folder: plan every run, run what is not done on a Dask client,
keep the table, and write the report on request.

The folder holds ``study.toml`` (the study file as it was run), ``points.jsonl`` and
``results.parquet`` (``table``), ``timeseries/`` where the study keeps signals, ``calibration.parquet``
for a calibration, and ``report/``.
"""

from __future__ import annotations

import contextlib
import json
from dataclasses import dataclass
from pathlib import Path

from ..errors import OutputError
from .calibrate import CalibrationResult, calibrate
from .designs import design_points
from .runner import Progress, dask_client, execute, plan_runs
from .study_file import Study, load_study
from .table import StudyTable


@dataclass
class StudySummary:
    folder: Path
    runs: int
    complete: int
    failed: int
    reused: int
    dashboard: str | None
    calibration: CalibrationResult | None = None


@contextlib.contextmanager
def _given(client):
    yield client


def prepare_folder(study: Study, folder: Path) -> None:
    """The study's folder: new, or the same study's (rerun: resume); another study's is refused."""
    folder.mkdir(parents=True, exist_ok=True)
    copy = folder / "study.toml"
    if copy.exists():
        try:
            extra = folder / "study-set.json"
            other = load_study(copy, json.loads(extra.read_text()) if extra.exists() else None)
        except Exception as exc:  # noqa: BLE001 - any unreadable copy means: not ours to continue
            raise OutputError(f"{folder}: holds a study.toml that cannot be read ({exc}); use another -o") from None
        if other.name != study.name:
            raise OutputError(
                f"{folder}: holds the results of study {other.name!r}, not {study.name!r}; use another -o"
            )
    copy.write_text(study.text)
    (folder / "study-set.json").write_text(json.dumps(study.overrides, indent=1))


def run_study(
    path: str | Path,
    out_dir: str | Path | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
    quiet: bool = False,
    on_client=None,
    client=None,
    overrides: list[str] | None = None,
) -> StudySummary:
    """Run the study at ``path`` into ``out_dir`` (default results/studies/<name>) and return what ran.

    Every point's scenario is validated before anything is submitted (``ScenarioError`` lists every
    problem). ``on_client(client)`` is called once the Dask client is up (e.g. to print the dashboard).
    ``client``: an existing Dask client to use instead of making one. ``overrides``: scenario overrides
    for every run, after the study's own ``set``.

    Raises:
        StudyInterrupted: Ctrl-C; what finished is in the folder and a rerun resumes.
    """
    study = load_study(path, overrides)
    folder = Path(out_dir) if out_dir else Path("results") / "studies" / study.name
    points = None if study.design.kind == "calibrate" else design_points(study.design)
    runs = plan_runs(study, points) if points is not None else []
    prepare_folder(study, folder)
    with StudyTable(folder) as table:
        done_before = set(table.done())
        with _given(client) if client is not None else dask_client(scheduler, workers, quiet=quiet) as client:
            if on_client is not None:
                on_client(client)
            dashboard = getattr(client, "dashboard_link", None)
            if study.design.kind == "calibrate":
                result = calibrate(study, client, table)
                frame = table.frame()
                return StudySummary(
                    folder,
                    len(frame),
                    int((frame.status == "complete").sum()),
                    int((frame.status != "complete").sum()),
                    0,
                    dashboard,
                    result,
                )
            progress = Progress(sum(r.hash not in done_before for r in runs), study.name)
            try:
                rows = execute(
                    runs,
                    client,
                    table,
                    signals=study.settings.timeseries,
                    metrics=study.settings.metrics,
                    timeseries_dir=folder / "timeseries",
                    progress=progress,
                )
            finally:
                progress.close()
    complete = sum(r["status"] == "complete" for r in rows)
    return StudySummary(
        folder, len(runs), complete, len(rows) - complete, sum(r.hash in done_before for r in runs), dashboard
    )
