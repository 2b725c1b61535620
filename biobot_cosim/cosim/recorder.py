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

from ..compiled import njit
from ..mechanics.robot import JOINT_IDS, SIDES, RobotLayout
from ..mechanics.units import FORCE_N, LENGTH_M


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
    extras: np.ndarray  # (8, 3) the three above, per joint (the array they are views of)


@dataclass(frozen=True)
class SignalGroup:
    """Columns ``pattern.format(key)`` for each key (one column when ``keys`` is None)."""

    pattern: str
    unit: str
    description: str
    keys: Sequence[str] | Callable[[RobotLayout], Sequence[str]] | None
    getter: Callable[[RunState], object]
    # where each column is, for the compiled gather of a row: (kind, i, j, scale, offset) per column from
    # the mechanics' row_sources (``gather_row``); None: the getter fills it. tests/test_recorder.py
    # holds the two to the same values.
    plan: Callable[[dict], list[tuple]] | None = None

    def names(self, layout: RobotLayout) -> list[str]:
        keys = self.keys(layout) if callable(self.keys) else self.keys
        return [self.pattern] if keys is None else [self.pattern.format(k) for k in keys]


def _leg_names(layout: RobotLayout) -> list[str]:
    return [leg.name for leg in layout.legs]


ARM_POINTS = ("rear_tip", "J1", "J2", "J3", "J4", "front_tip")  # along each arm, rear to front
ARM_POINT_KEYS = tuple(f"{s}_{p}_{ax}" for s in SIDES for p in ARM_POINTS for ax in "xyz")


# the kinds of column of the compiled gather (``gather_row``): where column c's value is, times its scale
SCALAR, STATE, TAU, STRETCH, EXTRA, LEG_POINT, JACOBIAN, ARM_POINT, GETTER = range(9)
SCALARS = ("t_s", "heading", "gain_L", "gain_R")  # the per-row scalars, in this order


def _scalars(*names: str):
    return lambda src: [(SCALAR, SCALARS.index(n), 0, 1.0, 0.0) for n in names]


def _from_state(field: str, picks=None, scale: float = 1.0):
    """Columns x[at[field][k]] * scale, for k in ``picks(src)`` (default: every position of the field)."""

    def plan(src):
        at = src["at"][field]
        ks = range(len(at)) if picks is None else picks(src)
        return [(STATE, int(at[k]), 0, scale, 0.0) for k in ks]

    return plan


def _per_joint(kind: int, j: int = 0):
    return lambda src: [(kind, k, j, 1.0, 0.0) for k in range(len(JOINT_IDS))]


SIGNALS: tuple[SignalGroup, ...] = (
    SignalGroup("t_s", "s", "time", None, lambda r: r.t_s, _scalars("t_s")),
    SignalGroup(
        "rod_{}_m",
        "m",
        "rod-midpoint position (x: the initial heading, y: to its left, z: up)",
        ("x", "y", "z"),
        lambda r: r.mech.rod_position_m,
        _from_state("q", lambda src: src["base_xyz"], LENGTH_M),
    ),
    SignalGroup(
        "heading_rad",
        "rad",
        "yaw of the body (positive: turned left)",
        None,
        lambda r: r.mech.heading,
        _scalars("heading"),
    ),
    SignalGroup(
        "gain_{}",
        "1",
        "steering gain of the left and right arm",
        ("L", "R"),
        lambda r: r.arm_gains,
        _scalars("gain_L", "gain_R"),
    ),
    SignalGroup(
        "work_J",
        "J",
        "net actuator work since the start (sum over joints of tau * omega dt)",
        None,
        lambda r: r.mech.work,
        _from_state("work", lambda src: [0]),
    ),
    SignalGroup(
        "positive_work_J",
        "J",
        "positive actuator work since the start (of the summed joint power)",
        None,
        lambda r: r.mech.positive_work,
        _from_state("work", lambda src: [1]),
    ),
    SignalGroup(
        "absolute_work_J",
        "J",
        "absolute actuator work since the start (sum over joints of |tau * omega| dt)",
        None,
        lambda r: r.mech.absolute_work,
        _from_state("work", lambda src: [2]),
    ),
    SignalGroup(
        "{}_angle_rad",
        "rad",
        "joint angle",
        JOINT_IDS,
        lambda r: r.mech.joint_angles_rad,
        _from_state("q", lambda src: src["actuated"]),
    ),
    SignalGroup("{}_tau_Nm", "N.m", "joint torque from the cell model", JOINT_IDS, lambda r: r.tau_Nm, _per_joint(TAU)),
    SignalGroup(
        "{}_lambda", "1", "film stretch handed to the cell model", JOINT_IDS, lambda r: r.stretch, _per_joint(STRETCH)
    ),
    SignalGroup(
        "{}_alpha",
        "1",
        "normalised Ca2+ activation (NaN where the cell model reports none)",
        JOINT_IDS,
        lambda r: r.alpha,
        _per_joint(EXTRA, 0),
    ),
    SignalGroup(
        "{}_Ca_uM",
        "uM",
        "Ca2+ of the cell model (NaN where it reports none)",
        JOINT_IDS,
        lambda r: r.calcium_uM,
        _per_joint(EXTRA, 1),
    ),
    SignalGroup(
        "{}_T_active_kPa",
        "kPa",
        "active tension of the cell model (NaN where it reports none)",
        JOINT_IDS,
        lambda r: r.active_tension_kPa,
        _per_joint(EXTRA, 2),
    ),
    SignalGroup(
        "{}_Fn_N",
        "N",
        "normal force of the leg",
        _leg_names,
        lambda r: r.mech.leg_normal_forces_N,
        _from_state("leg_fn", scale=FORCE_N),
    ),
    SignalGroup(
        "{}_v_fwd_m_s",
        "m/s",
        "forward slip velocity of the leg (along the body; at the last kinematics refresh)",
        _leg_names,
        lambda r: r.mech.leg_forward_velocities_m_s,
        lambda src: [
            (JACOBIAN, src["jacobian_row0"] + i, int(src["at"]["qd"][0]), LENGTH_M, 0.0)
            for i in range(len(src["at"]["leg_fn"]))
        ],
    ),
    SignalGroup(
        "{}_m",
        "m",
        "contact point of the leg, world x, y, z (for films)",
        lambda layout: [f"{leg.name}_{ax}" for leg in layout.legs for ax in "xyz"],
        lambda r: r.mech.leg_positions_m.ravel(),
        lambda src: [(LEG_POINT, i, ax, LENGTH_M, 0.0) for i in range(len(src["at"]["leg_fn"])) for ax in range(3)],
    ),
    SignalGroup(
        "{}_m",
        "m",
        "arm outline: rear tip, J1..J4 and front tip of each arm, world x, y, z (for films)",
        ARM_POINT_KEYS,
        lambda r: r.mech.arm_points_m.ravel(),
        lambda src: [
            (ARM_POINT, int(f), ax, LENGTH_M, float(off))
            for f, off in zip(src["arm_frames"], src["arm_offsets"], strict=True)
            for ax in range(3)
        ],
    ),
)


