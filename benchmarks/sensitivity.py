"""Sensitivity of the headline metrics to the values the paper leaves open or contradicts.

Each variant changes one scenario key; AS and VS run for DURATION_S (speed over t > 5 s), and the
gradient pair AG/VG (heading at the end) for the gamma_exp variants. Prints VS and AS speed, their
ratio (paper 4.35) and, where run, the VG/AG heading ratio (paper 2.91). Two runs at a time.

Run: .venv/bin/python benchmarks/sensitivity.py [duration_s]   (about 3 minutes at 20 s)
"""

from __future__ import annotations

import sys
from concurrent.futures import ProcessPoolExecutor

from biobot_cosim.cosim import scenario
from biobot_cosim.cosim.orchestrator import CoSimulation
from biobot_cosim.paths import PAPER_SCENARIOS

VARIANTS = {
    "defaults": [],
    "gamma_exp = 1": ["cell.parameters.gamma_exp=1"],
    "gamma_exp = 0.5": ["cell.parameters.gamma_exp=0.5"],
    "stop at 0.03 rad": ["robot.stop_angle_rad=0.03"],
    "no stop": ["robot.stop_angle_rad=3.0"],
    "supports 10 um up": ["robot.support_clearance_m=10e-6"],
    "supports 20 um up (idle)": ["robot.support_clearance_m=20e-6"],
    "joint damping 0.05 k": ["robot.joint_damping_N_m_s_rad=2.29e-7"],
    "atrial Table 4 kinetics": ['cell.preset="atrial"'],
    "corner legs on the inner segments": ['robot.corner_leg_attachment="inner"'],
    "the earlier defaults": [
        "cell.parameters.gamma_exp=1",
        'robot.corner_leg_attachment="inner"',
        "robot.support_clearance_m=20e-6",
        'cell.preset="atrial"',
    ],
}
GRADIENT_VARIANTS = (
    "defaults",
    "gamma_exp = 1",
    "supports 20 um up (idle)",
    "corner legs on the inner segments",
    "the earlier defaults",
)


def run(condition: str, variant: str, duration_s: float):
    sets = list(VARIANTS[variant])
    if condition.startswith("V"):  # a ventricular run has no atrial kinetics to change
        sets = [x for x in sets if not x.startswith("cell.preset")]
    sc = scenario.load(PAPER_SCENARIOS[condition], [f"simulation.duration_s={duration_s}"] + sets)
    with CoSimulation(sc) as cs:
        r = cs.run()
        m = r.metrics
    return condition, variant, m["speed_um_s"], m["final_heading_deg"], r.message


def main(duration_s: float = 20.0) -> None:
    jobs = [(c, v) for v in VARIANTS for c in ("AS", "VS")]
    jobs += [(c, v) for v in GRADIENT_VARIANTS for c in ("AG", "VG")]
    with ProcessPoolExecutor(max_workers=2) as pool:
        out = list(pool.map(run, *zip(*jobs, strict=True), [duration_s] * len(jobs)))
    res = {(c, v): (s, h, msg) for c, v, s, h, msg in out}
    print(
        f"{duration_s:g} s runs; speed over t > 5 s; paper: AS 10.05, VS 43.73 um/s, ratio 4.35; "
        "heading ratio VG/AG 2.91"
    )
    for v in VARIANTS:
        a, vs = res[("AS", v)][0], res[("VS", v)][0]
        line = f"{v:34s} AS {a:6.2f} um/s  VS {vs:6.2f} um/s  VS/AS {vs / a:5.2f}"
        if ("AG", v) in res:
            hg, hv = res[("AG", v)][1], res[("VG", v)][1]
            line += f"  heading AG {hg:5.2f} VG {hv:5.2f} deg, VG/AG {hv / hg:5.2f}"
        bad = [f"{c}: {res[(c, v)][2]}" for c in ("AS", "VS") if res[(c, v)][2] != "complete"]
        print(line + ("  " + "; ".join(bad) if bad else ""), flush=True)


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 20.0)
