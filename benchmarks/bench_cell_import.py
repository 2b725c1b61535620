"""The error budget and speed of the imported models' solver (biobot_cosim/cells/importer.py).

Imports the shipped electrophysiology model (Beeler-Reuter 1977, scenarios/cells/models/) with
builtin:Land2017, pre-paced, and runs one beat at rest with each candidate solver and internal
step; compares the peak Ca2+ and the peak T_active with a reference (RK4 at 1 us). Budget: both
within 1 %. Prints a table (error, seconds per simulated second of one FMU instance) and the
default the importer uses; --robot also times a 60 s robot run with eight such joints (the goal:
at most 60 s wall on the project's 2-core machine).

Run: .venv/bin/python benchmarks/bench_cell_import.py [--robot] [--out DIR]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from biobot_cosim.cells import importer
from biobot_cosim.fmi.instance import FmuInstance
from biobot_cosim.paths import CHECKOUT_DIR

MODEL = CHECKOUT_DIR / "scenarios" / "cells" / "models" / "beeler_reuter_1977.cellml"
BUDGET = 0.01
REFERENCE = ("rk4", 1e-6)
CANDIDATES = [
    ("rush-larsen", 5e-6),
    ("rush-larsen", 1e-5),
    ("rush-larsen", 2e-5),
    ("rush-larsen", 5e-5),
    ("rush-larsen", 1e-4),
    ("rk4", 1e-5),
    ("rk4", 2e-5),
    ("rk4", 5e-5),
]


def beat(fmu: Path, solver: str, step: float, period: float = 1.5, dt: float = 2e-4) -> tuple[float, float, float]:
    """Peak Ca [uM] and peak T_active [kPa] of one beat (sampled every ``dt``), and the wall seconds per
    simulated second of the FMU's own solver (the beat again in 10 ms communication steps, the robot's
    exchange cost left out)."""
    parameters = {"solver": importer.SOLVERS[solver], "dt_internal_max": step}
    with FmuInstance(fmu, "bench", inputs=["lambda", "dlambda_dt"], outputs=["Ca", "T_active"]) as f:
        f.initialize(0.0, parameters)
        n = round(period / dt)
        ca = np.empty(n)
        ta = np.empty(n)
        for k in range(n):
            ca[k], ta[k] = f.exchange(k * dt, dt, np.array([1.0, 0.0]))
    with FmuInstance(fmu, "speed", inputs=["lambda", "dlambda_dt"], outputs=["Ca", "T_active"]) as f:
        f.initialize(0.0, parameters)
        t0 = time.perf_counter()
        for k in range(150):
            f.exchange(k * period / 150, period / 150, np.array([1.0, 0.0]))
        wall = time.perf_counter() - t0
    return float(ca.max()), float(ta.max()), wall / period


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", action="store_true", help="also time a 60 s robot run with eight such joints")
    ap.add_argument("--out", help="import folder (default: a temporary folder)")
    args = ap.parse_args()
    out = Path(args.out or tempfile.mkdtemp(prefix="bench-cell-import-"))
    res = importer.import_model(MODEL, contraction="builtin:Land2017", prepace_beats=10, output_dir=out, period_s=1.5)
    fmu = res.fmus[2]
    ref_ca, ref_t, ref_speed = beat(fmu, *REFERENCE)
    print(
        f"{MODEL.name} + builtin:Land2017, pre-paced 10 beats of 1.5 s; reference {REFERENCE[0]} at {REFERENCE[1]:g} s:"
    )
    print(f"  peak Ca {ref_ca:.6g} uM, peak T_active {ref_t:.6g} kPa ({ref_speed:.2f} s per simulated s)")
    print(f"{'solver':<12} {'step [s]':>9} {'peak Ca err':>12} {'peak T err':>11} {'s per sim s':>12}  budget 1 %")
    for solver, step in CANDIDATES:
        try:
            ca, t, speed = beat(fmu, solver, step)
        except Exception as exc:  # noqa: BLE001 - an unstable step is a result of the benchmark
            print(f"{solver:<12} {step:>9.0e}  unstable: {str(exc).splitlines()[-1][:80]}")
            continue
        e_ca, e_t = (ca - ref_ca) / ref_ca, (t - ref_t) / ref_t
        ok = "ok" if max(abs(e_ca), abs(e_t)) <= BUDGET else "over"
        print(f"{solver:<12} {step:>9.0e} {100 * e_ca:>11.3f}% {100 * e_t:>10.3f}% {speed:>12.4f}  {ok}")
    print(f"default: {'rush-larsen'} at {importer.DEFAULT_STEP_S['rush-larsen']:g} s")
    if args.robot:
        cmd = [
            sys.executable,
            "-m",
            "biobot_cosim",
            "run",
            str(CHECKOUT_DIR / "scenarios" / "cells" / "VS_beeler_reuter.toml"),
            "--set",
            f"cell.fmu={fmu}",
            "-o",
            str(out / "runs"),
            "--overwrite",
        ]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True)
        print(f"60 s robot run, eight imported EP joints: {time.perf_counter() - t0:.1f} s wall (goal <= 60 s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
