"""Keeps an exception in a Python FMU's callback from corrupting the heap of the master's process.

pythonfmu 0.7 and pythonfmu3 0.3 share one C++ runtime. When a callback raises (``setup_experiment``
refusing tStart, ``exit_initialization_mode`` refusing a parameter, a getter before the model is
built), the runtime's ``handle_py_exception`` releases its three references (the slave class, the
instance, the instance's log queue) and turns the exception into an FMI error; the instance's
destructor (``fmi2FreeInstance``) releases the same three again, without checking. The instance was
freed at the first release, so the second one writes into freed memory, in every master that frees
an instance after a refused call (ours, libcosim, OMSimulator; fmpy's ``simulate_fmu`` frees none).

``WrapperSafe`` wraps every callback the runtime calls: when an exception leaves the outermost one
(the one the runtime called), it takes one extra reference to each of the three first, so the two
releases are balanced. A callback that returns never touches a count. The instance then lives until
the master frees it, as the runtime expects (its later calls, ``terminate`` included, find it alive).

``WrapperSafe.__init__`` also registers the runtime library's exit reset (``biobot_cosim.fmi.runtime_exit``:
the same runtime writes into freed memory as the process exits), whatever master loaded the FMU.
"""

from __future__ import annotations

import ctypes
import functools
from pathlib import Path

from ..fmi.runtime_exit import release_runtime_at_exit

# what the runtime calls by name (PyObject_CallMethod on the instance), FMI 2.0 and 3.0
CALLBACKS = (
    "setup_experiment",
    "enter_initialization_mode",
    "exit_initialization_mode",
    "do_step",
    "terminate",
    "get_real",
    "get_integer",
    "get_boolean",
    "get_string",
    "set_real",
    "set_integer",
    "set_boolean",
    "set_string",
    "get_float64",
    "get_int32",
    "get_int64",
    "get_uint64",
    "set_float64",
    "set_int32",
    "set_int64",
    "set_uint64",
    "_get_fmu_state",
    "_set_fmu_state",
)

_DEPTH = "_wrapper_safe_depth"


def _hold_for_the_runtime(instance) -> None:
    """One reference each to what the runtime releases once more than it took: the class it called, the
    instance and its log queue."""
    for obj in (type(instance), instance, getattr(instance, "log_queue", None)):
        if obj is not None:
            ctypes.pythonapi.Py_IncRef(ctypes.py_object(obj))


def _guarded(fn):
    @functools.wraps(fn)
    def call(self, *args, **kwargs):
        depth = self.__dict__.get(_DEPTH, 0)
        self.__dict__[_DEPTH] = depth + 1
        try:
            return fn(self, *args, **kwargs)
        except BaseException:
            if depth == 0:  # it leaves for the runtime: an inner callback's exception caught outside does not
                _hold_for_the_runtime(self)
            raise
        finally:
            self.__dict__[_DEPTH] = depth

    call._wrapper_safe = True
    return call


class WrapperSafe:
    """A base (before the wrapper's slave class) whose subclasses' runtime callbacks are wrapped, and
    whose runtime library resets its Python state before the C++ static destructors run at exit."""

    def __init__(self, **kwargs):
        resources = kwargs.get("resources")
        if resources:  # the FMU's resources folder: its binaries are beside it
            release_runtime_at_exit(Path(str(resources).removeprefix("file://")).parent)
        super().__init__(**kwargs)

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        for name in CALLBACKS:
            fn = getattr(cls, name, None)
            if fn is not None and not getattr(fn, "_wrapper_safe", False):
                setattr(cls, name, _guarded(fn))
