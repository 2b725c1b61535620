"""The compiled kernels made ready at set-up (``biobot-cosim compile``): the AOT module of the
functions every step calls (compiled.py), numba's cache of the others, and a check in a fresh
process that the AOT module is the one it uses."""

from __future__ import annotations

import json
import subprocess
import sys
import time

# the modules whose functions carry an AOT signature (the build compiles what is imported)
AOT_MODULES = (
    "biobot_cosim.mechanics.implicit_step",
    "biobot_cosim.mechanics.leg_kinematics",
    "biobot_cosim.cosim.coupling",
)

_PROBE = """
import json, sys
from biobot_cosim import compiled
from biobot_cosim.cosim.coupling import load_checked
from biobot_cosim.cosim.orchestrator import CoSimulation
from biobot_cosim.paths import PAPER_SCENARIOS
with CoSimulation(load_checked(PAPER_SCENARIOS["VS"], ["simulation.duration_s=0.01"])) as cs:
    ok = cs.run(keep_rows=False).complete
print(json.dumps({"complete": ok, "aot": compiled.aot_functions(), "numba": "numba" in sys.modules}))
"""


def aot_in_use() -> dict:
    """In a fresh process, a 10 ms VS run: {"complete", "aot": function -> AOT version used, "numba": imported}."""
    p = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, check=True)
    return json.loads(p.stdout.strip().splitlines()[-1])


def compile_kernels(force: bool = False) -> dict:
    """Build the AOT module (unless built from these sources already, or ``force``), fill numba's cache
    with the mechanics and coupling (what a process uses where the AOT module is stale or cannot be
    built), and check the module in a fresh process. Returns its folder, whether it was built now,
    why it cannot be built (or None), the seconds taken and the check's findings."""
    import importlib

    from .. import compiled
    from ..paths import PAPER_SCENARIOS
    from .coupling import load_checked
    from .orchestrator import CoSimulation

    t0 = time.perf_counter()
    for name in AOT_MODULES:
        importlib.import_module(name)
    unavailable = None
    try:
        built = compiled.build_ahead_of_time(force=force)
    except ImportError as e:  # a numba without numba.pycc: numba's cache serves, as before
        built, unavailable = None, f"numba has no AOT compiler ({e})"
    compiled.use_numba()
    with CoSimulation(load_checked(PAPER_SCENARIOS["VS"], ["simulation.duration_s=0.01"])) as cs:
        complete = cs.run(keep_rows=False).complete  # numba's versions, into its cache
    probe = aot_in_use()
    return {
        "folder": compiled.aot_dir(),
        "built": built is not None,
        "unavailable": unavailable,
        "seconds": time.perf_counter() - t0,
        "complete": complete and probe["complete"],
        "aot": probe["aot"],
        "numba_imported": probe["numba"],
    }
