"""Wall time of a user's commands and where it goes: the 60 s VS run alone (the run itself, split into
the eight FMUs, the mechanics' compiled steps, its kinematics and mass-matrix refreshes and the
orchestration), the whole command with start-up, `--help`, and the paper's four conditions with two
jobs and the report (what `make paper` runs once set up). Best of three each; the machine is shared.

Goals on the 2-core machine: VS run <= 1.5 s and its command <= 3 s, `make paper` <= 10 s,
`--help` well under a second.

Run: .venv/bin/python benchmarks/bench_end_to_end.py
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

from biobot_cosim.cosim import scenario
from biobot_cosim.cosim.orchestrator import CoSimulation
from biobot_cosim.paths import CHECKOUT_DIR, PAPER_CONDITIONS, PAPER_SCENARIOS

CLI = [sys.executable, "-m", "biobot_cosim"]


def best_of(n: int, f) -> float:
    walls = []
    for _ in range(n):
        t0 = time.perf_counter()
        f()
        walls.append(time.perf_counter() - t0)
    return min(walls)


def run_split() -> dict:
    sc = scenario.load(PAPER_SCENARIOS["VS"])
    best = None
    for _ in range(3):
        with CoSimulation(sc) as cs:
            r = cs.run()
        if best is None or r.timings_s["wall_s"] < best["wall_s"]:
            best = r.timings_s
    return best


def main() -> None:
    t = run_split()
    mech_steps = t["mechanics_s"] - t["mechanics_kinematics_s"] - t["mechanics_mass_matrix_s"]
    print(
        f"VS, 60 s simulated, the run itself: {t['wall_s']:.2f} s (goal 1.5 s) = "
        f"FMUs {t['fmu_s']:.2f} s + mechanics {t['mechanics_s']:.2f} s (compiled steps {mech_steps:.2f}, "
        f"Jacobian refreshes {t['mechanics_kinematics_s']:.2f}, mass-matrix refreshes "
        f"{t['mechanics_mass_matrix_s']:.2f}) + orchestration and recording {t['orchestration_s']:.2f} s"
    )
    with tempfile.TemporaryDirectory() as tmp:

        def vs_command():
            subprocess.run(
                [*CLI, "run", str(PAPER_SCENARIOS["VS"]), "-o", tmp, "--overwrite"], check=True, capture_output=True
            )

        def paper():
            subprocess.run(
                [
                    *CLI,
                    "run",
                    *(str(PAPER_SCENARIOS[c]) for c in PAPER_CONDITIONS),
                    "-o",
                    tmp,
                    "--jobs",
                    "2",
                    "--overwrite",
                ],
                check=True,
                capture_output=True,
            )
            subprocess.run(
                [*CLI, "report", *(str(Path(tmp) / c) for c in PAPER_CONDITIONS), "-o", str(Path(tmp) / "report")],
                check=True,
                capture_output=True,
            )

        print(
            f"biobot-cosim run scenarios/paper/VS.toml (start-up, run, metrics, files): "
            f"{best_of(3, vs_command):.2f} s (goal 3 s)"
        )
        print(
            f"the four conditions, --jobs 2, and the report (make paper once set up): "
            f"{best_of(3, paper):.2f} s (goal 10 s)"
        )
    help_s = best_of(5, lambda: subprocess.run([*CLI, "--help"], check=True, capture_output=True, cwd=CHECKOUT_DIR))
    print(f"biobot-cosim --help: {help_s:.2f} s")


if __name__ == "__main__":
    main()
