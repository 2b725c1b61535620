"""The mechanics FMU for FMI 3.0 (pythonfmu3): the same ``mechanics_slave.MechanicsSlave`` and the same
variables as the FMI 2.0 one (``mechanics_fmu``), plus FMI 3.0's independent variable ``time``.

libcosim imports FMI 2.0 only: the SSP package uses the FMI 2.0 FMU; this one is for FMI 3.0
importers with a Python host (fmpy). Importing this module needs pythonfmu3.
"""

from __future__ import annotations

from pythonfmu3 import Boolean, Float64, Fmi3Causality, Fmi3Slave, Fmi3Status, Fmi3Variability, Int32, String

from biobot_cosim.system.mechanics_slave import MechanicsSlave


class BiobotMechanics(MechanicsSlave, Fmi3Slave):
    _types = {float: Float64, int: Int32, bool: Boolean, str: String}
    _causalities = {"parameter": Fmi3Causality.parameter, "input": Fmi3Causality.input, "output": Fmi3Causality.output}
    _variabilities = {"parameter": Fmi3Variability.fixed, "input": Fmi3Variability.continuous}
    _continuous = Fmi3Variability.continuous
    _error_status = Fmi3Status.error
    _start_values = True

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0
        self.register_variable(
            Float64("time", causality=Fmi3Causality.independent, variability=Fmi3Variability.continuous)
        )
        self._set_up()

    def do_step(self, current_time: float, step_size: float):
        self.time = current_time + step_size
        return super().do_step(current_time, step_size)