@njit(
    aot="void(f8[::1], i8[:, ::1], f8[:, ::1], f8[::1], f8[::1], f8[::1], f8[::1], f8[:, ::1], f8[:, ::1], "
    "f8[:, ::1], f8[:, ::1], f8[:, :, ::1])"
)
def gather_row(out, plan, factors, scalars, x, tau, stretch, extras, K, leg_pos, frame_pos, frame_rot):
    """Every planned column of a row in one compiled call (the orchestrator records a row every few
    steps: the getters, one Python call each, took a quarter of a run). Column c is, by
    ``plan[c] = (kind, i, j)`` and ``factors[c] = (scale, offset)``, one of: scalars[i], x[i], tau[i],
    stretch[i], extras[i, j], leg_pos[i, j], the Jacobian row K[i] times x[j:] (a leg's velocity), an
    arm point frame_pos[i, j] + offset frame_rot[i, j, 0]; times scale. GETTER columns are left for
    the getters. The same arithmetic as the getters' (tests/test_recorder.py)."""
    for c in range(out.size):
        kind, i, j = plan[c, 0], plan[c, 1], plan[c, 2]
        if kind == GETTER:
            continue
        if kind == SCALAR:
            v = scalars[i]
        elif kind == STATE:
            v = x[i]
        elif kind == TAU:
            v = tau[i]
        elif kind == STRETCH:
            v = stretch[i]
        elif kind == EXTRA:
            v = extras[i, j]
        elif kind == LEG_POINT:
            v = leg_pos[i, j]
        elif kind == JACOBIAN:
            v = 0.0
            for k in range(K.shape[1]):
                v += K[i, k] * x[j + k]
        else:  # ARM_POINT
            v = frame_pos[i, j] + factors[c, 1] * frame_rot[i, j, 0]
        out[c] = v * factors[c, 0]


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
    """Builds the rows of a run from ``SIGNALS``: after ``prepare``, each row in one compiled call."""

    def __init__(self, layout: RobotLayout):
        self.groups = SIGNALS
        self.columns = signal_names(layout)
        self._widths = [len(g.names(layout)) for g in self.groups]
        self._plan = self._state = None

    def prepare(self, state: RunState) -> None:
        """Plan the compiled gather (``gather_row``) from the state's mechanics and cells, whose arrays
        are updated in place from now on (the leg points and link frames are read at each row)."""
        src = state.mech.row_sources()
        rows, self._getters, i = [], [], 0
        for group, width in zip(self.groups, self._widths, strict=True):
            planned = group.plan(src) if group.plan is not None else None
            if planned is None:
                planned = [(GETTER, 0, 0, 1.0, 0.0)] * width
                self._getters.append((i, width, group.getter))
            if len(planned) != width:
                raise ValueError(f"signal {group.pattern}: a plan of {len(planned)} columns for {width}")
            rows += planned
            i += width
        self._state = state
        self._plan = np.array([r[:3] for r in rows], dtype=np.int64)
        self._factors = np.array([r[3:] for r in rows], dtype=float)
        self._scalars = np.zeros(len(SCALARS))
        self._arrays = (src["x"], state.tau_Nm, state.stretch, state.extras, src["K"])

    def row(self, state: RunState) -> np.ndarray:
        """The current values of every column (compiled for the state ``prepare`` planned)."""
        if state is not self._state:
            return self.reference_row(state)
        out = np.empty(len(self.columns))
        sc, mech = self._scalars, state.mech
        sc[0], sc[1], sc[2], sc[3] = state.t_s, mech.heading, state.arm_gains[0], state.arm_gains[1]
        x, tau, stretch, extras, K = self._arrays
        frame_pos, frame_rot = mech.frames
        gather_row(out, self._plan, self._factors, sc, x, tau, stretch, extras, K, mech.leg_pos, frame_pos, frame_rot)
        for i, width, getter in self._getters:
            out[i : i + width] = getter(state)
        return out

    def reference_row(self, state: RunState) -> np.ndarray:
        """The row from the getters, one group at a time (the definition ``row`` is held to)."""
        out = np.empty(len(self.columns))
        i = 0
        for group, width in zip(self.groups, self._widths, strict=True):
            out[i : i + width] = group.getter(state)
            i += width
        return out
