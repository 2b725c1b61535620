"""Runs a study's planned points on a Dask cluster and records them.

Owns the task a worker runs (one co-simulation in memory, its metrics flattened into one row,
failures caught and recorded) and the loop that submits what is not done yet, records each run as it
finishes (gathered in the background: the loop only looks, so Ctrl-C and SIGTERM stop it at once),
says and bounds a wait for workers when the cluster has none (the last one left, the scheduler gone),
and cancels the rest on an interrupt or at the end of that wait. The plan is ``plan``'s, the cluster
``cluster``'s.
"""

from __future__ import annotations

import contextlib
import fnmatch
import os
import sys
import time
import uuid
from collections.abc import Callable, Iterable
from pathlib import Path

import pandas as pd

from ..cosim.scenario import Scenario
from ..errors import BiobotError, ScenarioError
from .cluster import ClusterError, default_workers_timeout_s
from .plan import PlannedRun
from .point_process import digests_here, run_in_point_process, run_point
from .table import StudyTable


class StudyInterrupted(BiobotError):
    """The study was stopped (Ctrl-C, SIGTERM) before every run finished; what finished is kept."""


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


def run_on_worker(scenario: Scenario, signals: list[str]) -> dict:
    """The task of one point: on a Dask worker, in the worker's point process (point_process); anywhere
    else in this process. The row says which worker ran it."""
    worker = _this_worker()
    if worker is None:
        return {"worker": f"local-{os.getpid()}", **run_point(scenario, signals)}
    try:
        row = run_in_point_process(scenario, signals)
    except EOFError as exc:
        row = {"status": "lost", "message": f"the point process of worker {worker} died: {exc}", "wall_s": None}
    return {"worker": worker, **row}


