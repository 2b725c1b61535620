"""End-to-end wall time of the 60 s VS scenario alone, split into the eight FMUs, the mechanics
and the orchestration. Target: 30 s; the four conditions with --jobs 2 (`make paper`):
60 s.

Run: .venv/bin/python benchmarks/bench_end_to_end.py
"""

from biobot_cosim.cosim import scenario
from biobot_cosim.cosim.orchestrator import CoSimulation
from biobot_cosim.paths import PAPER_SCENARIOS


def main() -> None:
    sc = scenario.load(PAPER_SCENARIOS["VS"])
    with CoSimulation(sc) as cs:
        r = cs.run()
    t = r.timings_s
    print(
        f"VS 60 s ({r.message}): wall {t['wall_s']:.1f} s = FMUs {t['fmu_s']:.1f} s + mechanics "
        f"{t['mechanics_s']:.1f} s + orchestration {t['orchestration_s']:.1f} s; target 30 s"
    )


if __name__ == "__main__":
    main()
