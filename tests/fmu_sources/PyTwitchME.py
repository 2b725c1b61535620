"""A model-exchange cell model written in Python (pythonfmu3, FMI 3.0), built by the tests: the
orchestrator integrates its state. da/dt = (u(t) - a) / 0.02 s with the twitch
u = (t/0.1) exp(1 - t/0.1) of each 1.5 s beat; tau = tau_sign * T_max * a * A_film * d * gain."""

import math

from pythonfmu3 import Float64, Fmi3Causality, Fmi3Initial, Fmi3Slave, Fmi3Variability, ModelExchange


class PyTwitchME(Fmi3Slave, ModelExchange):
    """Twitch cell model for model exchange."""

    author = "biobot-cosim tests"
    description = "twitch cell model, model exchange"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0
        self.a = 0.0
        self.der_a = 0.0
        self.lambda_ = 1.0
        self.dlambda_dt = 0.0
        self.gain = 1.0
        self.phase_offset = 0.0
        self.tau_sign = 1.0
        self.T_max = 8.0
        c, v = Fmi3Causality, Fmi3Variability
        self.register_variable(Float64("time", causality=c.independent, variability=v.continuous))
        self.register_variable(
            Float64(
                "lambda",
                causality=c.input,
                start=1.0,
                getter=lambda: self.lambda_,
                setter=lambda x: setattr(self, "lambda_", x),
            )
        )
        self.register_variable(Float64("dlambda_dt", causality=c.input, start=0.0))
        self.register_variable(Float64("gain", causality=c.input, start=1.0))
        self.register_variable(Float64("phase_offset", causality=c.parameter, variability=v.fixed, start=0.0))
        self.register_variable(Float64("tau_sign", causality=c.parameter, variability=v.fixed, start=1.0))
        self.register_variable(Float64("T_max", causality=c.parameter, variability=v.fixed, start=8.0))
        a_vr = len(self.vars)
        self.register_variable(
            Float64("a", causality=c.local, variability=v.continuous, start=0.0, initial=Fmi3Initial.exact)
        )
        self.register_variable(
            Float64(
                "der(a)",
                causality=c.local,
                variability=v.continuous,
                derivative=a_vr,
                getter=lambda: self._rate(),
                setter=lambda x: None,
            )
        )
        self.register_variable(
            Float64(
                "tau",
                causality=c.output,
                variability=v.continuous,
                getter=lambda: self.tau_sign * self.T_max * 1e3 * self.a * 1e-7 * 5e-4 * self.gain,
                setter=lambda x: None,
            )
        )

    def _rate(self):
        tl = (self.time - self.phase_offset) % 1.5
        return (tl / 0.1 * math.exp(1 - tl / 0.1) - self.a) / 0.02

    def get_continuous_state_derivatives(self):
        return [self._rate()]
