"""One communication step of every co-simulation FMU instance in a single native call.

Owns the ctypes binding of ``native/batch_exchange.c`` (built with the FMUs). For each instance
it sets the inputs, steps and reads the outputs, in C, with the function pointers fmpy loaded:
about 1 us per instance against 4-5 us through ctypes. A failing call is reported by the
instance that made it, with the same FmuError as ``FmuInstance.exchange``. Model-exchange
instances, or a missing library, mean no batch: the caller then exchanges instance by instance.
"""

from __future__ import annotations

import ctypes
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..paths import native_library
from .instance import FmuInstance


class _Slot(ctypes.Structure):
    _fields_ = [
        ("fmi_version", ctypes.c_int),
        ("component", ctypes.c_void_p),
        ("set_real", ctypes.c_void_p),
        ("do_step", ctypes.c_void_p),
        ("get_real", ctypes.c_void_p),
        ("vr_in", ctypes.POINTER(ctypes.c_uint32)),
        ("n_in", ctypes.c_size_t),
        ("vr_out", ctypes.POINTER(ctypes.c_uint32)),
        ("n_out", ctypes.c_size_t),
    ]


_LIBRARIES: dict[Path, ctypes.CDLL] = {}


def _library(path: Path) -> ctypes.CDLL | None:
    if path not in _LIBRARIES:
        if not path.exists():
            return None
        lib = ctypes.CDLL(str(path))
        lib.batch_exchange.restype = ctypes.c_int
        lib.batch_exchange.argtypes = [
            ctypes.POINTER(_Slot),
            ctypes.c_int,
            ctypes.c_double,
            ctypes.c_double,
            ctypes.c_void_p,
            ctypes.c_int,
            ctypes.c_void_p,
            ctypes.c_int,
            ctypes.POINTER(ctypes.c_int),
        ]
        _LIBRARIES[path] = lib
    return _LIBRARIES[path]


def _address(function) -> int:
    return ctypes.cast(function, ctypes.c_void_p).value


class BatchExchange:
    """The batch of ``instances``; ``inputs`` is an (n, in_width) array the caller fills before each
    ``exchange``, which returns the (n, out_width) outputs (both arrays are reused)."""

    def __init__(self, instances: Sequence[FmuInstance], lib: ctypes.CDLL):
        self.instances = list(instances)
        n = len(self.instances)
        in_width = max(len(c.input_names) for c in self.instances)
        out_width = max(len(c.output_names) for c in self.instances)
        self.inputs = np.zeros((n, in_width))
        self.outputs = np.zeros((n, out_width))
        self._slots = (_Slot * n)()
        for slot, inst in zip(self._slots, self.instances, strict=True):
            slot.fmi_version = 2 if inst.fmi2 else 3
            slot.component = inst.component
            slot.set_real, slot.get_real = _address(inst.reals.set_function), _address(inst.reals.get_function)
            slot.do_step = _address(inst.do_step.function)
            slot.vr_in, slot.n_in = inst.reals.vr_in, len(inst.input_names)
            slot.vr_out, slot.n_out = inst.reals.vr_out, len(inst.output_names)
        self._fn = lib.batch_exchange
        self._args = (self._slots, n)
        self._io = (self.inputs.ctypes.data, in_width, self.outputs.ctypes.data, out_width)
        self._status = ctypes.c_int()
        self._p_status = ctypes.byref(self._status)

    @classmethod
    def for_instances(cls, instances: Sequence[FmuInstance], library: Path | None = None) -> BatchExchange | None:
        """The batch, or None where it cannot serve (a model-exchange instance, no library)."""
        if not instances or any(c.do_step is None for c in instances):
            return None
        lib = _library(library or native_library("batch_exchange"))
        return cls(instances, lib) if lib is not None else None

    def exchange(self, t_s: float, dt_s: float) -> np.ndarray:
        """Advance every instance from t_s by dt_s with the rows of ``inputs``; the outputs."""
        code = self._fn(*self._args, t_s, dt_s, *self._io, self._p_status)
        if code >= 0:
            raise self.instances[code // 3].exchange_failure(code % 3, self._status.value, t_s, dt_s)
        return self.outputs
