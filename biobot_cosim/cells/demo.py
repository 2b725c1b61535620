"""Single-joint demo: one ventricular LandCardiomyocyte instance for 3 s at lambda = 1.

Owns the quick look a new user gets before running the robot: peak tension and torque,
a CSV and a plot. Uses only the FMU wrapper.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..fmi.build import fmu_path
from ..fmi.instance import FmuInstance
from ..paths import make_output_dir


def simulate_joint(
    fmu: Path, duration_s: float = 3.0, dt_comm_s: float = 1e-3, parameters: dict | None = None
) -> pd.DataFrame:
    """Run one instance at fixed lambda = 1 and return t_s, Ca_uM, alpha, T_active_kPa, tau_Nm."""
    n = int(round(duration_s / dt_comm_s))
    out = np.zeros((n + 1, 4))
    with FmuInstance(
        fmu, "joint", inputs=["lambda", "dlambda_dt", "gain"], outputs=["Ca", "alpha", "T_active", "tau"]
    ) as cell:
        cell.initialize(0.0, parameters)
        out[0] = list(cell.get(["Ca", "alpha", "T_active", "tau"]).values())
        inputs = np.array([1.0, 0.0, 1.0])
        for k in range(n):
            out[k + 1] = cell.exchange(k * dt_comm_s, dt_comm_s, inputs)
    return pd.DataFrame(
        {
            "t_s": np.arange(n + 1) * dt_comm_s,
            "Ca_uM": out[:, 0],
            "alpha": out[:, 1],
            "T_active_kPa": out[:, 2],
            "tau_Nm": out[:, 3],
        }
    )


def run_demo(out_dir: Path) -> dict:
    """Write demo.csv and demo.png to ``out_dir``; return the peak figures.

    Raises:
        OutputError: ``out_dir`` cannot be written (before the simulation).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = make_output_dir(out_dir, "demo folder")
    df = simulate_joint(fmu_path("LandCardiomyocyte", 2))
    df.to_csv(out_dir / "demo.csv", index=False)
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(7, 6))
    axes[0].plot(df.t_s, df.Ca_uM)
    axes[0].set_ylabel("Ca2+ [uM]")
    axes[1].plot(df.t_s, df.T_active_kPa)
    axes[1].set_ylabel("T_active [kPa]")
    axes[2].plot(df.t_s, df.tau_Nm * 1e6)
    axes[2].set_ylabel("torque [uN.m]")
    axes[2].set_xlabel("t [s]")
    axes[0].set_title("LandCardiomyocyte, ventricular, lambda = 1")
    fig.tight_layout()
    fig.savefig(out_dir / "demo.png", dpi=120)
    plt.close(fig)
    i = int(df.T_active_kPa.idxmax())
    return {
        "peak_T_active_kPa": float(df.T_active_kPa[i]),
        "t_peak_s": float(df.t_s[i]),
        "peak_tau_uNm": float(df.tau_Nm.max() * 1e6),
        "csv": str(out_dir / "demo.csv"),
        "plot": str(out_dir / "demo.png"),
    }
