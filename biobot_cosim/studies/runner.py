"""Running a study's points on a Dask cluster.

Owns the plan (every point on every base scenario, each scenario validated and its cell models
checked before anything is submitted, every problem listed), the task a worker runs (one
co-simulation in memory, its metrics flattened into one row, failures caught and recorded), the
client (an embedded ``distributed.LocalCluster`` on this machine, refused from a script's unguarded
top level, and shut down without noise; or a running scheduler) and the loop that submits what is not
done yet, records each run as it finishes (gathered in the background: the loop only looks, so Ctrl-C
and SIGTERM stop it at once), says and bounds a wait for workers when the cluster has none (the
last one left, the scheduler gone), and cancels the rest on an interrupt or at the end of that wait.
"""

from __future__ import annotations

import ast
import asyncio
import contextlib
import contextvars
import fnmatch
import logging
import math
import os
import sys
import time
import uuid
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from ..cosim.checks import check_cell_models
from ..cosim.recorder import signal_names
from ..cosim.scenario import Scenario, load
from ..errors import BiobotError, ScenarioError
from ..mechanics.robot import build_layout
from ..results.metrics import metric_names
from .designs import design_size
from .point_process import digests_here, run_in_point_process, run_point
from .study_file import Study, common_overrides  # noqa: F401 - common_overrides: re-exported
from .table import StudyTable
from .targets import target_problems

MAX_RUNS = 20_000  # a study plans at most this many runs unless asked (--max-runs): planning costs ~5 ms a run
WORKERS_TIMEOUT_S = 60.0  # how long a study waits for a worker when its cluster has none (at the start or later)
WORKERS_TIMEOUT_ENV = "BIOBOT_COSIM_WORKERS_TIMEOUT_S"  # sets it for the command line


class StudyInterrupted(BiobotError):
    """The study was stopped (Ctrl-C, SIGTERM) before every run finished; what finished is kept."""


class ClusterError(BiobotError):
    """The Dask scheduler cannot be reached or used, or the workers asked for cannot be had (also: no
    worker for the whole wait during a study, or the scheduler lost; what finished is then kept)."""


@dataclass(frozen=True)
class PlannedRun:
    """One point of the design on one base scenario, validated; or (``scenario`` None) one that a
    rerun found finished in the study's journal, which is not loaded or validated again."""

    point: int
    values: dict
    scenario: Scenario | None
    base_name: str = ""  # the base scenario's name (the table's ``scenario`` column)
    known_hash: str = ""  # the finished run's scenario hash, from the journal

    @property
    def hash(self) -> str:
        return self.scenario.hash if self.scenario is not None else self.known_hash

    @property
    def name(self) -> str:
        return self.scenario.name if self.scenario is not None else self.base_name


@dataclass
class Bases:
    """The study's base scenarios, each loaded once with the study's common overrides."""

    scenarios: dict[str, Scenario]  # by the reference in the study file
    common: list[str]
    labels: list[str]  # where each of ``common`` comes from


