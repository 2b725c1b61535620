"""Pacing: the model's stimulus becomes the FMU's ``T_period``, ``phase_offset``, ``stim_duration`` and
``stim_level``; and the beat the import's runs take.

Takes the Myokit model and its protocol (an ``.mmt`` file's ``[[protocol]]``, or the stimulus hard-coded
in the equations, which is removed from them); gives the pacing (level, duration, period, in model time
units; None for a model that is not paced, ``find_pacing``) and, once the model is prepared, the beat
period in s that ``--period`` or the model gives, checked (``checked_period``).
"""

from __future__ import annotations

import math
from pathlib import Path

from .common import ImportFailure, Prepared

# the longest beat: the paper's runs last 60 s, and the metrics and films take the beat as their unit
MAX_PERIOD_S = 60.0


def find_pacing(model, protocol, path: Path, notes: list) -> dict | None:
    """The model's stimulus as pacing: its hard-coded stimulus (removed from the equations), or the
    protocol of an .mmt file; in model time units."""
    import myokit.lib.guess as guess

    embedded = guess.remove_embedded_protocol(model)
    if embedded is not None:
        protocol = embedded
        notes.append("the model's embedded stimulus became the FMU's pacing (T_period, phase_offset)")
    if model.binding("pace") is None:
        return None
    events = protocol.events() if protocol is not None else []
    if not events:
        raise ImportFailure(
            f"{path}: {model.binding('pace').qname()}: the model is paced (bind pace) but gives no stimulus "
            "(no protocol, no embedded stimulus)"
        )
    e = events[0]
    if not e.period():
        notes.append(f"the stimulus of {path.name} is not periodic: paced every 1 s unless --period says otherwise")
    return {"level": e.level(), "duration": e.duration(), "period": e.period() or None}


def beat_period(prep: Prepared, period_s: float | None) -> float:
    """The beat [s] of the import's runs: --period, the model's stimulus period, its own T_period, or 1 s
    (as the generated table's T_period takes it)."""
    if prep.pacing:
        if period_s:
            return period_s
        return prep.pacing["period"] / prep.time_factor if prep.pacing["period"] else 1.0
    own = [e for e in prep.parameters if e.name == "T_period"]
    return float(own[0].var.eval() / own[0].factor) if own else 1.0


def checked_period(prep: Prepared, path: Path, period_s: float | None) -> float:
    """The beat period [s], before any work: ``--period`` only for a paced model; a beat longer than the
    stimulus and at most MAX_PERIOD_S."""
    if prep.pacing is None and period_s is not None:
        raise ImportFailure(f"{path}: --period: the model is not paced (no stimulus)")
    period = beat_period(prep, period_s)
    what = f"--period {period_s:g}" if period_s else "the model's beat"
    if not math.isfinite(period) or period <= 0:
        raise ImportFailure(f"{path}: {what}: {period:g} s is not a beat period (give --period)")
    if period > MAX_PERIOD_S:
        raise ImportFailure(
            f"{path}: {what}: {period:g} s is longer than {MAX_PERIOD_S:g} s (a robot run of the paper lasts 60 s "
            "and its metrics count beats)" + ("" if period_s else ": give --period")
        )
    if prep.pacing:
        stim = prep.pacing["duration"] / prep.time_factor
        if not period > stim:
            raise ImportFailure(f"{path}: {what}: {period:g} s must be longer than the model's stimulus ({stim:g} s)")
    return period
