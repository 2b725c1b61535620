"""The compiled core of the mechanics' time step: residual, Newton matrix, the Newton solve with
backtracking, and the step itself, for  M (u - qd*) = h g(u)  (the scheme is in world.py).

Owns only arithmetic on arrays handed in by ``Mechanics`` (M, the stacked leg Jacobian, the
state, the force-law parameters of ``force_laws.pack_force_laws``); it calls the laws of
``force_laws`` and knows nothing of PyBullet. Compiled with numba (cached on disk) because the
step is a few dozen operations on 14- and 30-element arrays, where NumPy's per-call cost
dominates.
"""

from __future__ import annotations

import numpy as np

from ..compiled import njit
from . import convex_step
from .dense import matvec
from .dense import solve as dense_solve
from .force_laws import (
    B_C,
    COULOMB,
    EXPLICIT_FRICTION,
    FWD,
    K_C,
    LAT,
    N_PARAMS,
    W_C,
    forward_law,
    joint_law,
    lateral_law,
    normal_law,
    stribeck,
)

# The arrays a step reads and changes are packed into a few, because each array handed from Python to
# compiled code costs its own type check (about 0.3 us): the Python-side names are views into them.
#
# The state x (float), in this order: q (n), qd (n), depth (L), the same three one step back (BDF2),
# has_prev (1: a previous step of this length exists), the actuator work [net, positive, absolute] in J (3) and
# the leg normal forces (L); n generalised coordinates, L legs.
# The model K (float, n columns): M (n rows), M^-1 (n rows), the stacked leg Jacobian (3 L rows:
# forward, lateral, up per leg).
# The joints ix (int): the actuated coordinates (a), then 1 for each that is an anterior joint (a).
# The parameters p: the force laws (force_laws.pack_force_laws), then the solver settings below.
TOL, MAX_NEWTON, TORQUE_TO_SI = N_PARAMS, N_PARAMS + 1, N_PARAMS + 2  # then convex_step.FN_RTOL
N_STEP_PARAMS = N_PARAMS + 4
# then per leg its friction multiplier (the drawn device's, 1: none), then per actuated joint its stiffness
# multiplier: p[LEG_SCALE + i], p[LEG_SCALE + n_leg + j]
LEG_SCALE = N_STEP_PARAMS
assert convex_step.LEG_SCALE == LEG_SCALE  # the two solves read one layout


def state_size(n: int, n_leg: int) -> int:
    return 4 * n + 3 * n_leg + 4


def state_views(x: np.ndarray, n: int, n_leg: int) -> dict[str, np.ndarray]:
    """Named views into a state vector (for the Python side)."""
    o = np.cumsum([0, n, n, n_leg, n, n, n_leg, 1, 3, n_leg])
    names = ("q", "qd", "depth", "prev_q", "prev_qd", "prev_depth", "has_prev", "work", "leg_fn")
    return {name: x[o[i] : o[i + 1]] for i, name in enumerate(names)}


@njit
def residual(u, qd_star, h, M, J, depth_base, q_act_base, act, anterior, p, out, work):
    """The residual, F_n per leg and the Newton matrix of the implicit step of length h at u, into
    ``out`` = (res, fn, jac); ``work`` = (v, forces, A, g, dg) is scratch. Written element by element
    into arrays made once per step (``solve``), in the order of the array expressions they replace:
    a step allocates no arrays per Newton iteration."""
    res, fn_out, jac = out
    v, forces, A, g, dg = work
    n_leg, n = J.shape[0] // 3, J.shape[1]
    for r in range(3 * n_leg):  # v = J u
        acc = 0.0
        for c in range(n):
            acc += J[r, c] * u[c]
        v[r] = acc
    forces[:] = 0.0
    A[:] = 0.0  # dF/dv @ J, row by row
    explicit = p[EXPLICIT_FRICTION] > 0.5
    for i in range(n_leg):
        vf, vl, vz = v[i], v[n_leg + i], v[2 * n_leg + i]
        # penetration rate d_dot = -v_z; the depth at the end of the step is depth + h d_dot
        fn, dfn_dddot = normal_law(depth_base[i] - h * vz, -vz, p[K_C], p[B_C], p[W_C], h)
        dfn = -dfn_dddot  # d F_n / d v_z
        fn_out[i] = fn
        forces[2 * n_leg + i] = fn
        for c in range(n):
            A[2 * n_leg + i, c] = dfn * J[2 * n_leg + i, c]
        if not explicit:
            m = p[LEG_SCALE + i]  # the leg's friction multiplier: its coefficients times m, as its F_n
            ff, dff, dff_dfn = forward_law(
                vf, fn * m, p[FWD], p[FWD + 1], p[FWD + 2], p[FWD + 3], p[FWD + 4], p[FWD + 5], p[FWD + 6]
            )
            fl, dfl, dfl_dfn = lateral_law(vl, fn * m, p[LAT], p[LAT + 1], p[LAT + 2])
            forces[i] = ff
            forces[n_leg + i] = fl
            # the friction depends on v directly and through F_n(v_z)
            f_through_fn, l_through_fn = dff_dfn * m * dfn, dfl_dfn * m * dfn
            for c in range(n):
                A[i, c] = dff * J[i, c] + f_through_fn * J[2 * n_leg + i, c]
                A[n_leg + i, c] = dfl * J[n_leg + i, c] + l_through_fn * J[2 * n_leg + i, c]
    g[:] = 0.0  # g = J^T forces, dg = J^T A
    dg[:] = 0.0
    for r in range(3 * n_leg):
        fr = forces[r]
        for c in range(n):
            g[c] += J[r, c] * fr
    for r in range(3 * n_leg):
        for i in range(n):
            jri = J[r, i]
            for c in range(n):
                dg[i, c] += jri * A[r, c]
    for j in range(act.size):  # joint springs, dampers and the anterior stop at the end of the step
        k = act[j]
        tau, dtau = joint_law(q_act_base[j] + h * u[k], u[k], anterior[j], h, p, p[LEG_SCALE + n_leg + j])
        g[k] += tau
        dg[k, k] += dtau
    for i in range(n):  # res = M (u - qd*) - h g, jac = M - h dg
        acc = 0.0
        for c in range(n):
            acc += M[i, c] * (u[c] - qd_star[c])
        res[i] = acc - h * g[i]
        for c in range(n):
            jac[i, c] = M[i, c] - h * dg[i, c]