class Progress:
    """Runs done (reused ones counted from the start), failed and running: a bar on a terminal, a line
    every 10 s otherwise (and at the end)."""

    def __init__(self, total: int, label: str, stream=None, reused: int = 0, quiet: bool = False):
        self.total, self.done, self.failed = total, reused, 0
        self.stream = stream or sys.stderr
        self.quiet = quiet  # count, print nothing
        self.tty = not quiet and hasattr(self.stream, "isatty") and self.stream.isatty()
        self._last = 0.0
        self.bar = None
        if self.tty and total > reused:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=reused, desc=label, unit="run", file=self.stream)

    def update(self, status: str, running: int, rows: int = 1) -> None:
        self.done += rows
        self.failed += rows * (status != "complete")
        if self.bar is not None:
            self.bar.update(rows)
            self.bar.set_postfix(failed=self.failed, running=running, refresh=False)
        elif not self.quiet and (time.monotonic() - self._last > 10 or self.done == self.total):
            self._last = time.monotonic()
            print(
                f"{self.done}/{self.total} runs done ({self.failed} failed, {running} queued or running)",
                file=self.stream,
                flush=True,
            )

    def note(self, text: str) -> None:
        """One line for the user (above the bar on a terminal); nothing when quiet."""
        if self.quiet:
            return
        if self.bar is not None:
            self.bar.write(text, file=self.stream)
        else:
            print(text, file=self.stream, flush=True)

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
    run asked for (also those done before), in the order of ``runs``.

    A scenario that several points share (same hash) runs once, and each of those points gets its row.
    ``client`` may be None when nothing is left to run. The results are gathered in the background (the
    wait here only looks, so Ctrl-C and SIGTERM stop it at once, whatever the cluster does); a cluster
    left without workers is said (``progress.note``) and waited on for ``default_workers_timeout_s()``.

    Raises:
        StudyInterrupted: on KeyboardInterrupt (SIGINT, or SIGTERM turned into it by the caller): the
            pending runs are cancelled, the finished ones are in the table.
        ClusterError: no worker for the wait (the last one left, or the scheduler stopped answering), or
            the connection to the scheduler lost: the pending runs are cancelled, the finished ones are in
            the table.
    """
    runs = list(runs)
    done = table.done()
    rows: dict[tuple, dict] = {}
    todo: dict[str, list[PlannedRun]] = {}  # by hash: a scenario that two points share runs once
    for r in runs:
        here = table.row_of(r.point, r.name)
        if here is not None and here.get("hash") == r.hash and here.get("status") in table.done_statuses:
            rows[(r.point, r.name)] = here
        elif r.hash in done:  # a point whose scenario another point ran: its own row, from that run
            row = _row(r, done[r.hash], extra, metrics)
            table.append(row)
            rows[(r.point, r.name)] = row
        elif r.scenario is None:  # planned as finished, but the journal changed since: cannot run it unloaded
            raise StudyInterrupted(f"{table.journal}: changed while the study was planned; run the same command again")
        else:
            todo.setdefault(r.hash, []).append(r)
    if not todo:
        return [rows[(r.point, r.name)] for r in runs]
    _refuse_workers_without_the_inputs(client, todo)
    watch = _WorkerWatch(client, progress)  # its wait read (and checked) before anything is submitted
    stop = _StopFlag()
    futures = {
        # a key of its own per submission: a key the scheduler is still forgetting (a cancelled or
        # released run of the same scenario) would make the new task wait for nothing
        client.submit(run_on_worker, group[0].scenario, signals or [], key=f"run-{h}-{uuid.uuid4().hex[:8]}"): group
        for h, group in todo.items()
    }
    pending = set(futures)
    try:
        with stop:
            for future, result in _as_they_finish(futures, pending, stop, watch):
                group = futures[future]
                pending.discard(future)
                result = _result_row(result)
                series = result.pop("_timeseries", None)
                if series is not None and timeseries_dir is not None:
                    timeseries_dir.mkdir(parents=True, exist_ok=True)
                    pd.DataFrame(series).to_parquet(timeseries_dir / f"{group[0].hash}.parquet", index=False)
                for r in group:
                    row = _row(r, result, extra, metrics)
                    table.append(row)
                    rows[(r.point, r.name)] = row
                if progress is not None:
                    progress.update(result["status"], len(pending), rows=len(group))
    except KeyboardInterrupt:
        _cancel(client, pending)
        table.write()
        raise StudyInterrupted(
            f"interrupted: {len(rows)} of {len(runs)} runs are done and kept in {table.folder}; "
            "run the same command again to run the rest"
        ) from None
    except _NoWorkers as exc:
        _cancel(client, pending)
        table.write()
        if exc.scheduler_lost:
            then = "start the scheduler and its workers again"
        else:
            then = "start a worker" + (f" (dask worker {watch.address} --nthreads 1)" if watch.address else "")
        lost = ClusterError(
            f"{exc}; {len(rows)} of {len(runs)} runs are done and kept in {table.folder}; "
            f"{then} and run the same command again to run the rest"
        )
        lost.exit_status = 1  # the study had started: no bad input
        raise lost from None
    return [rows[(r.point, r.name)] for r in runs if (r.point, r.name) in rows]


def _refuse_workers_without_the_inputs(client, todo: dict[str, list[PlannedRun]]) -> None:
    """A ScenarioError, before any run, where a worker lacks a file the scenarios name (a cell FMU, a grid, a
    controller's Python code) or holds another version: a study ships no files. Workers that join later
    are checked by each point (``point_process.input_files_differ``)."""
    files: dict[str, str] = {}
    for group in todo.values():
        files.update(dict(group[0].scenario.inputs))
    if not files:
        return
    try:
        seen = client.run(digests_here, sorted(files))
    except Exception:  # noqa: BLE001 - no answer now: each point checks its files itself
        return
    problems = [
        f"{path}: {'missing' if here == 'missing' else 'another version'} on worker {worker}: a study ships no "
        "files to its workers; copy it to the same path on every worker's machine"
        for worker, digests in sorted(seen.items())
        for path, here in sorted(digests.items())
        if here != files[path]
    ]
    if problems:
        raise ScenarioError(problems)


def _result_row(result) -> dict:
    """A worker's row, or the row of a run that came back as an error or cancelled (``as_completed``'s
    ``(type, exception, traceback)`` or exception): status ``lost``, run again next time."""
    if isinstance(result, dict):
        return result
    exc = result[1] if isinstance(result, tuple) and len(result) == 3 else result
    return {"status": "lost", "message": f"{type(exc).__name__}: {exc}", "worker": None, "wall_s": None}


def _cancel(client, futures) -> None:
    """Cancel ``futures``, without waiting on a scheduler that does not answer."""
    with contextlib.suppress(Exception):
        client.cancel(list(futures))


class _NoWorkers(Exception):
    """The cluster had no worker (or no scheduler) for the whole wait, or the connection to the scheduler
    was lost (``scheduler_lost``): why, naming it."""

    def __init__(self, text: str, scheduler_lost: bool = False):
        super().__init__(text)
        self.scheduler_lost = scheduler_lost


def _live_workers(client, timeout_s: float = 5.0) -> int | None:
    """The number of workers the client's scheduler has, or None when it does not answer (within
    ``timeout_s``: the wait stays one that Ctrl-C ends)."""
    if getattr(client, "status", "running") != "running":
        return None
    try:
        info = client.sync(client.scheduler.identity, n_workers=0, callback_timeout=timeout_s)
    except Exception:  # noqa: BLE001 - a scheduler gone, a comm closed: no answer
        return None
    return int(info.get("n_workers", len(info.get("workers", {}))))


class _WorkerWatch:
    """Looks, every ``every_s`` while runs are pending, whether the cluster still has workers. None left
    (the last one died or was stopped) or a scheduler that stopped answering is said at once, with the
    wait; a worker that joins ends the wait (and is said); a wait of ``default_workers_timeout_s()``
    raises ``_NoWorkers``, as does a client whose connection to the scheduler closed for good."""

    def __init__(self, client, progress: Progress | None, every_s: float = 1.0):
        self.client, self.progress, self.every_s = client, progress, every_s
        self.timeout_s = default_workers_timeout_s()
        embedded = getattr(client, "cluster", None) is not None
        address = getattr(getattr(client, "scheduler", None), "address", None)
        self.address = None if embedded else address
        self.where = "the embedded LocalCluster" if embedded else str(address)
        self.since: float | None = None  # when the workers were found gone
        self._last = time.monotonic()
        self._odd: dict = {}  # pending futures that ended (error, cancelled) but were not handed over

    def note(self, text: str) -> None:
        if self.progress is not None:
            self.progress.note(text)
        else:
            print(text, file=sys.stderr, flush=True)

    def look(self, pending: set) -> list:
        """Check the cluster (at most every ``every_s``); the pending futures that ended without being handed
        over (a result that could not be gathered), as (future, exception) to record."""
        now = time.monotonic()
        if now - self._last < self.every_s:
            return []
        self._last = now
        if getattr(self.client, "status", "running") in ("closing", "closed"):
            raise self.lost()
        n = _live_workers(self.client)
        if n:
            if self.since is not None:
                self.note(f"{self._said(f'has {n} worker(s) again')}; going on")
            self.since = None
        elif self.since is None:
            self.since = now
            what = "does not answer" if n is None else "has no workers (the last one left)"
            self.note(
                f"{self._said(what)}; waiting up to {self.timeout_s:g} s for "
                f"{'it' if n is None else 'one'} (Ctrl-C stops the study, keeping what finished)"
            )
        elif now - self.since > self.timeout_s:
            what = "did not answer" if n is None else "had no workers (the last one left)"
            raise _NoWorkers(self._named(f"{what} for {self.timeout_s:g} s"), scheduler_lost=n is None)
        ended = {f for f in pending if getattr(f, "status", None) in ("error", "cancelled")}
        stray = [f for f in ended if self._odd.get(f, 0) >= 2]  # the background gather gave up on them
        self._odd = {f: self._odd.get(f, 0) + 1 for f in ended}
        return [(f, RuntimeError(f"the run ended as {f.status} and its result could not be had")) for f in stray]

    def lost(self) -> _NoWorkers:
        """The client lost its connection to the scheduler (which cancels every pending run)."""
        return _NoWorkers(self._named("was lost: the connection to it closed"), scheduler_lost=True)

    def _said(self, what: str) -> str:
        """A note's start: ``tcp://HOST:PORT: the scheduler <what>``, or the embedded cluster's."""
        return f"{self.address}: the scheduler {what}" if self.address else f"{self.where} {what}"

    def _named(self, what: str) -> str:
        """An error's start, naming the scheduler as the command line's option does."""
        return f"--scheduler {self.address}: the scheduler {what}" if self.address else f"{self.where} {what}"


class _StopFlag:
    """SIGINT and SIGTERM set a flag while the study waits for its runs (in the main thread): the loop
    stops at its next look, instead of an exception raised in whatever code the signal hits (a
    garbage-collector callback of Dask's, a socket read)."""

    def __init__(self):
        self.set = False
        self._old = {}

    def __enter__(self):
        import signal
        import threading

        if threading.current_thread() is threading.main_thread():

            def handler(signum, frame):
                self.set = True

            self._old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
        return self

    def __exit__(self, *exc):
        import signal

        for s, h in self._old.items():
            signal.signal(s, h)


def _as_they_finish(futures, pending: set, stop: _StopFlag, watch: _WorkerWatch, poll_s: float = 0.1):
    """(future, result) of each of ``pending`` as it finishes, its result gathered in the background
    (``as_completed(with_results=True)``: nothing here blocks on a worker, so a result whose worker died
    before it was fetched waits without holding up the signals); KeyboardInterrupt once ``stop`` is set;
    the cluster watched while nothing comes (``watch``)."""
    from distributed import as_completed

    finished = as_completed(futures, with_results=True, raise_errors=False)
    while pending:
        if stop.set:
            raise KeyboardInterrupt
        batch = finished.next_batch(block=False) or watch.look(pending)
        if not batch:
            time.sleep(poll_s)
        for future, result in batch:
            if future in pending:
                if not isinstance(result, dict) and watch.client.status != "running":
                    raise watch.lost()  # cancelled by the lost connection: not a row, the run runs again
                yield future, result
    if stop.set:
        raise KeyboardInterrupt


_RUN_KEYS = ("point", "scenario", "hash")


def _row(r: PlannedRun, result: dict, extra, metrics) -> dict:
    """The table's row of run ``r`` from a worker's result (or from another point's row of its hash)."""
    body = {k: v for k, v in result.items() if k not in _RUN_KEYS and not k.startswith("var.")}
    return {
        "point": r.point,
        "scenario": r.name,
        "hash": r.hash,
        **{f"var.{k}": v for k, v in r.values.items()},
        **(extra(r) if extra else {}),
        **_select(body, metrics),
    }


def _select(row: dict, patterns: list[str] | None) -> dict:
    """The row with only the metrics matching ``patterns`` (the other columns always)."""
    if not patterns or patterns == ["*"]:
        return row
    return {
        k: v
        for k, v in row.items()
        if not k.startswith("metric.") or any(fnmatch.fnmatchcase(k[len("metric.") :], p) for p in patterns)
    }
