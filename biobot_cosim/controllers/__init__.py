"""Steering controllers (docs/controller-interface.md): the interface a controller meets, the
built-in laws, and a user's Python class named in a scenario.

The layer beside ``cells``: the cell models make the force, a controller sets each arm's share of it
from what the robot's sensors read. ``cosim.controller.Steering`` drives a controller during a run
(it samples the O2 field at the sensors, keeps the rate, checks every command).
"""

from __future__ import annotations

from .interface import ControllerInfo, Observation, checked_commands
from .laws import BUILT_IN
from .settings import LAWS, ControllerSettings


def make_controller(settings: ControllerSettings, O2_ref: float = 1.0):
    """The controller ``settings`` names: a built-in law, or an instance of the user's class."""
    if settings.law == "python":
        from .python_class import instantiate

        return instantiate(settings.python, dict(settings.parameters))
    if settings.law == "fmu":
        from .fmu import FmuController, shared_parameters

        params = {**shared_parameters(settings), **settings.parameters}
        return FmuController(settings.fmu, params, len(settings.sensors_m))
    return BUILT_IN[settings.law](settings, O2_ref)


def controller_name(settings: ControllerSettings) -> str:
    return {"python": settings.python, "fmu": settings.fmu}.get(settings.law, settings.law)


__all__ = [
    "LAWS",
    "ControllerInfo",
    "ControllerSettings",
    "Observation",
    "checked_commands",
    "controller_name",
    "make_controller",
]
