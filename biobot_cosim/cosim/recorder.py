"""The signals a run records, declared once: name (with its unit), unit, meaning and getter.

The time-series columns, the orchestrator's rows, the check of ``output.signals`` and the
signal table of the docs all come from ``SIGNALS``. A group expands over the joints or the
legs of the robot's layout, so a robot with other legs records other columns. The getters read
a ``RunState`` (what the co-simulation knows at a communication point).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..mechanics.robot import JOINT_IDS, SIDES, RobotLayout


class RunState(Protocol):
    """What the getters read: the time, the mechanics and the values exchanged at that time."""

    t_s: float
    mech: object  # mechanics.world.Mechanics
    arm_gains: np.ndarray  # (2,): left, right
    tau_Nm: np.ndarray  # (8,) joint torques, [L_J1..L_J4, R_J1..R_J4]
    stretch: np.ndarray  # (8,) film stretch lambda
    alpha: np.ndarray  # (8,) activation (NaN where the cell model has none)
    calcium_uM: np.ndarray  # (8,) Ca2+ (NaN where the cell model has none)
    active_tension_kPa: np.ndarray  # (8,) T_active (NaN where the cell model has none)


@dataclass(frozen=True)
class SignalGroup:
    """Columns ``pattern.format(key)`` for each key (one column when ``keys`` is None)."""

    pattern: str
    unit: str
    description: str
    keys: Sequence[str] | Callable[[RobotLayout], Sequence[str]] | None
    getter: Callable[[RunState], object]

    def names(self, layout: RobotLayout) -> list[str]:
        keys = self.keys(layout) if callable(self.keys) else self.keys
        return [self.pattern] if keys is None else [self.pattern.format(k) for k in keys]


def _leg_names(layout: RobotLayout) -> list[str]:
    return [leg.name for leg in layout.legs]


ARM_POINTS = ("rear_tip", "J1", "J2", "J3", "J4", "front_tip")  # along each arm, rear to front
ARM_POINT_KEYS = tuple(f"{s}_{p}_{ax}" for s in SIDES for p in ARM_POINTS for ax in "xyz")


SIGNALS: tuple[SignalGroup, ...] = (
    SignalGroup("t_s", "s", "time", None, lambda r: r.t_s),
    SignalGroup(
        "rod_{}_m",
        "m",
        "rod-midpoint position (x: the initial heading, y: to its left, z: up)",
        ("x", "y", "z"),
        lambda r: r.mech.rod_position_m,
    ),
    SignalGroup("heading_rad", "rad", "yaw of the body (positive: turned left)", None, lambda r: r.mech.heading),
    SignalGroup("gain_{}", "1", "steering gain of the left and right arm", ("L", "R"), lambda r: r.arm_gains),
    SignalGroup(
        "work_J",
        "J",
        "net actuator work since the start (sum over joints of tau * omega dt)",
        None,
        lambda r: r.mech.work,
    ),
    SignalGroup(
        "positive_work_J",
        "J",
        "positive actuator work since the start (of the summed joint power)",
        None,
        lambda r: r.mech.positive_work,
    ),
    SignalGroup(
        "absolute_work_J",
        "J",
        "absolute actuator work since the start (sum over joints of |tau * omega| dt)",
        None,
        lambda r: r.mech.absolute_work,
    ),
    SignalGroup("{}_angle_rad", "rad", "joint angle", JOINT_IDS, lambda r: r.mech.joint_angles_rad),
    SignalGroup("{}_tau_Nm", "N.m", "joint torque from the cell model", JOINT_IDS, lambda r: r.tau_Nm),
    SignalGroup("{}_lambda", "1", "film stretch handed to the cell model", JOINT_IDS, lambda r: r.stretch),
    SignalGroup(
        "{}_alpha",
        "1",
        "normalised Ca2+ activation (NaN where the cell model reports none)",
        JOINT_IDS,
        lambda r: r.alpha,
    ),
    SignalGroup(
        "{}_Ca_uM", "uM", "Ca2+ of the cell model (NaN where it reports none)", JOINT_IDS, lambda r: r.calcium_uM
    ),
    SignalGroup(
        "{}_T_active_kPa",
        "kPa",
        "active tension of the cell model (NaN where it reports none)",
        JOINT_IDS,
        lambda r: r.active_tension_kPa,
    ),
    SignalGroup("{}_Fn_N", "N", "normal force of the leg", _leg_names, lambda r: r.mech.leg_normal_forces_N),
    SignalGroup(
        "{}_v_fwd_m_s",
        "m/s",
        "forward slip velocity of the leg (along the body; at the last kinematics refresh)",
        _leg_names,
        lambda r: r.mech.leg_forward_velocities_m_s,
    ),
    SignalGroup(
        "{}_m",
        "m",
        "contact point of the leg, world x, y, z (for films)",
        lambda layout: [f"{leg.name}_{ax}" for leg in layout.legs for ax in "xyz"],
        lambda r: r.mech.leg_positions_m.ravel(),
    ),
    SignalGroup(
        "{}_m",
        "m",
        "arm outline: rear tip, J1..J4 and front tip of each arm, world x, y, z (for films)",
        ARM_POINT_KEYS,
        lambda r: r.mech.arm_points_m.ravel(),
    ),
)


def signal_names(layout: RobotLayout) -> list[str]:
    """Every column a run of a robot with ``layout`` records, in order (t_s first)."""
    return [name for group in SIGNALS for name in group.names(layout)]


def signal_table(layout: RobotLayout) -> list[tuple[str, str, str]]:
    """(columns, unit, meaning) per group, for the docs."""
    rows = []
    for g in SIGNALS:
        names = g.names(layout)
        rows.append(
            (names[0] if len(names) == 1 else f"{g.pattern.replace('{}', '<' + _what(g) + '>')}", g.unit, g.description)
        )
    return rows


def _what(group: SignalGroup) -> str:
    if group.keys is ARM_POINT_KEYS:
        return "arm point>_<axis"
    if callable(group.keys) and group.keys is not _leg_names:
        return "leg>_<axis"
    return "leg" if group.keys is _leg_names else "joint" if group.keys is JOINT_IDS else "axis"


class Recorder:
    """Builds the rows of a run from ``SIGNALS``."""

    def __init__(self, layout: RobotLayout):
        self.groups = SIGNALS
        self.columns = signal_names(layout)
        self._widths = [len(g.names(layout)) for g in self.groups]

    def row(self, state: RunState) -> np.ndarray:
        """The current values of every column."""
        out = np.empty(len(self.columns))
        i = 0
        for group, width in zip(self.groups, self._widths, strict=True):
            out[i : i + width] = group.getter(state)
            i += width
        return out
