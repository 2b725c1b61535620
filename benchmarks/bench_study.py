"""The cost of running a scenario as a study point: the overhead per point against a plain run of the
same 60 s scenario, and the speed-up from 1 to 2 Dask workers on this machine (2 cores).

The study is a grid of N points of VS that vary the steering gain k_p, which a straight run never
uses: every point does the same work as the plain run. The workers are started and warmed (each
runs one point) before the clock starts. Goal: overhead under 5 % per point.

Run: .venv/bin/python benchmarks/bench_study.py [N]   (about a minute at N = 8)
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from biobot_cosim.cosim.checks import load_checked
from biobot_cosim.cosim.orchestrator import CoSimulation
from biobot_cosim.paths import PAPER_SCENARIOS
from biobot_cosim.studies.cluster import dask_client
from biobot_cosim.studies.study import run_study

STUDY = """
name = "bench"
scenarios = ["paper:VS"]
[design]
kind = "grid"
[[design.variables]]
name = "k_p"
key = "controller.k_p"
values = {values}
"""


def main(n: int = 8) -> None:
    walls = []
    for _ in range(3):
        sc = load_checked(PAPER_SCENARIOS["VS"])
        t0 = time.perf_counter()
        with CoSimulation(sc) as cs:
            cs.run()
        walls.append(time.perf_counter() - t0)
    plain = min(walls)
    print(f"plain run of VS, 60 s: {plain:.2f} s (set-up and run, best of 3)")
    totals = {}
    with tempfile.TemporaryDirectory() as tmp:
        for workers in (1, 2):
            study = Path(tmp) / f"bench{workers}.toml"
            study.write_text(STUDY.format(values=[3.0 + 0.01 * i + workers for i in range(n)]))
            with dask_client(workers=workers) as client:
                # start-up is not a point's cost: each worker starts its point process on its first point
                warm = Path(tmp) / f"warm{workers}.toml"
                warm.write_text(STUDY.format(values=[1.0 + 0.01 * i + workers for i in range(workers)]))
                run_study(warm, Path(tmp) / f"warm{workers}", client=client)
                t0 = time.perf_counter()
                run_study(study, Path(tmp) / f"out{workers}", client=client)
                totals[workers] = time.perf_counter() - t0
            per_point = totals[workers] * workers / n
            print(
                f"{workers} worker(s): {n} points in {totals[workers]:.2f} s = {per_point:.2f} s of a worker per "
                f"point, {100 * (per_point - plain) / plain:+.1f} % against the plain run"
            )
    print(f"speed-up from 1 to 2 workers: {totals[1] / totals[2]:.2f}x")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 8)
