"""The H-robot in PyBullet: statics, creep under a push, symmetry, body-frame friction."""

import numpy as np
import pytest

from biobot_cosim.mechanics.force_laws import FrictionParameters, forward_friction
from biobot_cosim.mechanics.planar_reference import static_leg_forces
from biobot_cosim.mechanics.robot import RobotParameters
from biobot_cosim.mechanics.world import Mechanics


@pytest.fixture(scope="module")
def settled():
    m = Mechanics(dt_s=1e-3, kinematics_every=5)
    m.advance(1000)  # 1 s to settle
    yield m
    m.close()


def test_total_mass():
    assert RobotParameters().total_mass_kg == pytest.approx(10.8e-6, rel=0.01)


def test_rest_drift_and_static_load(settled):
    m = settled
    s0 = m.state()
    m.advance(5000)
    s1 = m.state()
    drift = np.linalg.norm(s1.rod_position_m[:2] - s0.rod_position_m[:2]) / 5.0
    assert drift < 0.05e-6  # m/s
    assert abs(np.degrees(s1.heading_rad - s0.heading_rad)) < 0.01
    weight = m.robot.total_mass_kg * m.robot.gravity_m_s2
    corner = np.array([leg.corner for leg in m.layout.legs])
    fn = s1.leg_normal_forces_N
    # the legs carry the weight; the supports, 5 um above the corner legs, touch, and each leg carries
    # what the independent planar model's statics give (there: 17.5 uN per corner, 6.0 uN per support);
    # their penetration is 5 um less than the corners'
    planar = static_leg_forces()  # rear corner, front corner, supports of one arm
    assert np.sum(fn) == pytest.approx(weight, rel=0.01)
    assert fn[corner] == pytest.approx(planar[0], rel=0.03)
    assert fn[~corner] == pytest.approx(planar[2], rel=0.05)
    depth = -s1.leg_positions_m[:, 2]
    assert depth == pytest.approx(fn / m.robot.contact_stiffness_N_m, rel=0.10)


def test_supports_out_of_reach_leave_the_weight_on_the_corners():
    # 20 um up, above the 13 um static penetration: the four corners carry weight / 4 each, the
    # paper's static corner load (26.9 uN)
    with Mechanics(RobotParameters(support_clearance_m=20e-6), dt_s=1e-3, kinematics_every=5) as m:
        m.advance(1000)
        fn = m.state().leg_normal_forces_N
        corner = np.array([leg.corner for leg in m.layout.legs])
        weight = m.robot.total_mass_kg * m.robot.gravity_m_s2
    assert fn[corner] == pytest.approx(weight / 4, rel=0.05)
    assert np.all(fn[~corner] == 0)


def _creep_speed(force_N):
    with Mechanics(dt_s=1e-3, kinematics_every=5) as m:
        m.advance(500)
        m.set_external_force([force_N, 0.0, 0.0])
        m.advance(1000)
        x0 = m.rod_position_m[0]
        m.advance(500)
        v = (m.rod_position_m[0] - x0) / 0.5
        fn = m.state().leg_normal_forces_N
    law = FrictionParameters().forward_law_si()
    from scipy.optimize import brentq  # here: SciPy's optimize is 0.3 s of every worker's collection

    predicted = brentq(lambda u: np.sum(forward_friction(u, fn, **law)) + force_N, -1e-2, 1e-2, xtol=1e-12)
    return v, predicted


def test_creep_under_a_constant_push_matches_the_friction_law():
    # steady sliding: the push balances the summed friction of the loaded legs at that speed
    v_fwd, pred_fwd = _creep_speed(30e-6)
    v_bwd, pred_bwd = _creep_speed(-30e-6)
    assert v_fwd == pytest.approx(pred_fwd, rel=0.05)
    assert v_bwd == pytest.approx(pred_bwd, rel=0.05)
    assert v_fwd > 0 > v_bwd
    assert abs(v_bwd) < abs(v_fwd) / 2  # the ratchet (measured: 2.6x at 30 uN)


def test_symmetric_torques_go_straight():
    with Mechanics(dt_s=1e-3, kinematics_every=5) as m:
        m.advance(200)
        y0, h0 = m.rod_position_m[1], m.heading
        for k in range(6000):
            a = max(0.0, np.sin(2 * np.pi * (k * 1e-3) / 1.5))
            tau = 0.3e-6 * a * np.array([1, 1, -1, -1])
            m.set_joint_torques(np.concatenate([tau, tau]))
            m.step()
        assert abs(m.rod_position_m[1] - y0) < 1e-6
        assert abs(np.degrees(m.heading - h0)) < 0.05


