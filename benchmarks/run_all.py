"""Runs the speed benchmarks and the error budget of the default steps (the budget's reference runs
take about 15 minutes the first time, and are reused after), and prints their figures."""

import runpy
import sys
from pathlib import Path

here = Path(__file__).parent
for name, argv in (
    ("bench_cell_fmu.py", []),
    ("bench_mechanics.py", []),
    ("bench_end_to_end.py", []),
    ("bench_memory.py", []),
    ("accuracy_budget.py", ["--default", "--candidates", ""]),
):
    print(f"== {name} {' '.join(argv)}", flush=True)
    sys.argv = [name, *argv]
    runpy.run_path(str(here / name), run_name="__main__")
