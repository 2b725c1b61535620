"""Reading and writing an FMU instance's variables.

Two ways: by name through fmpy's typed calls (parameters, start values, occasional reads), and
the raw path of every exchange: one C call sets all inputs and one reads all outputs, on
value-reference arrays and buffers prepared once. Both FMI 2.0 and 3.0.
"""

from __future__ import annotations

import ctypes
import math
import numbers
from collections.abc import Sequence

import numpy as np

REAL_TYPES = ("Real", "Float64", "Float32")
WHOLE_TYPES = ("Integer", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64", "Enumeration")


def real_number(value) -> float | None:
    """``value`` as a float if it is a real number (an int, a float, a Fraction, a NumPy integer or floating
    scalar, or a 0-d array of one: a torch or JAX scalar tensor too), else None: a bool, a string, a
    complex number are no command."""
    if isinstance(value, bool | np.bool_ | np.timedelta64 | np.datetime64):  # a duration is no number here
        return None
    if np.ma.isMaskedArray(value):  # a masked value is a missing one
        return None
    try:
        if isinstance(value, numbers.Real):
            x = float(value)
            if math.isinf(x) and np.isfinite(value):  # a finite number beyond any float (a long double 1e4000)
                return None
            return x
        if hasattr(value, "__array__") and not isinstance(value, str | bytes):
            try:
                a = np.asarray(value)
            except Exception:  # noqa: BLE001 - an object that says it is an array but is not
                return None
            if a.ndim == 0 and a.dtype.kind in "iuf":
                return float(a)
    except OverflowError:  # an integer or a fraction beyond any float (10**400)
        return None
    return None


def start_value_problem(kind: str, value) -> str | None:
    """Why ``value`` cannot be set to an FMU variable of type ``kind`` (None: it can), before the run: a
    bool or a string is no number, a number is no bool, a whole-number variable takes no fraction, a
    String variable takes a string."""
    x = real_number(value)
    if kind in REAL_TYPES:
        return None if x is not None and math.isfinite(x) else "expected a finite real number"
    if kind in WHOLE_TYPES:
        return None if x is not None and math.isfinite(x) and x.is_integer() else "expected a whole number"
    if kind == "Boolean":
        return None if isinstance(value, bool) else "expected true or false"
    if kind == "String":
        return None if isinstance(value, str) else "expected a string"
    return None


STATUS = ["OK", "Warning", "Discard", "Error", "Fatal", "Pending"]


def status_name(status: int) -> str:
    return STATUS[status] if 0 <= status < len(STATUS) else str(status)


def typed_accessors(fmu, fmi2: bool, var, where: str):
    """(getter, setter, cast) of fmpy's Python layer for the type of ``var``."""
    if var.type in ("Real", "Float64"):
        return (fmu.getReal, fmu.setReal, float) if fmi2 else (fmu.getFloat64, fmu.setFloat64, float)
    if var.type in ("Integer", "Int32"):
        return (fmu.getInteger, fmu.setInteger, int) if fmi2 else (fmu.getInt32, fmu.setInt32, int)
    if var.type == "Boolean":
        return fmu.getBoolean, fmu.setBoolean, bool
    from ..errors import FmuError

    raise FmuError(f"{where}: variable {var.name!r} has type {var.type}, which is not supported")


class RealExchange:
    """The inputs and outputs of an exchange as float64 buffers, set and read in one raw C call each.

    Args:
        functions: fmpy's table of the FMU's C functions.
        fmi2: FMI 2.0 (else 3.0).
        component: the instance handle.
        input_vrs, output_vrs: value references, in the order of the buffers.
    """

    def __init__(self, functions, fmi2: bool, component, input_vrs: Sequence[int], output_vrs: Sequence[int]):
        real = "Real" if fmi2 else "Float64"
        prefix = "fmi2" if fmi2 else "fmi3"
        self.fmi2 = fmi2
        self.set_function = functions[f"{prefix}Set{real}"]
        self.get_function = functions[f"{prefix}Get{real}"]
        self.component = component
        self.vr_in = (ctypes.c_uint32 * len(input_vrs))(*input_vrs)
        self.vr_out = (ctypes.c_uint32 * len(output_vrs))(*output_vrs)
        self.inputs = np.zeros(len(input_vrs))
        self.outputs = np.zeros(len(output_vrs))
        self._p_in = self.inputs.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self._p_out = self.outputs.ctypes.data_as(ctypes.POINTER(ctypes.c_double))

    def set_inputs(self) -> int:
        """fmi2SetReal / fmi3SetFloat64 of the whole input buffer; the FMI status."""
        n = len(self.inputs)
        if self.fmi2:
            return self.set_function(self.component, self.vr_in, n, self._p_in)
        return self.set_function(self.component, self.vr_in, n, self._p_in, n)

    def get_outputs(self) -> int:
        """fmi2GetReal / fmi3GetFloat64 into the output buffer; the FMI status."""
        n = len(self.outputs)
        if self.fmi2:
            return self.get_function(self.component, self.vr_out, n, self._p_out)
        return self.get_function(self.component, self.vr_out, n, self._p_out, n)
