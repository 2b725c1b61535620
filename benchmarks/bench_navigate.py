"""The cost of the navigation benchmark of the designed robot (issue 30: at most 75 s on a 2-core
machine; the paper's controller's 12 runs of 600 s took 84 s there): the 12 start headings of
studies/navigate_designed.toml on scenarios/navigate/designed.toml alone (the core field), 600 s runs
that stop at the core, on an embedded cluster of two workers, into a fresh folder; and the same
study run again (a resume: nothing left to run).

Run: .venv/bin/python benchmarks/bench_navigate.py [--docs]
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import biobot_cosim as bc
from biobot_cosim.paths import CHECKOUT_DIR

GOAL_S = 75.0
HEADINGS = [float(h) for h in range(0, 360, 30)]


def figures() -> dict[str, list[str]]:
    with tempfile.TemporaryDirectory() as tmp:
        study = Path(tmp) / "bench_navigate.toml"
        study.write_text(
            'name = "bench_navigate"\ndescription = "the designed robot, 12 headings"\n'
            f'scenarios = ["{(CHECKOUT_DIR / "scenarios/navigate/designed.toml").as_posix()}"]\n'
            '[design]\nkind = "grid"\n[[design.variables]]\nname = "start_heading_deg"\n'
            f'key = "simulation.start_heading_deg"\nvalues = {HEADINGS}\n'
        )
        t0 = time.perf_counter()
        table = bc.study(study, output=Path(tmp) / "out", workers=2)
        wall = time.perf_counter() - t0
        t1 = time.perf_counter()
        bc.study(study, output=Path(tmp) / "out", workers=2)
        again = time.perf_counter() - t1
    arrived = int(table["metric.time_to_target_s"].notna().sum())
    runs = table["wall_s"].astype(float)
    lines = [
        f"- the designed robot, 12 headings x 600 s (stop at the core), 2 workers: {wall:.1f} s; {arrived} of 12 "
        f"arrived (the issue's goal was {GOAL_S:g} s on its machine)",
        f"- a run {runs.min():.1f}-{runs.max():.1f} s, {runs.sum():.0f} s of runs in all for "
        f"{table['metric.t_end_s'].sum():.0f} s simulated: the study's wall time is {wall / (runs.sum() / 2):.2f}x "
        "the runs' own time over two workers (the cluster's start and the longest run's tail), in this run",
        f"- the same study again (a resume, nothing to run): {again:.1f} s",
    ]
    return {"navigation benchmark cost": lines}


def main(argv=None) -> int:
    from biobot_cosim.doc_blocks import docs_main

    doc = CHECKOUT_DIR / "docs" / "navigation.md"
    return docs_main(argv, __doc__.splitlines()[0], doc, "python benchmarks/bench_navigate.py --docs", figures)


if __name__ == "__main__":
    raise SystemExit(main())
