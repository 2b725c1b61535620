"""The oxygen steering controller (paper Eqs 14-15) and the linear O2 field.

Owns the field O2 = O2_ref + Dx * x_lat + Dy * y_fwd (x_lat: metres to the right of the initial
heading, y_fwd: metres along it) and the proportional law on the two anterior legs' samples.
Pure functions of positions and parameters; no simulation state.
"""

from __future__ import annotations

import numpy as np


def o2_at(pos_world_m: np.ndarray, O2_ref: float, dO2_dx_per_m: float, dO2_dy_per_m: float) -> np.ndarray:
    """O2 [1] at world positions (x forward initially, y to the left): x_lat = -y_world."""
    pos = np.atleast_2d(pos_world_m)
    return O2_ref + dO2_dx_per_m * (-pos[:, 1]) + dO2_dy_per_m * pos[:, 0]


def arm_gains(o2_left: float, o2_right: float, k_p: float, deadband: float, gain_min: float,
              gain_max: float) -> tuple[float, float]:
    """(g_L, g_R): delta = O2_R - O2_L (0 inside the deadband), g = clip(1 -/+ k_p delta)."""
    delta = o2_right - o2_left
    if abs(delta) < deadband:
        delta = 0.0
    g_l = min(max(1 - k_p * delta, gain_min), gain_max)
    g_r = min(max(1 + k_p * delta, gain_min), gain_max)
    return g_l, g_r
