"""Time-triggered changes of the environment and the controller (``[[events]]`` in a scenario):
at t_s, ``set`` = value. The queue hands each due event to a callback once, in time order, and
keeps a record of those applied (for the run's metadata)."""

from __future__ import annotations

from collections.abc import Callable, Sequence

from .schema import Event


class EventQueue:
    """The scenario's events, in time order.

    ``applied``: one dict per event applied so far, in the order applied, ready for JSON:
    ``t_s`` (the event's time), ``applied_at_s`` (the communication point that applied it: the
    first at or after t_s), ``section``, ``key``, ``value``. An event whose callback raised is
    not in it.
    """

    def __init__(self, events: Sequence[Event]):
        self._pending = sorted(events, key=lambda e: e.t_s)
        self.applied: list[dict] = []

    def due(self, t_s: float) -> bool:
        """Is an event due at or before t_s? (A communication point asks; most have none.)"""
        return bool(self._pending) and self._pending[0].t_s <= t_s + 1e-12

    def apply_due(self, t_s: float, apply: Callable[[str, str, object], None]) -> None:
        """Call ``apply(section, key, value)`` for every event due at or before t_s."""
        while self.due(t_s):
            ev = self._pending.pop(0)
            section, key = ev.set.split(".")
            apply(section, key, ev.value)
            self.applied.append({"t_s": ev.t_s, "applied_at_s": t_s, "section": section, "key": key, "value": ev.value})
