"""The paper's conclusions as distributions (docs/results.md): from studies/population_paper.toml's table, the
VS/AS speed ratio and the VG/AG heading ratio (of the populations' medians) with 95 % bootstrap intervals
(robots resampled within each population), and the probability that a random ventricular robot out-crawls a
random atrial one (over all pairs; its 95 % bootstrap interval), straight and in the gradient.

And from studies/population_width.toml, VS against AS as every source's variability widens, on the paper's law
and on the coulomb law (the same study with --set 'friction.law="coulomb"').

Run the studies first (256 runs of 60 s each, about 4 minutes each on two cores), then this:
    .venv/bin/biobot-cosim study studies/population_paper.toml --report
    .venv/bin/biobot-cosim study studies/population_width.toml --report
    .venv/bin/biobot-cosim study studies/population_width.toml --set 'friction.law="coulomb"' \
        -o results/studies/population_width_coulomb --report
    .venv/bin/python studies/population_table.py [--docs]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
TABLE = ROOT / "results" / "studies" / "population_paper" / "results.parquet"
WIDTH = ROOT / "results" / "studies" / "population_width" / "results.parquet"
WIDTH_COULOMB = ROOT / "results" / "studies" / "population_width_coulomb" / "results.parquet"
RESAMPLES = 4000


def _values(frame: pd.DataFrame, scenario: str, metric: str) -> np.ndarray:
    g = frame[(frame.scenario == scenario) & (frame.status == "complete")]
    return g[f"metric.{metric}"].to_numpy(dtype=float)


def _boot(a: np.ndarray, b: np.ndarray, stat, rng) -> tuple[float, float, float]:
    value = stat(a, b)
    draws = [stat(rng.choice(a, len(a)), rng.choice(b, len(b))) for _ in range(RESAMPLES)]
    low, high = np.percentile(draws, [2.5, 97.5])
    return float(value), float(low), float(high)


def ratio_of_medians(a, b):
    return np.median(a) / np.median(b)


def p_greater(a, b):
    """P(A > B) for a random A and a random B (ties count half)."""
    return float(np.mean(a[:, None] > b[None, :]) + 0.5 * np.mean(a[:, None] == b[None, :]))


def table() -> list[str]:
    if not TABLE.exists():
        sys.exit(f"{TABLE}: missing; run .venv/bin/biobot-cosim study studies/population_paper.toml first")
    frame = pd.read_parquet(TABLE)
    rng = np.random.default_rng(2026)
    counts = frame.groupby("scenario").size().to_dict()
    complete = frame[frame.status == "complete"].groupby("scenario").size().to_dict()
    rows = [
        (
            "VS/AS speed (medians)",
            4.35,
            _boot(_values(frame, "VS", "speed_um_s"), _values(frame, "AS", "speed_um_s"), ratio_of_medians, rng),
        ),
        (
            "VG/AG speed (medians)",
            4.57,
            _boot(_values(frame, "VG", "speed_um_s"), _values(frame, "AG", "speed_um_s"), ratio_of_medians, rng),
        ),
        (
            "VG/AG heading (medians)",
            2.91,
            _boot(
                _values(frame, "VG", "final_heading_deg"),
                _values(frame, "AG", "final_heading_deg"),
                ratio_of_medians,
                rng,
            ),
        ),
        (
            "P(a VS robot out-crawls an AS one)",
            None,
            _boot(_values(frame, "VS", "speed_um_s"), _values(frame, "AS", "speed_um_s"), p_greater, rng),
        ),
        (
            "P(a VG robot out-crawls an AG one)",
            None,
            _boot(_values(frame, "VG", "speed_um_s"), _values(frame, "AG", "speed_um_s"), p_greater, rng),
        ),
        (
            "P(a VG robot turns more than an AG one)",
            None,
            _boot(_values(frame, "VG", "final_heading_deg"), _values(frame, "AG", "final_heading_deg"), p_greater, rng),
        ),
    ]
    lines = [
        "Robots: " + ", ".join(f"{s} {complete.get(s, 0)} of {counts[s]} complete" for s in sorted(counts)) + ".",
        "",
        "| result | paper | populations (median) | 95 % interval |",
        "|---|---|---|---|",
    ]
    for name, paper, (value, low, high) in rows:
        lines.append(f"| {name} | {paper if paper is not None else '-'} | {value:.3g} | {low:.3g}-{high:.3g} |")
    lines += [
        "",
        "| condition | speed (um/s): median (25-75 %) | final heading (deg): median (25-75 %) |",
        "|---|---|---|",
    ]
    for s in ("AS", "VS", "AG", "VG"):
        v, h = _values(frame, s, "speed_um_s"), _values(frame, s, "final_heading_deg")
        q = lambda x: f"{np.median(x):.3g} ({np.percentile(x, 25):.3g}-{np.percentile(x, 75):.3g})"  # noqa: E731
        lines.append(f"| {s} | {q(v)} | {q(h)} |")
    return lines


def width_table(path: Path = WIDTH, command: str = "study studies/population_width.toml") -> list[str]:
    """VS against AS at each width of studies/population_width.toml: their median speeds, the ratio and
    P(a VS robot out-crawls an AS one), each with its 95 % bootstrap interval."""
    if not path.exists():
        sys.exit(f"{path}: missing; run .venv/bin/biobot-cosim {command} first")
    frame = pd.read_parquet(path)
    rng = np.random.default_rng(7)
    lines = [
        "| width (x every default spread) | VS speed, median (25-75 %) | AS speed, median (25-75 %) | "
        "VS/AS (medians), 95 % | P(VS out-crawls AS), 95 % | complete (VS, AS) |",
        "|---|---|---|---|---|---|",
    ]
    for width, g in frame.groupby("var.width", sort=True):
        vs, as_ = _values(g, "VS", "speed_um_s"), _values(g, "AS", "speed_um_s")
        r, rl, rh = _boot(vs, as_, ratio_of_medians, rng)
        p, pl, ph = _boot(vs, as_, p_greater, rng)
        q = lambda x: f"{np.median(x):.3g} ({np.percentile(x, 25):.3g}-{np.percentile(x, 75):.3g})"  # noqa: E731
        done = g[g.status == "complete"].groupby("scenario").size().to_dict()
        counts = g.groupby("scenario").size().to_dict()
        lines.append(
            f"| {width:g} | {q(vs)} | {q(as_)} | {r:.3g} ({rl:.3g}-{rh:.3g}) | {p:.3f} ({pl:.3f}-{ph:.3f}) | "
            f"{done.get('VS', 0)} of {counts.get('VS', 0)}, {done.get('AS', 0)} of {counts.get('AS', 0)} |"
        )
    return lines


def main(argv=None) -> int:
    sys.path.insert(0, str(ROOT))
    from biobot_cosim.doc_blocks import docs_main

    def blocks():
        coulomb = width_table(
            WIDTH_COULOMB,
            "study studies/population_width.toml --set 'friction.law=\"coulomb\"' "
            "-o results/studies/population_width_coulomb",
        )
        return {
            "population paper conclusions": table(),
            "population width": width_table(),
            "population width coulomb": coulomb,
        }

    doc = ROOT / "docs" / "results.md"
    return docs_main(argv, __doc__.splitlines()[0], doc, "python studies/population_table.py --docs", blocks)


if __name__ == "__main__":
    raise SystemExit(main())
