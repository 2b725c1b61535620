"""An example controller that paces the arms (docs/controller-interface.md): a scenario names it with
``controller.law = "python"``, ``controller.python = "pace_arms.py:PaceArms"`` and
``controller.pacing = true`` (the master then stimulates the cells, and a command may set each arm's
beat period).

Once per beat it compares the two sensors. While the difference exceeds ``threshold`` it paces the arm
on the normoxic side faster (``period_fast_s``) and the arm on the hypoxic side slower
(``period_slow_s``; twice the period is a skipped beat) at ``weak_gain``, so that the robot turns
towards the lower O2; inside the threshold both arms beat at ``period_s``.
"""


class PaceArms:
    def __init__(self, threshold=0.002, period_s=1.5, period_fast_s=0.75, period_slow_s=3.0, weak_gain=1.0):
        self.threshold = float(threshold)
        self.period_s = float(period_s)
        self.fast_s = float(period_fast_s)
        self.slow_s = float(period_slow_s)
        self.weak_gain = float(weak_gain)

    def reset(self, info):
        if info is not None and not info.pacing:
            raise ValueError("PaceArms sets the arms' beat periods: set controller.pacing = true")

    def step(self, obs):
        delta = obs.o2[1] - obs.o2[0]  # O2 right - O2 left
        if delta > self.threshold:  # lower O2 on the left: the left arm slow and weak, the right arm fast
            return {"gain_L": self.weak_gain, "gain_R": 1.0, "period_L_s": self.slow_s, "period_R_s": self.fast_s}
        if delta < -self.threshold:
            return {"gain_L": 1.0, "gain_R": self.weak_gain, "period_L_s": self.fast_s, "period_R_s": self.slow_s}
        return {"gain_L": 1.0, "gain_R": 1.0, "period_L_s": self.period_s, "period_R_s": self.period_s}