def check_study(study: Study, max_runs: int | None = MAX_RUNS) -> Bases:
    """Everything about the study that can be checked once, before any point is planned: its size, each
    base scenario with the common overrides (and their names: each a column value of its own), each
    design variable's key on each base, the metric, signal and plot patterns, the calibration targets.
    ``ScenarioError`` names the study file and key, once per problem."""
    where = str(study.path)
    settings, design = study.settings, study.design
    n_points, n_bases = design_size(design), len(settings.scenarios)
    if max_runs is not None and n_points * n_bases > max_runs:
        what = "at most" if design.kind == "calibrate" else ""
        raise ScenarioError(
            f"{where}: design: {what + ' ' if what else ''}{n_points} points x {n_bases} base scenario(s) = "
            f"{n_points * n_bases} runs, more than the limit of {max_runs}; raise it with --max-runs N if you mean it"
        )
    common, labels = common_overrides(study)
    problems: list[str] = []
    bases: dict[str, Scenario] = {}
    for ref, path in zip(settings.scenarios, study.base_paths(), strict=True):
        try:
            bases[ref] = load(path, common, labels)
        except ScenarioError as exc:
            problems += [f"{where}: scenarios: {ref}: {p}" for p in exc.problems]
    if problems:
        raise ScenarioError(list(dict.fromkeys(problems)))
    by_name: dict[str, str] = {}
    for ref, sc in bases.items():
        if sc.name in by_name:
            problems.append(
                f"{where}: scenarios: {ref!r} and {by_name[sc.name]!r} are both named {sc.name!r}, and the table "
                "tells base scenarios apart by name: give one of them another name (a file that extends it "
                'with name = "...")'
            )
        by_name[sc.name] = ref
    # each variable on each base at its first value, with the FMU's check of its parameters: a key the
    # scenarios or their cell models do not have is the study's (once, not once per point and arm)
    for i, v in enumerate(design.variables):
        first = design.points[0][v.name] if design.kind == "list" else v.values[0] if v.values else v.range[0]
        mine = v.overrides(first)
        for ref, path in zip(settings.scenarios, study.base_paths(), strict=True):
            try:
                found = check_cell_models(load(path, common + mine, labels + [f"design.variables[{i}]"] * len(mine)))
            except ScenarioError as exc:
                found = exc.problems
            if found:
                at = f"{where}: design.variables[{i}] ({v.name}) = {first!r} on {ref}"
                problems += [f"{at}: {p}" for p in found]
                break
    metrics, signals = set(), set()
    for sc in bases.values():
        columns = signal_names(build_layout(sc.settings.robot))
        metrics |= set(metric_names(columns, sc.environment.target_m is not None))
        signals |= set(columns)
    for key in ("metrics", "plots", "timeseries"):
        known = signals if key == "timeseries" else metrics
        for j, pattern in enumerate(getattr(settings, key)):
            if not any(fnmatch.fnmatchcase(name, pattern) for name in known):
                problems.append(
                    f"{where}: {key}[{j}]: {pattern!r} matches no {'signal' if key == 'timeseries' else 'metric'} "
                    f"of these scenarios (e.g. {', '.join(sorted(known)[:4])}; docs/studies.md)"
                )
    if design.kind == "calibrate":
        problems += target_problems(study, set(by_name), metrics)
    if problems:
        raise ScenarioError(list(dict.fromkeys(problems)))
    return Bases(bases, common, labels)


def plan_runs(
    study: Study, points: pd.DataFrame, bases: Bases | None = None, finished: dict | None = None
) -> list[PlannedRun]:
    """Every point on every base scenario; ``ScenarioError`` lists every problem of every point first.
    ``finished``: {(point, base scenario name): scenario hash} of the runs a rerun finds done in the
    study's journal (the same study and design: ``study.finished_in_folder``); those are not loaded or
    validated again."""
    bases = bases or check_study(study, max_runs=None)
    finished = finished or {}
    variables = study.design.variables
    runs, problems, checked = [], [], {}
    for ref, base in zip(study.settings.scenarios, study.base_paths(), strict=True):
        base_name = bases.scenarios[ref].name
        for row in points.to_dict("records"):  # any variable name (spaces, dashes): not itertuples
            values = {v.name: row[v.name] for v in variables}
            done_hash = finished.get((int(row["point"]), base_name))
            if done_hash:
                runs.append(PlannedRun(int(row["point"]), values, None, base_name, done_hash))
                continue
            mine = [(f"design.variables[{i}]", o) for i, v in enumerate(variables) for o in v.overrides(values[v.name])]
            try:
                sc = load(base, bases.common + [o for _, o in mine], bases.labels + [label for label, _ in mine])
            except ScenarioError as exc:
                problems += [(f"point {row['point']} {values}", p) for p in exc.problems]
                continue
            # the FMU checks depend on the cell models, which the designs rarely change: once per set-up
            key = (str(base), sc.cell.model_dump_json())
            if key not in checked:
                checked[key] = check_cell_models(sc)
            problems += [(f"point {row['point']} {values}", p) for p in checked[key]]
            runs.append(PlannedRun(int(row["point"]), values, sc))
    if problems:
        raise ScenarioError(_collapse(problems))
    return runs


def _collapse(problems: list[tuple[str, str]]) -> list[str]:
    """(point label, problem) pairs as lines, one per problem: the points that share it listed once."""
    by_problem: dict[str, list[str]] = {}
    for label, p in problems:
        by_problem.setdefault(p, [])
        if label not in by_problem[p]:
            by_problem[p].append(label)
    out = []
    for p, labels in by_problem.items():
        if len(labels) == 1:
            out.append(f"{labels[0]}: {p}")
        else:
            shown = ", ".join(labels[:3]) + (f" and {len(labels) - 3} more" if len(labels) > 3 else "")
            out.append(f"{len(labels)} points ({shown}): {p}")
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


