"""The coulomb friction law's Newton solve of the implicit step (``implicit_step.step`` calls it):
the step as the minimum of a strictly convex function, with the line search on that function.

With the friction's normal forces held, every force of the step is the gradient of a convex
potential of the new velocity u (the leg's penalty contact, a function of its own v_z; the joints'
springs, dampers and stop; the friction, ``force_laws.coulomb_law``), so the step's equation
M (u - qd*) = h g(u) is the stationarity condition of

    Phi(u) = 1/2 (u - qd*)' M (u - qd*) - h W(u),   grad W = g,

whose gradient is the residual and whose Hessian M - h dg/du is symmetric positive definite. Newton
on Phi with an exact line search (phi'(alpha) = du . res(u + alpha du) rises monotonically along the
direction; the step goes to its root) lowers Phi at every iteration: it has no local minimum of a
residual norm to stall in, the failure of the paper law's solve (docs/mechanics.md). The normal
forces the friction is held at are those at the Newton iterate once it has nearly converged, and the
solve ends when they agree with the ones at its solution (or after ``MAX_REFRESHES`` refreshes): the
structure of Drake's SAP and of MuJoCo's convex contact, with the normal force as the present penalty.

The line search evaluates only the gradient along the leg velocities (a few hundred operations); the
Hessian is assembled once per Newton iteration, at the point the search accepts. Same arrays and
units as ``implicit_step`` (mm-mg-s).
"""

from __future__ import annotations

import numpy as np

from ..compiled import njit
from .dense import matvec
from .dense import solve as dense_solve
from .force_laws import B_C, EPS_W, FWD, K_C, LAT, N_PARAMS, W_C, coulomb_law, joint_law, normal_law

# the normal forces the friction is held at are refreshed once the Newton update is below this many
# times the velocity tolerance; from the third refresh on halfway only (a leg at the edge of contact can
# make the plain update cycle), and at most this many times a step: then the last held forces stand and
# the convex solve converges with them (a point of studies/calibrate_physical.toml stalled without it:
# tests/test_coulomb_friction.py)
REFRESH_FACTOR = 1e3
MAX_REFRESHES = 4
# where in the step's parameters (``implicit_step``) the relative tolerance on the held normal forces
# is: they count as converged within that fraction of the largest (``Mechanics(normal_force_rtol=...)``)
FN_RTOL = N_PARAMS + 3
LEG_SCALE = N_PARAMS + 4  # implicit_step.LEG_SCALE: per leg its friction multiplier, then per joint its stiffness's


@njit
def gradient(u, qd_star, h, M, J, depth_base, q_act_base, act, anterior, p, legs, hold_here, out):
    """The residual (the gradient of Phi) at u, the legs' normal forces and the slopes the Hessian
    needs, into ``out`` = (res, fn, v, slopes, dtau): v = J u, per leg the slope rows (dF_n/dv_z,
    dF_f/dv_f, dF_f/dv_l, dF_l/dv_l), per actuated joint dtau/domega. ``legs`` holds per leg the
    forward and backward coefficients and the normal force the friction is held at (with
    ``hold_here``, the ones at u are taken)."""
    res, fn_out, v, slopes, dtau_out = out
    n_leg, n = J.shape[0] // 3, J.shape[1]
    for r in range(3 * n_leg):
        acc = 0.0
        for c in range(n):
            acc += J[r, c] * u[c]
        v[r] = acc
    for i in range(n):  # M (u - qd*)
        acc = 0.0
        for c in range(n):
            acc += M[i, c] * (u[c] - qd_star[c])
        res[i] = acc
    for i in range(n_leg):
        vf, vl, vz = v[i], v[n_leg + i], v[2 * n_leg + i]
        fn, dfn_dddot = normal_law(depth_base[i] - h * vz, -vz, p[K_C], p[B_C], p[W_C], h)
        fn_out[i] = fn
        if hold_here:
            legs[2, i] = fn
        fn_f = legs[2, i] * p[LEG_SCALE + i]  # the held normal force times the leg's friction multiplier
        ff, fl, a_ff, a_fl, a_ll = coulomb_law(vf, vl, fn_f, legs[0, i], legs[1, i], p[LAT], p[EPS_W], p[FWD + 6])
        slopes[0, i], slopes[1, i], slopes[2, i], slopes[3, i] = -dfn_dddot, a_ff, a_fl, a_ll
        for c in range(n):
            res[c] -= h * (ff * J[i, c] + fl * J[n_leg + i, c] + fn * J[2 * n_leg + i, c])
    for j in range(act.size):
        k = act[j]
        tau, dtau = joint_law(q_act_base[j] + h * u[k], u[k], anterior[j], h, p, p[LEG_SCALE + n_leg + j])
        res[k] -= h * tau
        dtau_out[j] = dtau


