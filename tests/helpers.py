"""Helpers the tests share (not fixtures): code run in a child process."""

from __future__ import annotations

from biobot_cosim.system.isolation import in_child_process  # noqa: F401 - the tests' import of it

# in_child_process: for code that loads FMUs made by pythonfmu or pythonfmu3, whose binaries crash now
# and then while a process exits (status 134), after all the work is done; the child leaves with
# os._exit, which keeps that out of the test session.


GRID_STUDY = """
name = "{name}"
scenarios = {scenarios}
duration_s = {duration_s!r}
plots = ["speed_um_s"]
{extra}
[design]
kind = "grid"

[[design.variables]]
name = "T_ref_kPa"
key = "cell.parameters.T_ref"
values = {values}
"""


def grid_study_text(name: str, values: str, scenarios: str = '["paper:VS"]', duration_s: float = 0.6, extra: str = ""):
    """A one-variable grid study over T_ref (the study tests' shared file; ``values`` and ``scenarios`` in TOML)."""
    return GRID_STUDY.format(name=name, values=values, scenarios=scenarios, duration_s=duration_s, extra=extra)
