"""The lowest forward friction regularisation the implicit step handles: the four paper conditions
for 30 s at v_reg = 1e-4 .. 2e-4 m/s (the paper's value), each reported as complete or with the
time it stalled. docs/mechanics.md ("Friction regularisation limit") quotes the table.

Run: .venv/bin/python benchmarks/vreg_limit.py   (about a minute)
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor

from biobot_cosim.cosim.checks import load_checked
from biobot_cosim.cosim.orchestrator import CoSimulation
from biobot_cosim.paths import PAPER_SCENARIOS

V_REG = (1e-4, 1.25e-4, 1.5e-4, 1.75e-4, 2e-4)


def run(condition: str, v_reg: float) -> str:
    sc = load_checked(PAPER_SCENARIOS[condition], ["simulation.duration_s=30", f"friction.v_reg_m_s={v_reg}"])
    with CoSimulation(sc) as cs:
        result = cs.run()
    if result.complete:
        return "complete"
    return "stalled at t = " + result.message.split("(t = ")[1].split(" s")[0] + " s"


def main() -> None:
    with ProcessPoolExecutor(2) as pool:
        jobs = {(v, c): pool.submit(run, c, v) for v in V_REG for c in PAPER_SCENARIOS}
        print("| v_reg (m/s) | " + " | ".join(PAPER_SCENARIOS) + " |")
        print("|---|" + "---|" * len(PAPER_SCENARIOS))
        for v in V_REG:
            print(f"| {v:g} | " + " | ".join(jobs[(v, c)].result() for c in PAPER_SCENARIOS) + " |", flush=True)


if __name__ == "__main__":
    main()
