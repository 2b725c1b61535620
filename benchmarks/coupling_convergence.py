"""Coupling study on the 60 s VS scenario: the master algorithm, the communication step, and the
torque held over physics substeps.

1. Jacobi and Gauss-Seidel with equal communication and physics steps of 4, 2, 1 and 0.5 ms.
2. Gauss-Seidel with the communication step twice, four times the physics step of 1 ms: the cells'
   torque is then held over 2 or 4 physics substeps (torque_hold constant), or ramped over them
   (linear).
The legs' Jacobians are refreshed every 10 ms and M every 80 ms throughout (the defaults). Prints the
distance at 60 s, its change from the finer step, and the wall time. Two runs at a time.

Run: .venv/bin/python benchmarks/coupling_convergence.py [duration_s]   (about a minute)
"""

from __future__ import annotations

import sys
from concurrent.futures import ProcessPoolExecutor

from biobot_cosim.cosim import scenario
from biobot_cosim.cosim.orchestrator import CoSimulation
from biobot_cosim.paths import PAPER_SCENARIOS

EQUAL_STEPS = (4e-3, 2e-3, 1e-3, 5e-4)
HELD = ((2e-3, 1e-3, "constant"), (4e-3, 1e-3, "constant"), (2e-3, 1e-3, "linear"), (4e-3, 1e-3, "linear"))
MASTERS = ("jacobi", "gauss-seidel")


def run(master: str, dt_comm_s: float, dt_physics_s: float, hold: str, duration_s: float) -> tuple[float, float, str]:
    every = int(round(1e-2 / dt_physics_s))
    sc = scenario.load(
        PAPER_SCENARIOS["VS"],
        [
            f"simulation.duration_s={duration_s}",
            f'simulation.master="{master}"',
            f"simulation.dt_comm_s={dt_comm_s}",
            f"simulation.dt_physics_s={dt_physics_s}",
            f"simulation.kinematics_every={every}",
            f"simulation.mass_matrix_every={8 * every}",
            "output.interval_s=0.02",
            f'simulation.torque_hold="{hold}"',
        ],
    )
    with CoSimulation(sc) as cs:
        r = cs.run()
    col = {c: r.data[:, i] for i, c in enumerate(r.columns)}
    return float(col["rod_x_m"][-1] - col["rod_x_m"][0]), r.timings_s["wall_s"], r.message


def main(duration_s: float = 60.0) -> None:
    jobs = [(m, dt, dt, "constant") for m in MASTERS for dt in EQUAL_STEPS]
    jobs += [("gauss-seidel", c, p, hold) for c, p, hold in HELD]
    with ProcessPoolExecutor(max_workers=2) as pool:
        futures = {job: pool.submit(run, *job, duration_s) for job in jobs}
        by = {job: f.result() for job, f in futures.items()}
    print(f"VS, {duration_s:g} s: distance at the end")
    for m in MASTERS:
        for i, dt in enumerate(EQUAL_STEPS):
            d, w, msg = by[(m, dt, dt, "constant")]
            line = f"{m:12s} dt_comm = dt_physics = {dt * 1e3:g} ms: {d * 1e3:.4f} mm ({msg}, wall {w:.1f} s)"
            if i:
                coarser = EQUAL_STEPS[i - 1]
                d0 = by[(m, coarser, coarser, "constant")][0]
                line += f"; change from {coarser * 1e3:g} ms: {100 * (d - d0) / d:+.2f} %"
            print(line, flush=True)
    d_fine = by[("gauss-seidel", 1e-3, 1e-3, "constant")][0]
    for c, p, hold in HELD:
        d, w, msg = by[("gauss-seidel", c, p, hold)]
        print(
            f"gauss-seidel dt_comm = {c * 1e3:g} ms over {int(round(c / p))} physics steps of {p * 1e3:g} ms, "
            f"torque {hold}: "
            f"{d * 1e3:.4f} mm ({100 * (d - d_fine) / d_fine:+.2f} % from equal 1 ms steps)"
        )
    d_j, d_g = by[("jacobi", 2e-3, 2e-3, "constant")][0], by[("gauss-seidel", 2e-3, 2e-3, "constant")][0]
    print(f"Jacobi vs Gauss-Seidel at 2 ms: {100 * (d_j - d_g) / d_g:+.2f} %")


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 60.0)
