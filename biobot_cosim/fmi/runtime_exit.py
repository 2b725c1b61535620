"""Keeps pythonfmu's runtime library from writing into freed memory as the process exits.

pythonfmu 0.7 and pythonfmu3 0.3 (one C++ runtime, copied into every FMU they build) keep the Python
state in a static ``std::shared_ptr`` and reset that pointer again in ``finalizePythonInterpreter``, a
function marked ``__attribute__((destructor))``. At exit the loader runs it *after* the C++ static
destructors have destroyed the pointer and freed its control block, so the reset decrements a count in
freed memory (valgrind: "Invalid read of size 4 in finalizePythonInterpreter ... inside a block of size
128 free'd", in every process that loaded a pythonfmu 0.7 FMU). When that block sat in one of glibc's
bins, the decrement broke the bin's links and the process aborted after all its work: "corrupted
double-linked list", status 134 (2 of 9 runs of ``pytest -n 2 tests/test_fmus_behave.py``).

``release_runtime_at_exit`` registers the loaded library's own ``finalizePythonInterpreter`` with the C
library's exit handlers (``__cxa_atexit``). Registered after the library's static destructors, it runs
before them: it resets the pointer while the pointer is alive, and the two later resets find nothing
to release. It keeps the ``dlopen`` reference it takes to such a library, so the library stays loaded
until the process exits and the handler never points into an unloaded one. A library without that
function (a C FMU's) is left as it was.
"""

from __future__ import annotations

import _ctypes
import ctypes
import os
import sys
from pathlib import Path

# the runtime binaries whose exit reset is registered (path -> the library, held so that it stays loaded)
RELEASED_AT_EXIT: dict[str, ctypes.CDLL] = {}
_NOT_A_RUNTIME: set[str] = set()  # loaded binaries without the reset (a C FMU's): looked at once
_BINARY_SUFFIX = {"linux": ".so", "darwin": ".dylib"}.get(sys.platform)


def release_runtime_at_exit(fmu_dir: str | Path | None) -> list[str]:
    """Register ``finalizePythonInterpreter`` of each pythonfmu binary this process has loaded from the
    FMU unpacked in ``fmu_dir`` (the folder holding ``binaries/``) with the C library's exit handlers,
    once per binary; the paths registered by this call. Nothing on a platform without ``dlopen``'s
    ``RTLD_NOLOAD`` (Windows), and never a library loaded here."""
    if not fmu_dir or _BINARY_SUFFIX is None or not hasattr(os, "RTLD_NOLOAD"):
        return []
    done = []
    for binary in sorted(Path(str(fmu_dir).removeprefix("file://")).glob(f"binaries/*/*{_BINARY_SUFFIX}")):
        key = str(binary.resolve())
        if key in RELEASED_AT_EXIT or key in _NOT_A_RUNTIME:
            continue
        try:  # only a library the process has loaded (RTLD_NOLOAD)
            lib = ctypes.CDLL(key, mode=os.RTLD_NOLOAD | os.RTLD_NOW)
        except OSError:
            continue
        reset = getattr(lib, "finalizePythonInterpreter", None)
        register = getattr(ctypes.CDLL(None), "__cxa_atexit", None)
        if reset is None or register is None:
            _NOT_A_RUNTIME.add(key)
            _ctypes.dlclose(lib._handle)  # the reference taken above: its unloading stays as it was
            continue
        register.argtypes = (ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p)
        register.restype = ctypes.c_int
        if register(ctypes.cast(reset, ctypes.c_void_p), None, None) == 0:  # no DSO handle: at exit only
            RELEASED_AT_EXIT[key] = lib
            done.append(key)
    return done
