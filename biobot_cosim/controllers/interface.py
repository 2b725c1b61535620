"""The controller interface (docs/controller-interface.md): what a controller sees, what it sets,
and the check of every command it returns.

A controller is an object with

- ``reset(info: ControllerInfo) -> None`` (optional): called once before the run, and again by a
  Gymnasium ``reset``; a controller with memory clears it here;
- ``step(obs: Observation) -> (gain_L, gain_R)``: called at the controller's rate (every
  communication step, or once per beat), from ``controller.t_enable_s`` on.

The master checks every command (``checked_commands``): two finite numbers in [0, gain_max]. Anything
else, or an exception from the controller, ends the run with one line naming the controller, the time
and the value (the rows computed so far are kept; metadata.json says how the run ended).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import SimulationError

SIDES = ("L", "R")


@dataclass(frozen=True)
class ControllerInfo:
    """What a controller is told once, before the run.

    Attributes:
        sensors_m: (n, 2) the sensors' positions in the robot's frame [m] (x forward, y left, from the
            rod midpoint); with no ``controller.sensors_m`` the two anterior corner legs (left, right) at
            their rest positions (the master then samples the legs themselves, as the paper does).
        beat_period_s: each arm's beat period (L, R) [s].
        dt_comm_s: the communication step [s].
        rate: "step" or "beat": how often ``step`` is called.
        gain_max: the highest gain a command may hold (``controller.gain_max``).
        gain_min: ``controller.gain_min`` (a law's floor; a command may go down to 0).
    """

    sensors_m: np.ndarray
    beat_period_s: tuple[float, float]
    dt_comm_s: float
    rate: str
    gain_max: float
    gain_min: float


@dataclass
class Observation:
    """What a controller sees at a call.

    Attributes:
        t_s: the time [s].
        o2: the O2 at each sensor (normalised: ``environment.O2_ref`` is normoxia).
        beat: each arm's beats begun so far (L, R): 1 during the first beat.
        beat_phase: each arm's phase in its beat (L, R), in [0, 1).
        dt_s: the time since the previous call [s] (0 at the first).
    """

    t_s: float
    o2: np.ndarray
    beat: tuple[int, int] = (0, 0)
    beat_phase: tuple[float, float] = (0.0, 0.0)
    dt_s: float = 0.0
    extra: dict = field(default_factory=dict)


def checked_commands(name: str, t_s: float, value, gain_max: float) -> tuple[float, float]:
    """(gain_L, gain_R) from what a controller returned, or a SimulationError naming the controller,
    the time and the value: two finite numbers in [0, gain_max]."""
    try:
        pair = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        pair = None
    if pair is None or len(pair) != 2:
        raise SimulationError(
            f"controller {name} returned {_short(value)}; expected (gain_L, gain_R)",
            t_s=t_s,
            participant=f"controller {name}",
        )
    for side, g in zip(SIDES, pair, strict=True):
        if not math.isfinite(g):
            raise SimulationError(
                f"controller {name} returned gain_{side} = {g}", t_s=t_s, participant=f"controller {name}"
            )
        if not 0.0 <= g <= gain_max:
            raise SimulationError(
                f"controller {name} returned gain_{side} = {g:.6g}, outside [0, gain_max = {gain_max:g}]",
                t_s=t_s,
                participant=f"controller {name}",
            )
    return pair


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."
