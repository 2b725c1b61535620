"""The whole robot as one co-simulation FMU (FMI 2.0, pythonfmu): the native orchestrator inside.

``export_robot_fmu`` packs the scenario's settings and its cell FMUs into the FMU's resources;
the FMU runs ``CoSimulation`` (``sample`` and ``step`` per communication step, as ``run`` does)
for every step its master asks for (a whole multiple of the scenario's ``dt_comm_s``).

Inputs ``gain_L``, ``gain_R`` (start 1) multiply the arm gains of the scenario's own controller:
with the controller as the scenario sets it and both at 1 the FMU is the scenario; an outer model
steers the robot through them (``controller.enabled = false`` leaves the steering to it alone).
Outputs: the rod position, heading, speed over the last step and the gains applied.

Like the mechanics FMU it needs a Python host with biobot-cosim installed (pythonfmu's binary does
not link libpython). Importing this module needs pythonfmu.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from pythonfmu import DefaultExperiment, Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status

from biobot_cosim.errors import BiobotError
from biobot_cosim.system.build import package_version, refuse_start_time
from biobot_cosim.system.wrapper_safety import WrapperSafe

MODEL_NAME = "BiobotRobot"
SETTINGS_FILE = "robot_scenario.json"
OUTPUTS = ("rod_x_m", "rod_y_m", "heading_rad", "speed_m_s", "applied_gain_L", "applied_gain_R")


class _OuterGains:
    """The scenario's steering with the outer model's gains multiplied in (``CoSimulation.steering``)."""

    def __init__(self, inner, outer: np.ndarray):
        self.inner, self.outer = inner, outer

    def __getattr__(self, name):  # the rest (set, its O2 samples, timings, name) is the scenario's steering
        return getattr(self.inner, name)

    def gains(self, t_s, anterior_legs_m, legs_version, **where):
        g = self.inner.gains(t_s, anterior_legs_m, legs_version, **where)
        return g[0] * self.outer[0], g[1] * self.outer[1]


def _load_settings(resources: Path) -> dict:
    return json.loads((resources / SETTINGS_FILE).read_text())


class BiobotRobot(WrapperSafe, Fmi2Slave):
    author = "biobot-cosim"
    version = package_version()
    _DESCRIPTION = (
        "biobot-cosim H-robot: 8 cell FMUs and the PyBullet mechanics under the native orchestrator, as one "
        "FMU; needs a Python host (fmpy, libcosimpy) with biobot-cosim installed"
    )

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.modelName = MODEL_NAME
        self.description = self._DESCRIPTION
        self._resources = Path(self.resources) if self.resources else None
        self._packed = _load_settings(self._resources) if self._resources else None
        if self._packed:
            sim = self._packed["settings"]["simulation"]
            self.default_experiment = DefaultExperiment(0.0, sim["duration_s"], sim["dt_comm_s"])
            self.description += f"; scenario {self._packed['name']}"
        self._gains = np.ones(2)
        self._out = np.zeros(len(OUTPUTS))
        self._cs = None
        self._k = 0
        for i, side in enumerate("LR"):
            self.register_variable(
                Real(
                    f"gain_{side}",
                    causality=Fmi2Causality.input,
                    variability=Fmi2Variability.continuous,
                    description=f"factor on the {'left' if i == 0 else 'right'} arm's gain (1: the scenario's own)",
                    getter=lambda i=i: float(self._gains[i]),
                    setter=lambda v, i=i: self._gains.__setitem__(i, v),
                ),
                nested=False,
            )
        for k, name in enumerate(OUTPUTS):
            self.register_variable(
                Real(
                    name,
                    causality=Fmi2Causality.output,
                    variability=Fmi2Variability.continuous,
                    getter=lambda k=k: float(self._outputs()[k]),
                ),
                nested=False,
            )

    def _start(self):
        if self._cs is not None:
            return self._cs
        from biobot_cosim.cosim.orchestrator import CoSimulation
        from biobot_cosim.cosim.scenario import Scenario
        from biobot_cosim.cosim.schema import ScenarioSettings

        packed = self._packed
        data = packed["settings"]
        for jid, rel in packed["cell_fmus"].items():  # the packed cell FMUs, each joint its own
            data["cell"]["joints"][jid] = {**(data["cell"]["joints"].get(jid) or {}), "fmu": str(self._resources / rel)}
        settings = ScenarioSettings.model_validate(data)
        sc = Scenario(packed["name"], self._resources / SETTINGS_FILE, settings, (), packed["text"])
        self._cs = CoSimulation(sc)
        self._cs.steering = _OuterGains(self._cs.steering, self._gains)
        self._k = 0
        self._cs.sample(0)
        self._rod_prev = self._cs.mech.rod_position_m[:2].copy()
        self._update(0.0)
        return self._cs

    def _update(self, dt: float) -> None:
        cs = self._cs
        rod = cs.mech.rod_position_m
        speed = float(np.hypot(*(rod[:2] - self._rod_prev)) / dt) if dt > 0 else 0.0
        self._out[:] = (rod[0], rod[1], cs.mech.heading, speed, cs.arm_gains[0], cs.arm_gains[1])

    def _outputs(self) -> np.ndarray:
        self._start()
        return self._out

    def setup_experiment(self, start_time: float, stop_time=None, tolerance=None):
        """tStart other than 0 is refused (an error status and its message), never shifted silently."""
        why = refuse_start_time(start_time, MODEL_NAME)
        if why:
            self._error(why)
            raise ValueError(why)

    def exit_initialization_mode(self):
        self._start()

    def _error(self, message: str) -> None:
        """To the FMI log and to stderr: pythonfmu hands its log only to a host that enabled its categories
        (fmpy's simulate_fmu does not), and a refused step would otherwise look like an early end."""
        self.log(message, status=Fmi2Status.error)
        print(f"error: {MODEL_NAME}: {message}", file=sys.stderr, flush=True)

    def do_step(self, current_time: float, step_size: float) -> bool:
        cs = self._start()
        n = step_size / cs.dt_comm
        if abs(n) <= 1e-6:  # within rounding of zero (a master's last step to its stop time): nothing to do
            return True
        if abs(n - round(n)) > 1e-6 or round(n) < 1:  # within rounding of the grid, as the Reference FMUs'
            # closeness test: a master's clock that sums its steps is off k * dt by about 1e-13 s
            self._error(
                f"the step {step_size!r} s is not a whole multiple of the scenario's dt_comm_s = {cs.dt_comm!r} s"
            )
            return False
        self._rod_prev = cs.mech.rod_position_m[:2].copy()
        try:
            for _ in range(int(round(n))):
                cs.sample(self._k)
                cs.step()
                self._k += 1
            cs.sample(self._k)  # the state at the end of the step, with the gains given now
        except BiobotError as exc:
            self._error(f"t = {current_time + step_size:.6g} s: {exc}")
            return False
        self._update(step_size)
        return True

    def terminate(self):
        if self._cs is not None:
            self._cs.close()
            self._cs = None