@njit
def solve(u0, qd_star, h, M, J, depth_base, q_act_base, act, anterior, p, tol, max_newton):
    """Newton with backtracking from u0: (converged, u, F_n, residual norm).

    Converged when the Newton update moves every leg velocity by less than ``tol`` or the residual
    is below ``tol`` times the heaviest diagonal entry of M. Not converged when the line search
    finds no descent (the caller then halves the step) or after ``max_newton`` iterations.
    """
    n, n_leg = M.shape[0], J.shape[0] // 3
    work = (np.empty(3 * n_leg), np.empty(3 * n_leg), np.empty((3 * n_leg, n)), np.empty(n), np.empty((n, n)))
    u, trial = u0.copy(), np.empty(n)
    res, fn, jac = np.empty(n), np.empty(n_leg), np.empty((n, n))  # at u
    res_t, fn_t, jac_t = np.empty(n), np.empty(n_leg), np.empty((n, n))  # at the trial point
    residual(u, qd_star, h, M, J, depth_base, q_act_base, act, anterior, p, (res, fn, jac), work)
    res_tol = tol * np.max(np.diag(M))
    norm = np.sqrt(np.sum(res * res))
    for _ in range(max_newton):
        if norm <= res_tol:
            return True, u, fn, norm
        du = dense_solve(jac, -res)
        alpha = 1.0
        while True:
            for i in range(n):
                trial[i] = u[i] + alpha * du[i]
            residual(trial, qd_star, h, M, J, depth_base, q_act_base, act, anterior, p, (res_t, fn_t, jac_t), work)
            norm_t = np.sqrt(np.sum(res_t * res_t))
            if norm_t <= (1.0 - 1e-4 * alpha) * norm:
                break
            if alpha < 1e-3:
                return False, u, fn, norm
            alpha *= 0.5
        # the trial point is the new iterate: the two sets of arrays change roles
        u, trial, res, res_t, fn, fn_t, jac, jac_t, norm = trial, u, res_t, res, fn_t, fn, jac_t, jac, norm_t
        if alpha * np.max(np.abs(matvec(J, du))) < tol:
            return True, u, fn, norm
    return False, u, fn, norm


