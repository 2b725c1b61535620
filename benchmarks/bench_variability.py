"""The cost of variability (docs/variability.md): a 60 s VS run with and without [variability], nine of each
alternated in one process (CPU time; the median of the nine ratios): the machinery on the deterministic
robot's physics (every source on with zero spread: the pacer fires the beats, the sensor model reads at its
rate), and a drawn robot (robot 1) whose own physics costs what it costs; and a population of 64 VS robots
of 60 s (studies' population design) on an embedded cluster of two workers.

Run: .venv/bin/python benchmarks/bench_variability.py [--docs]      (about 3 minutes on two cores)
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import biobot_cosim as bc
from biobot_cosim.paths import CHECKOUT_DIR

# the machinery at work on the deterministic robot's physics: a seed, every source on, each spread 0 but the
# jitter's (1e-9: the pacer fires the beats, at the cells' own times to the step) and the sensor model reading
# at its rate with no noise (the law called at each reading, the same gains)
MACHINERY = [
    "variability.seed=1",
    "variability.cells.sigma={ T_ref = 0, Ca_systolic = 0, tau_ttp = 0, tau_decay = 0 }",
    "variability.beats.period_sigma=0",
    "variability.beats.velocity_sigma=0",
    "variability.beats.jitter_sd=1e-9",
    "variability.beats.drift_sd=0",
    "variability.sensors.noise_sd=0",
    "variability.sensors.resolution=0",
    "variability.device.leg_friction_sigma=0",
    "variability.device.arm_stiffness_sigma=0",
]


def one_run(repeats: int = 9) -> str:
    from biobot_cosim.cosim.checks import load_checked
    from biobot_cosim.cosim.orchestrator import CoSimulation
    from biobot_cosim.paths import PAPER_SCENARIOS

    cases = {"off": [], "machinery": MACHINERY, "robot 1": ["variability.seed=1"]}
    walls = {name: [] for name in cases}
    extra = {}
    for _ in range(repeats):
        for name, overrides in cases.items():
            sc = load_checked(PAPER_SCENARIOS["VS"], overrides)
            # CPU time of this process (the run is one process): a shared host's stolen time is not counted
            t0 = time.process_time()
            with CoSimulation(sc) as cs:
                result = cs.run(keep_rows=False)
                meta = cs.metadata(result)
            walls[name].append(time.process_time() - t0)
            extra[name] = (meta["step_halvings"], meta["timings_s"]["controller_calls"], result.metrics["speed_um_s"])
    # the pacer's stimuli are the cells' own clock's to rounding (1e-8 of the speed), not to the bit
    if abs(extra["machinery"][2] / extra["off"][2] - 1) > 1e-6:
        raise SystemExit("the machinery case is not the deterministic robot: its speed differs")
    ratios = [b / a for a, b in zip(walls["off"], walls["machinery"], strict=True)]
    own = [b / a for a, b in zip(walls["off"], walls["robot 1"], strict=True)]
    med = {name: statistics.median(w) for name, w in walls.items()}
    return (
        f"- the machinery (a 60 s VS run, CPU time, {repeats} of each alternated in one process; every source on with "
        f"zero spread: the pacer firing the beats, the sensor read at 10 Hz; the speed the same within 1e-6): "
        f"without variability {med['off']:.2f} s, with it {med['machinery']:.2f} s (medians); the ratio "
        f"{statistics.median(ratios):.3f} (median of the {repeats} pairs; {min(ratios):.3f}-{max(ratios):.3f}); "
        f"controller calls {extra['off'][1]} and {extra['machinery'][1]}\n"
        f"- a drawn robot (robot 1, every source at its default): {med['robot 1']:.2f} s, "
        f"{statistics.median(own):.3f}x the deterministic robot, its own physics: {extra['robot 1'][0]} step "
        f"halvings (the deterministic robot {extra['off'][0]}), {extra['robot 1'][2]:.1f} um/s"
    )


def population(n: int = 64) -> str:
    with tempfile.TemporaryDirectory() as tmp:
        study = Path(tmp) / "bench_population.toml"
        study.write_text(
            f'name = "bench_population"\ndescription = "64 VS robots"\nscenarios = ["paper:VS"]\n'
            f'[design]\nkind = "population"\nn = {n}\nseed = 1\n'
        )
        t0 = time.perf_counter()
        table = bc.study(study, output=Path(tmp) / "out", workers=2, quiet=True)
        wall = time.perf_counter() - t0
    runs = table["wall_s"].astype(float)
    return (
        f"- a population of {n} VS robots of 60 s, 2 workers: {wall:.1f} s ({int((table.status == 'complete').sum())} "
        f"complete; a run {runs.min():.2f}-{runs.max():.2f} s, {runs.sum():.0f} s of runs in all)"
    )


def main(argv=None) -> int:
    from biobot_cosim.doc_blocks import docs_main

    doc = CHECKOUT_DIR / "docs" / "variability.md"
    command = "python benchmarks/bench_variability.py --docs"
    return docs_main(
        argv, __doc__.splitlines()[0], doc, command, lambda: {"variability cost": [one_run(), population()]}
    )


if __name__ == "__main__":
    raise SystemExit(main())
