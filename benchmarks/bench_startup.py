"""Start-up: what a command costs before and around its run, whole process, best of five.

Prints each figure beside its goal (issue 22, on the 2-core machine): `check` of one file
<= 0.3 s, a 0.01 s run <= 0.6 s, the 60 s VS command <= its run + 0.5 s, and a rerun of a finished
study with nothing left to run < 2 s (no cluster is started). Then the same short run with numba's
cached code instead of the AOT module (what ``biobot-cosim compile`` saves), where a 0.01 s run's
time goes (the imports, the set-up: PyBullet and the FMUs, the run itself), and the largest imports
of ``check`` (``python -X importtime``).

Run: .venv/bin/python benchmarks/bench_startup.py
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from biobot_cosim.paths import CHECKOUT_DIR, PAPER_SCENARIOS

CLI = [sys.executable, "-m", "biobot_cosim"]
VS = str(PAPER_SCENARIOS["VS"])


# Python's default: compiled modules cached as .pyc (a container may set PYTHONDONTWRITEBYTECODE; where no
# process ever wrote them, every process compiles the package from source: about 0.05 s more)
DEFAULT_ENV = {"PYTHONDONTWRITEBYTECODE": ""}


def _env(extra: dict | None = None) -> dict:
    return {**os.environ, **DEFAULT_ENV, **(extra or {})}


def wall(cmd: list[str], n: int = 5, env: dict | None = None) -> float:
    """Best wall time of ``n`` runs of ``cmd`` (whole process; ``env`` added to the environment), after
    one that fills Python's bytecode cache."""
    env = _env(env)
    subprocess.run(cmd, check=True, capture_output=True, cwd=CHECKOUT_DIR, env=env)
    best = float("inf")
    for _ in range(n):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, cwd=CHECKOUT_DIR, env=env)
        best = min(best, time.perf_counter() - t0)
    return best


def largest_imports(cmd: list[str], top: int = 8) -> list[tuple[str, float]]:
    """The top-level imports that cost most (cumulative ms), from ``python -X importtime``."""
    p = subprocess.run(
        [sys.executable, "-X", "importtime", *cmd[1:]], capture_output=True, text=True, cwd=CHECKOUT_DIR, env=_env()
    )
    rows = []
    for line in p.stderr.splitlines():
        m = re.match(r"import time:\s+\d+ \|\s+(\d+) \|( *)(\S+)", line)
        if m and len(m.group(2)) <= 2:  # the modules the command imports itself (and their first level)
            rows.append((m.group(3), int(m.group(1)) / 1e3))
    return sorted(rows, key=lambda r: -r[1])[:top]


def split_of_a_short_run() -> dict:
    """In one process: the imports, the set-up (PyBullet, the URDF, the FMUs), the run."""
    code = f"""
import json, time
t0 = time.perf_counter()
from biobot_cosim.cosim.checks import load_checked
from biobot_cosim.cosim.orchestrator import CoSimulation
t1 = time.perf_counter()
sc = load_checked({VS!r}, ["simulation.duration_s=0.01"])
t2 = time.perf_counter()
cs = CoSimulation(sc)
t3 = time.perf_counter()
r = cs.run(keep_rows=False)
t4 = time.perf_counter()
cs.close()
print(json.dumps(dict(imports_s=t1 - t0, scenario_s=t2 - t1, set_up_s=t3 - t2, run_s=t4 - t3)))
"""
    best = None
    for _ in range(3):
        p = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=CHECKOUT_DIR, env=_env()
        )
        d = json.loads(p.stdout.strip().splitlines()[-1])
        if best is None or sum(d.values()) < sum(best.values()):
            best = d
    return best


def row(name: str, value_s: float, goal: str, ok: bool) -> None:
    print(f"  {name:<44} {value_s:7.2f} s   goal {goal:<22} {'met' if ok else 'NOT met'}")


def main() -> None:
    print(f"start-up, whole process, best of 5 ({os.cpu_count()} cores; Python's bytecode cache on, its default):")
    help_s = wall([*CLI, "--help"])
    row("biobot-cosim --help", help_s, "well under 1 s", help_s < 0.5)
    check_s = wall([*CLI, "check", VS])
    row("biobot-cosim check paper/VS.toml", check_s, "<= 0.3 s", check_s <= 0.3)
    with tempfile.TemporaryDirectory() as tmp:
        short = [*CLI, "run", VS, "--set", "simulation.duration_s=0.01", "-o", tmp, "--overwrite", "-q"]
        short_s = wall(short)
        row("run paper/VS.toml, 0.01 s", short_s, "<= 0.6 s", short_s <= 0.6)
        full = [*CLI, "run", VS, "-o", tmp, "--overwrite", "-q"]
        best_cmd, best_run = float("inf"), float("inf")
        for _ in range(3):
            t0 = time.perf_counter()
            subprocess.run(full, check=True, capture_output=True, cwd=CHECKOUT_DIR, env=_env())
            best_cmd = min(best_cmd, time.perf_counter() - t0)
            meta = json.loads((Path(tmp) / "VS" / "metadata.json").read_text())
            best_run = min(best_run, meta["timings_s"]["wall_s"])
        row(
            "run paper/VS.toml, 60 s: the command",
            best_cmd,
            f"<= run + 0.5 = {best_run + 0.5:.2f} s",
            best_cmd <= best_run + 0.5,
        )
        print(f"  {'  of which the run itself (metadata wall_s)':<44} {best_run:7.2f} s")
        study = [*CLI, "study", str(CHECKOUT_DIR / "studies" / "smoke.toml"), "-o", str(Path(tmp) / "smoke")]
        subprocess.run([*study, "--workers", "2"], check=True, capture_output=True, cwd=CHECKOUT_DIR, env=_env())
        rerun_s = wall(study, 3)
        row("study smoke.toml again, nothing left to run", rerun_s, "< 2 s, no cluster", rerun_s < 2.0)
    from biobot_cosim.cosim.kernels import aot_in_use

    used = aot_in_use()["aot"]
    print(f"  the kernels ahead of time (biobot-cosim compile): {sum(used.values())} of {len(used)} in use")
    with tempfile.TemporaryDirectory() as tmp:
        short = [*CLI, "run", VS, "--set", "simulation.duration_s=0.01", "-o", tmp, "--overwrite", "-q"]
        jit_s = wall(short, env={"BIOBOT_COSIM_AOT": "0"})
    print(f"  {'the 0.01 s run with numba (BIOBOT_COSIM_AOT=0)':<44} {jit_s:7.2f} s   (numba from its cache)")
    print("a 0.01 s run in one process, best of 3:")
    for k, v in split_of_a_short_run().items():
        print(f"  {k:<44} {v:7.3f} s")
    print("the largest imports of `check` (cumulative):")
    for name, ms in largest_imports([*CLI, "check", VS]):
        print(f"  {name:<44} {ms:7.0f} ms")


if __name__ == "__main__":
    main()
