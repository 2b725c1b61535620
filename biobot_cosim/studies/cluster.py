"""The Dask cluster's life for a study: a running scheduler's address checked and probed (a server that
is no scheduler, or never answers, is an error within a bound), or an embedded ``LocalCluster`` on this
machine (refused from a script's unguarded top level, started with Ctrl-C kept for this process, shut
down in order without distributed's notes of the comms that close meanwhile); the number of workers
and the wait for workers."""

from __future__ import annotations

import asyncio
import contextlib
import contextvars
import logging
import math
import os
from collections.abc import Callable

from ..errors import BiobotError
from .main_guard import in_worker_start, main_guard_problem

WORKERS_TIMEOUT_S = 60.0  # how long a study waits for a worker when its cluster has none (at the start or later)
WORKERS_TIMEOUT_ENV = "BIOBOT_COSIM_WORKERS_TIMEOUT_S"  # sets it for the command line


class ClusterError(BiobotError):
    """The Dask scheduler cannot be reached or used, or the workers asked for cannot be had (also: no
    worker for the whole wait during a study, or the scheduler lost; what finished is then kept)."""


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
