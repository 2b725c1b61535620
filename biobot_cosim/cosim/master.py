"""Master algorithms: which torque the mechanics sees over a communication step [t_k, t_k+1].

Every step the cell FMUs advance first, from the stretch at t_k, to their torque at t_k+1; the
master decides what the mechanics then integrates with. Jacobi uses only what is known at t_k
(both sides at once, in principle in parallel); Gauss-Seidel also the cells' new torque. With
``linear`` the torque ramps over the physics substeps instead of being held.
"""

from __future__ import annotations

import numpy as np


class Jacobi:
    """Both participants from the values at t_k: tau(t_k) held, or extrapolated from tau(t_k-1)."""

    name = "jacobi"

    def mechanics_torques(
        self, tau_k: np.ndarray, tau_k1: np.ndarray, tau_prev: np.ndarray, linear: bool
    ) -> tuple[np.ndarray, np.ndarray]:
        """(torque at the start of the step, at its end) for the mechanics."""
        return (tau_k, 2 * tau_k - tau_prev) if linear else (tau_k, tau_k)


class GaussSeidel:
    """The cells first; the mechanics with their torque at t_k+1, held, or interpolated from tau(t_k)."""

    name = "gauss-seidel"

    def mechanics_torques(
        self, tau_k: np.ndarray, tau_k1: np.ndarray, tau_prev: np.ndarray, linear: bool
    ) -> tuple[np.ndarray, np.ndarray]:
        return (tau_k, tau_k1) if linear else (tau_k1, tau_k1)


MASTERS = {m.name: m for m in (Jacobi(), GaussSeidel())}
