"""The discrete readings the paper leaves open, tested at the committed defaults: the stretch sign
(common / per-joint), the corner legs' attachment (outer / inner) and the atrial kinetics (Table 7:
40/100 ms, Table 4: 52/135 ms). Each combination runs the four 60 s conditions from
scenarios/paper/ with those keys changed, and is scored by the calibration's own objective and
targets (studies/calibrate_paper.toml). Prints one row per combination: the objective and the
misses of the headline targets, in percent. Two runs at a time.

Run: .venv/bin/python benchmarks/paper_readings.py   (about two minutes)
"""

from __future__ import annotations

import itertools
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from biobot_cosim.cosim.checks import load_checked
from biobot_cosim.cosim.orchestrator import CoSimulation
from biobot_cosim.paths import PAPER_SCENARIOS
from biobot_cosim.results.metrics import flatten
from biobot_cosim.studies.calibrate import objective, resolve_terms
from biobot_cosim.studies.study_file import load_study

SIGNS = ("common", "per-joint")
ATTACHMENTS = ("outer", "inner")
ATRIAL = ("atrial_table7", "atrial")  # "atrial": Table 4
SHOWN = (
    "VS/AS speed",
    "VG/AG heading",
    "AS power_uW",
    "VS power_uW",
    "VS anterior_posterior_torque_ratio",
    "VS L_J3.peak_torque_uNm",
)


def run(condition: str, sets: tuple[str, ...]) -> dict:
    sc = load_checked(PAPER_SCENARIOS[condition], list(sets))
    with CoSimulation(sc) as cs:
        result = cs.run()
    return flatten(result.metrics, "metric.") if result.complete else {}


def main() -> None:
    terms = resolve_terms(load_study(Path(__file__).parents[1] / "studies" / "calibrate_paper.toml").design.targets)
    combos = list(itertools.product(SIGNS, ATTACHMENTS, ATRIAL))
    jobs = {}
    with ProcessPoolExecutor(2) as pool:
        for sign, attach, atrial in combos:
            base = (f'cell.stretch_sign="{sign}"', f'robot.corner_leg_attachment="{attach}"')
            for c in PAPER_SCENARIOS:
                sets = base + ((f'cell.preset="{atrial}"',) if c.startswith("A") else ())
                jobs[(sign, attach, atrial, c)] = pool.submit(run, c, sets)
        print(f"{'stretch sign':<10} {'attach':<6} {'atrial':<14} {'objective':>9}  " + "  ".join(SHOWN))
        for sign, attach, atrial in combos:
            by = {c: jobs[(sign, attach, atrial, c)].result() for c in PAPER_SCENARIOS}
            score, misses = objective(terms, by)
            cells = "  ".join(f"{100 * misses.get(k, float('nan')):+{len(k)}.1f}" for k in SHOWN)
            print(f"{sign:<10} {attach:<6} {atrial:<14} {score:9.4f}  {cells}", flush=True)


if __name__ == "__main__":
    main()
