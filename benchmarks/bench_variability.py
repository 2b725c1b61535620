"""The cost of variability (docs/variability.md): a 60 s VS run with and without [variability] (a seed: the cells
drawn, the O2 sensor model on), five of each alternated in one process (the median of the five ratios); and a
population of 64 VS robots of 60 s (studies' population design) on an embedded cluster of two workers.

Run: .venv/bin/python benchmarks/bench_variability.py [--docs]      (about 2 minutes on two cores)
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import biobot_cosim as bc
from biobot_cosim.paths import CHECKOUT_DIR


def one_run(repeats: int = 5) -> str:
    from biobot_cosim.cosim.checks import load_checked
    from biobot_cosim.cosim.orchestrator import CoSimulation
    from biobot_cosim.paths import PAPER_SCENARIOS

    walls = {"off": [], "on": []}
    for k in range(repeats):
        for name, extra in (("off", []), ("on", [f"variability.seed={k + 1}"])):
            sc = load_checked(PAPER_SCENARIOS["VS"], extra)
            t0 = time.perf_counter()
            with CoSimulation(sc) as cs:
                cs.run(keep_rows=False)
            walls[name].append(time.perf_counter() - t0)
    ratios = [b / a for a, b in zip(walls["off"], walls["on"], strict=True)]
    return (
        f"- a 60 s VS run, {repeats} of each alternated in one process: without variability "
        f"{statistics.median(walls['off']):.2f} s, with it {statistics.median(walls['on']):.2f} s (medians); the ratio "
        f"{statistics.median(ratios):.3f} (median of the {repeats} pairs; {min(ratios):.3f}-{max(ratios):.3f})"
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
    from biobot_cosim.doc_blocks import publish

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--docs", action="store_true", help="write the figures into docs/variability.md")
    args = ap.parse_args(argv)
    doc = CHECKOUT_DIR / "docs" / "variability.md"
    lines = [one_run(), population()]
    publish({"variability cost": lines}, doc, "python benchmarks/bench_variability.py --docs", args.docs)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
