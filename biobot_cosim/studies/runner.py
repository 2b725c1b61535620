"""Running a study's points on a Dask cluster.

Owns the plan (every point on every base scenario, each scenario validated and its cell models
checked before anything is submitted, every problem listed), the task a worker runs (one
co-simulation in memory, its metrics flattened into one row, failures caught and recorded), the
client (an embedded ``distributed.LocalCluster`` on this machine, or a running scheduler) and the
loop that submits what is not done yet, records each run as it finishes and cancels the rest on an
interrupt.
"""

from __future__ import annotations

import contextlib
import fnmatch
import logging
import os
import sys
import time
import traceback
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..cosim.coupling import check_cell_models
from ..cosim.scenario import Scenario, load
from ..errors import BiobotError, ScenarioError
from .study_file import Study
from .table import StudyTable


class StudyInterrupted(BiobotError):
    """The study was stopped (Ctrl-C, SIGTERM) before every run finished; what finished is kept."""


@dataclass(frozen=True)
class PlannedRun:
    """One point of the design on one base scenario, validated."""

    point: int
    values: dict
    scenario: Scenario

    @property
    def hash(self) -> str:
        return self.scenario.hash


def plan_runs(study: Study, points: pd.DataFrame) -> list[PlannedRun]:
    """Every point on every base scenario; ``ScenarioError`` lists every problem of every point first."""
    variables = study.design.variables
    common = list(study.settings.set)
    if study.settings.duration_s is not None:
        common.append(f"simulation.duration_s={study.settings.duration_s!r}")
    runs, problems, checked = [], [], {}
    for base in study.base_paths():
        for row in points.itertuples(index=False):
            values = {v.name: getattr(row, v.name) for v in variables}
            overrides = common + [o for v in variables for o in v.overrides(values[v.name])]
            try:
                sc = load(base, overrides)
            except ScenarioError as exc:
                problems += [f"point {row.point} {values}: {p}" for p in exc.problems]
                continue
            # the FMU checks depend on the cell models, which the designs rarely change: once per set-up
            key = (str(base), sc.cell.model_dump_json())
            if key not in checked:
                checked[key] = check_cell_models(sc)
            problems += [f"point {row.point} {values}: {p}" for p in checked[key]]
            runs.append(PlannedRun(int(row.point), values, sc))
    if problems:
        raise ScenarioError(list(dict.fromkeys(problems)))
    return runs


def flatten(metrics: dict, prefix: str = "") -> dict[str, float]:
    """Nested metrics as scalar columns: ``L_J1.peak_torque_uNm``, ``phase_lags_L_s.0``."""
    out = {}
    for k, v in metrics.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, name + "."))
        elif isinstance(v, list | tuple):
            out.update({f"{name}.{i}": float(x) for i, x in enumerate(v)})
        elif isinstance(v, int | float | np.floating) and not isinstance(v, bool):
            out[name] = float(v)
    return out


def _this_worker() -> str | None:
    """This Dask worker's name (None outside a worker), its statistical profiler stopped: it samples every
    thread's stack every 10 ms, which costs the co-simulation's loop about 20 %."""
    try:
        from distributed import get_worker

        w = get_worker()
    except (ImportError, ValueError):
        return None
    for name in ("profile", "profile-cycle"):
        callback = w.periodic_callbacks.get(name)
        if callback is not None and callback.is_running():
            w.loop.add_callback(callback.stop)  # the worker's event loop owns it
    return str(w.name)


def run_point(scenario: Scenario, signals: list[str]) -> dict:
    """One co-simulation, in memory, in this process: its flattened metrics, status and timing (and the
    kept signals). A failure of the run is a row with status ``failed`` and the message; nothing is
    raised, so one bad point never stops a study."""
    from ..cosim.orchestrator import CoSimulation

    t0 = time.perf_counter()
    row = {}
    try:
        with CoSimulation(scenario) as cs:
            result = cs.run()
        row.update(
            status="complete" if result.complete else "failed",
            message=result.message,
            **{f"metric.{k}": v for k, v in flatten(result.metrics).items()},
        )
        if signals:
            keep = [c for c in result.columns if c == "t_s" or any(fnmatch.fnmatchcase(c, p) for p in signals)]
            idx = [result.columns.index(c) for c in keep]
            row["_timeseries"] = {c: result.data[:, i] for c, i in zip(keep, idx, strict=True)}
    except BiobotError as exc:
        row.update(status="failed", message=str(exc))
    except Exception as exc:  # noqa: BLE001 - a bug in one point must not stop the study: recorded with its trace
        row.update(status="failed", message=f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=4)}")
    row["wall_s"] = time.perf_counter() - t0
    return row


