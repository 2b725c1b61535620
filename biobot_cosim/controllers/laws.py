"""The built-in steering laws (docs/controller-interface.md), each a controller of the interface.

- ``Difference``: the paper's law (Eqs 14-15) on the two sensors, delta = O2_R - O2_L (0 inside the
  deadband), g_L = clip(1 - k_p delta), g_R = clip(1 + k_p delta). Stateless.
- ``Local``: each arm's gain is its own sensor's O2 / O2_ref, clipped. Stateless.
- ``Temporal``: one sensor (the mean of the sensors, if several), compared over successive beats
  (klinokinesis, as a bacterium's run and tumble or a worm's pirouettes): it runs straight while the
  O2 falls per beat at least ``run_fraction`` of the fastest fall it remembers, and turns (the
  ``turn_side`` arm at ``gain_min``) otherwise.
- ``Bilateral``: delta as the paper's (with more than two sensors, in (left, right) pairs: the right
  sensors' mean O2 minus the left's), with integral action (``k_i_per_s``, bounded) and, with
  ``hysteresis`` > 0, a latch: it turns fully once |delta| exceeds the hysteresis and keeps turning
  until delta changes sign; with ``turn_when_rising`` it also turns (to ``turn_side``) while the
  sensors' mean O2 rose over the last beat and delta is inside the hysteresis (the core behind it).

A stateless law (``stateless = True``) gives the same command for the same O2, whatever the time,
so the master calls it only when the O2 it sees has changed (what the paper's law always did).
"""

from __future__ import annotations

import math

import numpy as np

from .interface import ControllerInfo, Observation
from .settings import ControllerSettings


def _clip(g: float, lo: float, hi: float) -> float:
    return min(max(g, lo), hi)


def sensed_delta(o2_left: float, o2_right: float, deadband: float) -> float:
    """delta = O2_R - O2_L, 0 inside the deadband."""
    delta = o2_right - o2_left
    return 0.0 if abs(delta) < deadband else delta


def opposed_gains(u: float, gain_min: float, gain_max: float) -> tuple[float, float]:
    """(g_L, g_R) = clip(1 - u), clip(1 + u): a turning command u shared out between the arms."""
    return _clip(1 - u, gain_min, gain_max), _clip(1 + u, gain_min, gain_max)


def difference_gains(
    o2_left: float, o2_right: float, k_p: float, deadband: float, gain_min: float, gain_max: float
) -> tuple[float, float]:
    """(g_L, g_R): delta = O2_R - O2_L (0 inside the deadband), g = clip(1 -/+ k_p delta)."""
    return opposed_gains(k_p * sensed_delta(o2_left, o2_right, deadband), gain_min, gain_max)


def local_gains(
    o2_left: float, o2_right: float, O2_ref: float, gain_min: float, gain_max: float
) -> tuple[float, float]:
    """(g_L, g_R) with each arm's force following the O2 at its own sensor: g = clip(O2 / O2_ref)."""
    scale = 1.0 / O2_ref if O2_ref > 0 else 0.0
    return _clip(o2_left * scale, gain_min, gain_max), _clip(o2_right * scale, gain_min, gain_max)


class Difference:
    name = "difference"
    stateless = True

    def __init__(self, c: ControllerSettings, O2_ref: float = 1.0):
        self.c = c

    def reset(self, info: ControllerInfo) -> None:
        pass

    def step(self, obs: Observation) -> tuple[float, float]:
        c = self.c
        return difference_gains(obs.o2[0], obs.o2[1], c.k_p, c.deadband, c.gain_min, c.gain_max)


class Local(Difference):
    name = "local"

    def __init__(self, c: ControllerSettings, O2_ref: float = 1.0):
        self.c, self.O2_ref = c, O2_ref

    def step(self, obs: Observation) -> tuple[float, float]:
        c = self.c
        return local_gains(obs.o2[0], obs.o2[1], self.O2_ref, c.gain_min, c.gain_max)


class Temporal:
    name = "temporal"
    stateless = False

    def __init__(self, c: ControllerSettings, O2_ref: float = 1.0):
        self.c = c
        self.reset(None)

    def reset(self, info: ControllerInfo | None) -> None:
        self.previous = None  # the O2 at the last call
        self.fastest_fall = 0.0  # the fastest fall per call remembered (decays)
        self.running = True

    def step(self, obs: Observation) -> tuple[float, float]:
        c = self.c
        o2 = float(np.mean(obs.o2))
        if self.previous is None:
            self.previous = o2
            return 1.0, 1.0
        fall = self.previous - o2
        self.previous = o2
        self.fastest_fall = max(self.fastest_fall * math.exp(-1.0 / c.memory_beats), fall)
        self.running = fall > 0 and fall >= c.run_fraction * self.fastest_fall
        if self.running:
            return _clip(1.0, c.gain_min, c.gain_max), _clip(1.0, c.gain_min, c.gain_max)
        weak, strong = c.gain_min, _clip(1.0, c.gain_min, c.gain_max)
        return (strong, weak) if c.turn_side == "right" else (weak, strong)


class Bilateral:
    name = "bilateral"
    stateless = False

    def __init__(self, c: ControllerSettings, O2_ref: float = 1.0):
        self.c = c
        self.pairs = len(c.sensors_m) > 2  # sensors in (left, right) pairs: each side's mean
        self.reset(None)

    def reset(self, info: ControllerInfo | None) -> None:
        self.integral = 0.0
        self.turn = 0  # the latched turn: +1 (O2_R > O2_L: the left arm weak, a left turn), -1, or 0
        self.beat = None  # the beat of the last call, and the sensors' mean O2 at its first call
        self.beat_o2 = None
        self.rising = False  # the mean O2 rose from the last beat's start to this one's

    def step(self, obs: Observation) -> tuple[float, float]:
        c = self.c
        o2 = obs.o2
        if self.pairs:
            delta = sensed_delta(float(np.mean(o2[0::2])), float(np.mean(o2[1::2])), c.deadband)
        else:
            delta = sensed_delta(o2[0], o2[1], c.deadband)
        lim = c.integral_limit
        self.integral = _clip(self.integral + c.k_i_per_s * delta * obs.dt_s, -lim, lim)
        if c.turn_when_rising and obs.beat[0] != self.beat:  # once a beat: the temporal tie-break
            mean = float(np.mean(o2))
            self.rising = self.beat_o2 is not None and mean > self.beat_o2
            self.beat, self.beat_o2 = obs.beat[0], mean
        if c.hysteresis > 0:
            if self.turn == 0 and abs(delta) > c.hysteresis:
                self.turn = 1 if delta > 0 else -1
            elif self.turn * delta < 0:
                self.turn = 0
            if self.turn == 0 and self.rising:  # moving up the O2 with the sides alike: turn to turn_side
                self.turn = -1 if c.turn_side == "right" else 1
            u = self.turn * (c.gain_max + 1.0) + self.integral  # a latched turn saturates both arms
        else:
            u = c.k_p * delta + self.integral
        return opposed_gains(u, c.gain_min, c.gain_max)


BUILT_IN = {law.name: law for law in (Difference, Local, Temporal, Bilateral)}
