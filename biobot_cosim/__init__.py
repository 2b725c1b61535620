"""biobot-cosim: FMI co-simulation of cardiomyocyte-driven biohybrid microrobots.

The Python API, for scripts and notebooks:

    import biobot_cosim as bc

    vs = bc.run("paper:VS", duration_s=6.5)          # in memory; output="folder" writes a result folder
    vs.metrics["speed_um_s"], vs.timeseries           # a dict; a DataFrame indexed by t_s [s]
    hot = bc.run(bc.load_scenario("paper:VS").with_({"cell.parameters.T_ref": 12.0}), duration_s=6.5)
    bc.compare(vs, hot=hot)                           # beside the paper's values
    table = bc.study("studies/smoke.toml", workers=1)   # the study table, a DataFrame

Every error a user can meet is a ``BiobotError``: ``ScenarioError`` (bad scenario or ``set``, with
the command line's message), ``OutputError``, ``FmuError``, ``SimulationError``. The command line,
``biobot-cosim``, is a client of this API. ``examples/quickstart.ipynb`` walks through it.
"""

__docformat__ = "google"

from .version import __version__  # the one source of the version (biobot_cosim/version.py)

# The Python API (biobot_cosim.api), imported on first use: `import biobot_cosim` and `biobot-cosim
# --help` stay fast (no NumPy, numba, PyBullet or pandas until a name below is used).
__all__ = [
    "run",
    "load",
    "Result",
    "load_scenario",
    "Scenario",
    "study",
    "compare",
    "BiobotError",
    "ScenarioError",
    "OutputError",
    "FmuError",
    "SimulationError",
    "ClusterError",
    "StudyInterrupted",
    "__version__",
]
_ERRORS = ("BiobotError", "ScenarioError", "OutputError", "FmuError", "SimulationError")


def __getattr__(name: str):
    if name in _ERRORS:
        from . import errors as source
    elif name in __all__:
        from . import api as source
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = globals()[name] = getattr(source, name)  # kept: the next use is a plain lookup
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