@njit(aot="Tuple((b1, f8))(f8, b1, f8[::1], f8[:, ::1], i8[::1], f8[::1], f8[::1], f8[::1])")
def step(dt, bdf2, x, K, ix, p, tau_fixed, tau_act):
    """One step of dt, updating the state ``x`` in place: (converged, residual norm).

    BDF2 (second order, L-stable) when ``bdf2`` (the previous step had the same length), else
    backward Euler: the end-of-step state is  x' = x_base + h u  (x = q, qd, leg depths) with
    BE: x_base = x, h = dt;  BDF2: x_base = (4 x - x_prev) / 3, h = 2 dt / 3. ``tau_fixed`` holds
    the bias and external forces, ``tau_act`` the actuator torques. With the EXPLICIT_FRICTION
    flag (the paper's law only), friction is a force from the velocities and normal forces at the start
    of the step. The coulomb law (COULOMB flag) is solved by ``convex_step.solve``, the paper's by ``solve``.
    Unconverged, nothing is changed.
    """
    n = K.shape[1]
    n_leg = (K.shape[0] - 2 * n) // 3
    n_act = ix.size // 2
    act, anterior = ix[:n_act], ix[n_act:] > 0
    M, M_inv, J = K[:n], K[n : 2 * n], K[2 * n :]
    q, qd, depth = x[:n], x[n : 2 * n], x[2 * n : 2 * n + n_leg]
    o = 2 * n + n_leg
    prev_q, prev_qd, prev_depth = x[o : o + n], x[o + n : o + 2 * n], x[o + 2 * n : o + 2 * n + n_leg]
    o += 2 * n + n_leg + 1  # past has_prev
    work, leg_fn = x[o : o + 3], x[o + 3 : o + 3 + n_leg]
    if bdf2:
        q_base = (4.0 * q - prev_q) / 3.0
        qd_base = (4.0 * qd - prev_qd) / 3.0
        depth_base = (4.0 * depth - prev_depth) / 3.0
        h = 2.0 * dt / 3.0
    else:
        q_base, qd_base, depth_base, h = q.copy(), qd.copy(), depth.copy(), dt
    tau = tau_fixed.copy()
    for a in range(n_act):
        tau[act[a]] += tau_act[a]
    coulomb, explicit = p[COULOMB] > 0.5, p[EXPLICIT_FRICTION] > 0.5
    # the coulomb law's coefficients per leg, lagged (at the start-of-step slip speed, so that the
    # implicit step never sees the Stribeck drop's negative slope), and the normal force it is held at
    legs = np.empty((3, n_leg))
    if coulomb:
        v = matvec(J, qd)
        for i in range(n_leg):
            speed = np.sqrt(v[i] * v[i] + v[n_leg + i] * v[n_leg + i])
            legs[0, i] = stribeck(speed, p[FWD], p[FWD + 1], p[FWD + 4])
            legs[1, i] = stribeck(speed, p[FWD + 2], p[FWD + 3], p[FWD + 4])
            legs[2, i] = leg_fn[i]
    elif explicit:  # the paper law's fine-step reference
        v = matvec(J, qd)
        for i in range(n_leg):
            fn_i = leg_fn[i] * p[LEG_SCALE + i]
            ff = forward_law(
                v[i], fn_i, p[FWD], p[FWD + 1], p[FWD + 2], p[FWD + 3], p[FWD + 4], p[FWD + 5], p[FWD + 6]
            )[0]
            fl = lateral_law(v[n_leg + i], fn_i, p[LAT], p[LAT + 1], p[LAT + 2])[0]
            tau += ff * J[i] + fl * J[n_leg + i]
    qd_star = qd_base + h * matvec(M_inv, tau)
    q_act_base = np.empty(n_act)
    for a in range(n_act):
        q_act_base[a] = q_base[act[a]]
    # start Newton from the velocity extrapolated from the last two steps (the last one after a
    # split), not from qd*: qd* carries the full gravity kick (about 10 mm/s per ms) that the contacts
    # cancel, and from there Newton crawls through the saturated tanh (the extrapolation saves about
    # one iteration in six)
    u0 = 2.0 * qd - prev_qd if bdf2 else qd
    tol, max_newton = p[TOL], int(p[MAX_NEWTON])
    if coulomb:
        ok, u, fn, norm = convex_step.solve(
            u0, qd_star, h, M, J, depth_base, q_act_base, act, anterior, p, tol, max_newton, legs
        )
    else:
        ok, u, fn, norm = solve(u0, qd_star, h, M, J, depth_base, q_act_base, act, anterior, p, tol, max_newton)
    if not ok:
        return False, norm
    power = 0.0
    absolute = 0.0  # the paper's "absolute output power": sum over the joints of |tau omega|
    for a in range(n_act):
        joint_power = tau_act[a] * u[act[a]]
        power += joint_power
        absolute += abs(joint_power)
    work[0] += power * p[TORQUE_TO_SI] * dt
    work[1] += max(power, 0.0) * p[TORQUE_TO_SI] * dt
    work[2] += absolute * p[TORQUE_TO_SI] * dt
    prev_q[:] = q
    prev_qd[:] = qd
    prev_depth[:] = depth
    qd[:] = u
    q[:] = q_base + h * u
    depth[:] = depth_base - h * matvec(J[2 * n_leg :], u)  # M and J are refreshed every few steps, depths every step
    leg_fn[:] = fn
    return True, norm


@njit(aot="i8(i8, f8, f8[::1], f8[:, ::1], i8[::1], f8[::1], f8[::1], f8[:, ::1], f8, f8)")
def run_steps(n_steps, dt, x, K, ix, p, tau_fixed, ramp, ramp_offset, ramp_len):
    """Up to ``n_steps`` steps of dt with the model K (M, J) and the bias held. The actuator torque of
    step j is ramp[0] + (ramp_offset + j + 0.5) / ramp_len (ramp[1] - ramp[0]). Returns the number of
    steps done; fewer than n_steps means the next step did not converge (the caller splits it).
    """
    n = K.shape[1]
    n_leg = (K.shape[0] - 2 * n) // 3
    i_has_prev = 4 * n + 2 * n_leg
    for j in range(n_steps):
        tau_act = ramp[0] + (ramp_offset + j + 0.5) / ramp_len * (ramp[1] - ramp[0])
        ok, _ = step(dt, x[i_has_prev] > 0.5, x, K, ix, p, tau_fixed, tau_act)
        if not ok:
            return j
        x[i_has_prev] = 1.0
    return n_steps