def scheduler_problem(address: str) -> str | None:
    """Why ``address`` is not a Dask scheduler's address (``tcp://host:port``), or None."""
    from urllib.parse import urlsplit

    if not isinstance(address, str):
        return f"--scheduler {address!r}: give the scheduler's address as a string, tcp://HOST:PORT"
    parts = urlsplit(address)
    if parts.scheme not in ("tcp", "tls") or not parts.hostname:
        return f"--scheduler {address!r}: not a scheduler address; give tcp://HOST:PORT (e.g. tcp://127.0.0.1:8786)"
    try:
        port = parts.port
    except ValueError:
        return f"--scheduler {address!r}: the port must be a number from 1 to 65535"
    if port is None:
        return f"--scheduler {address!r}: no port; give tcp://HOST:PORT (a scheduler listens on 8786 by default)"
    if not 1 <= port <= 65535:
        return f"--scheduler {address!r}: the port must be a number from 1 to 65535"
    return None


def worker_count(workers: int | None, todo: int, say: Callable[[str], None] | None = None) -> int:
    """The embedded cluster's process workers: ``workers`` (>= 1; default one per core), at most one per
    core and one per run to do; an adjustment is said."""
    cores = os.cpu_count() or 1
    if workers is not None and (not isinstance(workers, int) or isinstance(workers, bool)):
        raise ClusterError(
            f"--workers {workers!r}: a whole number of 1 or more, not a {type(workers).__name__} "
            f"(default: one per core, {cores} here)"
        )
    if workers is not None and workers < 1:
        raise ClusterError(f"--workers {workers}: give 1 or more (default: one per core, {cores} here)")
    n = workers or cores
    if n > cores:
        if say:
            say(f"--workers {n}: more than the {cores} cores here, each run needs one; using {cores}")
        n = cores
    return max(1, min(n, todo))


_WORKERS_TIMEOUT: contextvars.ContextVar[float | None] = contextvars.ContextVar("workers_timeout_s", default=None)


