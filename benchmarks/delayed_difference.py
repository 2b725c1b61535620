"""The paper's law one communication step late: the gains at t_k+1 from the O2 at t_k, as a fixed-step
master (libcosim) hands a controller FMU's outputs on (benchmarks/controller_fmu_delay.py). A controller
class of the interface (docs/controller-interface.md), called at every step from t = 0 (it keeps the
scenario's t_enable_s itself, as the FMU does)."""

from biobot_cosim.controllers.laws import difference_gains


class DelayedDifference:
    def __init__(self, k_p=3.0, deadband=0.005, gain_min=0.3, gain_max=1.0, t_enable_s=1.0, dt_s=0.002):
        self.k_p, self.deadband, self.gain_min, self.gain_max = k_p, deadband, gain_min, gain_max
        self.t_enable_s, self.dt_s = t_enable_s, dt_s
        self.previous = None

    def reset(self, info):
        self.previous = None

    def step(self, obs):
        before, self.previous = self.previous, (float(obs.o2[0]), float(obs.o2[1]))
        # the FMU's output at t_k is its value at the end of the step from t_k-1: enabled by the step's end
        if before is None or obs.t_s < self.t_enable_s - 1e-12:
            return 1.0, 1.0
        return difference_gains(*before, self.k_p, self.deadband, self.gain_min, self.gain_max)
