"""The master's pacing (``controller.pacing``): when each arm's cells are stimulated.

Owns each arm's stimulus train (its J1's stimulus times) and, from it, each joint's stimulus inputs
(``t_stim``, the latest stimulus, which may fall inside the coming communication step, and
``t_stim_prev``, the one before). An arm beats every ``T_period`` from its own phase (what its cells'
own clocks would do) until the controller commands another period; its joints fire after its J1 as
their own clocks do (the conduction wave, x_i / v_C, and any per-joint ``phase_offset``). The cell
models and their inputs are ``cells.interface``; docs/modelling-choices.md gives the lever's basis
and limits.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ScenarioError
from ..mechanics.robot import SIDES
from .coupling import first_stimuli_s

NONE_YET_S = -1e9  # the cells' start value of t_stim: no stimulus yet


class Pacer:
    """Each arm's stimuli and each joint's stimulus inputs.

    Args:
        clocks_s: (8, 2) each joint's own (T_period, phase_offset) [s], L_J1..L_J4, R_J1..R_J4.
        period_min_s: the shortest period a command may hold (how many stimuli a joint's delay spans).
        jitter: each arm's beat-to-beat jitter (``variability.BeatJitter``; None: none): each interval is
            the arm's period times its next factor, drawn when the beat before it fires.

    Raises:
        ScenarioError: an arm whose joints beat at different periods, or a joint that fires before its J1
            (one line each, naming the joint).
    """

    def __init__(self, clocks_s: np.ndarray, period_min_s: float, jitter=None):
        clocks_s = np.asarray(clocks_s, dtype=float).reshape(len(SIDES), -1, 2)
        n_arm = clocks_s.shape[1]
        problems = []
        self.delays_s = np.zeros((len(SIDES), n_arm))
        self.period_s = [0.0, 0.0]
        self.history: list[list[float]] = []
        self.count = [0, 0]
        for a, side in enumerate(SIDES):
            T, off = clocks_s[a, 0]
            self.period_s[a] = float(T)
            for i in range(n_arm):
                Ti, oi = clocks_s[a, i]
                if abs(Ti - T) > 1e-12 * T:
                    problems.append(
                        f"controller.pacing: {side}_J{i + 1} beats every {Ti:g} s and {side}_J1 every {T:g} s; the "
                        "master paces an arm as one (give its joints one T_period)"
                    )
                d = oi - off
                if d < -1e-12:
                    problems.append(
                        f"controller.pacing: {side}_J{i + 1} fires {-d:g} s before {side}_J1; the master fires an "
                        "arm's J1 first and its joints after it (the conduction wave)"
                    )
                self.delays_s[a, i] = max(d, 0.0)
        # the stimuli kept per arm: each joint's latest two, however many of its arm's a delay spans (at the
        # shortest spacing the stimuli can have: the cells' own period or a command's; command() keeps more)
        self.max_delay_s = float(self.delays_s.max())
        self.keep = self._kept(min(period_min_s, *self.period_s))
        for a in range(len(SIDES)):
            T, off = clocks_s[a, 0]
            first, _ = first_stimuli_s(float(T), float(off))
            self.history.append([first - (self.keep - 1 - k) * T for k in range(self.keep)])
            # the beats begun by t = 0, counted as the arm's own clock counts them (from its phase offset on)
            x = -float(off) / float(T)
            self.count[a] = math.floor(x + 1e-9) + 1 if x >= -1e-9 else 0
        if problems:
            raise ScenarioError(problems)
        self.jitter = jitter
        # each arm's pending interval over its period (the jitter's factor; 1 without one)
        self.factor = [jitter.factor(a) if jitter is not None else 1.0 for a in range(len(SIDES))]
        self.next_s = [h[-1] + p * f for h, p, f in zip(self.history, self.period_s, self.factor, strict=True)]
        # the shortest spacing jitter may give: the stimuli kept span the delays at it
        if jitter is not None:
            self.keep = self._kept(0.5 * min(period_min_s, *self.period_s))
        self.t_stim_s = np.full(len(SIDES) * n_arm, NONE_YET_S)
        self.t_stim_prev_s = np.full(len(SIDES) * n_arm, NONE_YET_S)
        self._due_s = -math.inf  # the next joint stimulus not yet in the inputs
        self.stimuli = 0  # stimuli fired by the master (per arm; for the record)
        self._joint_inputs(0.0)

    def _kept(self, spacing_s: float) -> int:
        return int(math.ceil(self.max_delay_s / spacing_s)) + 3

    def command(self, periods_s) -> None:
        """Each arm's period from now on (None: kept): its next beat comes that long after its last."""
        for a, p in enumerate(periods_s):
            if p is not None:
                self.period_s[a] = float(p)
                self.next_s[a] = self.history[a][-1] + float(p) * self.factor[a]
                # a shorter spacing: keep more of them
                self.keep = max(self.keep, self._kept(float(p) * (0.5 if self.jitter is not None else 1.0)))
        self._soonest_s = min(self._due_s, *self.next_s)

    def advance(self, t_s: float, dt_s: float) -> bool:
        """Fire the stimuli due by the end of the step from t_s (a command whose beat is past fires at t_s);
        True if a joint's inputs changed (``t_stim_s``, ``t_stim_prev_s``)."""
        end = t_s + dt_s
        if end < self._soonest_s:  # nothing due in this step (most steps): one comparison
            return False
        fired = False
        for a in range(len(SIDES)):
            while self.next_s[a] <= end:
                s = max(self.next_s[a], t_s)
                self.history[a] = self.history[a][len(self.history[a]) + 1 - self.keep :] + [s]
                self.count[a] += 1
                self.stimuli += 1
                if self.jitter is not None:
                    self.factor[a] = self.jitter.factor(a)
                self.next_s[a] = s + self.period_s[a] * self.factor[a]
                fired = True
        if fired or self._due_s <= end:
            self._joint_inputs(end)
            return True
        return False

    def _joint_inputs(self, end: float) -> None:
        """Each joint's latest stimulus by ``end`` and the one before; the next one due after it."""
        due = math.inf
        n_arm = self.delays_s.shape[1]
        for a in range(len(SIDES)):
            hist = self.history[a]
            for i in range(n_arm):
                d = self.delays_s[a, i]
                times = [s + d for s in hist if s + d <= end]
                j = a * n_arm + i
                self.t_stim_s[j] = times[-1] if times else NONE_YET_S
                self.t_stim_prev_s[j] = times[-2] if len(times) > 1 else NONE_YET_S
                later = [s + d for s in hist if s + d > end]
                if later:
                    due = min(due, later[0])
        self._due_s = due
        self._soonest_s = min(due, *self.next_s)  # the next time advance has anything to do

    def beats(self, t_s: float) -> tuple[tuple[int, int], tuple[float, float]]:
        """Each arm's beats begun by t_s (at t >= 0) and its phase in the current one (time since its last
        stimulus over its period), from the stimuli fired before t_s."""
        phases = []
        for a in range(len(SIDES)):
            x = (t_s - self.history[a][-1]) / self.period_s[a]
            phases.append(min(max(x, 0.0), 1.0 - 1e-12))
        return (self.count[0], self.count[1]), (phases[0], phases[1])
