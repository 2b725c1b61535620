"""The Dask side of a study (issue 27): a cluster that loses its workers or its scheduler is said and
waited on for a bounded time, Ctrl-C and SIGTERM stop the wait, a quiet study prints nothing, a script
without its `if __name__ == "__main__":` guard is refused in one line, bc.study's arguments are checked
first, an interrupted study in a temporary folder says truthfully where its runs are, and a point
process stops when its worker dies."""

from __future__ import annotations

import contextlib
import json
import logging
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

import biobot_cosim as bc
from biobot_cosim.errors import BiobotError, OutputError, ScenarioError
from biobot_cosim.studies import cluster as study_cluster
from biobot_cosim.studies import runner
from biobot_cosim.studies.cluster import ClusterError
from biobot_cosim.studies.runner import StudyInterrupted

DASK = str(Path(sys.executable).parent / "dask")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _journal(folder: Path) -> list[dict]:
    path = folder / "points.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


def _grid(values: list[float], duration_s: float = 0.3, name: str = "dask") -> dict:
    return {
        "name": name,
        "scenarios": ["paper:VS"],
        "duration_s": duration_s,
        "design": {"kind": "grid", "variables": [{"name": "T", "key": "cell.parameters.T_ref", "values": values}]},
    }


class _Cluster:
    """A `dask scheduler` on 127.0.0.1 and the `dask worker`s the test starts, each a process group of its
    own (the worker's nanny, worker process and point process die together), each with a bounded life;
    all stopped by ``close``."""

    def __init__(self):
        self.port = _free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.procs: list[subprocess.Popen] = []
        self.scheduler = self._start(
            [DASK, "scheduler", "--host", "127.0.0.1", "--port", str(self.port), "--no-dashboard"]
            + ["--idle-timeout", "120"]
        )
        deadline = time.time() + 30
        while time.time() < deadline:
            with contextlib.suppress(OSError):
                socket.create_connection(("127.0.0.1", self.port), timeout=1).close()
                return
            time.sleep(0.2)
        raise RuntimeError("the test's scheduler did not start")

    def _start(self, argv) -> subprocess.Popen:
        proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        self.procs.append(proc)
        return proc

    def worker(self, name: str) -> subprocess.Popen:
        """A worker of one thread, joined when this returns."""
        from distributed import Client

        proc = self._start(
            [DASK, "worker", self.address, "--name", name, "--nworkers", "1", "--nthreads", "1", "--no-dashboard"]
            + ["--host", "127.0.0.1", "--lifetime", "120", "--death-timeout", "30"]
        )
        with Client(self.address, timeout="30s") as c:
            c.wait_for_workers(1, timeout=60)
        return proc

    @staticmethod
    def kill(proc: subprocess.Popen) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)

    def close(self) -> None:
        for p in reversed(self.procs):
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGTERM)
        for p in self.procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.kill(p)


@pytest.fixture
def cluster():
    c = _Cluster()
    try:
        yield c
    finally:
        c.close()


def _on_first_update(monkeypatch, action):
    """Run ``action`` once, when the study records its first finished run (in the study's main thread)."""
    original, fired = runner.Progress.update, []

    def update(self, *args, **kwargs):
        original(self, *args, **kwargs)
        if not fired:
            fired.append(time.monotonic())
            action()

    monkeypatch.setattr(runner.Progress, "update", update)
    return fired


