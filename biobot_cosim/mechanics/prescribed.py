"""The mechanics under prescribed torques, without cell FMUs: a travelling wave of paper-like
magnitude, and the distance the robot crawls under it. The convergence checks of the mechanics
(time step, explicit-friction reference), the planar-reference comparison and the speed
benchmark of the mechanics all drive the robot with this."""

from __future__ import annotations

import numpy as np

from .force_laws import FrictionParameters
from .robot import RobotParameters
from .world import Mechanics


def wave_torques(t_s: float) -> np.ndarray:
    """Torques [N.m] of the 8 joints at t_s: 0.36 uN.m peaks, 0.25 s apart, signs +,+,-,- (the VS
    pattern, roughly: the ventricular transient's shape, 80 ms rise and 200 ms decay, every 1.5 s)."""
    out = []
    for i, sign in enumerate((1, 1, -1, -1)):
        tl = np.mod(t_s - 0.25 * i, 1.5)
        a = 0.5 * (1 - np.cos(np.pi * tl / 0.08)) if tl <= 0.08 else np.exp(-(tl - 0.08) / 0.2)
        out.append(sign * 0.36e-6 * a)
    return np.array(out * 2)


def crawl_distance(
    dt_s: float,
    actuate_s: float,
    settle_s: float = 0.5,
    friction_scheme: str = "implicit",
    dt_torque_s: float | None = None,
    kinematics_every_s: float = 2e-3,
    robot: RobotParameters | None = None,
    friction: FrictionParameters | None = None,
) -> float:
    """Rod-midpoint forward distance [m] after ``actuate_s`` of wave torques, after ``settle_s`` at rest.

    The torques are sampled every ``dt_torque_s`` (default: every step, as a co-simulation with equal
    steps hands them over) and held; M and J are refreshed every ``kinematics_every_s`` (at least
    every step).
    """
    every = max(1, int(round(kinematics_every_s / dt_s)))
    with Mechanics(robot, friction, dt_s=dt_s, kinematics_every=every, friction_scheme=friction_scheme) as m:
        m.advance(int(round(settle_s / dt_s)))
        x0 = m.rod_position_m[0]
        per = max(1, int(round((dt_torque_s or dt_s) / dt_s)))
        for k in range(int(round(actuate_s / (per * dt_s)))):
            m.set_joint_torques(wave_torques(k * per * dt_s))
            m.advance(per)
        return m.rod_position_m[0] - x0
