"""A helper process that runs a Dask worker's study points in its main thread.

A Dask worker runs tasks in a thread beside its event loop, whose periodic callbacks take the GIL
many times a second; the co-simulation's Python loop then runs about 16 % slower than in a plain
process (benchmarks/bench_study.py). So each worker hands its points, one at a time, to one helper
process of its own, started on the first point and kept for the worker's life: the worker's thread
waits on a pipe (without the GIL) while the helper computes. The helper leaves when the pipe closes,
that is when the worker does.

Protocol: each message is an 8-byte length and a pickle, on the helper's stdin and on a copy of its
stdout taken before stdout is pointed at stderr (PyBullet and FMUs print to stdout).
"""

from __future__ import annotations

import os
import pickle
import struct
import subprocess
import sys
import threading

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


def serve() -> None:
    """The helper's main loop: (scenario, signals) in, a row out, until stdin closes."""
    from .runner import run_point

    replies = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())  # what the libraries print goes to stderr
    requests = sys.stdin.buffer
    while True:
        try:
            scenario, signals = _receive(requests)
        except EOFError:
            return
        _send(replies, run_point(scenario, signals))


class PointProcess:
    """One helper process (started on the first ``run``; started again if it died)."""

    def __init__(self):
        self._proc: subprocess.Popen | None = None
        self._lock = threading.Lock()

    def _start(self) -> subprocess.Popen:
        if self._proc is None or self._proc.poll() is not None:
            self._proc = subprocess.Popen(
                [sys.executable, "-c", "from biobot_cosim.studies.point_process import serve; serve()"],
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
