"""Independent reference for the mechanics: a planar model of one arm, integrated by SciPy.

One arm in the x-z plane (5 rigid segments, joints J1..J4) carrying half the rod and therefore
half the load, with the same leg contact law and forward friction law as the PyBullet model
(``friction.py``) and the same joint springs, dampers and stop. Its equations of motion are
written here from the kinematics (Lagrange: M = sum m Jc^T Jc + I Jb^T Jb), not taken from
PyBullet, and integrated with a stiff variable-step solver (Radau). Under symmetric torques the
H-robot moves straight, so its forward speed must match this model. Also a fast model for sweeps.

Coordinates q = [x, z, phi, th1, th2, th3, th4] (mm, rad): the middle segment's centre and pitch
(about -y, positive nose-up) and the joint angles with the convention of robot_model (one axis,
-y: positive lowers the rear tip at J1, J2 and lifts the front tip at J3, J4). Units mm-mg-s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from ..compiled import njit
from .force_laws import B_C, FWD, K_C, W_C, FrictionParameters, forward_law, joint_law, normal_law, pack_force_laws
from .robot import RobotParameters
from .units import FORCE_N, LENGTH_M, MASS_KG, TORQUE_NM

N_Q = 7
# segment angle beta_s = A[s] @ q for segments seg0..seg4 (rear to front)
_A = np.zeros((5, N_Q))
_A[2, 2] = 1.0  # seg2: phi
_A[1, [2, 4]] = 1.0  # seg1: phi + th2
_A[0, [2, 4, 3]] = 1.0  # seg0: phi + th2 + th1
_A[3, [2, 5]] = 1.0  # seg3: phi + th3
_A[4, [2, 5, 6]] = 1.0  # seg4: phi + th3 + th4


@dataclass(frozen=True)
class PlanarArm:
    """Points as sums of segment-fixed vectors: rows (segment, c along, d across) from the body centre."""

    terms: np.ndarray  # (n_points, n_terms, 3): segment index, c, d (unused rows have segment -1)
    masses: np.ndarray  # per segment [mg]
    inertias: np.ndarray  # per segment about y [mg mm^2]
    com_point: np.ndarray  # index of each segment's COM among the points
    leg_point: np.ndarray  # indices of the legs among the points
    params: np.ndarray  # force-law parameters (force_laws.pack_force_laws)
    gravity_mm_s2: float


def build_arm(robot: RobotParameters, friction: FrictionParameters) -> PlanarArm:
    """The planar arm of ``robot`` with half the rod."""
    L = robot.segment_length_m / LENGTH_M
    t = robot.arm_thickness_m / LENGTH_M
    m_seg = robot.segment_mass_kg / MASS_KG
    m_rod_half = 0.5 * robot.rod_mass_kg / MASS_KG
    r_leg = robot.leg_radius_m / LENGTH_M
    z_leg = -0.5 * t - r_leg
    clear = robot.support_clearance_m / LENGTH_M
    h = 0.5 * L
    # each point: list of (segment, c, d); the body centre is the origin (x, z)
    j2 = [(2, -h, 0.0)]
    j1 = j2 + [(1, -L, 0.0)]
    j3 = [(2, h, 0.0)]
    j4 = j3 + [(3, L, 0.0)]
    points = (
        [
            j1 + [(0, -h, 0.0)],  # seg0 COM
            j2 + [(1, -h, 0.0)],  # seg1 COM
            [(2, 0.0, 0.0)],  # seg2 COM (with half the rod)
            j3 + [(3, h, 0.0)],  # seg3 COM
            j4 + [(4, h, 0.0)],  # seg4 COM
        ]
        + (
            [
                j2 + [(1, -L, z_leg)],  # rear corner leg (x = 1 mm = J1), on seg1
                j3 + [(3, L, z_leg)],  # front corner leg (x = 4 mm = J4), on seg3
            ]
            if robot.corner_leg_attachment == "inner"
            else [
                j1 + [(0, 0.0, z_leg)],  # the same places on the tip segments seg0 and seg4
                j4 + [(4, 0.0, z_leg)],
            ]
        )
        + [[(2, x_m / LENGTH_M - 2.5 * L, z_leg + clear)] for x_m in robot.support_leg_x_m]
    )
    n_terms = max(len(p) for p in points)
    terms = np.full((len(points), n_terms, 3), -1.0)
    for i, p in enumerate(points):
        for k, term in enumerate(p):
            terms[i, k] = term
    masses = np.array([m_seg, m_seg, m_seg + m_rod_half, m_seg, m_seg])
    inertias = np.full(5, m_seg * (L * L + t * t) / 12)
    return PlanarArm(
        terms,
        masses,
        inertias,
        np.arange(5),
        np.arange(5, len(points)),
        pack_force_laws(robot, friction),
        robot.gravity_m_s2 / LENGTH_M,
    )


@njit
def _point_kinematics(terms, q, qd, A):
    """Position, Jacobian (2 x 7) and velocity-product acceleration of every point."""
    n = terms.shape[0]
    pos = np.zeros((n, 2))
    jac = np.zeros((n, 2, N_Q))
    acc = np.zeros((n, 2))
    beta = A @ q
    beta_d = A @ qd
    for i in range(n):
        pos[i, 0], pos[i, 1] = q[0], q[1]
        jac[i, 0, 0] = 1.0
        jac[i, 1, 1] = 1.0
        for k in range(terms.shape[1]):
            s = int(terms[i, k, 0])
            if s < 0:
                continue
            c, d = terms[i, k, 1], terms[i, k, 2]
            cb, sb = np.cos(beta[s]), np.sin(beta[s])
            # e = (cos b, sin b), n = (-sin b, cos b); p += c e + d n
            pos[i, 0] += c * cb - d * sb
            pos[i, 1] += c * sb + d * cb
            dx, dz = -c * sb - d * cb, c * cb - d * sb  # d(p)/d(beta) = c n - d e
            for j in range(N_Q):
                jac[i, 0, j] += dx * A[s, j]
                jac[i, 1, j] += dz * A[s, j]
            acc[i, 0] -= beta_d[s] ** 2 * (c * cb - d * sb)
            acc[i, 1] -= beta_d[s] ** 2 * (c * sb + d * cb)
    return pos, jac, acc


@njit
def _rhs(t, y, terms, A, masses, inertias, legs, p, g, q_force):
    """dy/dt with the generalised external force q_force (x, z, phi, th1..th4) in nN, nN.mm."""
    out = np.empty(2 * N_Q)
    if not np.all(np.isfinite(y)):  # a diverged Newton trial of the solver: let it cut the step
        out[:] = np.nan
        return out
    q, qd = y[:N_Q].copy(), y[N_Q:].copy()
    pos, jac, acc = _point_kinematics(terms, q, qd, A)
    M = np.zeros((N_Q, N_Q))
    rhs = np.zeros(N_Q)
    for s in range(5):
        Jc = jac[s]
        M += masses[s] * (Jc.T @ Jc) + inertias[s] * np.outer(A[s], A[s])
        rhs -= masses[s] * (Jc.T @ acc[s])
        rhs -= masses[s] * g * Jc[1]  # gravity along -z
    for li in range(legs.size):
        i = legs[li]
        v = jac[i] @ qd
        fn, _ = normal_law(-pos[i, 1], -v[1], p[K_C], p[B_C], p[W_C], 0.0)
        ff, _, _ = forward_law(v[0], fn, p[FWD], p[FWD + 1], p[FWD + 2], p[FWD + 3], p[FWD + 4], p[FWD + 5], p[FWD + 6])
        rhs += jac[i, 0] * ff + jac[i, 1] * fn
    for j in range(4):  # J3 and J4 (j = 2, 3) are the anterior joints with the stop
        rhs[3 + j] += joint_law(q[3 + j], qd[3 + j], j >= 2, 0.0, p, 1.0)[0]
    rhs += q_force
    out[:N_Q] = qd
    out[N_Q:] = np.linalg.solve(M, rhs)
    return out


def static_leg_forces(robot: RobotParameters | None = None, settle_s: float = 1.0) -> np.ndarray:
    """Normal forces [N] of the arm's legs at rest (rear corner, front corner, then the supports), after
    ``settle_s`` of settling from the rest height: the static load of each leg by this model alone."""
    robot = robot or RobotParameters()
    arm = build_arm(robot, FrictionParameters())
    _, run = simulate(lambda t: np.zeros(4), 1e-3, robot=robot, settle_s=settle_s)
    q, qd = run.y[:N_Q, -1], run.y[N_Q:, -1]
    pos, jac, _ = _point_kinematics(arm.terms, q, qd, _A)
    p = arm.params
    forces = [normal_law(-pos[i, 1], -(jac[i] @ qd)[1], p[K_C], p[B_C], p[W_C], 0.0)[0] for i in arm.leg_point]
    return np.array(forces) * FORCE_N


def simulate(
    torques_Nm,
    duration_s: float,
    robot: RobotParameters | None = None,
    push_N: float = 0.0,
    friction: FrictionParameters | None = None,
    settle_s: float = 0.5,
    rtol: float = 1e-6,
    max_step_s: float = 1e-3,
    atol_mm: float = 1e-9,
    method: str = "LSODA",
):
    """Rod-midpoint x [m] at the end, after ``settle_s`` at rest and ``duration_s`` of actuation.

    Args:
        torques_Nm: callable t_s -> 4 joint torques [N.m] (J1..J4) of one arm.
        push_N: a constant forward force [N] on the body centre (half of the whole robot's push).
    Returns:
        (x_end_minus_x_start_m, solver result).
    """
    robot = robot or RobotParameters()
    arm = build_arm(robot, friction or FrictionParameters())
    weight_half = 0.5 * robot.total_mass_kg * robot.gravity_m_s2
    z0 = (robot.arm_thickness_m / 2 + robot.leg_radius_m - weight_half / 2 / robot.contact_stiffness_N_m) / LENGTH_M
    y0 = np.zeros(2 * N_Q)
    y0[1] = z0
    zero = np.zeros(N_Q)

    def rest(t, y):
        return _rhs(t, y, arm.terms, _A, arm.masses, arm.inertias, arm.leg_point, arm.params, arm.gravity_mm_s2, zero)

    settle = solve_ivp(rest, (0.0, settle_s), y0, method=method, rtol=rtol, atol=atol_mm, max_step=max_step_s)

    def f(t, y):
        force = np.zeros(N_Q)
        force[0] = push_N / FORCE_N
        force[3:] = np.asarray(torques_Nm(t), dtype=float) / TORQUE_NM
        return _rhs(t, y, arm.terms, _A, arm.masses, arm.inertias, arm.leg_point, arm.params, arm.gravity_mm_s2, force)

    run = solve_ivp(f, (0.0, duration_s), settle.y[:, -1], method=method, rtol=rtol, atol=atol_mm, max_step=max_step_s)
    if not run.success:
        raise RuntimeError(f"planar reference: {run.message}")
    return (run.y[0, -1] - run.y[0, 0]) * LENGTH_M, run
