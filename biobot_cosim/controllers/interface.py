"""The controller interface (docs/controller-interface.md): what a controller sees, what it sets,
and the check of every command it returns.

A controller is an object with

- ``reset(info: ControllerInfo) -> None`` (optional): called once before the run, and again by a
  Gymnasium ``reset``; a controller with memory clears it here;
- ``step(obs: Observation) -> (gain_L, gain_R)``: called at the controller's rate (every
  communication step, or once per beat), from ``controller.t_enable_s`` on. With ``controller.pacing``
  it may return a mapping instead: ``{"gain_L": .., "gain_R": .., "period_L_s": .., "period_R_s": ..}``,
  each period optional (absent: the arm keeps its period): the arm's next beat comes that long after
  its last one (at once if that time has passed).

The master checks every command (``checked_command_set``): gains two finite real numbers in [0,
gain_max] (a tuple, a list or an array of two; a mapping with pacing), periods finite real numbers in
[period_min_s, period_max_s]; a bool, a string, a set or a complex number is none. Anything else,
or an exception from the controller, ends the run with one line naming the controller, the time and the value (the rows
computed so far are kept; metadata.json says how the run ended).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..errors import SimulationError
from ..fmi.value_access import real_number

SIDES = ("L", "R")


@dataclass(frozen=True)
class ControllerInfo:
    """What a controller is told once, before the run.

    Attributes:
        sensors_m: (n, 2) the sensors' positions in the robot's frame [m] (x forward, y left, from the
            rod midpoint); with no ``controller.sensors_m`` the two anterior corner legs (left, right) at
            their rest positions (the master then samples the legs themselves, as the paper does).
        beat_period_s: each arm's beat period (L, R) [s].
        dt_comm_s: the communication step [s].
        rate: "step" or "beat": how often ``step`` is called.
        gain_max: the highest gain a command may hold (``controller.gain_max``).
        gain_min: ``controller.gain_min`` (a law's floor; a command may go down to 0).
        pacing: ``controller.pacing``: a command may set each arm's beat period (``period_L_s``,
            ``period_R_s``), and ``beat`` / ``beat_phase`` count the master's stimuli.
        period_range_s: (``controller.period_min_s``, ``controller.period_max_s``): the periods a command
            may hold [s].
    """

    sensors_m: np.ndarray
    beat_period_s: tuple[float, float]
    dt_comm_s: float
    rate: str
    gain_max: float
    gain_min: float
    pacing: bool = False
    period_range_s: tuple[float, float] = (0.33, 6.0)


@dataclass
class Observation:
    """What a controller sees at a call.

    Attributes:
        t_s: the time [s].
        o2: the O2 at each sensor (normalised: ``environment.O2_ref`` is normoxia).
        beat: each arm's beats begun so far (L, R): 1 during the first beat.
        beat_phase: each arm's phase in its beat (L, R), in [0, 1).
        dt_s: the time since the previous call [s] (0 at the first).
    """

    t_s: float
    o2: np.ndarray
    beat: tuple[int, int] = (0, 0)
    beat_phase: tuple[float, float] = (0.0, 0.0)
    dt_s: float = 0.0
    extra: dict = field(default_factory=dict)


def _ordered_pair(value):
    """The items of ``value`` if it is an ordered collection (a tuple, a list, a 1-d array: NumPy's, a
    tensor, a pandas Series), else None (a set has no order; a string, a mapping are no pair)."""
    if isinstance(value, list | tuple):
        return list(value)
    if np.ma.isMaskedArray(value):  # its items, the masked ones as no number
        return (
            [np.ma.masked if m else v for v, m in zip(value.data, np.ma.getmaskarray(value), strict=True)]
            if value.ndim == 1
            else None
        )
    if hasattr(value, "__array__") and not isinstance(value, str | bytes | Mapping):
        try:
            a = np.asarray(value)
        except Exception:  # noqa: BLE001
            return None
        return list(a) if a.ndim == 1 else None
    return None


def number_text(x: float) -> str:
    """``x`` as short as it reads back the same (3, 0.25, 1.0000000000000002): a message never rounds a
    value to one that satisfies the bound it breaks."""
    short = f"{x:g}"
    return short if float(short) == x else repr(float(x))


def checked_commands(name: str, t_s: float, value, gain_max: float) -> tuple[float, float]:
    """(gain_L, gain_R) from what a controller returned, or a SimulationError naming the controller,
    the time and the value: a pair (a tuple, a list or a 1-d array of two) of finite real numbers in
    [0, gain_max]. A string, a set (no order), a bool or a complex number is no command."""
    items = _ordered_pair(value)
    pair = tuple(real_number(v) for v in items) if items is not None else None
    if pair is None or len(pair) != 2 or None in pair:
        raise SimulationError(
            f"controller {name} returned {_short(value)}; expected (gain_L, gain_R), two real numbers",
            t_s=t_s,
            participant=f"controller {name}",
        )
    for side, g in zip(SIDES, pair, strict=True):
        if not math.isfinite(g):
            raise SimulationError(
                f"controller {name} returned gain_{side} = {g}", t_s=t_s, participant=f"controller {name}"
            )
        if not 0.0 <= g <= gain_max:
            raise SimulationError(
                f"controller {name} returned gain_{side} = {number_text(g)}, outside [0, gain_max = "
                f"{number_text(gain_max)}]",
                t_s=t_s,
                participant=f"controller {name}",
            )
    return pair


GAIN_KEYS = ("gain_L", "gain_R")
PERIOD_KEYS = ("period_L_s", "period_R_s")


def checked_command_set(
    name: str, t_s: float, value, gain_max: float, period_range: tuple[float, float] | None = None
) -> tuple[tuple[float, float], tuple[float | None, float | None] | None]:
    """((gain_L, gain_R), (period_L_s, period_R_s) or None) from what a controller returned: a pair of
    gains, or a mapping of gains and (with pacing: ``period_range`` = (period_min_s, period_max_s)) beat
    periods, a period None where the mapping has none. A SimulationError names the controller, the time
    and the value of anything else, and of a value that raises when it is read (a mapping whose lookup
    raises, an object whose length or items do). A labelled vector (a pandas Series whose index is not 0,
    1, ...) is a mapping of its labels, not a pair by position."""
    try:
        return _command_set(name, t_s, value, gain_max, period_range)
    except SimulationError:
        raise
    except Exception as exc:  # noqa: BLE001 - the value's own code raised while it was read
        raise SimulationError(
            f"controller {name} returned a {type(value).__name__} that raised {type(exc).__name__} when it was "
            "read as a command",
            t_s=t_s,
            participant=f"controller {name}",
        ) from None


def _command_set(name, t_s, value, gain_max, period_range):
    labels = getattr(value, "index", None)
    if hasattr(value, "to_dict") and labels is not None and list(labels) != list(range(len(labels))):
        value = value.to_dict()
    if not isinstance(value, Mapping):
        return checked_commands(name, t_s, value, gain_max), None

    def fail(why: str):
        raise SimulationError(f"controller {name} {why}", t_s=t_s, participant=f"controller {name}")

    unknown = sorted(str(k) for k in value if k not in GAIN_KEYS + PERIOD_KEYS)
    if unknown:
        fail(f"returned the key {unknown[0]!r}; a command holds {', '.join(GAIN_KEYS + PERIOD_KEYS)}")
    missing = [k for k in GAIN_KEYS if k not in value]
    if missing:
        fail(f"returned {_short(dict(value))} without {missing[0]}")
    for k in GAIN_KEYS:
        if real_number(value[k]) is None:
            fail(f"returned {k} = {_short(value[k])}; expected a real number")
    gains = checked_commands(name, t_s, tuple(value[k] for k in GAIN_KEYS), gain_max)
    given = [k for k in PERIOD_KEYS if k in value and value[k] is not None]
    if not given:
        return gains, None
    if period_range is None:
        fail(f"returned {given[0]} = {_short(value[given[0]])}, but controller.pacing is off (set it to pace the arms)")
    lo, hi = period_range
    periods = []
    for k in PERIOD_KEYS:
        v = value.get(k)
        if v is None:
            periods.append(None)
            continue
        p = real_number(v)
        if p is None:
            fail(f"returned {k} = {_short(v)}; expected a number of seconds (a real number, or None)")
        if not math.isfinite(p):
            fail(f"returned {k} = {p}")
        if not lo <= p <= hi:
            fail(
                f"returned {k} = {number_text(p)} s, outside [period_min_s = {number_text(lo)}, "
                f"period_max_s = {number_text(hi)}]"
            )
        periods.append(p)
    return gains, (periods[0], periods[1])


def _short(value) -> str:
    try:
        text = " ".join(repr(value).split())  # one line, whatever the value's repr spreads over
    except Exception:  # noqa: BLE001 - a repr of the user's that raises
        return f"a {type(value).__name__} (its repr cannot be shown)"
    return text if len(text) <= 80 else text[:77] + "..."
