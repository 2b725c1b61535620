"""Helpers the tests share (not fixtures): code run in a child process."""

from __future__ import annotations

import multiprocessing
import os
import pickle
import traceback


def _child(conn, func, args):
    try:
        conn.send_bytes(pickle.dumps((True, func(*args))))
    except BaseException as exc:  # noqa: BLE001 - everything goes back to the parent, which re-raises it
        conn.send_bytes(pickle.dumps((False, (exc, traceback.format_exc()))))
    finally:
        conn.close()
        # pythonfmu3's export library (0.3.x) frees a static shared_ptr twice at process exit, which
        # corrupts the heap now and then (exit status 134): the child leaves without the finalisers
        os._exit(0)


def in_child_process(func, *args):
    """``func(*args)`` in a forked child process; its result, or its exception raised here.

    For code that loads FMUs made by pythonfmu3: their binaries crash now and then while a process
    exits, after all the work is done; a child that ends with os._exit keeps that out of the test
    session. ``func`` must be a module-level function and its result picklable.
    """
    parent, child = multiprocessing.Pipe(duplex=False)
    proc = multiprocessing.get_context("fork").Process(target=_child, args=(child, func, args))
    proc.start()
    child.close()
    try:
        ok, value = pickle.loads(parent.recv_bytes())
    except EOFError:
        proc.join()
        raise RuntimeError(f"the child process died with exit status {proc.exitcode} before it answered") from None
    proc.join()
    if not ok:
        exc, text = value
        raise exc from RuntimeError(f"in the child process:\n{text}")
    return value


GRID_STUDY = """
name = "{name}"
scenarios = {scenarios}
duration_s = {duration_s!r}
plots = ["speed_um_s"]
{extra}
[design]
kind = "grid"

[[design.variables]]
name = "T_ref_kPa"
key = "cell.parameters.T_ref"
values = {values}
"""


def grid_study_text(name: str, values: str, scenarios: str = '["paper:VS"]', duration_s: float = 0.6, extra: str = ""):
    """A one-variable grid study over T_ref (the study tests' shared file; ``values`` and ``scenarios`` in TOML)."""
    return GRID_STUDY.format(name=name, values=values, scenarios=scenarios, duration_s=duration_s, extra=extra)