def run_on_worker(scenario: Scenario, signals: list[str]) -> dict:
    """The task of one point: on a Dask worker, in the worker's point process (point_process); anywhere
    else in this process. The row says which worker ran it."""
    worker = _this_worker()
    if worker is None:
        return {"worker": f"local-{os.getpid()}", **run_point(scenario, signals)}
    from .point_process import run_in_point_process

    try:
        row = run_in_point_process(scenario, signals)
    except EOFError as exc:
        row = {"status": "lost", "message": f"the point process of worker {worker} died: {exc}", "wall_s": None}
    return {"worker": worker, **row}


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None, quiet: bool = False):
    """A Dask client: of a running scheduler (``tcp://host:8786``), or of an embedded LocalCluster on
    this machine (process workers, one per core unless ``workers``, listening on 127.0.0.1), shut down
    at the end."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        client = Client(scheduler, timeout="20s")
        try:
            yield client
        finally:
            client.close()
        return
    try:
        import bokeh  # noqa: F401 - the dashboard needs it

        dashboard = "127.0.0.1:0"
    except ImportError:
        dashboard = None
    dask.config.set({"distributed.worker.profile.enabled": False, "distributed.nanny.pre-spawn-environ": {}})
    cluster = LocalCluster(
        n_workers=workers or os.cpu_count() or 1,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=dashboard,
        silence_logs=logging.ERROR if quiet else logging.WARNING,
    )
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


class Progress:
    """Points done, failed and running: a bar on a terminal, a line every 10 s otherwise."""

    def __init__(self, total: int, label: str, stream=None):
        self.total, self.done, self.failed = total, 0, 0
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._last = 0.0
        self.bar = None
        if self.tty and total:
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=label, unit="run", file=self.stream)

    def update(self, status: str, running: int) -> None:
        self.done += 1
        self.failed += status != "complete"
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix(failed=self.failed, running=running, refresh=False)
        elif time.monotonic() - self._last > 10 or self.done == self.total:
            self._last = time.monotonic()
            print(
                f"{self.done}/{self.total} runs done ({self.failed} failed, {running} running)",
                file=self.stream,
                flush=True,
            )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def execute(
    runs: Iterable[PlannedRun],
    client,
    table: StudyTable,
    signals: list[str] | None = None,
    metrics: list[str] | None = None,
    timeseries_dir: Path | None = None,
    progress: Progress | None = None,
    extra: Callable[[PlannedRun], dict] | None = None,
) -> list[dict]:
    """Run what the table does not hold yet; record each run as it finishes. Returns the rows of every
    run asked for (also those done before).

    Raises:
        StudyInterrupted: on KeyboardInterrupt (SIGINT, or SIGTERM turned into it by the caller): the
            pending runs are cancelled, the finished ones are in the table.
    """
    from distributed import as_completed

    runs = list(runs)
    done = table.done()
    rows = {r.hash: done[r.hash] for r in runs if r.hash in done}
    todo: dict[str, PlannedRun] = {}  # by hash: a scenario that two points share runs once
    for r in runs:
        if r.hash not in rows:
            todo.setdefault(r.hash, r)
    futures = {
        client.submit(run_on_worker, r.scenario, signals or [], key=f"run-{h}", pure=False): r for h, r in todo.items()
    }
    pending = set(futures)
    try:
        for future in as_completed(futures):
            r = futures[future]
            pending.discard(future)
            try:
                row = future.result()
            except Exception as exc:  # noqa: BLE001 - the worker died or the task could not run: run again next time
                row = {"status": "lost", "message": f"{type(exc).__name__}: {exc}", "worker": None, "wall_s": None}
            series = row.pop("_timeseries", None)
            if series is not None and timeseries_dir is not None:
                timeseries_dir.mkdir(parents=True, exist_ok=True)
                pd.DataFrame(series).to_parquet(timeseries_dir / f"{r.hash}.parquet", index=False)
            row = {
                "point": r.point,
                "scenario": r.scenario.name,
                "hash": r.hash,
                **{f"var.{k}": v for k, v in r.values.items()},
                **(extra(r) if extra else {}),
                **_select(row, metrics),
            }
            table.append(row)
            rows[r.hash] = row
            if progress is not None:
                progress.update(row["status"], len(pending))
    except KeyboardInterrupt:
        client.cancel(list(pending))
        table.write()
        raise StudyInterrupted(
            f"interrupted: {len(rows)} of {len(runs)} runs are done and kept in {table.folder}; "
            "run the same command again to run the rest"
        ) from None
    return [rows[r.hash] for r in runs if r.hash in rows]


def _select(row: dict, patterns: list[str] | None) -> dict:
    """The row with only the metrics matching ``patterns`` (the other columns always)."""
    if not patterns or patterns == ["*"]:
        return row
    return {
        k: v
        for k, v in row.items()
        if not k.startswith("metric.") or any(fnmatch.fnmatchcase(k[len("metric.") :], p) for p in patterns)
    }
