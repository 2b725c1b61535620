"""The lever table of docs/navigation.md ("The turning bound of each lever"): the smallest steady turning
radius of each lever and the forward speed at it, for the ventricular and the atrial robot: under the
paper's friction law at the calibrated friction.v_reg_lat_m_s and at half and twice it, and under the
coulomb law (docs/mechanics.md), from the lever studies' tables. The coulomb law does not read
v_reg_lat_m_s: its three points of each setting must agree to the bit, and the script stops if not.

Run the studies first under both laws (264 runs of 60 s, about 5 minutes on two cores), then this:
    for s in turning_gain turning_pacing turning_runtime_pacing turning_wave turning_robot; do
        .venv/bin/biobot-cosim study studies/$s.toml
        .venv/bin/biobot-cosim study studies/$s.toml --set 'friction.law="coulomb"' -o results/studies/${s}_coulomb
    done
    .venv/bin/python studies/turning_table.py            (prints the markdown table)
"""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parent.parent / "results" / "studies"
V_REG = {0.5: 4.395e-5, 1.0: 8.79e-5, 2.0: 1.758e-4}
ROBOTS = {"ventricular": ("VG", "VS"), "atrial": ("AG", "AS")}

# (row label, study, the variables' values) - each row one setting of a lever, v_reg_lat_m_s left free
ROWS = [
    ("the paper's controller (k_p 3: the weak arm at 0.55)", "turning_gain", {"gain_min": 0.55, "gain_max": 1.0}),
    ("force gain: the weak arm at 0.3 (the paper's floor)", "turning_gain", {"gain_min": 0.3, "gain_max": 1.0}),
    ("force gain: the weak arm off (0)", "turning_gain", {"gain_min": 0.0, "gain_max": 1.0}),
    ("force gain: weak arm off, strong arm at 2 (a bound)", "turning_gain", {"gain_min": 0.0, "gain_max": 2.0}),
    ("pacing: left arm every 0.5 s, right every 1.5 s", "turning_pacing", {"T_period_L_s": 0.5, "gain_min": 1.0}),
    ("pacing: left every 0.75 s and the right arm off", "turning_pacing", {"T_period_L_s": 0.75, "gain_min": 0.0}),
    (
        "pacing at run time (pace_arms.py): normoxic arm every 0.75 s, hypoxic every 3 s",
        "turning_runtime_pacing",
        {"weak_gain": 1.0},
    ),
    ("pacing at run time (pace_arms.py), the hypoxic arm off", "turning_runtime_pacing", {"weak_gain": 0.0}),
    ("pacing site: the right arm's wave reversed", "turning_wave", {"reversed": 1.0}),
    ("robot: legs' sideways friction mu_lat 0.2, weak arm off", "turning_robot", {"mu_lat": 0.2}),
    ("robot: legs' sideways friction mu_lat 0.1, weak arm off", "turning_robot", {"mu_lat": 0.1}),
]


def _frame(folder: str, command: str) -> pd.DataFrame:
    path = ROOT / folder / "results.parquet"
    if not path.exists():
        sys.exit(f"{path}: missing; run .venv/bin/biobot-cosim {command} first")
    return pd.read_parquet(path)


def _coulomb_cells(d: pd.DataFrame, label: str) -> list[str]:
    """Per robot: the coulomb law's radius and speed, its three v_reg_lat points required equal."""
    cells = []
    for bases in ROBOTS.values():
        mine = d[d.scenario.isin(bases)]
        radius = mine["metric.turning_radius_mm"].to_numpy(dtype=float)
        if len(radius) != len(V_REG) or not (radius == radius[0]).all():
            sys.exit(f"{label}: the coulomb law's points differ with v_reg_lat_m_s ({radius}): it reads it")
        cells += [f"{radius[0]:.3g}", f"{float(mine['metric.windowed_speed_um_s'].iloc[0]):.3g}"]
    return cells


def table() -> str:
    frames, coulomb = {}, {}
    for study in sorted({r[1] for r in ROWS}):
        frames[study] = _frame(study, f"study studies/{study}.toml")
        coulomb[study] = _frame(
            f"{study}_coulomb",
            f"study studies/{study}.toml --set 'friction.law=\"coulomb\"' -o results/studies/{study}_coulomb",
        )
    head = "| lever | " + " | ".join(
        f"{robot}: radius (mm) at v_reg x0.5 / x1 / x2 | speed at x1 (um/s)" for robot in ROBOTS
    )
    head += " | " + " | ".join(f"{robot}, coulomb law: radius (mm) | speed (um/s)" for robot in ROBOTS)
    lines = [head + " |", "|---" * (1 + 4 * len(ROBOTS)) + "|"]
    for label, study, values in ROWS:
        d, dc = frames[study], coulomb[study]
        for name, value in values.items():
            d = d[(d[f"var.{name}"] - value).abs() < 1e-12]
            dc = dc[(dc[f"var.{name}"] - value).abs() < 1e-12]
        cells = []
        for bases in ROBOTS.values():
            mine = d[d.scenario.isin(bases)]
            radius, speed = [], ""
            for factor, v in V_REG.items():
                row = mine[(mine["var.v_reg_lat_m_s"] - v).abs() < 1e-12]
                r = float(row["metric.turning_radius_mm"].iloc[0]) if len(row) else float("nan")
                radius.append(f"{r:.3g}")
                if factor == 1.0 and len(row):
                    speed = f"{float(row['metric.windowed_speed_um_s'].iloc[0]):.3g}"
            cells += [" / ".join(radius), speed]
        cells += _coulomb_cells(dc, label)
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(table())