# -- 1. a cluster without workers (or without its scheduler) is said, bounded, and stoppable ----------
@pytest.mark.slow  # a scheduler and workers of its own, killed: 4-13 s (make test-slow)
def test_a_study_whose_only_worker_dies_says_so_ends_after_the_wait_and_stops_on_sigterm(
    land_fmus, tmp_path, cluster, monkeypatch, capfd
):
    out = tmp_path / "out"
    grid = _grid([4.0, 5.0, 6.0, 7.0, 8.0, 9.0], duration_s=5.0)
    # (a) the worker dies after the first run: the wait is said at once and ends after workers_timeout_s
    worker = cluster.worker("w-a")
    fired = _on_first_update(monkeypatch, lambda: cluster.kill(worker))
    with pytest.raises(ClusterError) as caught:
        bc.study(grid, scheduler=cluster.address, output=out, workers_timeout_s=2)
    waited = time.monotonic() - fired[0]
    text = str(caught.value)
    assert f"scheduler={cluster.address!r}: the scheduler had no workers (the last one left) for 2 s" in text, text
    assert "runs are done and kept in" in text and "\n" not in text and "--scheduler" not in text, text
    assert 2 <= waited < 12, waited
    err = capfd.readouterr().err
    assert f"{cluster.address}: the scheduler has no workers (the last one left); waiting up to 2 s for one" in err
    done = [r for r in _journal(out) if r["status"] == "complete"]
    assert 1 <= len(done) < 6 and not [r for r in _journal(out) if r["status"] != "complete"]

    # (b) the command line, its worker killed during the study: SIGTERM ends the wait at once, exit 130,
    # what finished kept (the wait here is 60 s)
    monkeypatch.undo()
    worker = cluster.worker("w-b")
    log = tmp_path / "stderr.txt"
    with log.open("w") as stderr:
        proc = subprocess.Popen(
            [sys.executable, "-m", "biobot_cosim", "study", str(_file(tmp_path, grid)), "-o", str(out)]
            + ["--scheduler", cluster.address],
            stdout=subprocess.DEVNULL,
            stderr=stderr,
            env={**os.environ, study_cluster.WORKERS_TIMEOUT_ENV: "60"},
        )
        try:
            before = len(_journal(out))
            _wait_for(lambda: len(_journal(out)) > before, 60)
            cluster.kill(worker)
            _wait_for(lambda: "the scheduler has no workers (the last one left)" in log.read_text(), 20)
            t0 = time.monotonic()
            proc.send_signal(signal.SIGTERM)
            assert proc.wait(timeout=20) == 130
            assert time.monotonic() - t0 < 10
        finally:
            if proc.poll() is None:
                proc.kill()
    err = log.read_text()
    assert "interrupted: " in err and "runs are done and kept in" in err and "Traceback" not in err, err
    assert len([r for r in _journal(out) if r["status"] == "complete"]) > len(done)


@pytest.mark.slow  # a scheduler and workers of its own, killed: 4-13 s (make test-slow)
def test_a_study_whose_scheduler_dies_is_one_error_and_records_no_lost_runs(
    land_fmus, tmp_path, cluster, monkeypatch, capfd
):
    # the client cancels every pending run when its connection closes: not rows of the table (they run
    # again next time), one error naming the scheduler, nothing else said (no traceback of the reconnection)
    cluster.worker("w-c")
    _on_first_update(monkeypatch, lambda: cluster.kill(cluster.scheduler))
    other = tmp_path / "other"
    t0 = time.monotonic()
    with pytest.raises(ClusterError) as caught:
        bc.study(_grid([4.0, 5.0, 6.0, 7.0], 5.0, "lost"), scheduler=cluster.address, output=other, quiet=True)
    assert str(caught.value).startswith(
        f"scheduler={cluster.address!r}: the scheduler was lost: the connection to it closed; 1 of 4 runs are done"
    ), str(caught.value)
    assert time.monotonic() - t0 < 60
    assert [r["status"] for r in _journal(other)] == ["complete"]
    out, err = capfd.readouterr()
    assert out == "" and err == "", (out, err)


def _file(folder: Path, grid: dict) -> Path:
    """The study file of ``grid`` (the command line's form of the same study: its table resumes there)."""
    from biobot_cosim.api.studies import _study_text

    f = folder / f"{grid['name']}.toml"
    f.write_text(_study_text(grid))
    return f


