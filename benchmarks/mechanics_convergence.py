"""Time-step convergence of the mechanics and agreement with the fine-step explicit reference.

Under the prescribed travelling-wave torques of biobot_cosim/mechanics/prescribed.py (VS-like, 0.36 uN.m peaks), the
rod-midpoint distance after 6 s of actuation (after 0.5 s of settling) is computed with the
implicit scheme at several physics steps, and with friction as an explicit force at a fine step.
Prints each distance, the change on halving the step, and the difference to the reference.

Run: .venv/bin/python benchmarks/mechanics_convergence.py [--quick]
(about 5 minutes; --quick skips the explicit reference).
"""

from __future__ import annotations

import sys
import time

import numpy as np

from biobot_cosim.mechanics.prescribed import crawl_distance

SETTLE_S = 0.5
ACTUATE_S = 6.0


KINEMATICS_EVERY_S = 1e-2  # the default refresh of the legs' Jacobians (2 ms x 5)


def distance_after(dt_s: float, friction_scheme: str = "implicit") -> tuple[float, float]:
    """Distance [m] after ACTUATE_S of wave torques (sampled at every step), and the wall time [s]."""
    t0 = time.perf_counter()
    every = KINEMATICS_EVERY_S if friction_scheme == "implicit" else 2e-3
    d = crawl_distance(dt_s, ACTUATE_S, SETTLE_S, friction_scheme, kinematics_every_s=every)
    return d, time.perf_counter() - t0


def main(quick: bool = False) -> None:
    steps = [4e-3, 2e-3, 1e-3, 5e-4, 2e-4] + ([] if quick else [1e-4])
    results = {}
    for dt in steps:
        d, wall = distance_after(dt)
        line = f"implicit dt = {dt:.3g} s: distance {d * 1e6:.3f} um after {ACTUATE_S:g} s (wall {wall:.1f} s)"
        if results:
            coarser = list(results)[-1]
            line += f"; change from dt = {coarser:.3g} s: {100 * (d - results[coarser]) / d:+.2f} %"
        results[dt] = d
        print(line, flush=True)
    if not quick:
        ref, wall = distance_after(1e-5, "explicit")
        print(f"explicit friction, dt = 1e-05 s: distance {ref * 1e6:.3f} um (wall {wall:.0f} s)", flush=True)
        for dt, d in results.items():
            print(f"  implicit dt = {dt:.3g} s differs from the explicit reference by {100 * (d - ref) / ref:+.2f} %")
    fine = np.array(list(results.values()))
    print(f"spread of the implicit distances: {fine.min() * 1e6:.3f} .. {fine.max() * 1e6:.3f} um")


if __name__ == "__main__":
    main("--quick" in sys.argv)
