"""The robot's forward kinematics, the legs' contact points and their Jacobians, and the check that
the state is still physical: what a kinematics refresh needs, from the joint table of the URDF
(compiled: a few hundred multiply-adds on small arrays, where NumPy's per-call cost and PyBullet's
would dominate; written out on scalars, so that a refresh allocates only its results). Rows of the
stacked Jacobian: forward, lateral and up per leg, the forward and lateral axes turning with the
body's yaw. tests/test_mechanics.py checks both against PyBullet."""

from __future__ import annotations

import numpy as np

from ..compiled import njit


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
    k = np.empty((3, 3))  # [a]x, its square and the joint's turn, reused (no allocation per joint)
    kk = np.empty((3, 3))
    turn = np.empty((3, 3))
    o = np.empty(3)
    for j in range(n):
        a0, a1, a2 = axis_local[j, 0], axis_local[j, 1], axis_local[j, 2]
        if revolute[j]:
            # Rodrigues: R(a, q) = I + sin q [a]x + (1 - cos q) [a]x^2
            k[0, 0], k[0, 1], k[0, 2] = 0.0, -a2, a1
            k[1, 0], k[1, 1], k[1, 2] = a2, 0.0, -a0
            k[2, 0], k[2, 1], k[2, 2] = -a1, a0, 0.0
            s, c1 = np.sin(q[j]), 1.0 - np.cos(q[j])
            for r in range(3):
                for c in range(3):
                    kk[r, c] = k[r, 0] * k[0, c] + k[r, 1] * k[1, c] + k[r, 2] * k[2, c]
                    turn[r, c] = ((1.0 if r == c else 0.0) + s * k[r, c]) + c1 * kk[r, c]
            for r in range(3):
                o[r] = origin[j, r]
        else:
            for r in range(3):
                for c in range(3):
                    turn[r, c] = 1.0 if r == c else 0.0
            o[0], o[1], o[2] = origin[j, 0] + a0 * q[j], origin[j, 1] + a1 * q[j], origin[j, 2] + a2 * q[j]
        pj = parent[j]
        if pj >= 0:
            for r in range(3):
                pos[j, r] = pos[pj, r] + (rot[pj, r, 0] * o[0] + rot[pj, r, 1] * o[1] + rot[pj, r, 2] * o[2])
                for c in range(3):
                    rot[j, r, c] = rot[pj, r, 0] * turn[0, c] + rot[pj, r, 1] * turn[1, c] + rot[pj, r, 2] * turn[2, c]
        else:
            for r in range(3):
                pos[j, r] = o[r]
                for c in range(3):
                    rot[j, r, c] = turn[r, c]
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
        for r in range(3):
            axes[j, r] = (
                frame_rot[j, r, 0] * axis_local[j, 0]
                + frame_rot[j, r, 1] * axis_local[j, 1]
                + frame_rot[j, r, 2] * axis_local[j, 2]
            )
    c, s = np.cos(yaw), np.sin(yaw)
    for i in range(n_leg):
        k = leg_link[i]
        for r in range(3):
            pts[i, r] = frame_pos[k, r] + (
                frame_rot[k, r, 0] * local[i, 0] + frame_rot[k, r, 1] * local[i, 1] + frame_rot[k, r, 2] * local[i, 2]
            )
        p0, p1, p2 = pts[i, 0], pts[i, 1], pts[i, 2]
        j = k
        while j >= 0:
            a0, a1, a2 = axes[j, 0], axes[j, 1], axes[j, 2]
            if revolute[j]:
                r0, r1, r2 = p0 - frame_pos[j, 0], p1 - frame_pos[j, 1], p2 - frame_pos[j, 2]
                jx, jy, jz = a1 * r2 - a2 * r1, a2 * r0 - a0 * r2, a0 * r1 - a1 * r0
            else:
                jx, jy, jz = a0, a1, a2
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