def _wait_for(condition, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError("timed out")
        time.sleep(0.1)


@pytest.mark.slow  # long (a process, a cluster or a build of its own): the slow tier, which CI runs too
def test_a_scheduler_slow_to_answer_is_waited_on_with_a_word():
    class Silent(BaseHTTPRequestHandler):
        def do_GET(self):  # noqa: N802 - the http.server API
            self.send_response(200)
            self.end_headers()

        def log_message(self, *args):
            pass

    server = ThreadingHTTPServer(("127.0.0.1", 0), Silent)
    server.daemon_threads = True
    threading.Thread(target=server.serve_forever, daemon=True).start()
    notes: list[str] = []
    try:
        with pytest.raises(ClusterError, match="no Dask scheduler answered within 3 s"):
            with study_cluster.dask_client(f"tcp://127.0.0.1:{server.server_port}", timeout_s=3, say=notes.append):
                pass
    finally:
        server.shutdown()
    assert notes == [
        f"tcp://127.0.0.1:{server.server_port}: no answer yet; waiting up to 3 s for the scheduler to answer "
        "(Ctrl-C stops)"
    ]


def test_the_wait_for_workers_is_set_by_the_api_or_the_environment(monkeypatch):
    monkeypatch.delenv(study_cluster.WORKERS_TIMEOUT_ENV, raising=False)
    assert study_cluster.default_workers_timeout_s() == 60.0
    monkeypatch.setenv(study_cluster.WORKERS_TIMEOUT_ENV, "7.5")
    assert study_cluster.default_workers_timeout_s() == 7.5
    with study_cluster.workers_timeout(3):
        assert study_cluster.default_workers_timeout_s() == 3.0
    assert study_cluster.default_workers_timeout_s() == 7.5
    for bad in ("abc", "0", "-1", "inf"):
        monkeypatch.setenv(study_cluster.WORKERS_TIMEOUT_ENV, bad)
        with pytest.raises(ClusterError, match=rf"{study_cluster.WORKERS_TIMEOUT_ENV}="):
            study_cluster.default_workers_timeout_s()


# -- 2. a quiet study prints nothing, its cluster's shutdown included ---------------------------------
@pytest.mark.slow  # long (a process, a cluster or a build of its own): the slow tier, which CI runs too
def test_a_quiet_study_prints_nothing(land_fmus, capfd):
    table = bc.study(_grid([9.2, 12.0], duration_s=0.3), workers=2, quiet=True)
    assert list(table.status) == ["complete", "complete"]
    out, err = capfd.readouterr()
    assert out == "" and err == "", (out, err)


def test_the_notes_of_closed_comms_are_kept_out_only_during_the_close():
    from distributed.comm.core import CommClosedError

    def record(name: str, exc: BaseException | None, text: str = "heartbeat failed") -> logging.LogRecord:
        info = (type(exc), exc, None) if exc is not None else None
        return logging.LogRecord(name, logging.ERROR, __file__, 1, text, (), info)

    closed = record("distributed.worker", CommClosedError("in <TCP>: Stream is closed"))
    other = record("distributed.worker", ValueError("a real problem"), "Compute failed")
    assert study_cluster._is_closed_comm(closed) and not study_cluster._is_closed_comm(other)
    assert not study_cluster._is_closed_comm(record("biobot", CommClosedError("x")))  # only distributed's own
    handler = logging.StreamHandler()
    logging.getLogger("distributed").addHandler(handler)
    try:
        with study_cluster._closed_comms_quiet():
            assert not handler.filter(closed) and handler.filter(other)
        assert handler.filter(closed)  # after the close, as before
    finally:
        logging.getLogger("distributed").removeHandler(handler)


# -- 3. a script without its guard --------------------------------------------------------------------
def test_a_script_without_its_main_guard_is_refused_in_one_line(tmp_path):
    script = tmp_path / "no_guard.py"
    script.write_text(
        "import biobot_cosim as bc\n"
        f"grid = {_grid([9.2])!r}\n"
        "table = bc.study(grid, workers=2, quiet=True)\n"
        "print('ran', len(table))\n"
    )
    t0 = time.monotonic()
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert done.returncode == 1 and "ran" not in done.stdout
    lines = done.stderr.strip().splitlines()
    assert lines[-1] == (
        f"biobot_cosim.studies.cluster.ClusterError: {script}:3: bc.study starts Dask worker processes, and each "
        "runs this script again, which would start the study again there: call it under "
        '`if __name__ == "__main__":` (or pass scheduler= a running Dask scheduler)'
    ), done.stderr
    # refused before any cluster started: no worker's traceback, nothing else said
    assert done.stderr.count("Traceback") == 1 and "bootstrapping" not in done.stderr
    assert "distributed" not in done.stderr and time.monotonic() - t0 < 60


def test_the_guard_is_found_where_the_scripts_top_level_is(tmp_path):
    script = tmp_path / "guards.py"
    script.write_text(
        "from biobot_cosim.studies.main_guard import main_guard_problem\n"
        "def check(label):\n"
        "    print(label, 'refused' if main_guard_problem() else 'ok')\n"
        "def main():\n"
        "    check('in a function called under the guard')\n"
        "check('top level')\n"
        "def unguarded():\n"
        "    check('in a function called from the top level')\n"
        "unguarded()\n"
        "if __name__ == '__main__':\n"
        "    check('under the guard')\n"
        "    main()\n"
        "if __name__ in ('__main__',):\n"
        "    check('under an in-guard')\n"
        "if __name__ != '__main__':\n"
        "    pass\n"
        "else:\n"
        "    check('in the else of a != guard')\n"
        "try:\n"
        "    if '__main__' == __name__:\n"
        "        check('under a guard inside try')\n"
        "finally:\n"
        "    pass\n"
    )
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == [
        "top level refused",
        "in a function called from the top level refused",
        "under the guard ok",
        "in a function called under the guard ok",
        "under an in-guard ok",
        "in the else of a != guard ok",
        "under a guard inside try ok",
    ]
    # python -c and a package's __main__ are not run again by the workers: no check there
    inline = subprocess.run(
        [sys.executable, "-c", "from biobot_cosim.studies.main_guard import main_guard_problem as m; print(m())"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert inline.stdout.strip() == "None"


# -- 4. bc.study's arguments -------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs, kind, message",
    [
        (dict(workers="1"), ClusterError, "workers='1': a whole number of 1 or more, not a str"),
        (dict(workers=1.5), ClusterError, "workers=1.5: a whole number of 1 or more, not a float"),
        (dict(workers=True), ClusterError, "workers=True: a whole number of 1 or more, not a bool"),
        (dict(workers=0), ClusterError, "workers=0: give 1 or more"),
        (dict(workers=-1), ClusterError, "workers=-1: give 1 or more"),
        (dict(scheduler=8786), ClusterError, "scheduler=8786: a running Dask scheduler's address as a string"),
        (dict(scheduler="localhost"), ClusterError, "scheduler='localhost': not a scheduler address"),
        (dict(output=5), OutputError, "output=5: a folder, as a str or a pathlib.Path, not an int"),
        (dict(output=b"out"), OutputError, "output=b'out': a folder, as a str or a pathlib.Path, not a bytes"),
        (dict(output=""), OutputError, "output='': names no folder"),
        (dict(set=["a=1"]), ScenarioError, "set=['a=1']: a dict of key paths to values"),
        (dict(set={1: 2}), ScenarioError, "set: 1: a key path is a string"),
        (dict(set={"robot.E_Pa": object()}), ScenarioError, "set['robot.E_Pa']: "),
        (dict(quiet="yes"), BiobotError, "quiet='yes': True or False, not a str"),
        (dict(retry_failed=None), BiobotError, "retry_failed=None: True or False, not a NoneType"),
        (dict(workers_timeout_s="3"), ClusterError, "workers_timeout_s='3': a number of seconds above 0"),
        (dict(workers_timeout_s=0), ClusterError, "workers_timeout_s=0: a number of seconds above 0"),
        (dict(workers_timeout_s=float("nan")), ClusterError, "workers_timeout_s=nan: a number of seconds above 0"),
    ],
)
def test_every_argument_of_study_is_checked_first_in_one_line(tmp_path, kwargs, kind, message):
    kwargs.setdefault("output", tmp_path / "never")
    with pytest.raises(kind) as caught:
        bc.study(_grid([9.2]), **kwargs)
    text = str(caught.value)
    assert text.startswith(message) and "\n" not in text, text
    assert "--" not in text and not (tmp_path / "never").exists()  # the API's words; nothing made


@pytest.mark.parametrize("study", [None, 5, b"study.toml", ""])
def test_a_study_of_the_wrong_kind_is_one_line(study):
    with pytest.raises(ScenarioError, match=r"^study: ") as caught:
        bc.study(study)
    assert "\n" not in str(caught.value)


def test_the_runners_own_checks_refuse_the_wrong_types():
    with pytest.raises(ClusterError, match=r"^--workers '2': a whole number of 1 or more, not a str"):
        study_cluster.worker_count("2", 4)
    assert study_cluster.scheduler_problem(8786).startswith(
        "--scheduler 8786: give the scheduler's address as a string"
    )


# -- 5. an interrupted study in a temporary folder ----------------------------------------------------
@pytest.mark.slow  # long (a process, a cluster or a build of its own): the slow tier, which CI runs too
def test_an_interrupted_study_in_a_temporary_folder_keeps_it_and_says_where(land_fmus, tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # this test's temporary folders, to look at

    def interrupt():
        raise KeyboardInterrupt  # as Ctrl-C while the study waits for its runs

    grid = _grid([9.2, 12.0, 13.0, 14.0], duration_s=0.3)
    _on_first_update(monkeypatch, interrupt)
    with pytest.raises(StudyInterrupted) as caught:
        bc.study(grid, workers=1, quiet=True)
    text = str(caught.value)
    (kept,) = tmp_path.glob("biobot-study-*/out")
    assert text == (
        f"interrupted: 1 of 4 runs are done and kept in {kept}, the temporary folder of output=None, kept because "
        f"the study stopped early (delete it when done); pass output={str(kept)!r} to run the rest"
    )
    assert [r["status"] for r in _journal(kept)] == ["complete"]
    monkeypatch.undo()
    table = bc.study(grid, workers=1, quiet=True, output=kept)  # as the message says: the rest runs there
    assert table.attrs["reused"] == 1 and list(table.status) == ["complete"] * 4


def test_a_temporary_folder_without_finished_runs_is_removed_and_not_named(tmp_path, monkeypatch):
    import biobot_cosim.studies.study as study_module

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))

    def interrupted(path, folder, *args, **kwargs):
        folder.mkdir(parents=True)
        (folder / "points.jsonl").write_text("")
        raise StudyInterrupted(f"interrupted: 0 of 1 runs are done and kept in {folder}; run the same command again")

    monkeypatch.setattr(study_module, "run_study", interrupted)
    with pytest.raises(StudyInterrupted) as caught:
        bc.study(_grid([9.2]), workers=1, quiet=True)
    assert str(caught.value) == (
        "interrupted: no run had finished, so nothing is kept (output=None: its temporary folder is removed)"
    )
    assert not list(tmp_path.glob("biobot-study-*"))


# -- 6. a point process whose worker dies stops its point ---------------------------------------------
@pytest.mark.slow  # a scheduler and workers of its own, killed: 4-13 s (make test-slow)
def test_a_point_process_stops_its_point_when_its_worker_dies(land_fmus, tmp_path):
    # a stand-in for a worker: it hands its point process a long run (about 25 s) and says the helper's
    # pid; killed, its helper must not go on computing a row nobody will read
    parent = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, threading\n"
            "import biobot_cosim as bc\n"
            "from biobot_cosim.studies.point_process import PointProcess\n"
            "sc = bc.load_scenario('paper:VS', set={'simulation.duration_s': 600.0})\n"
            "p = PointProcess()\n"
            "proc = p._start()\n"
            "print(proc.pid, flush=True)\n"
            "p.run(sc, [])\n",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    helper = int(parent.stdout.readline())
    try:
        time.sleep(3.0)  # the helper has imported and is running the point
        assert _alive(helper)
        parent.kill()
        parent.wait(timeout=10)
        _wait_for(lambda: not _alive(helper), 5)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.kill(helper, signal.SIGKILL)
    err = parent.stderr.read()
    assert "Traceback" not in err, err


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(") ")[-1][0] != "Z"  # a zombie has finished
    except FileNotFoundError:
        return False


def test_an_embedded_cluster_that_cannot_start_is_one_error(monkeypatch):
    import distributed

    def broken(*args, **kwargs):
        raise RuntimeError("Nanny failed to start.")

    monkeypatch.setattr(distributed, "LocalCluster", broken)
    with pytest.raises(ClusterError, match=r"^the embedded LocalCluster did not start \(Nanny failed to start.\)"):
        with study_cluster.dask_client(workers=1):
            pass
