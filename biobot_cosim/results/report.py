"""The four-way comparison report: our metrics beside the paper's (Markdown and CSV), the
per-joint table, and the paper's figures (displacement, work loop, heading) as PNG. Reads result
folders and the paper's targets (``targets``) only."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from .targets import load_targets


def _load(folder: Path) -> tuple[str, dict, dict]:
    meta = json.loads((folder / "metadata.json").read_text())
    metrics = json.loads((folder / "metrics.json").read_text())
    return meta["scenario"], metrics, meta


def write_report(folders: list[Path], out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    runs = {}
    for f in folders:
        name, metrics, meta = _load(f)
        runs[name] = (f, metrics, meta)
    targets = load_targets()
    rows = []
    for metric, paper in targets.metrics.items():
        for name, (_, m, meta) in runs.items():
            ours = m.get(metric)
            ref = paper.get(name)
            rows.append(
                {
                    "metric": metric,
                    "condition": name,
                    "ours": ours,
                    "paper": ref,
                    "ratio": (ours / ref) if (ours is not None and ref) else None,
                    "complete": meta["complete"],
                }
            )
    table = pd.DataFrame(rows)
    table.to_csv(out / "comparison.csv", index=False)
    wide = table.pivot(index="metric", columns="condition", values=["ours", "paper"])
    lines = ["| metric | " + " | ".join(f"{c} ours | {c} paper" for c in runs) + " |", "|---|" + "---|---|" * len(runs)]
    for metric in targets.metrics:
        cells = []
        for c in runs:
            o = wide.loc[metric, ("ours", c)] if ("ours", c) in wide.columns else np.nan
            p = wide.loc[metric, ("paper", c)] if ("paper", c) in wide.columns else np.nan
            cells.append(f"{o:.4g} | {p:.4g}" if pd.notna(p) else f"{o:.4g} | -")
        lines.append(f"| {metric} | " + " | ".join(cells) + " |")
    joint_rows = []
    for name, (_, m, _) in runs.items():
        for side in ("L", "R"):
            for j in ("J1", "J2", "J3", "J4"):
                d = m.get(f"{side}_{j}", {})
                joint_rows.append({"condition": name, "joint": f"{side}_{j}", **d})
    pd.DataFrame(joint_rows).to_csv(out / "joints.csv", index=False)
    (out / "comparison.md").write_text("\n".join(lines) + "\n")
    written = [out / "comparison.md", out / "comparison.csv", out / "joints.csv"]

    series = {name: pd.read_csv(f / "timeseries.csv") for name, (f, _, _) in runs.items()}

    def save(fig, name: str) -> None:
        fig.tight_layout()
        fig.savefig(out / name, dpi=120)
        plt.close(fig)
        written.append(out / name)

    def lacking(name: str, group: dict, columns: tuple[str, ...]) -> bool:
        """True (and say so) when a run left out a signal the figure needs (output.signals)."""
        missing = sorted({c for ts in group.values() for c in columns if c not in ts.columns})
        if missing:
            print(f"skipped {name}: the time series lack {', '.join(missing)} (see output.signals)")
        return bool(missing)

    straight = {n: ts for n, ts in series.items() if not n.endswith("G")} or series
    gradient = {n: ts for n, ts in series.items() if n.endswith("G")} or series
    if not lacking("displacement.png", series, ("rod_x_m",)):
        _displacement(series, save)
    if not lacking("workloop_J1.png", straight, ("L_J1_angle_rad", "L_J1_tau_Nm")):
        _workloop(straight, save)
    if not lacking("heading_trajectory.png", gradient, ("heading_rad", "rod_x_m", "rod_y_m")):
        _heading(gradient, save)
    return written


def _displacement(series: dict, save) -> None:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for name, ts in series.items():
        ax.plot(ts.t_s, (ts.rod_x_m - ts.rod_x_m[0]) * 1e3, label=name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("rod-midpoint forward displacement [mm]")
    ax.legend()
    save(fig, "displacement.png")


def _workloop(straight: dict, save) -> None:
    """The paper's work-loop figure: the J1 torque-angle loop of the straight runs over one steady cycle."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 4))
    for name, ts in straight.items():
        w = (ts.t_s >= 30) & (ts.t_s <= 31.5)
        if w.any():
            ax.plot(ts.L_J1_angle_rad[w], ts.L_J1_tau_Nm[w] * 1e6, label=name)
    ax.set_xlabel("J1 angle [rad]")
    ax.set_ylabel("J1 torque [uN.m]")
    ax.set_title("work loop, t = 30-31.5 s")
    ax.legend()
    save(fig, "workloop_J1.png")


def _heading(gradient: dict, save) -> None:
    """The paper's heading figure: heading and normalised trajectory of the gradient runs."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for name, ts in gradient.items():
        axes[0].plot(ts.t_s, np.degrees(-ts.heading_rad), label=name)
        fwd = (ts.rod_x_m - ts.rod_x_m[0]).to_numpy()
        lat = -(ts.rod_y_m - ts.rod_y_m[0]).to_numpy()
        axes[1].plot(fwd * 1e3, lat / max(np.max(np.abs(fwd)), 1e-12), label=name)
    axes[0].set_xlabel("t [s]")
    axes[0].set_ylabel("heading towards low O2 [deg]")
    axes[1].set_xlabel("forward distance [mm]")
    axes[1].set_ylabel("lateral deviation / forward distance")
    axes[0].legend()
    save(fig, "heading_trajectory.png")
