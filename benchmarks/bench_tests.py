"""The quick test suite's time and where its CPU goes (issue 22: `make test` under 60 s on 2 cores).

Runs the suite as `make test` does (pytest-xdist, `-n auto --dist loadfile`, Python's bytecode cache
on) with a plugin that
measures each test's CPU seconds, its own and its child processes' (benchmarks/plugins/
cpu_per_test.py), and prints the wall time, the CPU the tests and the whole run took, the floor that
CPU sets on this many cores (CPU / cores: no distribution of the tests beats it), and the test files
and tests that take most.

Run: .venv/bin/python benchmarks/bench_tests.py [--top N]
"""

from __future__ import annotations

import argparse
import collections
import glob
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from biobot_cosim.paths import CHECKOUT_DIR


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--top", type=int, default=12, help="how many files and tests to list (default 12)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        env = {
            **os.environ,
            "BIOBOT_TEST_CPU_DIR": tmp,
            "PYTHONDONTWRITEBYTECODE": "",  # as make test runs it: Python's bytecode cache on
            "PYTHONPATH": os.pathsep.join(
                filter(None, [str(Path(__file__).parent / "plugins"), os.environ.get("PYTHONPATH")])
            ),
        }
        cmd = [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-n",
            "auto",
            "--dist",
            "loadfile",
            "-p",
            "cpu_per_test",
            "-p",
            "no:cacheprovider",
        ]
        t0 = time.perf_counter()
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        p = subprocess.run(cmd, cwd=CHECKOUT_DIR, env=env, capture_output=True, text=True)
        wall_s = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        per_test: collections.Counter = collections.Counter()
        for f in glob.glob(os.path.join(tmp, "cpu-*.json")):
            per_test.update(json.loads(Path(f).read_text()))
    if p.returncode != 0:
        print(p.stdout[-3000:], p.stderr[-2000:])
        sys.exit(f"the test suite failed (exit {p.returncode})")
    total_cpu_s = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    cores = os.cpu_count() or 1
    tests_cpu_s = sum(per_test.values())
    per_file: collections.Counter = collections.Counter()
    for nodeid, s in per_test.items():
        per_file[nodeid.split("::")[0]] += s
    print(f"{p.stdout.strip().splitlines()[-1]}  ({cores} cores)")
    print(f"  {'wall, whole command':<52} {wall_s:7.1f} s   goal 60 s {'met' if wall_s <= 60 else 'NOT met'}")
    print(f"  {'CPU, whole command (every process)':<52} {total_cpu_s:7.1f} s")
    print(f"  {'CPU in the tests themselves':<52} {tests_cpu_s:7.1f} s")
    print(f"  {'the rest: start-up, collection on every worker':<52} {total_cpu_s - tests_cpu_s:7.1f} s")
    print(f"  {'floor: whole CPU / cores':<52} {total_cpu_s / cores:7.1f} s")
    print(f"the {args.top} test files that take most CPU:")
    for name, s in per_file.most_common(args.top):
        print(f"  {name:<52} {s:7.1f} s")
    print(f"the {args.top} tests that take most CPU:")
    for name, s in per_test.most_common(args.top):
        print(f"  {name[:100]:<100} {s:6.1f} s")


if __name__ == "__main__":
    main()
