"""The same system in two masters, on the same machine in one run: the native orchestrator in Jacobi
mode (torque held, physics step = communication step = 2 ms) against libcosim running the SSP
package ``export-ssp`` writes (8 C cell FMUs + the pythonfmu mechanics FMU). Per master: microseconds
per communication step and the wall time of the 60 s VS run (the stepping alone; best of
``--repeat``), and the start-up apart (loading the FMUs, building the PyBullet world, the compiled
code from its cache, libcosim's initialisation and first step).

Goal (issue 19): native at least 3x faster than libcosim.

Run: .venv/bin/python benchmarks/bench_interop.py [--duration 60] [--repeat 2]
"""

from __future__ import annotations

import argparse
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from biobot_cosim.cosim.checks import load_checked
from biobot_cosim.cosim.orchestrator import CoSimulation
from biobot_cosim.paths import PAPER_SCENARIOS
from biobot_cosim.system.build import build_mechanics_fmu
from biobot_cosim.system.interop import matching_overrides, run_libcosim
from biobot_cosim.system.ssp import export_ssp


def native(sc) -> tuple[float, float]:
    """(start-up, stepping) wall seconds of one native run."""
    t0 = time.perf_counter()
    with CoSimulation(sc) as cs:
        t1 = time.perf_counter()
        r = cs.run(keep_rows=False)
    assert r.complete, r.message
    return t1 - t0, r.timings_s["wall_s"]


COLD_NATIVE = """
import time, sys
t0 = time.perf_counter()
from biobot_cosim.cosim.checks import load_checked
from biobot_cosim.cosim.orchestrator import CoSimulation
sc = load_checked(sys.argv[1], sys.argv[2:])
with CoSimulation(sc) as cs:
    cs.sample(0)
    cs.step()
print(time.perf_counter() - t0)
"""
COLD_LIBCOSIM = """
import time, sys, os
t0 = time.perf_counter()
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
log_output_level(CosimLogLevel.ERROR)
ex = CosimExecution.from_ssp_file(sys.argv[1], step_size=2000000)
ex.step()
print(time.perf_counter() - t0, flush=True)
os._exit(0)
"""


def cold(script: str, *args: str) -> float:
    """Seconds from a fresh interpreter to the first step done (imports, FMUs, compiled code from its cache)."""
    r = subprocess.run([sys.executable, "-c", script, *args], capture_output=True, text=True, check=True)
    return float(r.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    build_mechanics_fmu()
    vs = PAPER_SCENARIOS["VS"]
    sc = load_checked(vs, matching_overrides(load_checked(vs), args.duration))
    n = sc.simulation.n_comm
    with tempfile.TemporaryDirectory() as tmp:
        ssp = Path(tmp) / "VS.ssp"
        export = export_ssp(sc, ssp)
        nat = [native(sc) for _ in range(args.repeat)]
        lib = [run_libcosim(ssp, sc.simulation.dt_comm_s, n, export, observe=False) for _ in range(args.repeat)]
        cold_native = cold(COLD_NATIVE, str(vs), *matching_overrides(load_checked(vs), 0.01))
        cold_lib = cold(COLD_LIBCOSIM, str(ssp))
    rows = [
        ("native Jacobi", min(s for _, s in nat), min(u for u, _ in nat)),
        ("libcosim (SSP)", min(t.wall_s for t in lib), min(t.startup_s for t in lib)),
    ]
    print(
        f"VS, {args.duration:g} s simulated, {n} communication steps of 2 ms; {platform.node()}, best of {args.repeat}"
    )
    print()
    print("| master | us per step | run (stepping) [s] | start-up [s] |")
    print("|---|---|---|---|")
    for name, wall, startup in rows:
        print(f"| {name} | {wall / n * 1e6:.0f} | {wall:.2f} | {startup:.2f} |")
    ratio = rows[1][1] / rows[0][1]
    print()
    print(f"start-up from a fresh process to the first step: native {cold_native:.2f} s, libcosim {cold_lib:.2f} s")
    print(f"native is {ratio:.1f}x faster than libcosim per step (goal >= 3x): {'met' if ratio >= 3 else 'NOT met'}")


if __name__ == "__main__":
    main()
