"""The oxygen steering controller (paper Eqs 14-15) and the linear O2 field.

Owns the field O2 = O2_ref + Dx * x_lat + Dy * y_fwd (x_lat: metres to the right of the initial
heading, y_fwd: metres along it), the proportional law on the two anterior legs' samples, and
``Steering``, which applies them during a run and recomputes the gains only when the legs have
moved (a kinematics refresh) or a parameter has changed (an event).
"""

from __future__ import annotations

import numpy as np

from .schema import Controller, Environment


def o2_at(pos_world_m: np.ndarray, O2_ref: float, dO2_dx_per_m: float, dO2_dy_per_m: float) -> np.ndarray:
    """O2 [1] at world positions (x forward initially, y to the left): x_lat = -y_world."""
    pos = np.atleast_2d(pos_world_m)
    return O2_ref + dO2_dx_per_m * (-pos[:, 1]) + dO2_dy_per_m * pos[:, 0]


def arm_gains(
    o2_left: float, o2_right: float, k_p: float, deadband: float, gain_min: float, gain_max: float
) -> tuple[float, float]:
    """(g_L, g_R): delta = O2_R - O2_L (0 inside the deadband), g = clip(1 -/+ k_p delta)."""
    delta = o2_right - o2_left
    if abs(delta) < deadband:
        delta = 0.0
    g_l = min(max(1 - k_p * delta, gain_min), gain_max)
    g_r = min(max(1 + k_p * delta, gain_min), gain_max)
    return g_l, g_r


class Steering:
    """The controller during a run: the arm gains from the anterior legs' positions.

    Args:
        controller: the law's parameters.
        environment: the O2 field.
    """

    def __init__(self, controller: Controller, environment: Environment):
        self.controller = controller
        self.environment = environment
        self._key = None
        self._value = (1.0, 1.0)
        self._version = 0  # bumped whenever a parameter changes

    def set(self, section: str, key: str, value) -> None:
        """Change a controller or environment key (an event)."""
        if section == "controller":
            self.controller = self.controller.model_copy(update={key: value})
        else:
            self.environment = self.environment.model_copy(update={key: value})
        self._version += 1

    def gains(self, t_s: float, anterior_legs_m, legs_version: int) -> tuple[float, float]:
        """(g_L, g_R) at t_s; ``anterior_legs_m`` (left, right) changes only when ``legs_version`` does
        and is called only then."""
        c = self.controller
        if not c.enabled or t_s < c.t_enable_s:
            return 1.0, 1.0
        key = (legs_version, self._version)
        if key != self._key:
            e = self.environment
            o2 = o2_at(anterior_legs_m(), e.O2_ref, e.dO2_dx_per_m, e.dO2_dy_per_m)
            self._key = key
            self._value = arm_gains(o2[0], o2[1], c.k_p, c.deadband, c.gain_min, c.gain_max)
        return self._value
