"""The public Python API, re-exported from the package's top level (``import biobot_cosim as bc``):
``run``, ``load``, ``Result``, ``load_scenario``, ``Scenario``, ``study`` and ``compare`` (and the errors a
study adds, ``ClusterError`` and ``StudyInterrupted``). The command
line is its client: ``biobot-cosim run`` takes ``execute``, the path ``run`` takes.

Each name is imported on first use, so that ``import biobot_cosim`` stays light."""

from __future__ import annotations

import importlib

_WHERE = {
    "run": "runs",
    "load_scenario": "runs",
    "execute": "runs",
    "scenario_file": "runs",
    "load": "results",
    "Result": "results",
    "compare": "compare",
    "study": "studies",
}

__all__ = ["run", "load", "Result", "load_scenario", "Scenario", "study", "compare", "ClusterError", "StudyInterrupted"]


def __getattr__(name: str):
    if name == "Scenario":
        from ..cosim.scenario import Scenario

        return Scenario
    if name == "ClusterError":  # what bc.study raises besides the scenario's errors
        from ..studies.cluster import ClusterError

        return ClusterError
    if name == "StudyInterrupted":
        from ..studies.runner import StudyInterrupted

        return StudyInterrupted
    if name in _WHERE:
        value = globals()[name] = getattr(importlib.import_module(f"{__name__}.{_WHERE[name]}"), name)
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *_WHERE, "Scenario", "ClusterError", "StudyInterrupted"})
