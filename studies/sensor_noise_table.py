"""The designed robot under variability (docs/navigation.md): from studies/population_navigate.toml's
table, the arrival over 12 headings x 16 robots with its 95 % Wilson interval, per heading, and the time to
the core; from studies/population_sensor_noise.toml's, per noise level the arrival rate over the headings
and the robots, with its Wilson interval, and the median time to the core.

Run the studies first, then this:
    .venv/bin/biobot-cosim study studies/population_navigate.toml --report
    .venv/bin/biobot-cosim study studies/population_sensor_noise.toml --report
    .venv/bin/python studies/sensor_noise_table.py [--docs]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
TABLE = ROOT / "results" / "studies" / "population_sensor_noise" / "results.parquet"
NAVIGATE = ROOT / "results" / "studies" / "population_navigate" / "results.parquet"


def navigate_table() -> list[str]:
    """The arrival of the designed robot over the headings and robots of studies/population_navigate.toml."""
    from biobot_cosim.studies.population import wilson_interval

    if not NAVIGATE.exists():
        sys.exit(f"{NAVIGATE}: missing; run .venv/bin/biobot-cosim study studies/population_navigate.toml first")
    frame = pd.read_parquet(NAVIGATE)
    t = frame["metric.time_to_target_s"].where(frame.status == "complete")
    arrived = t.notna()
    k, n = int(arrived.sum()), len(frame)
    low, high = wilson_interval(k, n)
    per = frame.assign(arrived=arrived).groupby("var.start_heading_deg")["arrived"].agg(["sum", "size"])
    worst = per.loc[per["sum"].idxmin()]
    wl, wh = wilson_interval(int(worst["sum"]), int(worst["size"]))
    times = t.dropna()
    q1, med, q3 = np.percentile(times, [25, 50, 75]) if k else (np.nan,) * 3
    return [
        f"- arrived: {k} of {n} ({k / n:.1%}; 95 % Wilson {low:.1%}-{high:.1%}); robots per heading "
        f"{int(per['size'].min())}-{int(per['size'].max())}, the fewest arrivals from one heading "
        f"{int(worst['sum'])} of {int(worst['size'])} ({worst.name:g} deg; {wl:.1%}-{wh:.1%})",
        f"- time to the core: median {med:.1f} s, quartiles {q1:.1f}-{q3:.1f} s, at most {times.max():.1f} s; "
        f"{int((frame.status != 'complete').sum())} runs did not complete",
    ]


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
    from biobot_cosim.doc_blocks import docs_main

    doc = ROOT / "docs" / "navigation.md"
    return docs_main(
        argv,
        __doc__.splitlines()[0],
        doc,
        "python studies/sensor_noise_table.py --docs",
        lambda: {"population navigate arrival": navigate_table(), "sensor noise arrival": table()},
    )


if __name__ == "__main__":
    raise SystemExit(main())
