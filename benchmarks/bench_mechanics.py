"""Wall time per simulated second of the mechanics alone under a prescribed travelling-wave torque
pattern of paper-like magnitude (sampled at every step), at the scenarios' default step and
refreshes, split into PyBullet calls and our per-step work.

Run: .venv/bin/python benchmarks/bench_mechanics.py [dt_s]
"""

from __future__ import annotations

import cProfile
import pstats
import sys
import time

from biobot_cosim.cosim.schema import Simulation
from biobot_cosim.mechanics.prescribed import wave_torques
from biobot_cosim.mechanics.world import Mechanics

DEFAULT = Simulation()


def _drive(m: Mechanics, n: int, dt_s: float, k0: int) -> None:
    """n physics steps, the torques handed over at each, as the co-simulation does."""
    for k in range(k0, k0 + n):
        m.set_joint_torques(wave_torques(k * dt_s))
        m.advance(1)


def main(dt_s: float = DEFAULT.dt_physics_s, sim_s: float = 3.0) -> None:
    # the legs' Jacobians and M refreshed as in the scenarios (every 10 and 80 ms at 2 ms)
    with Mechanics(
        dt_s=dt_s,
        kinematics_every=max(1, int(round(DEFAULT.kinematics_every * DEFAULT.dt_physics_s / dt_s))),
        mass_matrix_every=max(1, int(round(DEFAULT.mass_matrix_every * DEFAULT.dt_physics_s / dt_s))),
    ) as m:
        m.advance(int(0.5 / dt_s))
        n = int(round(sim_s / dt_s))
        walls = []
        for rep in range(3):  # the machine is shared: report the best of three passes, and the spread
            t0 = time.perf_counter()
            _drive(m, n, dt_s, rep * n)
            walls.append(time.perf_counter() - t0)
        wall = min(walls)
        # the split comes from a second, profiled pass (profiling slows everything about 2x)
        prof = cProfile.Profile()
        prof.enable()
        _drive(m, n, dt_s, 3 * n)
        prof.disable()
    stats = pstats.Stats(prof)
    total = sum(v[2] for v in stats.stats.values())
    pyb = sum(v[2] for k, v in stats.stats.items() if "pybullet" in str(k))
    print(
        f"dt = {dt_s:g} s: {wall / sim_s:.3f} s wall per simulated second ({wall / n * 1e6:.0f} us per step; "
        f"three passes {min(walls) / sim_s:.3f}-{max(walls) / sim_s:.3f}); "
        f"PyBullet calls {100 * pyb / total:.0f} % of the time, our per-step work (Newton on the implicit "
        f"contact/friction/joint forces) the rest."
    )


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else DEFAULT.dt_physics_s)
