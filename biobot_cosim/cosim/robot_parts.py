"""The robot's parts as the orchestrator (``CoSimulation``) and the mechanics FMU
(``system.mechanics_model``) both build and sample them, written once so that the two stay the
same system (the libcosim check compares them to 1e-6): the mechanics with its start heading, the
films' stretch, the anterior legs the O2 controller samples, and, at a communication point, the
events due and then the arms' gains.

``settings`` is a ``Scenario`` or its ``ScenarioSettings`` (the same section attributes).
"""

from __future__ import annotations

import math

import numpy as np

from ..mechanics.robot import SIDES
from ..mechanics.world import Mechanics
from .controller import Steering
from .coupling import FilmStretch
from .events import EventQueue
from .variability import draw_of, sensor_model


def make_mechanics(settings, gui: bool = False) -> Mechanics:
    """The PyBullet world of the scenario's robot and friction (times the drawn device's multipliers),
    turned to its start heading."""
    sim = settings.simulation
    device = draw_of(settings)
    mech = Mechanics(
        settings.robot,
        settings.friction,
        dt_s=sim.dt_physics_s,
        kinematics_every=sim.kinematics_every,
        mass_matrix_every=sim.mass_matrix_every,
        gui=gui,
        leg_friction_scale=device.leg_friction or None,
        arm_stiffness_scale=device.arm_stiffness or None,
    )
    try:
        if sim.start_heading_deg:
            mech.reset(math.radians(sim.start_heading_deg))
    except BaseException:
        mech.close()
        raise
    return mech


def film_stretch(settings, moment_arm_m) -> FilmStretch:
    """The films' stretch from the joint angles: one sign per joint, J1..J4 of each arm."""
    cell = settings.cell
    signs = tuple(cell.tau_sign) if cell.stretch_sign == "per-joint" else (1.0,) * 4
    return FilmStretch(signs * len(SIDES), np.asarray(moment_arm_m), settings.robot.segment_length_m)


def anterior_legs(mech: Mechanics) -> list[int]:
    """The index of each arm's anterior corner leg (L, R): where the O2 controller samples the field."""
    legs = mech.layout.legs
    return [next(k for k, leg in enumerate(legs) if leg.side == s and leg.corner and leg.anterior) for s in SIDES]


def beat_clocks(settings) -> tuple[tuple[float, float], tuple[float, float]]:
    """Each arm's (beat period [s], phase offset of its J1 [s]) from the settings alone (the mechanics FMU,
    which holds no cells): its T_period and phase_offset parameters (the preset's, the cell's, the arm's)
    and the wave's x_1 / v_C, times the drawn beats' multipliers; 1.5 s without a T_period. A run takes its
    cells' own (``CellBank.clocks_s``)."""
    cell = settings.cell
    drawn = draw_of(settings)
    out = []
    for side in SIDES:
        params = dict(cell.parameters)
        params.update(cell.left_parameters if side == "L" else cell.right_parameters)
        T = params.get("T_period", 1.5)
        T = (float(T) if T and T > 0 else 1.5) * drawn.period_of(side)
        off = params.get("phase_offset", 0.0) + cell.joint_x_m[0] / (cell.wave_speed_m_s * drawn.velocity_of(side))
        out.append((T, float(off)))
    return tuple(out)


def steering_and_events(settings, clocks=None) -> tuple[Steering, EventQueue]:
    """The O2 controller (at the start heading) and the scenario's events; ``clocks``: each arm's (period,
    phase offset) [s] of its beats (default ``beat_clocks``: the scenario's, where no cells are at hand)."""
    heading = math.radians(settings.simulation.start_heading_deg)
    cell = settings.cell
    steering = Steering(
        settings.controller,
        settings.environment,
        heading,
        beat_clocks=beat_clocks(settings) if clocks is None else clocks,
        dt_comm_s=settings.simulation.dt_comm_s,
        hypoxia=(cell.hypoxia_force_drop, cell.hypoxia_O2_normoxic, cell.hypoxia_O2_hypoxic),
        sensor=sensor_model(settings),
    )
    return steering, EventQueue(settings.events)


def arm_leg_centres_m(mech: Mechanics) -> np.ndarray:
    """(2, 3): the mean position of each arm's legs (L, R), where the cells' own hypoxia is read."""
    legs = mech.layout.legs
    pos = mech.leg_positions_m
    return np.array([pos[[k for k, leg in enumerate(legs) if leg.side == s]].mean(axis=0) for s in SIDES])


class Sensing:
    """What the steering reads of the mechanics, as the callables ``Steering.gains`` takes: made once a run
    (a communication point calls them only where the kinematics changed)."""

    def __init__(self, mech: Mechanics, legs: list[int]):
        self.mech = mech
        self.anterior_legs_m = lambda: mech.leg_positions_m[legs]  # the anterior corner legs (L, R)
        self.pose = lambda: (mech.rod_position_m, mech.heading)
        self.arm_legs_m = lambda: arm_leg_centres_m(mech)


def gains_at(t_s: float, steering: Steering, events: EventQueue, sensing: Sensing) -> np.ndarray:
    """The arms' gains at t_s, after the events due then (which may change the controller or field)."""
    if events.due(t_s):
        events.apply_due(t_s, lambda section, key, value: steering.set(section, key, value, t_s))
    return steering.gains(
        t_s,
        sensing.anterior_legs_m,
        sensing.mech.kinematics_version,
        pose=sensing.pose,
        arm_legs_m=sensing.arm_legs_m,
    )
