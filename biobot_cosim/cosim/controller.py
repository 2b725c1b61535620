"""The oxygen steering controller (paper Eqs 14-15) during a run.

The law on the two anterior legs' O2 samples (``arm_gains``), the alternative where each arm's
cells weaken with the O2 at their own anterior leg (``local_gains``), and ``Steering``, which
applies them and recomputes the gains only when the legs have moved (a kinematics refresh) or a
parameter has changed (an event). The field itself is ``environment.oxygen``.
"""

from __future__ import annotations

import numpy as np
from pydantic import ValidationError

from ..environment.oxygen import OutsideFieldError, OxygenSettings, field_from
from ..errors import SimulationError
from .schema import Controller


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


def local_gains(
    o2_left: float, o2_right: float, O2_ref: float, gain_min: float, gain_max: float
) -> tuple[float, float]:
    """(g_L, g_R) with each arm's force following the O2 at its own anterior leg: g = clip(O2 / O2_ref)."""
    scale = 1.0 / O2_ref if O2_ref > 0 else 0.0
    return tuple(min(max(o2 * scale, gain_min), gain_max) for o2 in (o2_left, o2_right))


class Steering:
    """The controller during a run: the arm gains from the anterior legs' positions.

    Args:
        controller: the law's parameters.
        environment: the O2 field (its file, for a grid, already checked by the scenario).
        start_heading_rad: the robot's heading at t = 0 (the frame of a linear field).
    """

    def __init__(self, controller: Controller, environment: OxygenSettings, start_heading_rad: float = 0.0):
        self.controller = controller
        self.environment = environment
        self.start_heading_rad = start_heading_rad  # a linear field's axes follow it
        self.field = field_from(environment, start_heading_rad)
        self._key = None
        self._value = (1.0, 1.0)
        self._o2_key = None
        self._o2 = None
        self._version = 0  # bumped whenever a parameter changes

    def set(self, section: str, key: str, value, t_s: float | None = None) -> None:
        """Change a controller or environment key (an event); a field that cannot be built (a grid
        file that does not load) ends the run, naming the event's time and key."""
        model = self.controller if section == "controller" else self.environment
        try:
            new = type(model).model_validate({**model.model_dump(), key: value})
            field = field_from(new, self.start_heading_rad) if section == "environment" else self.field
        except ValidationError as exc:
            why = "; ".join(e["msg"].removeprefix("Value error, ") for e in exc.errors())
            raise SimulationError(f"event {section}.{key} = {value!r}: {why}", t_s=t_s, participant="events") from None
        except ValueError as exc:  # a grid file that does not load
            raise SimulationError(f"event {section}.{key} = {value!r}: {exc}", t_s=t_s, participant="events") from None
        if section == "controller":
            self.controller = new
        else:
            self.environment, self.field = new, field
        self._version += 1

    def gains(self, t_s: float, anterior_legs_m, legs_version: int) -> tuple[float, float]:
        """(g_L, g_R) at t_s; ``anterior_legs_m`` (left, right) changes only when ``legs_version`` does
        and is called only then."""
        c = self.controller
        if not c.enabled or t_s < c.t_enable_s:
            return 1.0, 1.0
        key = self._sample_key(legs_version)
        if key != self._key:
            o2 = self.o2(t_s, anterior_legs_m, legs_version)
            self._key = key
            if c.gain_source == "local":
                self._value = local_gains(o2[0], o2[1], self.environment.O2_ref, c.gain_min, c.gain_max)
            else:
                self._value = arm_gains(o2[0], o2[1], c.k_p, c.deadband, c.gain_min, c.gain_max)
        return self._value

    def _sample_key(self, legs_version: int) -> tuple[int, int]:
        # a uniform field has the same O2 wherever the legs are: sampled once per parameter change
        return (0 if getattr(self.field, "uniform", False) else legs_version, self._version)

    def o2(self, t_s: float, anterior_legs_m, legs_version: int) -> np.ndarray:
        """The O2 at the left and right anterior leg (what the gains come from), sampled once per
        change of the legs (``legs_version``; ``anterior_legs_m`` is called only then) or of a
        parameter, whether the controller is on or not (the mechanics FMU outputs it)."""
        key = self._sample_key(legs_version)
        if key != self._o2_key:
            try:
                self._o2 = np.asarray(self.field.value(np.asarray(anterior_legs_m())[:, :2]), dtype=float)
            except OutsideFieldError as exc:
                raise SimulationError(f"O2 field: {exc}", t_s=t_s, participant="environment") from None
            self._o2_key = key
        return self._o2
