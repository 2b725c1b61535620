"""One communication step of every cell FMU in a single native call.

Owns the ctypes binding of ``biobot_cosim/native/batch_exchange.c`` (built with the FMUs into
``build/fmus/cmake/native/``). For each co-simulation instance it sets the inputs, steps and
reads the outputs, in C, with the function pointers fmpy loaded. This is the orchestrator's fast
path: about 1 us per instance against 4-5 us through ctypes. A failing call is reported by the
instance that made it, with the same FmuError as ``CellFmu.exchange``. Model-exchange instances,
or a missing library, mean no batch: the orchestrator then exchanges instance by instance.
"""

from __future__ import annotations

import ctypes
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from . import fmu_build
from .cell_fmu import CellFmu


class _Slot(ctypes.Structure):
    _fields_ = [("fmi_version", ctypes.c_int), ("component", ctypes.c_void_p), ("set_real", ctypes.c_void_p),
                ("do_step", ctypes.c_void_p), ("get_real", ctypes.c_void_p),
                ("vr_in", ctypes.POINTER(ctypes.c_uint32)), ("n_in", ctypes.c_size_t),
                ("vr_out", ctypes.POINTER(ctypes.c_uint32)), ("n_out", ctypes.c_size_t)]


_LIBRARIES: dict[Path, ctypes.CDLL] = {}


def _library(path: Path) -> ctypes.CDLL | None:
    if path not in _LIBRARIES:
        if not path.exists():
            return None
        lib = ctypes.CDLL(str(path))
        lib.batch_exchange.restype = ctypes.c_int
        lib.batch_exchange.argtypes = [ctypes.POINTER(_Slot), ctypes.c_int, ctypes.c_double, ctypes.c_double,
                                       ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p, ctypes.c_int,
                                       ctypes.POINTER(ctypes.c_int)]
        _LIBRARIES[path] = lib
    return _LIBRARIES[path]


class BatchExchange:
    """The batch of ``cells``; ``inputs`` is an (n, in_width) array the caller fills before each
    ``exchange``, which returns the (n, out_width) outputs (both arrays are reused)."""

    def __init__(self, cells: Sequence[CellFmu], lib: ctypes.CDLL):
        self.cells = list(cells)
        n = len(self.cells)
        in_width = max(len(c.input_names) for c in self.cells)
        out_width = max(len(c.output_names) for c in self.cells)
        self.inputs = np.zeros((n, in_width))
        self.outputs = np.zeros((n, out_width))
        self._slots = (_Slot * n)()
        for slot, cell in zip(self._slots, self.cells, strict=True):
            fast = cell.fast_path()
            slot.fmi_version = fast["fmi_version"]
            slot.component = fast["component"]
            slot.set_real, slot.do_step, slot.get_real = fast["set_real"], fast["do_step"], fast["get_real"]
            slot.vr_in, slot.n_in = fast["vr_in"], len(cell.input_names)
            slot.vr_out, slot.n_out = fast["vr_out"], len(cell.output_names)
        self._fn = lib.batch_exchange
        self._args = (self._slots, n)
        self._io = (self.inputs.ctypes.data, in_width, self.outputs.ctypes.data, out_width)
        self._status = ctypes.c_int()
        self._p_status = ctypes.byref(self._status)

    @classmethod
    def for_cells(cls, cells: Sequence[CellFmu], library: Path | None = None) -> BatchExchange | None:
        """The batch, or None where it cannot serve (a model-exchange instance, no library)."""
        if not cells or any(c.interface != "co-simulation" for c in cells):
            return None
        lib = _library(library or fmu_build.batch_exchange_library())
        return cls(cells, lib) if lib is not None else None

    def exchange(self, t_s: float, dt_s: float) -> np.ndarray:
        """Advance every instance from t_s by dt_s with the rows of ``inputs``; the outputs."""
        code = self._fn(*self._args, t_s, dt_s, *self._io, self._p_status)
        if code >= 0:
            raise self.cells[code // 3].exchange_failure(code % 3, self._status.value, t_s, dt_s)
        return self.outputs
