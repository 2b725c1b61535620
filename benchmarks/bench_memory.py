"""Peak memory of `biobot-cosim run` against the simulated duration (issue 18: 239 MB at 60 s and
375 MB at 600 s before the metrics were streamed). Each run is a process of its own; its peak
resident set (ru_maxrss) is printed beside the goal: memory must not grow with the run's length
(at most +10 % from 60 s to 600 s).

    .venv/bin/python benchmarks/bench_memory.py [--durations 60 600 3600] [--scenario FILE --set KEY=VALUE ...]

(issue 30: the designed robot over 1 h, its stop at the target off:
``--scenario scenarios/navigate/designed.toml --set simulation.stop_at_target=false --durations 60 3600``)
"""

import argparse
import subprocess
import sys
import tempfile

CHILD = """
import resource, sys
from biobot_cosim.cli import main
extra = [a for s in sys.argv[4:] for a in ("--set", s)]
code = main(["run", sys.argv[3], "-o", sys.argv[1], "--set", f"simulation.duration_s={sys.argv[2]}", *extra])
print("maxrss_kB", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, "code", code, flush=True)
"""


def peak_mb(duration_s: float, scenario: str = "scenarios/paper/VS.toml", sets: list[str] | None = None) -> float:
    with tempfile.TemporaryDirectory() as out:
        proc = subprocess.run(
            [sys.executable, "-c", CHILD, out, repr(duration_s), scenario, *(sets or [])],
            capture_output=True,
            text=True,
            check=True,
        )
    line = next(x for x in proc.stdout.splitlines() if x.startswith("maxrss_kB"))
    return int(line.split()[1]) / 1024


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--durations", type=float, nargs="+", default=[60.0, 600.0])
    parser.add_argument("--scenario", default="scenarios/paper/VS.toml")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    peaks = {d: peak_mb(d, args.scenario, args.set) for d in args.durations}
    base = peaks[args.durations[0]]
    for d, mb in peaks.items():
        change = f"{100 * (mb / base - 1):+.1f} % against {args.durations[0]:g} s"
        print(f"{args.scenario} {d:g} s: peak RSS {mb:.0f} MB ({change})")
    growth = max(peaks.values()) / base - 1
    print(f"growth {100 * growth:+.1f} % (goal: at most +10 %): {'met' if growth <= 0.10 else 'MISSED'}")


if __name__ == "__main__":
    main()
