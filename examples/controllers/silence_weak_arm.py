"""An example controller (docs/controller-interface.md): a class a scenario names with
``controller.law = "python"`` and ``controller.python = "silence_weak_arm.py:SilenceWeakArm"``.

Once per beat it compares the two sensors and silences the arm on the hypoxic side for that beat
(gain 0: its cells do not contract), so that the robot turns towards the lower O2; while the
difference is below ``threshold`` both arms beat. It keeps the difference of the last
``window_beats`` beats and acts on their mean (memory against the gait's wobble).
"""

from collections import deque


class SilenceWeakArm:
    def __init__(self, threshold=0.002, window_beats=2, silenced_gain=0.0):
        self.threshold = float(threshold)
        self.window = int(window_beats)
        self.silenced_gain = float(silenced_gain)
        self.reset(None)

    def reset(self, info):
        self.deltas = deque(maxlen=max(1, self.window))

    def step(self, obs):
        o2_left, o2_right = obs.o2[0], obs.o2[1]
        self.deltas.append(o2_right - o2_left)
        delta = sum(self.deltas) / len(self.deltas)
        if delta > self.threshold:  # lower O2 on the left: silence the left arm, turn left
            return self.silenced_gain, 1.0
        if delta < -self.threshold:
            return 1.0, self.silenced_gain
        return 1.0, 1.0
