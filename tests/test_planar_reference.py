"""The PyBullet mechanics against the independent planar SciPy model of one arm."""

import numpy as np
import pytest

from biobot_cosim.cosim.schema import Simulation
from biobot_cosim.mechanics.planar_reference import simulate
from biobot_cosim.mechanics.prescribed import wave_torques
from biobot_cosim.mechanics.robot import RobotParameters
from biobot_cosim.mechanics.world import Mechanics

DEFAULT = Simulation()  # the scenarios' default physics step and refreshes


def _pybullet_distance(
    duration_s: float, settle_s: float, push_N: float = 0.0, robot: RobotParameters | None = None
) -> float:
    """Forward distance [m] under the wave torques (sampled at every step) or a constant push."""
    dt = DEFAULT.dt_physics_s
    with Mechanics(
        robot, dt_s=dt, kinematics_every=DEFAULT.kinematics_every, mass_matrix_every=DEFAULT.mass_matrix_every
    ) as m:
        m.advance(int(round(settle_s / dt)))
        m.set_external_force([push_N, 0.0, 0.0])
        x0 = m.rod_position_m[0]
        for k in range(int(round(duration_s / dt))):
            m.set_joint_torques(wave_torques(k * dt) if push_N == 0.0 else np.zeros(8))
            m.advance(1)
        return m.rod_position_m[0] - x0


def test_creep_matches_the_planar_model():
    # a 30 uN push on the whole robot is 15 uN on one arm carrying half the load
    _, run = simulate(lambda t: np.zeros(4), 1.0, settle_s=0.2, push_N=15e-6)
    i = np.searchsorted(run.t, 0.5)
    v_planar = (run.y[0, -1] - run.y[0, i]) / (run.t[-1] - run.t[i]) * 1e-3
    v_pybullet = _pybullet_distance(0.5, 0.7, push_N=30e-6) / 0.5
    assert v_pybullet == pytest.approx(v_planar, rel=0.02)


@pytest.mark.slow  # a comparison check (about 10 s): the slow tier, which CI runs too
def test_crawling_matches_the_planar_model_over_one_cycle():
    # symmetric torques: the H-robot moves straight, like one arm with half the rod and load; two
    # models that share only the force laws agree to 1 % (measured over 1.5 s: -0.06 %, docs/mechanics.md)
    planar, _ = simulate(lambda t: wave_torques(t)[:4], 1.5, settle_s=0.5)
    assert _pybullet_distance(1.5, 0.5) == pytest.approx(planar, rel=0.01)


@pytest.mark.slow  # a variant of the crawl above (7 s): make test-slow
def test_crawling_with_the_corner_legs_on_the_tip_segments_matches_the_planar_model():
    # the corner legs on the tip segments (the default) with the supports out of reach (20 um)
    robot = RobotParameters(corner_leg_attachment="outer", support_clearance_m=20e-6)
    planar, _ = simulate(lambda t: wave_torques(t)[:4], 1.5, robot=robot, settle_s=0.5)
    outer = _pybullet_distance(1.5, 0.5, robot=robot)
    assert outer == pytest.approx(planar, rel=0.01)  # measured: -0.07 %
    # the legs turn with both joints of their end: a longer stride than "inner" legs
    inner = _pybullet_distance(1.5, 0.5, robot=RobotParameters(corner_leg_attachment="inner"))
    assert outer > 1.3 * inner


@pytest.mark.slow
def test_forward_speed_matches_the_planar_model_over_six_seconds():
    planar, _ = simulate(lambda t: wave_torques(t)[:4], 6.0, settle_s=0.5)
    assert _pybullet_distance(6.0, 0.5) == pytest.approx(planar, rel=0.01)  # measured: -0.09 %
