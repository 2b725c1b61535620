"""Cost of one LandCardiomyocyte doStep at 1 ms through the project's wrapper (set inputs,
doStep, get outputs), per FMI version. Target: below 10 us per call on the 2-core CI machine.

Run: .venv/bin/python benchmarks/bench_cell_fmu.py
"""

from __future__ import annotations

import time

import numpy as np

from biobot_cosim.fmi import build as fmu_build
from biobot_cosim.fmi.instance import FmuInstance


def bench(version: int, n_steps: int = 20000, repeats: int = 5) -> float:
    path = fmu_build.fmu_path("LandCardiomyocyte", version)
    if not path.exists():
        fmu_build.build()
    best = float("inf")
    with FmuInstance(path, "bench", inputs=["lambda", "dlambda_dt", "gain"], outputs=["tau", "T_active"]) as cell:
        cell.initialize(0.0)
        inputs = np.array([1.0, 0.0, 1.0])
        k = 0
        for _ in range(repeats):
            t0 = time.perf_counter()
            for _ in range(n_steps):
                cell.exchange(k * 1e-3, 1e-3, inputs)
                k += 1
            best = min(best, (time.perf_counter() - t0) / n_steps)
    return best * 1e6


def main() -> None:
    for version in (2, 3):
        us = bench(version)
        print(
            f"LandCardiomyocyte FMI {version}.0: {us:.2f} us per exchange (set 3 inputs + doStep 1 ms + "
            f"get 2 outputs), best of 5 x 20000; target < 10 us: {'met' if us < 10 else 'NOT met'}"
        )


if __name__ == "__main__":
    main()
