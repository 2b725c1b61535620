"""A cell model that names and scales its variables its own way, packaged with pythonfmu3 by
tests/test_python_fmu.py: stretch in percent, stress in Pa, its phase in ms, no torque and no
gain. A scenario maps it onto the interface ([cell.mapping], torque_from_tension).
stress = T_max_Pa * u(t - delay) * stretch / 100, u = (t/0.1) exp(1 - t/0.1) per 1.5 s beat."""

import math

from pythonfmu3 import Float64, Fmi3Causality, Fmi3Slave, Fmi3Variability
from pythonfmu3.unit import Unit


class PyTension(Fmi3Slave):
    """Twitch stress model with its own names and units (FMI 3.0 co-simulation)."""

    author = "biobot-cosim tests"
    description = "twitch stress model with non-interface names and units"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0
        self.stretch_pct = 100.0
        self.stretch_rate = 0.0
        self.stress = 0.0
        self.delay = 0.0
        self.T_max_Pa = 8000.0
        self.register_units(
            [
                Unit("%", factor=0.01),
                Unit("%/s", s=-1, factor=0.01),
                Unit("Pa", kg=1, m=-1, s=-2),
                Unit("ms", s=1, factor=1e-3),
            ]
        )
        c, v = Fmi3Causality, Fmi3Variability
        self.register_variable(Float64("time", causality=c.independent, variability=v.continuous))
        self.register_variable(Float64("stretch_pct", causality=c.input, start=100.0, unit="%"))
        self.register_variable(Float64("stretch_rate", causality=c.input, start=0.0, unit="%/s"))
        self.register_variable(Float64("stress", causality=c.output, unit="Pa"))
        self.register_variable(Float64("delay", causality=c.parameter, variability=v.fixed, start=0.0, unit="ms"))
        self.register_variable(Float64("T_max_Pa", causality=c.parameter, variability=v.fixed, start=8000.0, unit="Pa"))

    def do_step(self, current_time, step_size):
        t = current_time + step_size
        tl = (t - self.delay * 1e-3) % 1.5
        u = tl / 0.1 * math.exp(1 - tl / 0.1)
        self.stress = self.T_max_Pa * u * self.stretch_pct / 100.0
        return True
