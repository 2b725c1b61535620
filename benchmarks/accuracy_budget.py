"""The error budget of the default steps: every headline metric of the four paper conditions, at
candidate step settings, against the reference settings (``simulation.accuracy = "reference"``:
0.05 ms communication and physics steps, M and J refreshed every step).

Budget: each headline metric within 0.5 % of the reference. Headline metrics: distance at the
end, stride, mean corner F_n, absolute and positive power, peak joint torque (the largest of the
eight joints), and for the gradient conditions the final heading. Prints one table per candidate
and the wall time of each run; the reference runs are kept in results/accuracy/reference/ and
reused while their scenario hash is the same.

Run: .venv/bin/python benchmarks/accuracy_budget.py [--duration 60] [--candidates 2e-3:5:20,5e-3:1:4] [--default]
(each candidate is dt_comm_s = dt_physics_s : kinematics_every : mass_matrix_every; --default adds the
scenarios' own defaults). The reference takes about 7 min per condition, two at a time; each candidate
a few seconds.
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from biobot_cosim.cosim import scenario
from biobot_cosim.cosim.orchestrator import CoSimulation
from biobot_cosim.paths import CHECKOUT_DIR, PAPER_CONDITIONS, PAPER_SCENARIOS

BUDGET = 0.005
OUT = CHECKOUT_DIR / "results" / "accuracy"
HEADLINE = (
    "distance_mm",
    "stride_um",
    "mean_corner_Fn_uN",
    "power_uW",
    "positive_power_uW",
    "peak_torque_uNm",
    "final_heading_deg",
)


def headline(metrics: dict, condition: str) -> dict[str, float]:
    joints = [v for k, v in metrics.items() if isinstance(v, dict) and "peak_torque_uNm" in v]
    out = {k: metrics[k] for k in HEADLINE if k in metrics}
    out["peak_torque_uNm"] = max(j["peak_torque_uNm"] for j in joints)
    if not condition.endswith("G"):
        out.pop("final_heading_deg", None)  # about 0 in a straight run: no relative error to speak of
    return out


def run(condition: str, sets: list[str], duration_s: float, cache: Path | None) -> tuple[dict, float]:
    sc = scenario.load(PAPER_SCENARIOS[condition], [f"simulation.duration_s={duration_s}", *sets])
    if cache is not None and (cache / "result.json").exists():
        saved = json.loads((cache / "result.json").read_text())
        if saved["scenario_hash"] == sc.hash:
            return saved["metrics"], saved["wall_s"]
    t0 = time.perf_counter()
    with CoSimulation(sc) as cs:
        r = cs.run()
    wall = time.perf_counter() - t0
    if not r.complete:
        raise RuntimeError(f"{condition} {sets}: {r.message}")
    if cache is not None:
        cache.mkdir(parents=True, exist_ok=True)
        (cache / "result.json").write_text(
            json.dumps({"scenario_hash": sc.hash, "metrics": r.metrics, "wall_s": wall}, default=float)
        )
    return r.metrics, wall


def _candidate_sets(dt_s: float, every: int, mass_every: int) -> list[str]:
    return [
        f"simulation.dt_comm_s={dt_s}",
        f"simulation.dt_physics_s={dt_s}",
        f"simulation.kinematics_every={every}",
        f"simulation.mass_matrix_every={mass_every}",
    ]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--candidates", default="2e-3:5:20,2e-3:10:20")
    parser.add_argument("--default", action="store_true", help="also the scenarios' own defaults")
    args = parser.parse_args()
    candidates = {
        f"dt {float(dt) * 1e3:g} ms, J every {every}, M every {mass}": _candidate_sets(float(dt), int(every), int(mass))
        for dt, every, mass in (c.split(":") for c in args.candidates.split(",") if c)
    }
    if args.default:
        candidates = {"the defaults": [], **candidates}
    jobs = [
        ("reference", c, ['simulation.accuracy="reference"'], OUT / f"reference-{args.duration:g}s" / c)
        for c in PAPER_CONDITIONS
    ]
    jobs += [(name, c, sets, None) for name, sets in candidates.items() for c in PAPER_CONDITIONS]
    with ProcessPoolExecutor(max_workers=2) as pool:
        futures = {(name, c): pool.submit(run, c, sets, args.duration, cache) for name, c, sets, cache in jobs}
        results = {key: f.result() for key, f in futures.items()}
    ref = {c: headline(results[("reference", c)][0], c) for c in PAPER_CONDITIONS}
    print(
        f"{args.duration:g} s runs; reference = 0.05 ms steps, M/J every step (wall "
        + ", ".join(f"{c} {results[('reference', c)][1]:.0f} s" for c in PAPER_CONDITIONS)
        + ")"
    )
    print(
        "reference values: "
        + "; ".join(f"{c}: " + ", ".join(f"{k} {v:.5g}" for k, v in ref[c].items()) for c in PAPER_CONDITIONS)
    )
    for name in candidates:
        worst = 0.0
        print(f"\n### {name}\n")
        print("| condition | " + " | ".join(HEADLINE) + " | wall (s) |")
        print("|---|" + "---|" * (len(HEADLINE) + 1))
        for c in PAPER_CONDITIONS:
            m, wall = results[(name, c)]
            got = headline(m, c)
            cells = []
            for k in HEADLINE:
                if k not in ref[c]:
                    cells.append("")
                    continue
                dev = (got[k] - ref[c][k]) / ref[c][k]
                worst = max(worst, abs(dev))
                cells.append(f"{100 * dev:+.2f} %")
            print(f"| {c} | " + " | ".join(cells) + f" | {wall:.1f} |")
        verdict = "inside" if worst <= BUDGET else "OUTSIDE"
        print(f"\nworst deviation {100 * worst:.2f} %: {verdict} the {100 * BUDGET:g} % budget", flush=True)


if __name__ == "__main__":
    main()