def timeout_problem(value, name: str = "workers_timeout_s=") -> str | None:
    """Why ``value`` is no usable wait for workers, in seconds (a finite number above 0), or None."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return f"{name}{value!r}: a number of seconds above 0, not a {type(value).__name__}"
    if not math.isfinite(value) or value <= 0:
        return f"{name}{value!r}: a number of seconds above 0 (a finite one)"
    return None


def default_workers_timeout_s() -> float:
    """How long a study waits for a worker when its cluster has none: ``workers_timeout(...)``'s value
    where one is set (``bc.study(workers_timeout_s=...)``), else the ``BIOBOT_COSIM_WORKERS_TIMEOUT_S``
    environment variable (the command line's setting), else 60 s.

    Raises:
        ClusterError: the environment variable is not a number of seconds above 0.
    """
    value = _WORKERS_TIMEOUT.get()
    if value is not None:
        return float(value)
    text = os.environ.get(WORKERS_TIMEOUT_ENV, "").strip()
    if not text:
        return WORKERS_TIMEOUT_S
    try:
        seconds = float(text)
    except ValueError:
        seconds = text
    why = timeout_problem(seconds, f"{WORKERS_TIMEOUT_ENV}=")
    if why:
        raise ClusterError(why)
    return seconds


@contextlib.contextmanager
def workers_timeout(seconds: float | None):
    """The wait for workers (``workers_timeout_s``) of the studies run inside (None: the default)."""
    token = _WORKERS_TIMEOUT.set(seconds)
    try:
        yield
    finally:
        _WORKERS_TIMEOUT.reset(token)


def _rerun_main_file() -> Path | None:
    """The script that multiprocessing's spawn (how Dask starts its worker processes) runs again in
    every process it starts, or None: the rule of ``multiprocessing.spawn.get_preparation_data`` and
    ``_fixup_main_*`` (a module run with ``-m`` is run again unless it is a package's ``__main__``; a
    script is, unless it is IPython's launcher; an interactive session or ``-c`` has nothing to run)."""
    main = sys.modules.get("__main__")
    name = getattr(getattr(main, "__spec__", None), "name", None)
    if name is not None and (name == "__main__" or name.endswith(".__main__")):
        return None
    file = getattr(main, "__file__", None)
    if not isinstance(file, str) or Path(file).stem == "ipython":
        return None
    return Path(file)


def _guards(test: ast.expr) -> str | None:
    """Which branch of ``if test:`` runs only in the script's own process: "body" for
    ``__name__ == "__main__"`` (alone or in an ``and``), "orelse" for ``__name__ != "__main__"``."""
    if isinstance(test, ast.BoolOp) and isinstance(test.op, ast.And):
        return "body" if any(_guards(v) == "body" for v in test.values) else None
    if isinstance(test, ast.Compare) and len(test.ops) == 1:
        sides = [test.left, test.comparators[0]]
        names = any(isinstance(x, ast.Name) and x.id == "__name__" for x in sides)
        main = any(isinstance(x, ast.Constant) and x.value == "__main__" for x in sides)
        if names and main:
            return {ast.Eq: "body", ast.NotEq: "orelse"}.get(type(test.ops[0]))
        listed = isinstance(test.comparators[0], ast.Tuple | ast.List | ast.Set) and any(
            isinstance(x, ast.Constant) and x.value == "__main__" for x in test.comparators[0].elts
        )
        if isinstance(test.left, ast.Name) and test.left.id == "__name__" and listed:  # __name__ in ("__main__",)
            return {ast.In: "body", ast.NotIn: "orelse"}.get(type(test.ops[0]))
    return None


def _guarded(statements: list[ast.stmt], line: int) -> bool:
    """Whether ``line`` lies, among ``statements``, inside an ``if __name__ == "__main__":`` branch."""
    for node in statements:
        if not node.lineno <= line <= (node.end_lineno or node.lineno):
            continue
        if isinstance(node, ast.If):
            branch = _guards(node.test)
            inside_body = any(s.lineno <= line <= (s.end_lineno or s.lineno) for s in node.body)
            if branch == ("body" if inside_body else "orelse") and line > node.test.end_lineno:
                return True
        for field in ("body", "orelse", "finalbody", "handlers"):
            children = getattr(node, field, None)
            if isinstance(children, list) and children and _guarded(children, line):
                return True
        for case in getattr(node, "cases", []) or []:  # match statements
            if _guarded(case.body, line):
                return True
    return False


def main_guard_problem(caller: str = "bc.study") -> str | None:
    """Why starting the embedded cluster here would start the study again in every worker process, or
    None: Dask starts its workers with multiprocessing's spawn, which runs the ``__main__`` script again in
    each; a call of ``caller`` from the script's top level, outside ``if __name__ == "__main__":``, would
    run there too (a traceback per worker). Found from the script's text at the line its top level is
    running (a call inside a function counts where the function was called from the top level)."""
    main = sys.modules.get("__main__")
    file = _rerun_main_file()
    if file is None or main is None:
        return None
    frame, line = sys._getframe(1), None
    while frame is not None:  # the script's own top level: the outermost of its frames
        if frame.f_globals is main.__dict__ and frame.f_code.co_name == "<module>":
            line = frame.f_lineno
        frame = frame.f_back
    if line is None:
        return None
    try:
        tree = ast.parse(file.read_bytes(), str(file))
    except (OSError, SyntaxError, ValueError):
        return None
    if _guarded(tree.body, line):
        return None
    return (
        f"{file}:{line}: {caller} starts Dask worker processes, and each runs this script again, which would "
        f'start the study again there: call it under `if __name__ == "__main__":` (or pass scheduler= a '
        "running Dask scheduler)"
    )


def in_worker_start() -> bool:
    """Whether this is a process that multiprocessing's spawn is starting, running the parent's script
    again (as ``__mp_main__``) at its top level: a study called there is one ``main_guard_problem``
    missed (a guard it does not know), and must not start."""
    frame = sys._getframe(1)
    while frame is not None:
        if frame.f_code.co_name == "<module>" and frame.f_globals.get("__name__") == "__mp_main__":
            return True
        frame = frame.f_back
    return False


def refuse_unguarded_start(caller: str = "bc.study") -> None:
    """Refuse to start an embedded cluster from unguarded top-level code (``main_guard_problem``): a
    ``ClusterError`` in the script's process; in a worker process being started (spawn running the script
    again), one line on stderr and the process leaves (SystemExit: no traceback per worker).

    Raises:
        ClusterError: the call is not under ``if __name__ == "__main__":``.
    """
    if in_worker_start():
        raise SystemExit(
            f"error: {caller} was called in a Dask worker process as it started (multiprocessing runs the "
            f'script again in each): call it under `if __name__ == "__main__":`'
        )
    why = main_guard_problem(caller)
    if why:
        raise ClusterError(why)


def _probe(address: str, timeout_s: float, say: Callable[[str], None] | None = None) -> str | None:
    """Ask whatever listens at ``address`` who it is, in an event loop of its own (a server that never
    answers is abandoned cleanly at ``timeout_s``): None if a Dask scheduler answered, else why not. An
    answer slower than 2 s is waited for with a word (``say``)."""
    import asyncio
    import threading

    from distributed.comm import connect

    async def ask():
        comm = await asyncio.wait_for(connect(address, timeout=timeout_s), timeout_s)
        try:
            await asyncio.wait_for(comm.write({"op": "identity"}), timeout_s)
            return await asyncio.wait_for(comm.read(), timeout_s)
        finally:
            comm.abort()

    box: dict = {}

    def run():
        try:
            box["reply"] = asyncio.run(ask())
        except BaseException as exc:  # noqa: BLE001 - handed to the caller's thread
            box["error"] = exc

    thread = threading.Thread(target=run, daemon=True)  # the caller may be inside a running loop (a notebook)
    thread.start()
    thread.join(min(2.0, timeout_s))
    if thread.is_alive() and say:
        say(f"{address}: no answer yet; waiting up to {timeout_s:g} s for the scheduler to answer (Ctrl-C stops)")
    thread.join(3 * timeout_s + 5)
    reply = box.get("reply")
    if isinstance(reply, dict) and reply.get("type") == "Scheduler":
        return None
    if "error" in box:
        exc = box["error"]
        why = "no answer" if isinstance(exc, asyncio.TimeoutError | TimeoutError) else f"{type(exc).__name__}: {exc}"
    else:
        why = "no answer" if thread.is_alive() else f"it answered as {str(reply)[:80]!r}"
    why = why.splitlines()[0][:200]
    return f"something listens there but no Dask scheduler answered within {timeout_s:g} s ({why})"


def _connect(address: str, timeout_s: float, say: Callable[[str], None] | None = None):
    """A Client of the scheduler at ``address`` (or ClusterError, within about ``timeout_s``): a closed
    port, a server that is not a scheduler (which may never answer), a scheduler that does not answer."""
    import socket
    from urllib.parse import urlsplit

    from distributed import Client

    parts = urlsplit(address)
    try:
        socket.create_connection((parts.hostname, parts.port), timeout=min(5.0, timeout_s)).close()
    except OSError as exc:
        raise ClusterError(
            f"--scheduler {address}: cannot connect ({exc.strerror or exc}); is `dask scheduler` running there?"
        ) from None
    why = _probe(address, timeout_s, say)
    if why:
        raise ClusterError(f"--scheduler {address}: {why}")
    try:
        return Client(address, timeout=f"{timeout_s}s")
    except (OSError, TimeoutError) as exc:
        raise ClusterError(f"--scheduler {address}: the scheduler did not take the client: {exc}") from None


@contextlib.contextmanager
def _ignoring_sigint():
    """SIGINT ignored while the embedded cluster starts its processes, which inherit it: a Ctrl-C to the
    process group then reaches only this process, which stops the study and closes the cluster (no
    tracebacks from the workers, their nannies or the point processes). (Blocking it instead, to keep a
    Ctrl-C of the start for afterwards, does not reach them: distributed starts them from threads of its
    own, whose signal mask is not this thread's.)"""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


@contextlib.contextmanager
def dask_client(
    scheduler: str | None = None,
    workers: int | None = None,
    timeout_s: float = 20.0,
    workers_timeout_s: float | None = None,
    say: Callable[[str], None] | None = None,
):
    """A Dask client: of a running scheduler (``tcp://host:8786``), or of an embedded LocalCluster on
    this machine (``workers`` process workers, listening on 127.0.0.1), shut down at the end (the
    client, then the cluster: its workers retired before its scheduler closes, without distributed's
    notes of the comms that closed meanwhile). A scheduler without workers is waited on for
    ``workers_timeout_s`` (default ``default_workers_timeout_s()``), said with ``say``.

    Raises:
        ClusterError: the address is not a scheduler's, none answers there within ``timeout_s``, no worker
            joins it within ``workers_timeout_s``; the embedded cluster asked for from a script's top level
            outside ``if __name__ == "__main__":`` (its worker processes would run the script again).
    """
    import dask
    from distributed import Client, LocalCluster

    wait_s = workers_timeout_s if workers_timeout_s is not None else default_workers_timeout_s()
    if scheduler:
        why = scheduler_problem(scheduler)
        if why:
            raise ClusterError(why)
        client = _connect(scheduler, timeout_s, say)
        try:
            if not client.scheduler_info().get("workers"):
                if say:
                    say(
                        f"{scheduler}: the scheduler has no workers yet; waiting up to {wait_s:g} s for one "
                        "(Ctrl-C stops)"
                    )
                try:
                    client.wait_for_workers(1, timeout=wait_s)
                except TimeoutError:
                    raise ClusterError(
                        f"--scheduler {scheduler}: no worker joined the scheduler within {wait_s:g} s; "
                        f"start some: dask worker {scheduler} --nthreads 1"
                    ) from None
            yield client
        finally:
            with _closed_comms_quiet(), contextlib.suppress(Exception):  # a scheduler gone: a short wait
                client.close(timeout=10)
        return
    refuse_unguarded_start("a study on the embedded cluster")
    try:
        import bokeh  # noqa: F401 - the dashboard needs it

        dashboard = "127.0.0.1:0"
    except ImportError:
        dashboard = None
    dask.config.set({"distributed.worker.profile.enabled": False, "distributed.nanny.pre-spawn-environ": {}})
    cluster = client = None
    try:
        with _ignoring_sigint():
            try:
                cluster = LocalCluster(
                    n_workers=workers or os.cpu_count() or 1,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=dashboard,
                    silence_logs=logging.ERROR,  # the workers' warnings (a cancelled task, ...) are not the user's
                )
            except (OSError, RuntimeError, TimeoutError) as exc:  # a worker process that died as it started, ...
                why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                raise ClusterError(
                    f"the embedded LocalCluster did not start ({why}); what its worker processes said is above"
                ) from None
        client = Client(cluster)
        yield client
    finally:  # also after a SIGTERM (a KeyboardInterrupt) as the client was made
        if cluster is not None:
            _close_embedded(client, cluster)


def _is_closed_comm(record: logging.LogRecord) -> bool:
    """Whether ``record`` is distributed's (or tornado's) note of a comm that closed: a worker's heartbeat
    to a scheduler that is closing, a stream cut as its peer left."""
    if not record.name.startswith(("distributed", "tornado", "asyncio")):
        return False
    exc = record.exc_info[1] if record.exc_info else None
    if isinstance(exc, OSError | asyncio.CancelledError):  # CommClosedError, StreamClosedError, a reconnection
        return True  # the close cancelled
    text = record.getMessage()
    return any(w in text for w in ("CommClosedError", "StreamClosedError", "Stream is closed", "Connection reset"))


class _ClosedComms(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return not _is_closed_comm(record)


def _log_handlers() -> list[logging.Handler]:
    """The handlers of the root logger and of distributed's and tornado's loggers."""
    handlers = list(logging.getLogger().handlers)
    for name, logger in list(logging.Logger.manager.loggerDict.items()):
        if isinstance(logger, logging.Logger) and name.startswith(("distributed", "tornado", "asyncio")):
            handlers += [h for h in logger.handlers if h not in handlers]
    return handlers


def quiet_closed_comms() -> None:
    """From now on, in this process, no note of a comm that closed (``_is_closed_comm``): run on the
    embedded cluster's workers as it shuts down (they end with it)."""
    for h in _log_handlers():
        if not any(isinstance(f, _ClosedComms) for f in h.filters):
            h.addFilter(_ClosedComms())


@contextlib.contextmanager
def _closed_comms_quiet():
    """No note of a comm that closed in this process while inside (the scheduler and the nannies of the
    embedded cluster live here); the handlers as they were afterwards."""
    added = []
    for h in _log_handlers():
        f = _ClosedComms()
        h.addFilter(f)
        added.append((h, f))
    try:
        yield
    finally:
        for h, f in added:
            h.removeFilter(f)


def _close_embedded(client, cluster) -> None:
    """Shut the embedded cluster down in order: its workers told to keep the closed comms of the shutdown to
    themselves, the client (if one was made) closed, then the cluster (which retires its workers before it
    closes the scheduler), each bounded; nothing said of the comms that close meanwhile."""
    with _closed_comms_quiet():
        if client is not None:
            with contextlib.suppress(Exception):
                client.run(quiet_closed_comms, on_error="ignore")
            with contextlib.suppress(Exception):
                client.close(timeout=10)
        with contextlib.suppress(Exception):
            cluster.close(timeout=30)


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
