"""A model-exchange cell model with events, written in Python (pythonfmu3, FMI 3.0) and built by
the tests. The activation a contracts towards 1, da/dt = (1 - a) / tau, until it reaches a_release
(a state event on the indicator a_release - a); then it relaxes, da/dt = -a / tau, until the next
beat starts (a time event every T_period). Its trajectory is known in closed form, so the tests can
check that the importer stops at both kinds of event."""

import math

from pythonfmu3 import Float64, Fmi3Causality, Fmi3Initial, Fmi3Slave, Fmi3Variability, ModelExchange
from pythonfmu3.modelexchange import Fmi3UpdateDiscreteStatesResult


class PyLatchME(Fmi3Slave, ModelExchange):
    """Latching twitch: contract to a_release, relax until the next beat."""

    author = "biobot-cosim tests"
    description = "latching twitch cell model with a state event and time events, model exchange"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0
        self.a = 0.0
        self.lambda_ = 1.0
        self.dlambda_dt = 0.0
        self.gain = 1.0
        self.tau_sign = 1.0
        self.T_max = 8.0
        self.tau_act = 0.02
        self.a_release = 0.8
        self.T_period = 0.15
        self.contracting = True
        self.next_beat = self.T_period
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
        for name, start in (
            ("tau_sign", 1.0),
            ("T_max", 8.0),
            ("tau_act", 0.02),
            ("a_release", 0.8),
            ("T_period", 0.15),
        ):
            self.register_variable(Float64(name, causality=c.parameter, variability=v.fixed, start=start))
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
                getter=self._rate,
                setter=lambda x: None,
            )
        )
        self.register_variable(
            Float64(
                "release_indicator",
                causality=c.local,
                variability=v.continuous,
                getter=self._indicator,
                setter=lambda x: None,
            ),
            has_event_indicator=True,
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
        return ((1.0 if self.contracting else 0.0) - self.a) / self.tau_act

    def _indicator(self):
        return self.a_release - self.a if self.contracting else 1.0

    def get_continuous_state_derivatives(self):
        return [self._rate()]

    def get_event_indicators(self):
        return [self._indicator()]

    def update_discrete_states(self):
        if self.time >= self.next_beat - 1e-12:
            self.contracting = True
            self.next_beat += self.T_period * math.ceil((self.time - self.next_beat + 1e-12) / self.T_period + 1e-9)
        elif self.contracting and self.a >= self.a_release - 1e-9:
            self.contracting = False
        return Fmi3UpdateDiscreteStatesResult(nextEventTimeDefined=True, nextEventTime=self.next_beat)
