"""The designed robot's arrival against the O2 sensor's noise (docs/navigation.md): from
studies/population_sensor_noise.toml's table, per noise level the arrival rate over the 12 headings and the
robots, with its 95 % Wilson interval, and the median time to the core.

Run the study first, then this:
    .venv/bin/biobot-cosim study studies/population_sensor_noise.toml --report
    .venv/bin/python studies/sensor_noise_table.py [--docs]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
TABLE = ROOT / "results" / "studies" / "population_sensor_noise" / "results.parquet"


def table() -> list[str]:
    sys.path.insert(0, str(ROOT))
    from biobot_cosim.studies.population import wilson_interval

    if not TABLE.exists():
        sys.exit(f"{TABLE}: missing; run .venv/bin/biobot-cosim study studies/population_sensor_noise.toml first")
    frame = pd.read_parquet(TABLE)
    lines = [
        "| O2 noise sd (O2 units; mmHg at 46 mmHg = 1) | runs | arrived | rate, 95 % Wilson "
        "| time to the core, median (s) |",
        "|---|---|---|---|---|",
    ]
    for sd, g in frame.groupby("var.noise_sd", sort=True):
        t = g[g.status == "complete"]["metric.time_to_target_s"]
        k = int(t.notna().sum())
        low, high = wilson_interval(k, len(g))
        median = f"{np.median(t.dropna()):.1f}" if k else "-"
        lines.append(
            f"| {sd:g} ({sd * 46:.2g}) | {len(g)} | {k} | {k / len(g):.0%} ({low:.0%}-{high:.0%}) | {median} |"
        )
    return lines


def main(argv=None) -> int:
    sys.path.insert(0, str(ROOT))
    from biobot_cosim.doc_blocks import publish

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--docs", action="store_true", help="write the table into docs/navigation.md")
    args = ap.parse_args(argv)
    doc = ROOT / "docs" / "navigation.md"
    publish({"sensor noise arrival": table()}, doc, "python studies/sensor_noise_table.py --docs", args.docs)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
