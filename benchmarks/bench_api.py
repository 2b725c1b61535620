"""The 60 s VS run through the Python API against the same run on the command line, each a fresh
process (start-up, the checks, the run and its results): ``biobot-cosim run`` into a folder, and
``bc.run`` in memory and into a folder. Best of three each, interleaved (the machine is shared).

Goal (issue 21): the API takes no longer than the command line (within 5 %, the noise of this
machine), in memory or into a folder.

Run: .venv/bin/python benchmarks/bench_api.py
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

from biobot_cosim.paths import PAPER_SCENARIOS

VS = str(PAPER_SCENARIOS["VS"])
ROUNDS = 3
SLACK = 1.05  # the noise of a shared machine between two equal runs


def timed(argv: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, capture_output=True)
    return time.perf_counter() - t0


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        api = "import sys, biobot_cosim as bc; r = bc.run(sys.argv[1], output=sys.argv[2] or None, overwrite=True); "
        api += "assert r.complete, r.message; print(r.metrics['speed_um_s'])"
        commands = {
            "command line (biobot-cosim run -o)": [sys.executable, "-m", "biobot_cosim", "run", VS, "-o", tmp, "-q"],
            "API, in memory (bc.run)": [sys.executable, "-c", api, VS, ""],
            "API, into a folder (bc.run(output=))": [sys.executable, "-c", api, VS, str(Path(tmp) / "api")],
        }
        commands["command line (biobot-cosim run -o)"].append("--overwrite")
        for argv in commands.values():  # once each, unmeasured: the compiled code's cache, the files' pages
            timed(argv)
        best = dict.fromkeys(commands, float("inf"))
        for _ in range(ROUNDS):
            for name, argv in commands.items():
                best[name] = min(best[name], timed(argv))
    cli = best["command line (biobot-cosim run -o)"]
    ok = True
    print(f"VS, 60 s simulated, a fresh process each, best of {ROUNDS}:")
    for name, wall in best.items():
        line = f"  {name:40s} {wall:6.2f} s"
        if name.startswith("API"):
            line += f"  ({wall / cli:.2f} x the command line's)"
            ok &= wall <= SLACK * cli
        print(line)
    print(f"goal: the API within {SLACK:.2f} x the command line: {'met' if ok else 'NOT met'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
