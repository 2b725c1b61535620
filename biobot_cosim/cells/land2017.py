"""Land et al. 2017 crossbridge model in NumPy: the independent reference for the C FMU.

Owns the equations of Land et al. 2017 (``fmus/LandCardiomyocyte/README.md``) (rates in 1/s, Ca in uM, tension in kPa)
as plain functions: right-hand side, closed-form steady state and active tension. The FMU
in ``fmus/LandCardiomyocyte`` is checked against this module; nothing here talks to an FMU.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LandParameters:
    """Land 2017 parameters, Table 5 ("whole organ") values, rates in 1/s."""

    k_TRPN: float = 100.0
    n_TRPN: float = 2.0
    Ca50_ref: float = 0.805  # uM
    TRPN50: float = 0.35
    k_u: float = 1000.0
    n_Tm: float = 5.0
    k_uw: float = 182.0
    k_ws: float = 12.0
    r_w: float = 0.5
    r_s: float = 0.25
    gamma_s: float = 8.5
    gamma_w: float = 615.0
    phi: float = 2.23
    A_eff: float = 25.0
    beta0: float = 2.3
    beta1: float = -2.4  # uM
    T_ref: float = 120.0  # kPa

    @property
    def derived(self) -> dict[str, float]:
        """k_wu, k_su, k_b [1/s], A, c_w, c_s [1/s] (Land et al. 2017)."""
        p = self
        return {
            "k_wu": p.k_uw * (1 / p.r_w - 1) - p.k_ws,
            "k_su": p.k_ws * p.r_w * (1 / p.r_s - 1),
            "k_b": p.k_u * p.TRPN50**p.n_Tm / (1 - p.r_s - (1 - p.r_s) * p.r_w),
            "A": p.A_eff * p.r_s / ((1 - p.r_s) * p.r_w + p.r_s),
            "c_w": p.phi * p.k_uw * (1 - p.r_s) * (1 - p.r_w) / ((1 - p.r_s) * p.r_w),
            "c_s": p.phi * p.k_ws * (1 - p.r_s) * p.r_w / p.r_s,
        }


def h_lambda(lam: float, p: LandParameters) -> float:
    """Length dependence h(lambda) [1]."""
    lm = min(lam, 1.2)
    return max(0.0, 1 + p.beta0 * (lm + min(lm, 0.87) - 1.87))


def ca50(lam: float, p: LandParameters) -> float:
    """Ca2+ sensitivity [uM] at stretch lam (additive beta1)."""
    return p.Ca50_ref + p.beta1 * (min(lam, 1.2) - 1)


def rhs(x, ca_uM: float, lam: float, dlam_dt_per_s: float, p: LandParameters) -> np.ndarray:
    """Time derivatives [1/s] of the six states at Ca [uM], stretch and stretch rate [1/s]."""
    catrpn, b, w, s, zw, zs = x
    d = p.derived
    u = 1 - b - s - w
    ctn = max(catrpn, 0.0) ** (p.n_Tm / 2)
    block = min(100.0, 1 / ctn) if ctn > 0 else 100.0
    gamma_wu = p.gamma_w * abs(zw)
    gamma_su = p.gamma_s * (zs if zs > 0 else (-zs - 1 if zs < -1 else 0.0))
    return np.array(
        [
            p.k_TRPN * ((ca_uM / ca50(lam, p)) ** p.n_TRPN * (1 - catrpn) - catrpn),
            d["k_b"] * block * u - p.k_u * ctn * b,
            p.k_uw * u - (d["k_wu"] + p.k_ws + gamma_wu) * w,
            p.k_ws * w - (d["k_su"] + gamma_su) * s,
            d["A"] * dlam_dt_per_s - d["c_w"] * zw,
            d["A"] * dlam_dt_per_s - d["c_s"] * zs,
        ]
    )


def steady_state(ca_uM: float, lam: float, p: LandParameters) -> np.ndarray:
    """Closed-form steady state (dlambda/dt = 0) at constant Ca [uM] and stretch."""
    d = p.derived
    r = (ca_uM / ca50(lam, p)) ** p.n_TRPN
    catrpn = r / (1 + r)
    ctn = catrpn ** (p.n_Tm / 2)
    if ctn <= 0:
        return np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    w_u = p.k_uw / (d["k_wu"] + p.k_ws)
    s_u = p.k_ws * w_u / d["k_su"]
    b_u = (d["k_b"] / p.k_u) * min(100.0, 1 / ctn) / ctn
    u = 1 / (1 + b_u + w_u + s_u)
    return np.array([catrpn, b_u * u, w_u * u, s_u * u, 0.0, 0.0])


def active_tension(x, lam: float, p: LandParameters) -> float:
    """T_active [kPa] of state x at stretch lam."""
    _, _, w, s, zw, zs = x
    return h_lambda(lam, p) * (p.T_ref / p.r_s) * ((zs + 1) * s + zw * w)


def prescribed_calcium(
    t_s,
    tau_ttp_s: float,
    tau_decay_s: float,
    period_s: float = 1.5,
    ca_diastolic_uM: float = 0.1,
    ca_systolic_uM: float = 1.0,
    phase_offset_s: float = 0.0,
):
    """The paper's prescribed transient: (Ca [uM], alpha [1]) at t_s (Eqs 4-5): a raised-cosine rise to
    the peak at tau_ttp, then an exponential decay with tau_decay, every period."""
    t_local = np.mod(np.asarray(t_s, dtype=float) - phase_offset_s, period_s)
    alpha = np.where(
        t_local <= tau_ttp_s,
        0.5 * (1 - np.cos(np.pi * t_local / tau_ttp_s)),
        np.exp(-(t_local - tau_ttp_s) / tau_decay_s),
    )
    return ca_diastolic_uM + (ca_systolic_uM - ca_diastolic_uM) * alpha, alpha


def isometric_twitches(
    duration_s: float,
    p: LandParameters,
    tau_ttp_s: float,
    tau_decay_s: float,
    period_s: float = 1.5,
    lam: float = 1.0,
    dt_out_s: float = 1e-3,
    rtol: float = 1e-10,
):
    """T_active [kPa] on a grid of dt_out_s over ``duration_s`` of prescribed twitches at fixed stretch,
    integrated by SciPy (Radau, tolerance ``rtol``) from the diastolic steady state, piece by piece
    between the transient's kinks (each beat start and peak). Returns (t_s, T_active_kPa)."""
    from scipy.integrate import solve_ivp

    def f(t, x):
        ca, _ = prescribed_calcium(t, tau_ttp_s, tau_decay_s, period_s)
        return rhs(x, float(ca), lam, 0.0, p)

    kinks = sorted(
        {0.0, duration_s}
        | {
            k * period_s + d
            for k in range(int(duration_s / period_s) + 1)
            for d in (0.0, tau_ttp_s)
            if 0 < k * period_s + d < duration_s
        }
    )
    grid = np.arange(int(round(duration_s / dt_out_s)) + 1) * dt_out_s
    x = steady_state(0.1, lam, p)
    out = np.empty(len(grid))
    out[0] = active_tension(x, lam, p)
    for a, b in zip(kinks[:-1], kinks[1:], strict=True):
        inside = grid[(grid > a + 1e-12) & (grid < b - 1e-12)]
        sol = solve_ivp(f, (a, b), x, method="Radau", rtol=rtol, atol=1e-12, t_eval=np.append(inside, b))
        for t, xs in zip(sol.t, sol.y.T, strict=True):
            k = int(round(t / dt_out_s))
            if abs(k * dt_out_s - t) < 1e-9:
                out[k] = active_tension(xs, lam, p)
        x = sol.y[:, -1]
    return grid, out
