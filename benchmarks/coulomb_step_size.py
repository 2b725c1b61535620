"""The coulomb friction law against the step size (docs/mechanics.md, "The friction laws"): VS and VG for 20 s at
the default 2 ms communication and physics steps, at 1 ms and at 0.5 ms (the refreshes every 6 ms and 84 ms
as at the default: kinematics_every and mass_matrix_every scaled), the final distance and heading, and each
one's relative difference from the 0.5 ms run. The Stribeck factor is lagged by one step, so this is where a
step-size error of the law would show.

Run: .venv/bin/python benchmarks/coulomb_step_size.py [--docs]     (about a minute on 2 cores)
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor

from biobot_cosim.paths import CHECKOUT_DIR, PAPER_SCENARIOS

STEPS = {2e-3: (3, 42), 1e-3: (6, 84), 5e-4: (12, 168)}  # dt: (kinematics_every, mass_matrix_every)


def _run(condition: str, dt: float) -> dict:
    from biobot_cosim.cosim.checks import load_checked
    from biobot_cosim.cosim.orchestrator import CoSimulation

    k, m = STEPS[dt]
    sets = [
        'friction.law="coulomb"',
        "simulation.duration_s=20.0",
        f"simulation.dt_comm_s={dt!r}",
        f"simulation.dt_physics_s={dt!r}",
        f"simulation.kinematics_every={k}",
        f"simulation.mass_matrix_every={m}",
    ]
    with CoSimulation(load_checked(PAPER_SCENARIOS[condition], sets)) as cs:
        r = cs.run(keep_rows=False)
        return {
            "complete": r.complete,
            "distance_mm": r.metrics["distance_mm"],
            "heading": r.metrics["final_heading_deg"],
        }


def main(argv=None) -> int:
    from biobot_cosim.doc_blocks import publish

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--docs", action="store_true", help="write the table into docs/mechanics.md")
    args = ap.parse_args(argv)
    with ProcessPoolExecutor(2) as pool:
        jobs = {(c, dt): pool.submit(_run, c, dt) for c in ("VS", "VG") for dt in STEPS}
        got = {k: j.result() for k, j in jobs.items()}
    fine = min(STEPS)
    lines = [
        "| run | step (ms) | distance (mm) | vs 0.5 ms | final heading (deg) | vs 0.5 ms |",
        "|---|---|---|---|---|---|",
    ]
    for c in ("VS", "VG"):
        ref = got[(c, fine)]
        for dt in STEPS:
            r = got[(c, dt)]
            dh = f"{r['heading'] / ref['heading'] - 1:+.2%}" if c == "VG" else "-"
            lines.append(
                f"| {c} | {dt * 1e3:g} | {r['distance_mm']:.5f} | {r['distance_mm'] / ref['distance_mm'] - 1:+.3%} "
                f"| {r['heading']:.4f} | {dh} |"
            )
    doc = CHECKOUT_DIR / "docs" / "mechanics.md"
    publish({"coulomb step size": lines}, doc, "python benchmarks/coulomb_step_size.py --docs", args.docs)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
