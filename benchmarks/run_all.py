"""Runs every benchmark and prints its figures."""

import runpy
from pathlib import Path

here = Path(__file__).parent
for name in ("bench_cell_fmu.py", "bench_mechanics.py", "bench_end_to_end.py"):
    print(f"== {name}")
    runpy.run_path(str(here / name), run_name="__main__")
