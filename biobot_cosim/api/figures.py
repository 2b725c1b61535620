"""The figures ``Result.plot`` draws: one kind on one matplotlib Axes, so that several runs drawn on
the same Axes compare them. The same quantities, units and conventions as the report's figures
(``results.report.write_figures``); pyplot's current backend is kept (inline in a notebook)."""

from __future__ import annotations

import numpy as np

from ..mechanics.robot import JOINT_IDS
from ..results.metrics import strides

JOINTS = JOINT_IDS[:4]  # the left arm's
# kind: (columns it needs, the output.signals pattern that records them)
NEEDS = {
    "displacement": (("rod_x_m", "rod_y_m"), "rod_*"),
    "trajectory": (("rod_x_m", "rod_y_m"), "rod_*"),
    "heading": (("heading_rad",), "heading_rad"),
    "speed": (("rod_x_m", "rod_y_m"), "rod_*"),
    "strides": (("rod_x_m", "rod_y_m"), "rod_*"),
    "joints": (tuple(f"{j}_tau_Nm" for j in JOINTS), "L_J*_tau_Nm"),
    "workloop": (("L_J1_angle_rad", "L_J1_tau_Nm"), "L_J1_*"),
    "calcium": (tuple(f"{j}_Ca_uM" for j in JOINTS), "L_J*_Ca_uM"),
    "tension": (tuple(f"{j}_T_active_kPa" for j in JOINTS), "L_J*_T_active_kPa"),
}


def _period_s(result) -> float:
    """The beat's period the run's metrics used (metadata.json's metrics context; 1.5 s, the paper's)."""
    return float((result.metadata.get("metrics_context") or {}).get("period_s") or 1.5)


def draw(result, kind: str, ax, style: dict):
    if kind not in NEEDS:
        raise ValueError(f"plot: {kind!r} is not one of {', '.join(NEEDS)}")
    ts = result.timeseries
    columns, pattern = NEEDS[kind]
    missing = [c for c in columns if c not in ts.columns]
    if missing:
        raise ValueError(
            f"plot {kind!r}: the time series of {result.name} lacks {', '.join(missing)} (record them: "
            f"output.signals with {pattern!r}, or unset)"
        )
    if len(ts) < 2:
        raise ValueError(f"plot {kind!r}: {result.name} recorded fewer than two samples")
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(7, 4))
    t = ts.index.to_numpy(dtype=float)
    style = dict(style)
    label = style.pop("label", result.name)
    if kind in ("displacement", "trajectory"):
        dx, dy = (ts.rod_x_m - ts.rod_x_m.iloc[0]) * 1e3, (ts.rod_y_m - ts.rod_y_m.iloc[0]) * 1e3
        if kind == "displacement":
            ax.plot(t, np.hypot(dx, dy), label=label, **style)
            ax.set_xlabel("t [s]")
            ax.set_ylabel("rod-midpoint displacement [mm]")
        else:
            (line,) = ax.plot(dx, dy, label=label, **style)
            ax.plot(dx.iloc[0], dy.iloc[0], "o", color=line.get_color())
            ax.set_xlabel("x, the initial heading [mm]")
            ax.set_ylabel("y, to its left [mm]")
            ax.set_aspect("equal", adjustable="datalim")
    elif kind == "heading":
        # +: right, as final_heading_deg, the report and the film count it (heading_rad is +: left)
        ax.plot(t, -np.degrees(ts.heading_rad - ts.heading_rad.iloc[0]), label=label, **style)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("turned [deg] (+: right)")
    elif kind in ("speed", "strides"):
        period = _period_s(result)
        stride_um = strides(t, ts.rod_x_m.to_numpy(), ts.rod_y_m.to_numpy(), period, t[0]) * 1e6
        marks = t[0] + period * np.arange(len(stride_um) + 1)  # the beat marks strides() samples at
        if kind == "speed":
            ax.plot(marks[1:], stride_um / period, "o-", ms=3, label=label, **style)
            ax.set_xlabel("t (end of the beat) [s]")
            ax.set_ylabel("speed over the beat [um/s]")
        else:
            ax.plot(np.arange(1, len(marks)), stride_um, "o-", ms=3, label=label, **style)
            ax.set_xlabel("beat")
            ax.set_ylabel("stride [um]")
    elif kind == "workloop":
        period = _period_s(result)
        w = t >= t[-1] - period
        ax.plot(ts.L_J1_angle_rad[w], ts.L_J1_tau_Nm[w] * 1e6, label=label, **style)
        ax.set_xlabel("J1 angle [rad]")
        ax.set_ylabel("J1 torque [uN.m]")
        ax.set_title(f"work loop, the last beat (t = {t[-1] - period:g}-{t[-1]:g} s)")
    else:
        suffix, scale, unit = {
            "joints": ("tau_Nm", 1e6, "torque [uN.m]"),
            "calcium": ("Ca_uM", 1.0, "Ca2+ [uM]"),
            "tension": ("T_active_kPa", 1.0, "T_active [kPa]"),
        }[kind]
        for j in JOINTS:
            ax.plot(t, ts[f"{j}_{suffix}"] * scale, label=f"{label} {j[2:]}", **style)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"left arm: {unit}")
    ax.legend(fontsize=8)
    return ax
