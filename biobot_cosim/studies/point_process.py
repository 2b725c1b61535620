"""A helper process that runs a Dask worker's study points in its main thread.

A Dask worker runs tasks in a thread beside its event loop, whose periodic callbacks take the GIL
many times a second; the co-simulation's Python loop then runs about 16 % slower than in a plain
process (benchmarks/bench_study.py). So each worker hands its points, one at a time, to one helper
process of its own, started on the first point and kept for the worker's life: the worker's thread
waits on a pipe (without the GIL) while the helper computes. The helper leaves when the pipe closes,
that is when the worker does; and, when the worker dies or is stopped while a point runs, within half a
second, its point abandoned (closed in order) and nothing printed: a study stopped, or a worker killed,
leaves no helper computing a point whose row can no longer be delivered.

Protocol: each message is an 8-byte length and a pickle, on the helper's stdin and on a copy of its
stdout taken before stdout is pointed at stderr (PyBullet and FMUs print to stdout).
"""

from __future__ import annotations

import fnmatch
import os
import pickle
import signal
import struct
import subprocess
import sys
import threading
import time
import traceback

from ..cosim.scenario import Scenario
from ..errors import BiobotError
from ..results.metrics import flatten

_HEADER = struct.Struct("<Q")


def _send(stream, obj) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(_HEADER.pack(len(data)) + data)
    stream.flush()


def _receive(stream):
    header = stream.read(_HEADER.size)
    if len(header) < _HEADER.size:
        raise EOFError("the point process closed its pipe")
    (size,) = _HEADER.unpack(header)
    data = stream.read(size)
    if len(data) < size:
        raise EOFError("the point process closed its pipe mid-message")
    return pickle.loads(data)


class _Orphaned(BaseException):
    """The worker that started this helper is gone (a BaseException: the point's own error handling,
    which records every Exception as a failed run, lets it through)."""


def _stop_when_orphaned(parent: int, every_s: float = 0.5) -> None:
    """Raise ``_Orphaned`` in the main thread once this process's parent is not ``parent``, the worker
    that started it (it died or was stopped, and the helper was handed to another parent; perhaps before
    this helper got here); a thread of its own, awake twice a second."""
    import _thread

    def on_signal(signum, frame):
        raise _Orphaned

    signal.signal(signal.SIGTERM, on_signal)  # how the watch reaches the main thread (and a plain kill)

    def watch():
        while os.getppid() == parent:
            time.sleep(every_s)
        _thread.interrupt_main(signal.SIGTERM)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def serve(parent: int | None = None) -> None:
    """The helper's main loop: (scenario, signals) in, a row out, until stdin closes or ``parent`` (the
    worker's process id) is gone."""
    replies = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())  # what the libraries print goes to stderr
    requests = sys.stdin.buffer
    try:
        if os.name == "posix" and parent is not None:  # elsewhere a dead parent's id stays
            _stop_when_orphaned(parent)

        while True:
            try:
                scenario, signals = _receive(requests)
            except EOFError:
                return
            _send(replies, run_point(scenario, signals))
    except (_Orphaned, BrokenPipeError, ConnectionError):  # the worker is gone: nobody to reply to
        return


class PointProcess:
    """One helper process (started on the first ``run``; started again if it died)."""

    def __init__(self):
        self._proc: subprocess.Popen | None = None
        self._lock = threading.Lock()

    def _start(self) -> subprocess.Popen:
        if self._proc is None or self._proc.poll() is not None:
            self._proc = subprocess.Popen(
                [sys.executable, "-c", f"from biobot_cosim.studies.point_process import serve; serve({os.getpid()})"],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
            )
        return self._proc

    def run(self, scenario, signals: list[str]) -> dict:
        """One point in the helper; raises EOFError if the helper died (the row then says so)."""
        with self._lock:
            proc = self._start()
            _send(proc.stdin, (scenario, signals))
            return _receive(proc.stdout)


_PROCESS = PointProcess()


def run_in_point_process(scenario, signals: list[str]) -> dict:
    return _PROCESS.run(scenario, signals)


if __name__ == "__main__":
    serve()


def input_files_differ(scenario: Scenario) -> str:
    """Why this process cannot run ``scenario`` as it was planned ("" if it can): a file it names (a cell
    FMU, a grid, a controller's Python code) is missing here or is another version (its SHA-256). A study
    ships no files to its workers: a remote worker needs them at the same paths. Such a point's row is
    "lost": the next run of the study runs it again."""
    from ..cosim.scenario_files import input_file_digest

    for path, digest in scenario.inputs:
        here = input_file_digest(path)
        if here != digest:
            what = "is missing"
            if here != "missing":
                what = f"is another version (SHA-256 {here[:12]}, planned {digest[:12]})"
            return (
                f"{path} {what} in this worker's process (pid {os.getpid()}): a study ships no files to its "
                "workers; copy the file to the same path on every worker's machine, then run the study again"
            )
    return ""


def digests_here(paths: list[str]) -> dict[str, str]:
    """The SHA-256 of each file in this process ("missing" where there is none): what a study asks each
    worker before it submits, so that a worker without a scenario's files is said before any run."""
    from ..cosim.scenario_files import input_file_digest

    return {p: input_file_digest(p) for p in paths}


def run_point(scenario: Scenario, signals: list[str]) -> dict:
    """One co-simulation, in memory, in this process: its flattened metrics, status and timing (and the
    kept signals). A failure of the run is a row with status ``failed`` and the message; nothing is
    raised, so one bad point never stops a study."""
    from ..cosim.orchestrator import CoSimulation

    t0 = time.perf_counter()
    row = {}
    differs = input_files_differ(scenario)
    if differs:  # a worker on another machine, or a file edited since the study was planned
        return {"status": "lost", "message": differs, "wall_s": time.perf_counter() - t0}  # run again once there
    try:
        with CoSimulation(scenario) as cs:
            result = cs.run(keep_rows=bool(signals))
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
