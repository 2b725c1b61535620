"""The co-simulation path of one FMU instance: set the inputs, doStep, read the outputs, in three
raw C calls (``FmuInstance.exchange`` for one instance, ``batch`` for many at once)."""

from __future__ import annotations

import ctypes


class CoSimulationStep:
    """fmi2DoStep / fmi3DoStep of one instance, with its output arguments allocated once."""

    def __init__(self, functions, fmi2: bool, component):
        self.fmi2 = fmi2
        self.function = functions["fmi2DoStep" if fmi2 else "fmi3DoStep"]
        self.component = component
        # fmi3DoStep's four output arguments (the flags are not used: no event mode)
        self._flag, self._last_time = ctypes.c_bool(), ctypes.c_double()
        self._out3 = (
            ctypes.byref(self._flag),
            ctypes.byref(self._flag),
            ctypes.byref(self._flag),
            ctypes.byref(self._last_time),
        )

    def __call__(self, t_s: float, dt_s: float) -> int:
        """Advance from t_s by dt_s; the FMI status."""
        if self.fmi2:
            return self.function(self.component, t_s, dt_s, 1)
        return self.function(self.component, t_s, dt_s, True, *self._out3)
