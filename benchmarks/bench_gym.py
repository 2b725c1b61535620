"""The cost of one step of biobot_cosim/Navigate-v0 (one beat, 1.5 s of the robot) against the same beat
in a plain run of the orchestrator (``CoSimulation.run`` without rows), and of a controller call.

Goal (issue 29): a step of one beat costs at most 50 ms on the issue's machine. The figure printed is
the median over 40 steps after a warm-up, best of three rounds (the machine is shared).

Run: .venv/bin/python benchmarks/bench_gym.py [--docs]
"""

from __future__ import annotations

import statistics
import time

import gymnasium as gym

import biobot_cosim as bc
import biobot_cosim.gym  # noqa: F401 - registers the environment
from biobot_cosim.cosim.orchestrator import CoSimulation

GOAL_MS = 50.0
STEPS = 40


def env_step_ms() -> float:
    env = gym.make("biobot_cosim/Navigate-v0").unwrapped
    env.reset(seed=1, options={"start_heading_deg": 90.0})
    env.step([1.0, 1.0])  # warm-up
    times = []
    for i in range(STEPS):
        t0 = time.perf_counter()
        env.step([1.0, 0.3] if i % 2 else [0.3, 1.0])
        times.append(time.perf_counter() - t0)
    env.close()
    return statistics.median(times) * 1e3


def run_beat_ms() -> tuple[float, dict]:
    sc = bc.load_scenario("packaged:navigate/V_90.toml", {"simulation.duration_s": STEPS * 1.5})
    with CoSimulation(sc) as cs:
        r = cs.run(keep_rows=False)
    return r.timings_s["wall_s"] / STEPS * 1e3, r.timings_s


def controller_call_us(law: dict) -> float:
    """A controller call's cost in a 20 s run of V_45 [us] (the run's own ``controller_s`` over its calls)."""
    t = bc.run("packaged:navigate/V_45.toml", duration_s=20.0, set=law).metadata["timings_s"]
    return t["controller_s"] / max(1, t["controller_calls"]) * 1e6


def figures() -> dict[str, list[str]]:
    env = min(env_step_ms() for _ in range(3))
    run, timings = min((run_beat_ms() for _ in range(3)), key=lambda x: x[0])
    per_call_us = timings["controller_s"] / max(1, timings["controller_calls"]) * 1e6
    lines = [
        f"- a Navigate-v0 step of one beat: {env:.1f} ms (the median of {STEPS} steps, best of three rounds; the "
        f"issue's goal was {GOAL_MS:g} ms on its machine)",
        f"- the same beat in a plain run (`CoSimulation.run`, no rows): {run:.1f} ms; the step costs "
        f"{env / run:.2f}x the plain run's beat, both measured in this run",
        f"- the paper's controller: {timings['controller_calls']} calls in {STEPS * 1.5:g} s, "
        f"{per_call_us:.2f} us a call",
    ]
    fmu = min(
        controller_call_us({"controller.law": "fmu", "controller.fmu": "builtin:DifferenceController"})
        for _ in range(2)
    )
    law = min(controller_call_us({}) for _ in range(2))
    lines.append(
        f'- a call of the DifferenceController FMU (controller.law = "fmu"): {fmu:.1f} us, against {law:.1f} us '
        f"for the same law built in: {fmu / law:.1f}x, both measured in this run (20 s of V_45, best of two)"
    )
    return {"gym step cost": lines}


def main(argv=None) -> int:
    from biobot_cosim.doc_blocks import docs_main
    from biobot_cosim.paths import CHECKOUT_DIR

    doc = CHECKOUT_DIR / "docs" / "controller-interface.md"
    return docs_main(argv, __doc__.splitlines()[0], doc, "python benchmarks/bench_gym.py --docs", figures)


if __name__ == "__main__":
    raise SystemExit(main())
