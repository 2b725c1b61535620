"""The robot's forward kinematics, the legs' contact points and their Jacobians, and the check that
the state is still physical: what a kinematics refresh needs, from the joint table of the URDF
(compiled: a few hundred multiply-adds on small arrays, where NumPy's per-call cost and PyBullet's
would dominate). Rows of the stacked Jacobian: forward, lateral and up per leg, the forward and
lateral axes turning with the body's yaw. tests/test_mechanics.py checks both against PyBullet."""

from __future__ import annotations

import numpy as np

from ..compiled import njit
from .dense import matmul, matvec


@njit(aot="Tuple((f8[:, ::1], f8[:, :, ::1]))(f8[::1], i8[::1], f8[:, ::1], f8[:, ::1], b1[::1])")
def forward_kinematics(q, parent, origin, axis_local, revolute):
    """World position (n, 3) and orientation (n, 3, 3) of every link frame at the coordinates q.

    Link j hangs from its parent by joint j, whose frame sits at ``origin[j]`` in the parent's link
    frame with the parent's orientation (the URDF's origins have no rotation) and which turns about
    (revolute) or slides along (prismatic) ``axis_local[j]`` by q[j]; link j's frame is the joint's.
    Parents come before their children.
    """
    n = q.size
    pos = np.empty((n, 3))
    rot = np.empty((n, 3, 3))
    for j in range(n):
        if parent[j] >= 0:
            p_par, r_par = pos[parent[j]], rot[parent[j]]
        else:
            p_par, r_par = np.zeros(3), np.eye(3)
        a = axis_local[j]
        if revolute[j]:
            # Rodrigues: R(a, q) = I + sin q [a]x + (1 - cos q) [a]x^2
            k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
            turn = np.eye(3) + np.sin(q[j]) * k + (1.0 - np.cos(q[j])) * matmul(k, k)
            pos[j] = p_par + matvec(r_par, origin[j])
            rot[j] = matmul(r_par, turn)
        else:
            pos[j] = p_par + matvec(r_par, origin[j] + a * q[j])
            rot[j] = r_par
    return pos, rot


@njit(aot="f8[:, ::1](f8[:, ::1], f8[:, :, ::1], i8[::1], f8[:, ::1], b1[::1], i8[::1], f8[:, ::1], f8, f8[:, ::1])")
def leg_points_and_jacobian(frame_pos, frame_rot, parent, axis_local, revolute, leg_link, local, yaw, out):
    """The contact points (L, 3) of L legs, and their stacked Jacobian written into ``out`` (3 L, n).

    Every link j is moved by one joint (its DOF j) whose frame is the link's frame: a revolute
    joint turns about its axis through the frame origin, a prismatic one slides along it. The velocity
    of a point p on link k is then  sum over the joints j from k to the base of
    (axis_j x (p - o_j)) qd_j  (revolute)  or  axis_j qd_j  (prismatic).

    Args:
        frame_pos, frame_rot: (n, 3) and (n, 3, 3) world pose of each link's frame.
        parent: (n,) the parent link of each link, -1 for the world.
        axis_local: (n, 3) each joint's axis in its link's frame.
        revolute: (n,) 1 for a revolute joint, 0 for a prismatic one.
        leg_link: (L,) the link each leg is on.
        local: (L, 3) each leg's contact point in its link's frame.
        yaw: the body's yaw [rad]: the forward axis is (cos, sin, 0), the lateral (-sin, cos, 0).
        out: (3 L, n): rows forward, lateral, up per leg.
    """
    n_leg, n = leg_link.size, frame_pos.shape[0]
    pts = np.empty((n_leg, 3))
    out[:] = 0.0
    axes = np.empty((n, 3))
    for j in range(n):
        axes[j] = matvec(frame_rot[j], axis_local[j])
    c, s = np.cos(yaw), np.sin(yaw)
    for i in range(n_leg):
        k = leg_link[i]
        p = frame_pos[k] + matvec(frame_rot[k], local[i])
        pts[i] = p
        j = k
        while j >= 0:
            a = axes[j]
            if revolute[j]:
                r = p - frame_pos[j]
                jx, jy, jz = a[1] * r[2] - a[2] * r[1], a[2] * r[0] - a[0] * r[2], a[0] * r[1] - a[1] * r[0]
            else:
                jx, jy, jz = a[0], a[1], a[2]
            out[i, j] = c * jx + s * jy
            out[n_leg + i, j] = -s * jx + c * jy
            out[2 * n_leg + i, j] = jz
            j = parent[j]
    return pts


@njit(aot="b1(f8[::1], f8[::1], f8[::1], i8[::1], i8[::1], f8, f8, f8)")
def state_in_range(q, qd, depth, angle_idx, base_idx, max_depth, max_angle, max_speed):
    """True while every coordinate is finite, no leg is deeper than max_depth, no angle at angle_idx
    exceeds max_angle and no base speed (the coordinates at base_idx) exceeds max_speed."""
    for i in range(q.size):
        if not (np.isfinite(q[i]) and np.isfinite(qd[i])):
            return False
    for i in range(depth.size):
        if not depth[i] < max_depth:
            return False
    for i in angle_idx:
        if not abs(q[i]) < max_angle:
            return False
    for i in base_idx:
        if not abs(qd[i]) < max_speed:
            return False
    return True
