"""A controller whose commands come from outside the run: the Gymnasium environment
(``biobot_cosim.gym``) sets ``command`` before it advances the run, and reads ``last_observation``.

Named in a scenario as ``controller.law = "python"``, ``controller.python =
"biobot_cosim.controllers.external:External"``: the master checks its commands as any other's.
"""

from __future__ import annotations

from .interface import ControllerInfo, Observation


class External:
    stateless = False

    def __init__(self):
        self.command = (1.0, 1.0)
        self.last_observation: Observation | None = None

    def reset(self, info: ControllerInfo) -> None:
        self.last_observation = None

    def step(self, obs: Observation):
        self.last_observation = obs
        return self.command
