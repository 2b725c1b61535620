"""The legs' contact points and their Jacobians, from the link frames and link Jacobians PyBullet
gives at a kinematics refresh, and the check that the state is still physical (compiled: a few
hundred multiply-adds on small arrays, where NumPy's per-call cost would dominate). Rows of the
stacked Jacobian: forward, lateral and up per leg, the forward and lateral axes turning with the
body's yaw."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _rotation(quat):
    """The rotation matrix of a quaternion (x, y, z, w), PyBullet's order; normalised as PyBullet's own
    getMatrixFromQuaternion does (its quaternions are unit only to about 1e-8)."""
    x, y, z, w = quat[0], quat[1], quat[2], quat[3]
    s = 2.0 / (x * x + y * y + z * z + w * w)
    xs, ys, zs = x * s, y * s, z * s
    wx, wy, wz = w * xs, w * ys, w * zs
    xx, xy, xz = x * xs, x * ys, x * zs
    yy, yz, zz = y * ys, y * zs, z * zs
    return np.array(
        [[1.0 - (yy + zz), xy - wz, xz + wy], [xy + wz, 1.0 - (xx + zz), yz - wx], [xz - wy, yz + wx, 1.0 - (xx + yy)]]
    )


@njit(cache=True)
def leg_points_and_jacobian(frame_pos, frame_quat, parent, axis_local, revolute, leg_link, local, yaw):
    """(contact points (L, 3), stacked Jacobian (3 L, n)) of L legs, from the world frames of the links.

    Every link j is moved by one joint (its DOF j) whose frame is the link's URDF frame: a revolute
    joint turns about its axis through the frame origin, a prismatic one slides along it. The velocity
    of a point p on link k is then  sum over the joints j from k to the base of
    (axis_j x (p - o_j)) qd_j  (revolute)  or  axis_j qd_j  (prismatic).

    Args:
        frame_pos, frame_quat: (n, 3) and (n, 4) world pose of each link's frame (PyBullet's
            worldLinkFrame: quaternion x, y, z, w).
        parent: (n,) the parent link of each link, -1 for the world.
        axis_local: (n, 3) each joint's axis in its link's frame.
        revolute: (n,) 1 for a revolute joint, 0 for a prismatic one.
        leg_link: (L,) the link each leg is on.
        local: (L, 3) each leg's contact point in its link's frame.
        yaw: the body's yaw [rad]: the forward axis is (cos, sin, 0), the lateral (-sin, cos, 0).
    """
    n_leg, n = leg_link.size, frame_pos.shape[0]
    pts = np.empty((n_leg, 3))
    out = np.zeros((3 * n_leg, n))
    axes = np.empty((n, 3))
    for j in range(n):
        axes[j] = _rotation(frame_quat[j]) @ axis_local[j]
    c, s = np.cos(yaw), np.sin(yaw)
    for i in range(n_leg):
        k = leg_link[i]
        p = frame_pos[k] + _rotation(frame_quat[k]) @ local[i]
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
    return pts, out


@njit(cache=True)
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
