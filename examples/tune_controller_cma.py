"""Tune a steering controller with CMA-ES (the `cma` package) on biobot_cosim/Navigate-v0.

The controller is the paper's difference law with its two parameters free: the gain k_p on
delta = O2_R - O2_L and the weak arm's floor gain_min. Each candidate steers the ventricular robot
for 60 s from two start headings (45 and 90 deg off the core 5 mm away, scenarios/navigate/V_0.toml's
field); the objective is the mean distance left to the core [mm]. CMA-ES (population 6, 5
generations: 30 candidates, 60 episodes) takes a few minutes on a 2-core machine; --docs writes what it
found and how long it took into docs/controller-interface.md, with the date and the machine.

Run:   .venv/bin/python examples/tune_controller_cma.py [GENERATIONS] [--docs]   (needs biobot-cosim[gym])
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import cma
import gymnasium as gym
import numpy as np

import biobot_cosim.gym  # noqa: F401 - registers biobot_cosim/Navigate-v0

HEADINGS_DEG = (45.0, 90.0)
EPISODE_S = 60.0


def policy(obs: np.ndarray, k_p: float, gain_min: float) -> np.ndarray:
    delta = float(obs[1] - obs[0])  # O2_R - O2_L at the anterior legs
    return np.clip([1.0 - k_p * delta, 1.0 + k_p * delta], gain_min, 1.0).astype(np.float32)


def distance_left_mm(env, x) -> float:
    k_p, gain_min = math.exp(x[0]), min(max(x[1], 0.0), 1.0)
    left = []
    for heading in HEADINGS_DEG:
        obs, info = env.reset(seed=0, options={"start_heading_deg": heading})
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(policy(obs, k_p, gain_min))
            done = terminated or truncated
        left.append(info["distance_mm"])
    return float(np.mean(left))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("generations", nargs="?", type=int, default=5, help="CMA-ES generations (default 5)")
    ap.add_argument("--docs", action="store_true", help="write the outcome into docs/controller-interface.md")
    args = ap.parse_args(argv)
    env = gym.make("biobot_cosim/Navigate-v0", duration_s=EPISODE_S).unwrapped
    t0 = time.perf_counter()
    start = [math.log(3.0), 0.3]  # the paper's k_p = 3 and gain_min = 0.3
    paper = distance_left_mm(env, start)
    es = cma.CMAEvolutionStrategy(start, 0.8, {"popsize": 6, "seed": 1, "bounds": [[-2, 0.0], [7, 1.0]], "verbose": -9})
    es.inject([start])  # the paper's parameters among the first candidates: the best found is no worse
    for g in range(args.generations):
        xs = es.ask()
        es.tell(xs, [distance_left_mm(env, x) for x in xs])
        best = es.result.xbest
        print(
            f"generation {g + 1}: best {es.result.fbest:.3f} mm left at k_p = {math.exp(best[0]):.3g}, "
            f"gain_min = {best[1]:.3f} ({time.perf_counter() - t0:.0f} s)",
            flush=True,
        )
    env.close()
    best = es.result.xbest
    episodes = len(HEADINGS_DEG) * (1 + es.countevals)
    wall_s = time.perf_counter() - t0
    line = (
        f"{args.generations} generations of 6, {episodes} episodes of {EPISODE_S:g} s, in {wall_s:.0f} s: "
        f"k_p = {math.exp(best[0]):.3g}, gain_min = {min(max(best[1], 0.0), 1.0):.3f} leave the robot "
        f"{es.result.fbest:.3f} mm from the core after {EPISODE_S:g} s, against {paper:.3f} mm with the paper's "
        "k_p = 3 and gain_min = 0.3"
    )
    from biobot_cosim.doc_blocks import publish

    doc = Path(__file__).resolve().parents[1] / "docs" / "controller-interface.md"
    publish({"cma tuning": [line]}, doc, "python examples/tune_controller_cma.py --docs", args.docs)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
