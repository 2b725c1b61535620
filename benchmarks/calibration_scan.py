"""Which values of the paper's open (and one given) parameters come near the paper's results?

A grid over the corner legs' attachment (not given), the friction regularisation speed v_reg
(given by the paper as 2e-4 m/s), gamma_exp (not given), the support clearance (not given) and
the atrial kinetics (Table 4 or Table 7). Each
point runs AS and VS for DURATION_S and reports their speeds (t > 5 s), the ratio, and the worst
relative miss against the paper's AS 10.05 um/s, VS 43.73 um/s and VS/AS 4.35. The answer to
"can the open values alone close the gap" is the best row with v_reg = 2e-4.

Run: .venv/bin/python benchmarks/calibration_scan.py [duration_s]   (about 5 minutes at 12 s)
"""

from __future__ import annotations

import itertools
import sys
from concurrent.futures import ProcessPoolExecutor

from biobot_cosim.cosim import scenario
from biobot_cosim.cosim.orchestrator import CoSimulation
from biobot_cosim.paths import PAPER_SCENARIOS

PAPER_AS_UM_S, PAPER_VS_UM_S = 10.05, 43.73
ATTACHMENT = ("inner", "outer")
V_REG_M_S = (2e-4, 2e-5)
GAMMA_EXP = (0.0, 1.0, 2.0)
SUPPORT_CLEARANCE_M = (5e-6, 20e-6)
ATRIAL_PRESETS = ("atrial", "atrial_table7")


def speed(condition: str, sets: tuple[str, ...], duration_s: float) -> float:
    sc = scenario.load(PAPER_SCENARIOS[condition], [f"simulation.duration_s={duration_s}", *sets])
    with CoSimulation(sc) as cs:
        r = cs.run()
        return r.metrics["speed_um_s"]


def main(duration_s: float = 12.0) -> None:
    common = [
        (
            f'robot.corner_leg_attachment="{a}"',
            f"friction.v_reg_m_s={v}",
            f"cell.parameters.gamma_exp={g}",
            f"robot.support_clearance_m={c}",
        )
        for a, v, g, c in itertools.product(ATTACHMENT, V_REG_M_S, GAMMA_EXP, SUPPORT_CLEARANCE_M)
    ]
    jobs = [("VS", s) for s in common]
    jobs += [("AS", (*s, f'cell.preset="{p}"')) for s in common for p in ATRIAL_PRESETS]
    with ProcessPoolExecutor(max_workers=2) as pool:
        speeds = dict(zip(jobs, pool.map(speed, *zip(*jobs, strict=True), [duration_s] * len(jobs)), strict=True))
    rows = []
    for s in common:
        vs = speeds[("VS", s)]
        for p in ATRIAL_PRESETS:
            a = speeds[("AS", (*s, f'cell.preset="{p}"'))]
            miss = max(abs(a / PAPER_AS_UM_S - 1), abs(vs / PAPER_VS_UM_S - 1), abs(vs / a / 4.35 - 1))
            rows.append((miss, [x.split("=")[1].strip('"') for x in s], p, a, vs))
    print(f"{duration_s:g} s runs, speeds over t > 5 s; paper AS 10.05, VS 43.73 um/s, VS/AS 4.35")
    print("| legs | v_reg (m/s) | gamma_exp | supports (m) | atrial | AS (um/s) | VS (um/s) | VS/AS | worst miss |")
    print("|---|---|---|---|---|---|---|---|---|")
    for miss, (at, v, g, c), p, a, vs in sorted(rows, key=lambda r: r[0]):
        print(f"| {at} | {v} | {g} | {c} | {p} | {a:.2f} | {vs:.2f} | {vs / a:.2f} | {100 * miss:.0f} % |", flush=True)


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 12.0)
