"""The mechanics FMU for FMI 2.0 (pythonfmu): ``mechanics_slave.MechanicsSlave`` behind the FMI
interface.

Inputs: the eight joint torques ``<joint>_tau_Nm`` (L_J1..R_J4). Outputs: per joint the film
stretch ``<joint>_lambda``, its rate ``<joint>_dlambda_dt`` and the angle; the arm gains
``gain_L``, ``gain_R`` (the O2 controller, inside: ``mechanics_model`` says why) and the O2 they
come from; the rod position, heading and the actuator works (what the metrics read).
Parameters: ``scenario_json`` (the scenario's settings as JSON: every key, so none is lost; empty,
the settings packed in the FMU's ``resources/scenario.json``, as an SSP package's copy has them),
one parameter per scalar robot, friction, environment and controller key (set: it wins over
the JSON), and per joint the film's moment arm and the torque input's scale.

The binary pythonfmu ships does not link libpython: the FMU runs only inside a Python process
where biobot-cosim (and so pybullet, numba and scipy) is installed; ``needsExecutionTool`` says
so. Importing this module needs pythonfmu.
"""

from __future__ import annotations

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Status

from biobot_cosim.system.mechanics_slave import MechanicsSlave


class BiobotMechanics(MechanicsSlave, Fmi2Slave):
    _types = {float: Real, int: Integer, bool: Boolean, str: String}
    _causalities = {"parameter": Fmi2Causality.parameter, "input": Fmi2Causality.input, "output": Fmi2Causality.output}
    _variabilities = {"parameter": Fmi2Variability.fixed, "input": Fmi2Variability.continuous}
    _continuous = Fmi2Variability.continuous
    _error_status = Fmi2Status.error

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._set_up()
