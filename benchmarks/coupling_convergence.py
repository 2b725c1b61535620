"""Coupling study: communication step and master algorithm on the 60 s VS scenario.

For Jacobi and Gauss-Seidel at dt_comm = 0.8, 0.4 and 0.2 ms (physics step 0.2 ms), prints the
distance at 60 s, the change on halving dt_comm, and the wall time. Two runs at a time.

Run: .venv/bin/python benchmarks/coupling_convergence.py [duration_s]   (about 3 minutes)
"""

from __future__ import annotations

import sys
from concurrent.futures import ProcessPoolExecutor

from biobot_cosim.cosim import scenario
from biobot_cosim.cosim.orchestrator import CoSimulation
from biobot_cosim.paths import PAPER_SCENARIOS

DT_COMM = (8e-4, 4e-4, 2e-4)
MASTERS = ("jacobi", "gauss-seidel")


def run(master: str, dt_comm_s: float, duration_s: float) -> tuple[str, float, float, float, str]:
    sc = scenario.load(
        PAPER_SCENARIOS["VS"],
        [f"simulation.duration_s={duration_s}", f'simulation.master="{master}"', f"simulation.dt_comm_s={dt_comm_s}"],
    )
    with CoSimulation(sc) as cs:
        r = cs.run()
    col = {c: r.data[:, i] for i, c in enumerate(r.columns)}
    return master, dt_comm_s, float(col["rod_x_m"][-1] - col["rod_x_m"][0]), r.timings_s["wall_s"], r.message


def main(duration_s: float = 60.0) -> None:
    jobs = [(m, dt) for m in MASTERS for dt in DT_COMM]
    with ProcessPoolExecutor(max_workers=2) as pool:
        out = list(pool.map(run, *zip(*jobs, strict=True), [duration_s] * len(jobs)))
    by = {(m, dt): (d, w, msg) for m, dt, d, w, msg in out}
    for m in MASTERS:
        for i, dt in enumerate(DT_COMM):
            d, w, msg = by[(m, dt)]
            line = (
                f"{m:12s} dt_comm = {dt * 1e3:.1f} ms: distance {d * 1e3:.4f} mm at {duration_s:g} s "
                f"({msg}, wall {w:.0f} s)"
            )
            if i:
                d0 = by[(m, DT_COMM[i - 1])][0]
                line += f"; change on halving: {100 * (d - d0) / d:+.2f} %"
            print(line, flush=True)
    d_j, d_g = by[("jacobi", DT_COMM[-1])][0], by[("gauss-seidel", DT_COMM[-1])][0]
    print(f"Jacobi vs Gauss-Seidel at {DT_COMM[-1] * 1e3:.1f} ms: {100 * (d_j - d_g) / d_g:+.2f} %")


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 60.0)