def _creep_velocity(heading_rad: float, force_N: float) -> np.ndarray:
    """Rod-midpoint velocity [m/s] under a push along the robot's forward axis, started at heading_rad."""
    with Mechanics(dt_s=1e-3, kinematics_every=5) as m:
        m.reset(heading_rad)
        m.advance(500)
        forward = np.array([np.cos(heading_rad), np.sin(heading_rad), 0.0])
        m.set_external_force(force_N * forward)
        m.advance(1000)
        p0 = m.rod_position_m.copy()
        m.advance(500)
        return (m.rod_position_m - p0) / 0.5


def test_friction_axes_turn_with_the_robot():
    # the ratchet acts along the arms, wherever they point: a robot released at 30 degrees and pushed
    # along its own forward axis creeps along that axis as fast as the unrotated one. Were the
    # friction axes fixed in the world, the push would meet a mix of forward (mu 0.1) and lateral
    # (mu 0.8) friction and the creep would be several times slower and off the axis.
    v0 = _creep_velocity(0.0, 30e-6)
    v30 = _creep_velocity(np.radians(30), 30e-6)
    assert np.linalg.norm(v30[:2]) == pytest.approx(np.linalg.norm(v0[:2]), rel=1e-3)
    assert np.degrees(np.arctan2(v30[1], v30[0])) == pytest.approx(30.0, abs=0.05)


def test_corner_legs_on_a_joint_belong_to_the_chosen_side():
    # the corner legs sit on J1 and J4: "inner" puts them on the segments next to the body, "outer" on
    # the tip segments; either way the leg is at the same place at rest (to within the micrometre by
    # which the arms sag differently under their own weight) and carries weight / 4
    loads = {}
    for attachment, links in (("inner", {"L_seg1", "L_seg3"}), ("outer", {"L_seg0", "L_seg4"})):
        m = Mechanics(
            RobotParameters(corner_leg_attachment=attachment, support_clearance_m=20e-6), dt_s=1e-3, kinematics_every=5
        )
        try:
            legs = [leg for leg in m.layout.legs if leg.corner and leg.side == "L"]
            assert {leg.link for leg in legs} == links
            m.advance(500)
            s = m.state()
            corner = np.array([leg.corner for leg in m.layout.legs])
            loads[attachment] = (s.leg_positions_m[corner, :2].copy(), s.leg_normal_forces_N[corner].copy())
        finally:
            m.close()
    weight = RobotParameters().total_mass_kg * RobotParameters().gravity_m_s2
    assert np.allclose(loads["inner"][0], loads["outer"][0], atol=2e-6)
    assert loads["outer"][1] == pytest.approx(weight / 4, rel=0.05)


def test_the_legs_jacobian_is_pybullets(settled):
    # the legs' positions and Jacobians come from our forward kinematics (leg_kinematics); at a bent,
    # turned and tilted pose they must be PyBullet's link frames and its own point Jacobians (calculateJacobian at each
    # link's frame, moved to the contact point: J_p = J_lin - r x J_ang). PyBullet's link frames carry
    # single-precision rounding (measured: 1.5e-7 between the two, on entries of order 1 mm), hence 1e-6
    import pybullet

    m = settled
    q0 = m.q.copy()
    rng = np.random.default_rng(3)
    m.q[:] = q0 + rng.normal(0.0, 0.2, q0.size)
    try:
        m._sync()
        m._kinematics()
        cid, zeros, q = m._client._client, [0.0] * m.n_dof, list(m.q)
        yaw = m.q[m.joint_index["base_yaw"]]
        e_f, e_l = np.array([np.cos(yaw), np.sin(yaw), 0.0]), np.array([-np.sin(yaw), np.cos(yaw), 0.0])
        n_leg = len(m.layout.legs)
        for i, leg in enumerate(m.layout.legs):
            link = m.link_index[leg.link]
            st = pybullet.getLinkState(m.body, link, computeForwardKinematics=1, physicsClientId=cid)
            rot = np.array(pybullet.getMatrixFromQuaternion(st[5])).reshape(3, 3)
            r = rot @ np.array(leg.local_point_mm)
            assert m.leg_pos[i] == pytest.approx(np.array(st[4]) + r, abs=1e-6)
            jl, ja = (
                np.array(a)
                for a in pybullet.calculateJacobian(m.body, link, [0.0, 0.0, 0.0], q, zeros, zeros, physicsClientId=cid)
            )
            jp = jl - np.cross(r[:, None], ja, axis=0)
            assert m.J_all[i] == pytest.approx(e_f @ jp, abs=1e-6)
            assert m.J_all[n_leg + i] == pytest.approx(e_l @ jp, abs=1e-6)
            assert m.J_all[2 * n_leg + i] == pytest.approx(jp[2], abs=1e-6)
    finally:
        m.q[:] = q0
        m._sync()
        m._kinematics()