@njit
def hessian(h, M, J, act, slopes, dtau, jac):
    """The Newton matrix M - h dg/du from the slopes ``gradient`` left: dg/du = J' B J + the joints'
    diagonal, B per leg the symmetric block of the friction and the normal contact."""
    n_leg, n = J.shape[0] // 3, J.shape[1]
    for i in range(n):
        for c in range(n):
            jac[i, c] = M[i, c]
    for i in range(n_leg):
        f, lat, z = J[i], J[n_leg + i], J[2 * n_leg + i]
        s_z, s_ff, s_fl, s_ll = slopes[0, i], slopes[1, i], slopes[2, i], slopes[3, i]
        for r in range(n):
            bf = h * (s_ff * f[r] + s_fl * lat[r])  # h (B J)' row r, forward, lateral and normal
            bl = h * (s_fl * f[r] + s_ll * lat[r])
            bz = h * s_z * z[r]
            for c in range(n):
                jac[r, c] -= bf * f[c] + bl * lat[c] + bz * z[c]
    for j in range(act.size):
        jac[act[j], act[j]] -= h * dtau[j]


@njit
def curvature(h, M, act, slopes, dtau, du, w):
    """phi''(alpha) = du' (M - h dg/du) du, from the leg velocities w = J du (no Hessian needed)."""
    n, n_leg = M.shape[0], w.size // 3
    acc = 0.0
    for i in range(n):
        row = 0.0
        for c in range(n):
            row += M[i, c] * du[c]
        acc += du[i] * row
    for i in range(n_leg):
        wf, wl, wz = w[i], w[n_leg + i], w[2 * n_leg + i]
        acc -= h * (
            slopes[1, i] * wf * wf + 2.0 * slopes[2, i] * wf * wl + slopes[3, i] * wl * wl + slopes[0, i] * wz * wz
        )
    for j in range(act.size):
        acc -= h * dtau[j] * du[act[j]] * du[act[j]]
    return acc


@njit
def _dot(a, b):
    acc = 0.0
    for i in range(a.size):
        acc += a[i] * b[i]
    return acc


@njit
def solve(u0, qd_star, h, M, J, depth_base, q_act_base, act, anterior, p, tol, max_newton, legs):
    """Newton on Phi from u0: (converged, u, F_n, residual norm). Converged when the Newton update
    moves every leg velocity by less than ``tol`` and the held normal forces are those at u (within
    ``p[FN_RTOL]`` of the largest); not
    converged after ``max_newton`` iterations (the caller then halves the step)."""
    n, n_leg = M.shape[0], J.shape[0] // 3
    n_act = act.size

    def scratch():
        return (np.empty(n), np.empty(n_leg), np.empty(3 * n_leg), np.empty((4, n_leg)), np.empty(n_act))

    at_u, at_t = scratch(), scratch()  # at the iterate and at the line search's trial point
    u, trial, jac, w = u0.copy(), np.empty(n), np.empty((n, n)), np.empty(3 * n_leg)
    fn_held = legs[2]
    gradient(u, qd_star, h, M, J, depth_base, q_act_base, act, anterior, p, legs, True, at_u)
    refreshes = 0
    for _ in range(max_newton):
        res, fn = at_u[0], at_u[1]
        hessian(h, M, J, act, at_u[3], at_u[4], jac)
        du = dense_solve(jac, -res)
        w[:] = matvec(J, du)
        dv = np.max(np.abs(w))
        if dv < REFRESH_FACTOR * tol:  # nearly converged: are the held normal forces the ones at u?
            change, scale = 0.0, 0.0
            for i in range(n_leg):
                change = max(change, abs(fn[i] - fn_held[i]))
                scale = max(scale, fn[i])
            if change > p[FN_RTOL] * scale and refreshes < MAX_REFRESHES:
                omega = 1.0 if refreshes < 2 else 0.5
                for i in range(n_leg):
                    fn_held[i] += omega * (fn[i] - fn_held[i])
                refreshes += 1
                gradient(u, qd_star, h, M, J, depth_base, q_act_base, act, anterior, p, legs, False, at_u)
                continue
            if dv < tol:
                return True, u, fn, np.sqrt(_dot(res, res))
        d0 = _dot(du, res)  # phi'(0) < 0: the Newton matrix is positive definite
        alpha, lo, hi = 1.0, 0.0, 1.0
        for _ in range(60):
            for i in range(n):
                trial[i] = u[i] + alpha * du[i]
            gradient(trial, qd_star, h, M, J, depth_base, q_act_base, act, anterior, p, legs, False, at_t)
            d = _dot(du, at_t[0])
            if d <= 0.0 and alpha == 1.0:  # Phi falls all along the full step: take it
                break
            if d > 0.0:
                hi = alpha
            else:
                lo = alpha
            if abs(d) <= -0.1 * d0 or hi - lo < 1e-12:
                break
            nxt = alpha - d / curvature(h, M, act, at_t[3], at_t[4], du, w)  # Newton on phi'
            alpha = nxt if lo < nxt < hi else 0.5 * (lo + hi)
        u, trial, at_u, at_t = trial, u, at_t, at_u
    return False, u, at_u[1], np.sqrt(_dot(at_u[0], at_u[0]))
