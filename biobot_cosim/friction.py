"""Contact laws of the legs: penalty normal contact and the regularised anisotropic
Armstrong-Helouvry friction of the paper (SPEC section 2).

Pure, vectorised functions of penetration, velocities and normal force; units are whatever the
caller uses consistently (the mechanics passes scaled mm-mg-s values). No PyBullet here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FrictionParameters:
    """Coefficients of the friction law (paper Table 2). Speeds in m/s, sigma in N.s/m."""

    mu_s_fwd: float = 0.15
    mu_k_fwd: float = 0.10
    mu_s_bwd: float = 1.20
    mu_k_bwd: float = 1.00
    mu_lat: float = 0.8
    v_s_m_s: float = 1e-4
    v_reg_m_s: float = 2e-4
    sigma_visc_N_s_m: float = 0.01


def forward_friction(v, f_n, mu_s_fwd, mu_k_fwd, mu_s_bwd, mu_k_bwd, v_s, v_reg, sigma):
    """Friction force along the arm's forward axis (SPEC section 2), opposing v.

    F = -tanh(v/v_reg) [mu_k F_n + (mu_s - mu_k) F_n exp(-(v/v_s)^2) + sigma |v|],
    mu = 0.5 (1 + s) mu_fwd + 0.5 (1 - s) mu_bwd with s = tanh(v/v_reg).
    """
    s = np.tanh(v / v_reg)
    mu_s = 0.5 * (1 + s) * mu_s_fwd + 0.5 * (1 - s) * mu_s_bwd
    mu_k = 0.5 * (1 + s) * mu_k_fwd + 0.5 * (1 - s) * mu_k_bwd
    return -s * (mu_k * f_n + (mu_s - mu_k) * f_n * np.exp(-((v / v_s) ** 2)) + sigma * np.abs(v))


def lateral_friction(v, f_n, mu_lat, v_reg, sigma):
    """Sideways friction, regularised like the forward law with one coefficient."""
    return -np.tanh(v / v_reg) * (mu_lat * f_n + sigma * np.abs(v))


def normal_force(d, d_dot, k_c, b, w=0.0):
    """Penalty contact F_n = s(d, w) max(0, k_c d + b d_dot) (paper: Simscape's spatial contact).

    s is a smoothstep from 0 at d = 0 to 1 at d = w (w = 0: a plain step). Without it the damping
    term makes F_n jump by b d_dot at touch-down, which stalls the implicit solve.
    """
    return normal_force_with_slope(d, d_dot, k_c, b, w, 0.0)[0]


def normal_force_with_slope(d, d_dot, k_c, b, w, dt):
    """F_n and dF_n/d(d_dot) when the penetration follows d = d0 + dt d_dot (implicit step)."""
    d = np.asarray(d, dtype=float)
    g = k_c * d + b * d_dot
    active = (d > 0) & (g > 0)
    if w > 0:
        x = np.clip(d / w, 0.0, 1.0)
        s = x * x * (3 - 2 * x)
        ds = 6 * x * (1 - x) / w
    else:
        s = (d > 0).astype(float)
        ds = np.zeros_like(d)
    fn = np.where(active, s * g, 0.0)
    dfn = np.where(active, ds * dt * g + s * (k_c * dt + b), 0.0)
    return fn, dfn


def forward_friction_with_slope(v, f_n, mu_s_fwd, mu_k_fwd, mu_s_bwd, mu_k_bwd, v_s, v_reg, sigma):
    """``forward_friction``, dF/dv at fixed F_n, and dF/dF_n (for Newton's method)."""
    s = np.tanh(v / v_reg)
    ds = (1 - s * s) / v_reg
    b_s = 0.5 * (mu_s_fwd - mu_s_bwd)
    b_k = 0.5 * (mu_k_fwd - mu_k_bwd)
    mu_s = 0.5 * (mu_s_fwd + mu_s_bwd) + b_s * s
    mu_k = 0.5 * (mu_k_fwd + mu_k_bwd) + b_k * s
    e = np.exp(-((v / v_s) ** 2))
    g = mu_k * f_n + (mu_s - mu_k) * f_n * e + sigma * np.abs(v)
    dg = b_k * ds * f_n + (b_s - b_k) * ds * f_n * e + (mu_s - mu_k) * f_n * (-2 * v / v_s**2) * e + sigma * np.sign(v)
    return -s * g, -(ds * g + s * dg), -s * (mu_k + (mu_s - mu_k) * e)


def lateral_friction_with_slope(v, f_n, mu_lat, v_reg, sigma):
    """``lateral_friction``, dF/dv at fixed F_n, and dF/dF_n."""
    s = np.tanh(v / v_reg)
    g = mu_lat * f_n + sigma * np.abs(v)
    return -s * g, -((1 - s * s) / v_reg * g + s * sigma * np.sign(v)), -s * mu_lat
