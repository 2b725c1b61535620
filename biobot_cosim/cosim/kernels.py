"""The compiled kernels made ready at set-up (``biobot-cosim compile``): the AOT module of the
functions every step calls (compiled.py), numba's cache of the others, and a check in a fresh
process that the AOT module is the one it uses."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

# a run of paper VS in a fresh process: what it used and imported, and where the robot ended
PROBE = """
import json, sys
from biobot_cosim import compiled
from biobot_cosim.cosim.checks import load_checked
from biobot_cosim.cosim.orchestrator import CoSimulation
from biobot_cosim.paths import PAPER_SCENARIOS
with CoSimulation(load_checked(PAPER_SCENARIOS["VS"], ["simulation.duration_s=%r"])) as cs:
    ok = cs.run(keep_rows=False).complete
    row = cs.recorder.row(cs)  # the recorded row's kernel too (a run that keeps no rows builds none)
    q = [float(v) for v in cs.mech.q]
imported = sorted(m for m in ("numba", "scipy") if m in sys.modules)
print(json.dumps({"complete": ok, "aot": compiled.aot_functions(), "imported": imported, "q": q, "row": row.tolist()}))
"""


def aot_in_use(duration_s: float = 0.01, env: dict | None = None, before: str = "") -> dict:
    """In a fresh process (``env`` added to its environment, the code ``before`` run first), a VS run
    of ``duration_s``: {"complete", "aot": function -> its AOT version used, "imported": which of numba
    and SciPy it imported, "q": the robot's coordinates at the end, "row": its recorded row then}."""
    p = subprocess.run(
        [sys.executable, "-c", before + PROBE % duration_s],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, **(env or {})},
    )
    return json.loads(p.stdout.strip().splitlines()[-1])


def compile_kernels(force: bool = False) -> dict:
    """Build the AOT module (unless built from these sources already, or ``force``), fill numba's cache
    with the mechanics and coupling (what a process uses where the AOT module is stale or cannot be
    built) and with the rest (the planar reference, the force laws on arrays), and check the module
    in a fresh process. Returns its folder, whether it was built now,
    why it cannot be built (or None), the seconds taken and the check's findings."""
    from .. import compiled
    from ..paths import PAPER_SCENARIOS
    from .checks import load_checked
    from .orchestrator import CoSimulation  # imports every module whose functions carry an AOT signature

    t0 = time.perf_counter()
    unavailable = None
    try:
        built = compiled.build_ahead_of_time(force=force)
    except Exception as e:  # no numba.pycc, no C compiler: numba's cache serves, as before
        built, unavailable = None, f"{type(e).__name__}: {str(e).strip().splitlines()[-1] if str(e).strip() else e!r}"
    compiled.use_numba()
    with CoSimulation(load_checked(PAPER_SCENARIOS["VS"], ["simulation.duration_s=0.01"])) as cs:
        complete = cs.run(keep_rows=True).complete  # numba's versions (the recorded row's too), into its cache
    # and the compiled code no run uses: the planar reference model and the force laws on arrays (the
    # tests and benchmarks; about 11 s to compile from nothing, 1 s once cached)
    from ..mechanics import force_laws, planar_reference

    planar_reference.static_leg_forces(settle_s=0.01)
    force_laws.forward_friction_with_slope(0.0, 1.0, 0.5, 0.4, 0.6, 0.5, 1e-3, 1e-4, 0.0)
    force_laws.lateral_friction_with_slope(0.0, 1.0, 0.5, 1e-4, 0.0)
    force_laws.normal_force_with_slope(0.0, 0.0, 1.0, 0.1, 0.0, 0.0)
    probe = aot_in_use()
    return {
        "folder": compiled.aot_dir(),
        "built": built is not None,
        "unavailable": unavailable,
        "seconds": time.perf_counter() - t0,
        "complete": complete and probe["complete"],
        "aot": probe["aot"],
        "numba_imported": "numba" in probe["imported"],
    }
