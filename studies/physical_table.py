"""What of the paper survives the physical friction law: the table of docs/results.md ("What survives the coulomb
friction law"). The paper's headline results (speeds, VS/AS, headings, VG/AG, power, cost of transport) of
the four conditions under

- the paper's law at its calibrated values (scenarios/paper/, as today);
- the coulomb law at the same values (scenarios/paper/ with friction.law = "coulomb");
- the coulomb law recalibrated (scenarios/physical/: the best point of studies/calibrate_physical.toml,
  which fits only the values the paper leaves open),

each beside the paper's value, and the calibrations' objectives (the weighted RMS of the relative misses).

Run: .venv/bin/python studies/physical_table.py [--docs]        (12 runs of 60 s, about 20 s on 2 cores)
"""

from __future__ import annotations

import argparse
import math
from concurrent.futures import ProcessPoolExecutor

from biobot_cosim.paths import CHECKOUT_DIR, PAPER_SCENARIOS

CONDITIONS = ("AS", "VS", "AG", "VG")
PHYSICAL = CHECKOUT_DIR / "scenarios" / "physical"
SETTINGS = {
    "paper's law (scenarios/paper/)": lambda c: (PAPER_SCENARIOS[c], []),
    "coulomb law, the same values": lambda c: (PAPER_SCENARIOS[c], ['friction.law="coulomb"']),
    "coulomb law, recalibrated (scenarios/physical/)": lambda c: (PHYSICAL / f"{c}.toml", []),
}
METRICS = ("speed_um_s", "final_heading_deg", "power_uW", "cost_of_transport")


def _metrics(path, overrides) -> dict:
    from biobot_cosim.cosim.checks import load_checked
    from biobot_cosim.cosim.orchestrator import CoSimulation

    with CoSimulation(load_checked(path, overrides)) as cs:
        result = cs.run(keep_rows=False)
    if not result.complete:
        raise SystemExit(f"{path}: {result.message}")
    return {m: result.metrics[m] for m in METRICS}


def _fmt(x: float) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.3g}"


def table() -> list[str]:
    from biobot_cosim.results.targets import load_targets

    targets = load_targets()
    with ProcessPoolExecutor(2) as pool:
        jobs = {(s, c): pool.submit(_metrics, *where(c)) for s, where in SETTINGS.items() for c in CONDITIONS}
        got = {k: j.result() for k, j in jobs.items()}
    rows = []
    for metric, conditions in (
        ("speed_um_s", CONDITIONS),
        ("final_heading_deg", ("AG", "VG")),
        ("power_uW", CONDITIONS),
        ("cost_of_transport", CONDITIONS),
    ):
        for c in conditions:
            rows.append((f"{metric} {c}", targets.value(metric, c), [got[(s, c)][metric] for s in SETTINGS]))
        if metric == "speed_um_s":
            for name, num, den in (("VS/AS speed", "VS", "AS"), ("VG/AG speed", "VG", "AG")):
                paper = next(r.value for r in targets.ratios if r.name == name)
                rows.append((name, paper, [got[(s, num)][metric] / got[(s, den)][metric] for s in SETTINGS]))
        if metric == "final_heading_deg":
            paper = next(r.value for r in targets.ratios if r.name == "VG/AG heading")
            rows.append(("VG/AG heading", paper, [got[(s, "VG")][metric] / got[(s, "AG")][metric] for s in SETTINGS]))
    lines = ["| result | paper | " + " | ".join(SETTINGS) + " |", "|---|---|" + "---|" * len(SETTINGS)]
    for name, paper, values in rows:
        lines.append(f"| {name} | {_fmt(paper)} | " + " | ".join(_fmt(v) for v in values) + " |")
    return lines


def main(argv=None) -> int:
    from biobot_cosim.doc_blocks import publish

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--docs", action="store_true", help="write the table into docs/results.md")
    args = ap.parse_args(argv)
    doc = CHECKOUT_DIR / "docs" / "results.md"
    publish({"physical friction survival": table()}, doc, "python studies/physical_table.py --docs", args.docs)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
