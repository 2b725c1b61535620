"""Work in a child process: for code that loads FMUs in another master (libcosim) or may crash.

A master that aborts (libcosim on a package it refuses, status 134) takes only the child with it.
The child does the work, sends its result back and leaves with ``os._exit``, without the
finalisers, and a failure inside is still raised here. (pythonfmu's runtime also corrupted the heap
as a process exited; that is fixed where the FMUs are instantiated: ``biobot_cosim.fmi.runtime_exit``.)
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import signal
import traceback


def _child(conn, func, args):
    # Ctrl-C reaches the whole process group: the parent takes it and ends this child with SIGTERM, which
    # ends it at once (the parent's own handlers, inherited by the fork, turned both into a KeyboardInterrupt
    # here, which could land in libcosim's finalisers and print "Exception ignored ... Traceback")
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        conn.send_bytes(pickle.dumps((True, func(*args))))
    except BaseException as exc:  # noqa: BLE001 - everything goes back to the parent, which re-raises it
        text = traceback.format_exc()
        try:
            payload = pickle.dumps((False, (exc, text)))
            pickle.loads(payload)  # some exceptions (fmpy's) pickle but do not unpickle
        except Exception:  # noqa: BLE001 - an exception that does not travel: its text
            payload = pickle.dumps((False, (RuntimeError(f"{type(exc).__name__}: {exc}"), text)))
        conn.send_bytes(payload)
    finally:
        conn.close()
        os._exit(0)


def in_child_process(func, *args):
    """``func(*args)`` in a forked child process; its result, or its exception raised here.

    ``func`` must be a module-level function and its result picklable.

    Raises:
        RuntimeError: the child died before it answered (its exit status named).
    """
    parent, child = multiprocessing.Pipe(duplex=False)
    proc = multiprocessing.get_context("fork").Process(target=_child, args=(child, func, args))
    proc.start()
    child.close()
    try:
        try:
            ok, value = pickle.loads(parent.recv_bytes())
        except EOFError:
            proc.join()
            raise RuntimeError(f"the child process died with exit status {proc.exitcode} before it answered") from None
        proc.join()
    finally:  # interrupted (Ctrl-C, SIGTERM turned into an exception) or done: no child left working
        parent.close()
        if proc.is_alive():
            proc.terminate()
            proc.join(5)
    if not ok:
        exc, text = value
        raise exc from RuntimeError(f"in the child process:\n{text}")
    return value
