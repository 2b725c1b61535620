"""The compiled core of the mechanics' time step: residual, Newton matrix, the Newton solve with
backtracking, and the step itself, for  M (u - qd*) = h g(u)  (the scheme is in world.py).

Owns only arithmetic on arrays handed in by ``Mechanics`` (M, the stacked leg Jacobian, the
state, the force-law parameters of ``force_laws.pack_force_laws``); it calls the laws of
``force_laws`` and knows nothing of PyBullet. Compiled with numba (cached on disk) because the
step is a few dozen operations on 14- and 30-element arrays, where NumPy's per-call cost
dominates.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit

from .force_laws import (
    B_C,
    EXPLICIT_FRICTION,
    FWD,
    K_C,
    LAT,
    W_C,
    forward_law,
    joint_law,
    lateral_law,
    normal_law,
)

# What a step changes, in place: generalised positions and velocities, leg depths, the same one step
# back (BDF2), whether that step exists, the actuator work [net, positive] in J and the leg forces
StepState = namedtuple("StepState", "q qd depth prev_q prev_qd prev_depth has_prev work leg_fn")
# What a step reads: M and its inverse, the stacked leg Jacobian (forward, lateral, up rows), the
# actuated coordinates, which of them are anterior joints, the force-law parameters, the Newton
# tolerance and iteration limit, and the torque unit in N.m
StepModel = namedtuple("StepModel", "M M_inv J act anterior p tol max_newton torque_to_si")


@njit(cache=True)
def residual(u, qd_star, h, M, J, depth_base, q_act_base, act, anterior, p):
    """(residual, F_n per leg, Newton matrix) of the implicit step of length h at u."""
    n_leg = J.shape[0] // 3
    v = J @ u
    forces = np.zeros(3 * n_leg)
    A = np.zeros_like(J)  # dF/dv @ J, row by row
    explicit = p[EXPLICIT_FRICTION] > 0.5
    fn_out = np.zeros(n_leg)
    for i in range(n_leg):
        vf, vl, vz = v[i], v[n_leg + i], v[2 * n_leg + i]
        # penetration rate d_dot = -v_z; the depth at the end of the step is depth + h d_dot
        fn, dfn_dddot = normal_law(depth_base[i] - h * vz, -vz, p[K_C], p[B_C], p[W_C], h)
        dfn = -dfn_dddot  # d F_n / d v_z
        fn_out[i] = fn
        forces[2 * n_leg + i] = fn
        A[2 * n_leg + i] = dfn * J[2 * n_leg + i]
        if not explicit:
            ff, dff, dff_dfn = forward_law(
                vf, fn, p[FWD], p[FWD + 1], p[FWD + 2], p[FWD + 3], p[FWD + 4], p[FWD + 5], p[FWD + 6]
            )
            fl, dfl, dfl_dfn = lateral_law(vl, fn, p[LAT], p[LAT + 1], p[LAT + 2])
            forces[i] = ff
            forces[n_leg + i] = fl
            # the friction depends on v directly and through F_n(v_z)
            A[i] = dff * J[i] + dff_dfn * dfn * J[2 * n_leg + i]
            A[n_leg + i] = dfl * J[n_leg + i] + dfl_dfn * dfn * J[2 * n_leg + i]
    g = J.T @ forces
    dg = J.T @ A
    for j in range(act.size):  # joint springs, dampers and the anterior stop at the end of the step
        k = act[j]
        tau, dtau = joint_law(q_act_base[j] + h * u[k], u[k], anterior[j], h, p)
        g[k] += tau
        dg[k, k] += dtau
    return M @ (u - qd_star) - h * g, fn_out, M - h * dg


@njit(cache=True)
def solve(u0, qd_star, h, M, J, depth_base, q_act_base, act, anterior, p, tol, max_newton):
    """Newton with backtracking from u0: (converged, u, F_n, residual norm).

    Converged when the Newton update moves every leg velocity by less than ``tol`` or the residual
    is below ``tol`` times the heaviest diagonal entry of M. Not converged when the line search
    finds no descent (the caller then halves the step) or after ``max_newton`` iterations.
    """
    u = u0.copy()
    res, fn, jac = residual(u, qd_star, h, M, J, depth_base, q_act_base, act, anterior, p)
    res_tol = tol * np.max(np.diag(M))
    norm = np.sqrt(np.sum(res * res))
    for _ in range(max_newton):
        if norm <= res_tol:
            return True, u, fn, norm
        du = np.linalg.solve(jac, -res)
        alpha = 1.0
        while True:
            trial = u + alpha * du
            res_t, fn_t, jac_t = residual(trial, qd_star, h, M, J, depth_base, q_act_base, act, anterior, p)
            norm_t = np.sqrt(np.sum(res_t * res_t))
            if norm_t <= (1.0 - 1e-4 * alpha) * norm:
                break
            if alpha < 1e-3:
                return False, u, fn, norm
            alpha *= 0.5
        u, res, fn, jac, norm = trial, res_t, fn_t, jac_t, norm_t
        if alpha * np.max(np.abs(J @ du)) < tol:
            return True, u, fn, norm
    return False, u, fn, norm


@njit(cache=True)
def step(dt, bdf2, state, model, tau_fixed, tau_act):
    """One step of dt, updating ``state`` (a StepState) in place: (converged, residual norm).

    BDF2 (second order, L-stable) when ``bdf2`` (the previous step had the same length), else
    backward Euler: the end-of-step state is  x' = x_base + h u  (x = q, qd, leg depths) with
    BE: x_base = x, h = dt;  BDF2: x_base = (4 x - x_prev) / 3, h = 2 dt / 3. ``tau_fixed`` holds
    the bias and external forces, ``tau_act`` the actuator torques. With the EXPLICIT_FRICTION
    flag, friction is a force from the velocities and normal forces at the start of the step.
    Unconverged, nothing is changed.
    """
    s, m = state, model
    J, p, act = m.J, m.p, m.act
    n_leg = J.shape[0] // 3
    if bdf2:
        q_base = (4.0 * s.q - s.prev_q) / 3.0
        qd_base = (4.0 * s.qd - s.prev_qd) / 3.0
        depth_base = (4.0 * s.depth - s.prev_depth) / 3.0
        h = 2.0 * dt / 3.0
    else:
        q_base, qd_base, depth_base, h = s.q.copy(), s.qd.copy(), s.depth.copy(), dt
    tau = tau_fixed.copy()
    for a in range(act.size):
        tau[act[a]] += tau_act[a]
    if p[EXPLICIT_FRICTION] > 0.5:
        v = J @ s.qd
        for i in range(n_leg):
            ff = forward_law(
                v[i], s.leg_fn[i], p[FWD], p[FWD + 1], p[FWD + 2], p[FWD + 3], p[FWD + 4], p[FWD + 5], p[FWD + 6]
            )[0]
            fl = lateral_law(v[n_leg + i], s.leg_fn[i], p[LAT], p[LAT + 1], p[LAT + 2])[0]
            tau += ff * J[i] + fl * J[n_leg + i]
    qd_star = qd_base + h * (m.M_inv @ tau)
    q_act_base = np.empty(act.size)
    for a in range(act.size):
        q_act_base[a] = q_base[act[a]]
    # start Newton from the last velocity, not qd*: qd* carries the full gravity kick (about 10 mm/s
    # per ms) that the contacts cancel, and from there Newton crawls through the saturated tanh
    ok, u, fn, norm = solve(s.qd, qd_star, h, m.M, J, depth_base, q_act_base, act, m.anterior, p, m.tol, m.max_newton)
    if not ok:
        return False, norm
    power = 0.0
    for a in range(act.size):
        power += tau_act[a] * u[act[a]]
    power *= m.torque_to_si
    s.work[0] += power * dt
    s.work[1] += max(power, 0.0) * dt
    s.prev_q[:] = s.q
    s.prev_qd[:] = s.qd
    s.prev_depth[:] = s.depth
    s.qd[:] = u
    s.q[:] = q_base + h * u
    s.depth[:] = depth_base - h * (J[2 * n_leg :] @ u)  # M and J are refreshed every few steps, depths every step
    s.leg_fn[:] = fn
    return True, norm


@njit(cache=True)
def run_steps(n, dt, state, model, tau_fixed, tau_start, tau_end, ramp_offset, ramp_len):
    """Up to ``n`` steps of dt with the model (M, J, the bias) held. The actuator torque of step j is
    tau_start + (ramp_offset + j + 0.5) / ramp_len (tau_end - tau_start). Returns the number of
    steps done; fewer than n means the next step did not converge (the caller splits it).
    """
    for j in range(n):
        tau_act = tau_start + (ramp_offset + j + 0.5) / ramp_len * (tau_end - tau_start)
        ok, _ = step(dt, state.has_prev[0], state, model, tau_fixed, tau_act)
        if not ok:
            return j
        state.has_prev[0] = True
    return n
