"""``make docs``' part for the navigation benchmark: the table of the benchmark studies' reports
(``navigation.csv``) written into docs/navigation.md between its markers, and their fan figures copied
to docs/figures/.

    python -m biobot_cosim.studies.navigation_docs docs/navigation.md results/navigate/benchmark_paper \
        results/navigate/benchmark_designed
"""

from __future__ import annotations

import math
import shutil
import sys
import time
from pathlib import Path

import pandas as pd

from ..doc_blocks import markers, write_block

BLOCK = "navigation benchmark"
BEGIN, END = markers(BLOCK)


def _f(v, digits: int = 3) -> str:
    return "-" if not isinstance(v, float | int) or not math.isfinite(v) else f"{v:.{digits}g}"


def table(folders: list[Path]) -> list[str]:
    lines = [
        "| study | base scenario | arrived | time to target, median (25-75 %) (s) | time / straight-line time, "
        "median | path ratio, median | chemotactic index, mean | closest approach, median (mm) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for folder in folders:
        rows = pd.read_csv(Path(folder) / "report" / "navigation.csv")
        for r in rows.to_dict("records"):
            q25, q75 = _f(r["time_to_target_q25_s"], 4), _f(r["time_to_target_q75_s"], 4)
            spread = f"{_f(r['time_to_target_median_s'], 4)} ({q25}-{q75})"
            lines.append(
                f"| {Path(folder).name} | {r['scenario']} | {int(r['arrived'])} of {int(r['runs'])} | {spread} | "
                f"{_f(r['time_ratio_median'])} | {_f(r['path_ratio_median'])} | {_f(r['chemotactic_index_mean'])} | "
                f"{_f(r['closest_approach_median_mm'])} |"
            )
    return lines


def write(doc: Path, folders: list[Path]) -> list[Path]:
    cmd = "python -m biobot_cosim.studies.navigation_docs " + " ".join(str(p) for p in [doc, *folders])
    header = f"Written by `{cmd}` (`make docs`) on {time.strftime('%Y-%m-%d')}; do not edit by hand."
    write_block(doc, BLOCK, table(folders), header)
    figures = doc.parent / "figures"
    figures.mkdir(exist_ok=True)
    copied = []
    for folder in folders:
        for fan in sorted((Path(folder) / "report").glob("navigation_fan_*.png")):
            target = figures / fan.name
            shutil.copyfile(fan, target)
            copied.append(target)
    return [doc, *copied]


if __name__ == "__main__":
    for p in write(Path(sys.argv[1]), [Path(a) for a in sys.argv[2:]]):
        print(f"wrote {p}")
