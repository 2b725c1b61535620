"""The legs' contact points and their Jacobians, from the link frames and link Jacobians PyBullet
gives at a kinematics refresh (compiled: a few hundred multiply-adds on small arrays, where NumPy's
per-call cost would dominate). Rows of the stacked Jacobian: forward, lateral and up per leg, the
forward and lateral axes turning with the body's yaw."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _rotation(quat):
    """The rotation matrix of a unit quaternion (x, y, z, w), PyBullet's order."""
    x, y, z, w = quat[0], quat[1], quat[2], quat[3]
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


@njit(cache=True)
def leg_points_and_jacobian(jac_lin, jac_ang, frame_pos, frame_quat, link_row, local, yaw):
    """(contact points (L, 3), stacked Jacobian (3 L, n)) of L legs.

    Args:
        jac_lin, jac_ang: (links, 3, n) linear and angular Jacobians of each leg link's frame origin.
        frame_pos, frame_quat: (links, 3) and (links, 4) world pose of each link frame.
        link_row: (L,) which link each leg is on.
        local: (L, 3) each leg's contact point in its link frame.
        yaw: the body's yaw [rad]: the forward axis is (cos, sin, 0), the lateral (-sin, cos, 0).
    """
    n_leg, n = link_row.size, jac_lin.shape[2]
    pts = np.empty((n_leg, 3))
    out = np.empty((3 * n_leg, n))
    c, s = np.cos(yaw), np.sin(yaw)
    for i in range(n_leg):
        k = link_row[i]
        rot = _rotation(frame_quat[k])
        r = rot @ local[i]  # from the frame origin to the contact point (calculateJacobian's point)
        pts[i] = frame_pos[k] + r
        for col in range(n):
            # point Jacobian: v_p = v_o + w x r  ->  J_p = J_lin - r x J_ang, column by column
            a0, a1, a2 = jac_ang[k, 0, col], jac_ang[k, 1, col], jac_ang[k, 2, col]
            jx = jac_lin[k, 0, col] - (r[1] * a2 - r[2] * a1)
            jy = jac_lin[k, 1, col] - (r[2] * a0 - r[0] * a2)
            jz = jac_lin[k, 2, col] - (r[0] * a1 - r[1] * a0)
            out[i, col] = c * jx + s * jy
            out[n_leg + i, col] = -s * jx + c * jy
            out[2 * n_leg + i, col] = jz
    return pts, out
