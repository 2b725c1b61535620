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


def normal_force(d, d_dot, k_c, b):
    """Penalty contact F_n = max(0, k_c d + b d_dot) for penetration d > 0, else 0."""
    return np.where(d > 0, np.maximum(0.0, k_c * d + b * d_dot), 0.0)


def forward_friction_with_slope(v, f_n, mu_s_fwd, mu_k_fwd, mu_s_bwd, mu_k_bwd, v_s, v_reg, sigma):
    """``forward_friction`` and its derivative dF/dv at fixed F_n (for Newton's method)."""
    s = np.tanh(v / v_reg)
    ds = (1 - s * s) / v_reg
    b_s = 0.5 * (mu_s_fwd - mu_s_bwd)
    b_k = 0.5 * (mu_k_fwd - mu_k_bwd)
    mu_s = 0.5 * (mu_s_fwd + mu_s_bwd) + b_s * s
    mu_k = 0.5 * (mu_k_fwd + mu_k_bwd) + b_k * s
    e = np.exp(-((v / v_s) ** 2))
    g = mu_k * f_n + (mu_s - mu_k) * f_n * e + sigma * np.abs(v)
    dg = b_k * ds * f_n + (b_s - b_k) * ds * f_n * e + (mu_s - mu_k) * f_n * (-2 * v / v_s**2) * e + sigma * np.sign(v)
    return -s * g, -(ds * g + s * dg)


def lateral_friction_with_slope(v, f_n, mu_lat, v_reg, sigma):
    """``lateral_friction`` and dF/dv at fixed F_n."""
    s = np.tanh(v / v_reg)
    g = mu_lat * f_n + sigma * np.abs(v)
    return -s * g, -((1 - s * s) / v_reg * g + s * sigma * np.sign(v))
