"""The project's exception hierarchy: every error a user can meet is one of these.

``BiobotError`` -> ``ScenarioError`` (bad scenario file: names file and key path),
``OutputError`` (a result folder that cannot be written or is in use: names the folder),
``FmuError`` (a missing, broken or non-conforming FMU, or an FMI call that failed: names the
FMU, instance, function and status), ``SimulationError`` (a failure during a run: names the
time, participant and the last values).
"""

from __future__ import annotations


class BiobotError(Exception):
    """Base class of all errors raised by biobot-cosim. ``exit_status``: what the command line exits
    with: 2, bad input (nothing started), or 1, work that started did not finish (a failed run, a
    study whose cluster was lost)."""

    exit_status = 2


class ScenarioError(BiobotError):
    """A scenario file is invalid. ``problems`` lists every problem found."""

    def __init__(self, problems: list[str] | str):
        self.problems = [problems] if isinstance(problems, str) else list(problems)
        super().__init__("\n".join(self.problems))


class OutputError(BiobotError):
    """A result folder cannot be used: it holds other results, is not writable, or is locked."""


class FmuError(BiobotError):
    """An FMU is missing, broken, does not meet the interface, or an FMI call failed."""

    def __init__(self, message: str, problems: list[str] | None = None):
        self.problems = list(problems or [])
        text = message if not self.problems else message + "\n" + "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(text)


class SimulationError(BiobotError):
    """A run failed at time ``t_s`` in ``participant``; ``last_values`` holds what was known."""

    exit_status = 1

    def __init__(
        self, message: str, t_s: float | None = None, participant: str | None = None, last_values: dict | None = None
    ):
        self.t_s = t_s
        self.participant = participant
        self.last_values = dict(last_values or {})
        where = []
        if t_s is not None:
            where.append(f"t = {t_s:.6g} s")
        if participant:
            where.append(participant)
        text = f"{message} ({', '.join(where)})" if where else message
        if self.last_values:
            text += "; last values: " + ", ".join(
                f"{k} = {v:.6g}" if isinstance(v, float) else f"{k} = {v}" for k, v in self.last_values.items()
            )
        super().__init__(text)
