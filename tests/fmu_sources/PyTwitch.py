"""A cell model written in Python and packaged with pythonfmu3 by tests/test_python_fmu.py: it shows
that an FMU built outside this repository's C toolchain drives the robot through the same
interface. tau = tau_sign * T_max * u(t) * A_film * d * gain with the twitch
u = (t/0.1) exp(1 - t/0.1) of each 1.5 s beat; it ignores the stretch."""

import math

from pythonfmu3 import Float64, Fmi3Causality, Fmi3Slave, Fmi3Variability


class PyTwitch(Fmi3Slave):
    """Twitch cell model (FMI 3.0 co-simulation through pythonfmu3)."""

    author = "biobot-cosim tests"
    description = "twitch cell model written in Python"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.lambda_ = 1.0
        self.dlambda_dt = 0.0
        self.gain = 1.0
        self.tau = 0.0
        self.phase_offset = 0.0
        self.tau_sign = 1.0
        self.T_max = 8.0
        self.time = 0.0
        self.register_variable(
            Float64("time", causality=Fmi3Causality.independent, variability=Fmi3Variability.continuous)
        )
        self.register_variable(
            Float64(
                "lambda",
                causality=Fmi3Causality.input,
                start=1.0,
                getter=lambda: self.lambda_,
                setter=lambda v: setattr(self, "lambda_", v),
            )
        )
        self.register_variable(Float64("dlambda_dt", causality=Fmi3Causality.input, start=0.0))
        self.register_variable(Float64("gain", causality=Fmi3Causality.input, start=1.0))
        self.register_variable(Float64("tau", causality=Fmi3Causality.output))
        self.register_variable(
            Float64("phase_offset", causality=Fmi3Causality.parameter, variability=Fmi3Variability.fixed, start=0.0)
        )
        self.register_variable(
            Float64("tau_sign", causality=Fmi3Causality.parameter, variability=Fmi3Variability.fixed, start=1.0)
        )
        self.register_variable(
            Float64("T_max", causality=Fmi3Causality.parameter, variability=Fmi3Variability.fixed, start=8.0)
        )

    def do_step(self, current_time, step_size):
        t = current_time + step_size
        tl = (t - self.phase_offset) % 1.5
        u = tl / 0.1 * math.exp(1 - tl / 0.1)
        self.tau = self.tau_sign * self.T_max * 1e3 * u * 1e-7 * 5e-4 * self.gain
        return True
