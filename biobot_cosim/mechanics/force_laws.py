"""The force elements of the robot that the mechanics integrates implicitly: the legs' penalty
normal contact, the friction (one of two laws, ``FrictionParameters.law``: the paper's regularised
anisotropic Armstrong-Helouvry law, forward and lateral apart, or the coupled maximum-dissipation
"coulomb" law), and the joints' springs, dampers and anterior stop.

Each law is written once, as a scalar function compiled with numba that returns the force and
its derivatives (the implicit step and the planar reference call these directly); the public
functions below apply them element-wise to arrays, in any consistent units. ``pack_force_laws``
is the one place where the parameters become the scaled-unit vector the compiled code reads.
No PyBullet here.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import BaseModel, Field

from ..compiled import njit
from .robot import PARAMETER_CONFIG, RobotParameters
from .units import DAMPING_N_S_M, LENGTH_M, STIFFNESS_N_M, TORQUE_NM

FRICTION_LAWS = ("paper", "coulomb")
# the coulomb law's default regularising speed: the largest of the convergence check's eps whose
# speeds and headings are within its error budget of the eps -> 0 limit (benchmarks/friction_limit.py,
# docs/mechanics.md "The coulomb law")
EPS_DEFAULT_M_S = 6.25e-7


class FrictionParameters(BaseModel):
    """Coefficients of the friction law (paper Table 2) and which law they enter. Speeds in m/s,
    sigma in N.s/m."""

    model_config = PARAMETER_CONFIG

    law: Literal["paper", "coulomb"] = Field(
        "paper",
        description=(
            "paper: the paper's law (regularised by v_reg_m_s and v_reg_lat_m_s, forward and sideways apart); "
            "coulomb: one maximum-dissipation law over the asymmetric elliptic friction set, regularised by "
            "eps_m_s (docs/mechanics.md)"
        ),
    )

    mu_s_fwd: float = Field(0.15, ge=0, le=100, description="static friction coefficient, forward")
    mu_k_fwd: float = Field(0.10, ge=0, le=100, description="kinetic friction coefficient, forward")
    mu_s_bwd: float = Field(1.20, ge=0, le=100, description="static friction coefficient, backward")
    mu_k_bwd: float = Field(1.00, ge=0, le=100, description="kinetic friction coefficient, backward")
    mu_lat: float = Field(0.8, ge=0, le=100, description="sideways friction coefficient")
    v_s_m_s: float = Field(1e-4, gt=0, le=1.0, description="Stribeck speed")
    v_reg_m_s: float = Field(
        2e-4,
        gt=0,
        le=1.0,
        description=(
            "regularising speed of the forward law (tanh); below about 1.75e-4 the implicit step can "
            "stall (docs/mechanics.md)"
        ),
    )
    sigma_visc_N_s_m: float = Field(0.01, ge=0, le=1e3, description="viscous friction coefficient")
    v_reg_lat_m_s: float | None = Field(
        None, gt=0, le=1.0, description="regularising speed of the lateral law (the paper gives none); unset: v_reg_m_s"
    )
    eps_m_s: float = Field(
        EPS_DEFAULT_M_S,
        gt=0,
        le=1e-3,
        description=(
            "coulomb law: the slip speed below which a leg counts as sticking (at most eps in every direction), "
            "a numerical tolerance whose default a convergence check chose (docs/mechanics.md)"
        ),
    )

    def forward_law_si(self) -> dict[str, float]:
        """The keyword arguments of ``forward_friction`` (SI units) for these coefficients."""
        return dict(
            mu_s_fwd=self.mu_s_fwd,
            mu_k_fwd=self.mu_k_fwd,
            mu_s_bwd=self.mu_s_bwd,
            mu_k_bwd=self.mu_k_bwd,
            v_s=self.v_s_m_s,
            v_reg=self.v_reg_m_s,
            sigma=self.sigma_visc_N_s_m,
        )


# layout of the packed parameter vector (scaled units)
K_C, B_C, W_C = 0, 1, 2  # normal contact: stiffness, damping, transition width
FWD = 3  # 7 values: mu_s_fwd, mu_k_fwd, mu_s_bwd, mu_k_bwd, v_s, v_reg, sigma
LAT = 10  # 3 values: mu_lat, v_reg, sigma
K_J, C_J, K_STOP, STOP_ANGLE = 13, 14, 15, 16  # joint stiffness, damping, stop stiffness and angle
EXPLICIT_FRICTION = 17  # 1: friction as an explicit force (the fine-step reference)
COULOMB = 18  # 1: the coulomb law (FWD and LAT hold its coefficients; the regularising speeds are unused)
EPS_W = 19  # the coulomb law's regularising term c eps (``coulomb_law``)
N_PARAMS = 20


def pack_force_laws(
    robot: RobotParameters, friction: FrictionParameters, explicit_friction: bool = False
) -> np.ndarray:
    """The force-law parameters in mm-mg-s units, in the layout above."""
    p = np.zeros(N_PARAMS)
    p[K_C] = robot.contact_stiffness_N_m / STIFFNESS_N_M
    p[B_C] = robot.contact_damping_N_s_m / DAMPING_N_S_M
    p[W_C] = robot.contact_transition_width_m / LENGTH_M
    f = friction
    sigma = f.sigma_visc_N_s_m / DAMPING_N_S_M
    p[FWD : FWD + 7] = (
        f.mu_s_fwd,
        f.mu_k_fwd,
        f.mu_s_bwd,
        f.mu_k_bwd,
        f.v_s_m_s / LENGTH_M,
        f.v_reg_m_s / LENGTH_M,
        sigma,
    )
    p[LAT : LAT + 3] = (f.mu_lat, (f.v_reg_lat_m_s or f.v_reg_m_s) / LENGTH_M, sigma)
    k_j = robot.k_joint_N_m_rad / TORQUE_NM
    p[K_J], p[C_J] = k_j, robot.joint_damping_N_m_s_rad / TORQUE_NM
    p[K_STOP], p[STOP_ANGLE] = robot.stop_stiffness_factor * k_j, robot.stop_angle_rad
    p[EXPLICIT_FRICTION] = 1.0 if explicit_friction else 0.0
    p[COULOMB] = 1.0 if f.law == "coulomb" else 0.0
    p[EPS_W] = coulomb_scale(f) * f.eps_m_s / LENGTH_M
    return p


def coulomb_scale(f: FrictionParameters) -> float:
    """c of the coulomb law's regularising term c eps: the smallest nonzero kinetic coefficient, so
    that a leg creeps at most eps in any direction before its force reaches the friction set's
    boundary (0 when there is no friction at all)."""
    return min((mu for mu in (f.mu_k_fwd, f.mu_k_bwd, f.mu_lat) if mu > 0), default=0.0)


@njit
def stribeck(speed, mu_s, mu_k, v_s):
    """The coefficient mu_k + (mu_s - mu_k) exp(-(speed/v_s)^2) at a slip speed (the coulomb law takes it
    at the start of the step: lagged, so that the implicit step never sees its velocity weakening)."""
    return mu_k + (mu_s - mu_k) * math.exp(-((speed / v_s) ** 2))


@njit
def coulomb_law(vf, vl, fn, a_fwd, a_bwd, mu_lat, c_eps, sigma):
    """(F_f, F_l, dF_f/dv_f, dF_f/dv_l, dF_l/dv_l) of a leg slipping at (v_f, v_l) under F_n: the
    coupled maximum-dissipation law over the friction set {(f_f / a)^2 + (f_l / mu_lat)^2 <= F_n^2},
    a = a_fwd where f_f < 0 (sliding forward) and a_bwd where f_f > 0: two half-ellipses, a convex set.

    F = -F_n grad sqrt((a v_f)^2 + (mu_lat v_l)^2 + c_eps^2) - sigma v, the gradient of a convex
    potential (continuously differentiable across v_f = 0, where the two halves meet), so that its
    slope is symmetric and negative definite. As c_eps -> 0 it is the support function's subgradient:
    a sliding leg's force lies on the set's boundary, in the direction of maximum dissipation.
    """
    a = a_fwd if vf > 0.0 else a_bwd
    a2, m2 = a * a, mu_lat * mu_lat
    w2 = a2 * vf * vf + m2 * vl * vl + c_eps * c_eps
    if w2 <= 0.0:  # no Coulomb friction at all
        return -sigma * vf, -sigma * vl, -sigma, 0.0, -sigma
    w = math.sqrt(w2)
    gf, gl = a2 * vf / w, m2 * vl / w
    return (
        -fn * gf - sigma * vf,
        -fn * gl - sigma * vl,
        -fn * (a2 - gf * gf) / w - sigma,
        fn * gf * gl / w,
        -fn * (m2 - gl * gl) / w - sigma,
    )


@njit
def forward_law(v, f_n, mu_s_fwd, mu_k_fwd, mu_s_bwd, mu_k_bwd, v_s, v_reg, sigma):
    """(F, dF/dv, dF/dF_n) along the arm's forward axis, opposing v.

    F = -tanh(v/v_reg) [mu_k F_n + (mu_s - mu_k) F_n exp(-(v/v_s)^2) + sigma |v|],
    mu = 0.5 (1 + s) mu_fwd + 0.5 (1 - s) mu_bwd with s = tanh(v/v_reg).
    """
    s = math.tanh(v / v_reg)
    ds = (1.0 - s * s) / v_reg
    b_s = 0.5 * (mu_s_fwd - mu_s_bwd)
    b_k = 0.5 * (mu_k_fwd - mu_k_bwd)
    mu_s = 0.5 * (mu_s_fwd + mu_s_bwd) + b_s * s
    mu_k = 0.5 * (mu_k_fwd + mu_k_bwd) + b_k * s
    e = math.exp(-((v / v_s) ** 2))
    sign = 1.0 if v > 0 else (-1.0 if v < 0 else 0.0)
    g = mu_k * f_n + (mu_s - mu_k) * f_n * e + sigma * abs(v)
    dg = b_k * ds * f_n + (b_s - b_k) * ds * f_n * e + (mu_s - mu_k) * f_n * (-2.0 * v / v_s**2) * e + sigma * sign
    return -s * g, -(ds * g + s * dg), -s * (mu_k + (mu_s - mu_k) * e)


@njit
def lateral_law(v, f_n, mu_lat, v_reg, sigma):
    """(F, dF/dv, dF/dF_n) sideways, regularised like the forward law with one coefficient."""
    s = math.tanh(v / v_reg)
    sign = 1.0 if v > 0 else (-1.0 if v < 0 else 0.0)
    g = mu_lat * f_n + sigma * abs(v)
    return -s * g, -((1.0 - s * s) / v_reg * g + s * sigma * sign), -s * mu_lat


@njit
def normal_law(d, d_dot, k_c, b, w, dt):
    """(F_n, dF_n/d(d_dot)) of F_n = s(d, w) max(0, k_c d + b d_dot), with d = d0 + dt d_dot.

    s is a smoothstep from 0 at d = 0 to 1 at d = w (paper: Simscape's s(d, w); w = 0: a step).
    Without it the damping term makes F_n jump by b d_dot at touch-down, which stalls the implicit
    solve.
    """
    g = k_c * d + b * d_dot
    if d <= 0.0 or g <= 0.0:
        return 0.0, 0.0
    if w > 0.0:
        x = min(d / w, 1.0)
        s = x * x * (3.0 - 2.0 * x)
        ds = 6.0 * x * (1.0 - x) / w
    else:
        s, ds = 1.0, 0.0
    return s * g, ds * dt * g + s * (k_c * dt + b)


@njit
def joint_law(theta, omega, anterior, h, p, k_scale):
    """(tau, dtau/domega) of a joint's spring, damper and (anterior joints) ventral stop at the
    angle theta = theta_base + h omega reached at the end of an implicit step of length h; the
    spring's and the stop's stiffness times ``k_scale`` (its arm's drawn multiplier, 1: none)."""
    k_j, k_stop = p[K_J] * k_scale, p[K_STOP] * k_scale
    tau = -k_j * theta - p[C_J] * omega
    dtau = -k_j * h - p[C_J]
    if anterior and theta < -p[STOP_ANGLE]:
        tau += k_stop * (-p[STOP_ANGLE] - theta)
        dtau -= k_stop * h
    return tau, dtau


# -- array versions (for users, tests and the explicit-friction reference) ---------------------
@njit
def _forward_array(v, f_n, p):
    out = np.empty((3, v.size))
    for i in range(v.size):
        out[0, i], out[1, i], out[2, i] = forward_law(v[i], f_n[i], p[0], p[1], p[2], p[3], p[4], p[5], p[6])
    return out


@njit
def _lateral_array(v, f_n, p):
    out = np.empty((3, v.size))
    for i in range(v.size):
        out[0, i], out[1, i], out[2, i] = lateral_law(v[i], f_n[i], p[0], p[1], p[2])
    return out


@njit
def _coulomb_array(vf, vl, fn, speed0, p):
    out = np.empty((5, vf.size))
    for i in range(vf.size):
        a_fwd = stribeck(speed0[i], p[0], p[1], p[4])
        a_bwd = stribeck(speed0[i], p[2], p[3], p[4])
        r = coulomb_law(vf[i], vl[i], fn[i], a_fwd, a_bwd, p[5], p[6], p[7])
        for k in range(5):
            out[k, i] = r[k]
    return out


@njit
def _normal_array(d, d_dot, p):
    out = np.empty((2, d.size))
    for i in range(d.size):
        out[0, i], out[1, i] = normal_law(d[i], d_dot[i], p[0], p[1], p[2], p[3])
    return out


def _apply(kernel, x, y, params):
    x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    out = kernel(np.ascontiguousarray(x).ravel(), np.ascontiguousarray(y).ravel(), np.array(params, dtype=float))
    return tuple(row.reshape(x.shape) for row in out)


def forward_friction_with_slope(v, f_n, mu_s_fwd, mu_k_fwd, mu_s_bwd, mu_k_bwd, v_s, v_reg, sigma):
    """``forward_law`` element-wise: (F, dF/dv, dF/dF_n)."""
    return _apply(_forward_array, v, f_n, (mu_s_fwd, mu_k_fwd, mu_s_bwd, mu_k_bwd, v_s, v_reg, sigma))


def forward_friction(v, f_n, mu_s_fwd, mu_k_fwd, mu_s_bwd, mu_k_bwd, v_s, v_reg, sigma):
    """Friction force along the arm's forward axis (see ``forward_law``)."""
    return forward_friction_with_slope(v, f_n, mu_s_fwd, mu_k_fwd, mu_s_bwd, mu_k_bwd, v_s, v_reg, sigma)[0]


def lateral_friction_with_slope(v, f_n, mu_lat, v_reg, sigma):
    """``lateral_law`` element-wise: (F, dF/dv, dF/dF_n)."""
    return _apply(_lateral_array, v, f_n, (mu_lat, v_reg, sigma))


def lateral_friction(v, f_n, mu_lat, v_reg, sigma):
    """Sideways friction (see ``lateral_law``)."""
    return lateral_friction_with_slope(v, f_n, mu_lat, v_reg, sigma)[0]


def coulomb_friction_with_slope(v_f, v_l, f_n, friction: FrictionParameters, speed0=None):
    """``coulomb_law`` element-wise for these coefficients, its Stribeck factor at the slip speed
    ``speed0`` (default: the speed of (v_f, v_l) itself), in SI units:
    (F_f, F_l, dF_f/dv_f, dF_f/dv_l, dF_l/dv_l)."""
    f = friction
    v_f, v_l, f_n = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (v_f, v_l, f_n)))
    speed = np.hypot(v_f, v_l) if speed0 is None else np.broadcast_to(np.asarray(speed0, dtype=float), v_f.shape)
    flat = [np.ascontiguousarray(x).ravel() for x in (v_f, v_l, f_n, speed)]
    law = (f.mu_s_fwd, f.mu_k_fwd, f.mu_s_bwd, f.mu_k_bwd, f.v_s_m_s, f.mu_lat, coulomb_scale(f) * f.eps_m_s)
    out = _coulomb_array(*flat, np.array([*law, f.sigma_visc_N_s_m]))
    return tuple(row.reshape(v_f.shape) for row in out)


def normal_force_with_slope(d, d_dot, k_c, b, w, dt):
    """``normal_law`` element-wise: (F_n, dF_n/d(d_dot)) with d = d0 + dt d_dot."""
    return _apply(_normal_array, d, d_dot, (k_c, b, w, dt))


def normal_force(d, d_dot, k_c, b, w=0.0):
    """Penalty contact F_n = s(d, w) max(0, k_c d + b d_dot) (see ``normal_law``)."""
    return normal_force_with_slope(d, d_dot, k_c, b, w, 0.0)[0]
