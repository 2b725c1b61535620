"""Cost of one LandCardiomyocyte doStep at 1 ms through the project's wrapper (set inputs,
doStep, get outputs), per FMI version (the figure docs/numerical-checks.md quotes, written there with
the date and machine by --docs; the issue's target was below 10 us a call).

Run: .venv/bin/python benchmarks/bench_cell_fmu.py [--docs]
"""

from __future__ import annotations

import time
from pathlib import Path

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


def main(argv=None) -> int:
    from biobot_cosim.doc_blocks import docs_main

    def blocks():
        us = {version: bench(version) for version in (2, 3)}
        return {
            "cell exchange cost": [
                f"FMI 2.0: {us[2]:.2f} us, FMI 3.0: {us[3]:.2f} us per exchange (set 3 inputs, doStep 1 ms, "
                "get 2 outputs; best of 5 x 20000)"
            ]
        }

    doc = Path(__file__).resolve().parents[1] / "docs" / "numerical-checks.md"
    return docs_main(argv, __doc__.splitlines()[0], doc, "python benchmarks/bench_cell_fmu.py --docs", blocks)


if __name__ == "__main__":
    raise SystemExit(main())
