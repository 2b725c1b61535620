"""The steering controller during a run: ``Steering`` samples the O2 field at the controller's
sensors, calls the controller at its rate, checks its commands and applies the cells' own hypoxia.

The controllers themselves (the interface, the built-in laws, a user's class) are the
``controllers`` layer; the field is ``environment.oxygen``. The paper's law is stateless, so it is
called only when the O2 it sees has changed (a kinematics refresh, or a parameter change by an
event): the same gains, to the bit, as calling it at every step.
"""

from __future__ import annotations

import math
import time
import warnings

import numpy as np
from pydantic import ValidationError

from ..controllers import ControllerInfo, Observation, controller_name, make_controller
from ..controllers.interface import checked_command_set
from ..controllers.laws import BUILT_IN
from ..controllers.python_class import CLASS_INTERRUPTS, error_line
from ..environment.oxygen import OutsideFieldError, OxygenSettings, field_from
from ..errors import BiobotError, SimulationError
from .schema import Controller


def hypoxia_factor(o2: float, drop: float, O2_normoxic: float, O2_hypoxic: float) -> float:
    """The share of its force an arm's cells give at ``o2``: 1 at or above ``O2_normoxic``, 1 - drop at or
    below ``O2_hypoxic``, linear between (docs/modelling-choices.md: hypoxia acting on the cells)."""
    if drop <= 0.0:
        return 1.0
    span = O2_normoxic - O2_hypoxic
    x = (O2_normoxic - o2) / span if span > 0 else float(o2 < O2_normoxic)
    return 1.0 - drop * min(max(x, 0.0), 1.0)


class Steering:
    """The controller during a run: the arm gains at each communication point.

    Args:
        controller: the ``[controller]`` settings.
        environment: the O2 field (its file, for a grid, already checked by the scenario).
        start_heading_rad: the robot's heading at t = 0 (the frame of a linear field).
        beat_clocks: each arm's (period [s], phase offset [s]) of its beats (L, R).
        dt_comm_s: the communication step.
        hypoxia: (drop, O2_normoxic, O2_hypoxic) of the cells' own response to O2 (drop 0: none).
        sensor: what the controller reads the O2 through (``variability.SensorModel``; None: the field's
            values as they are). The field, the mechanics FMU's O2 outputs and the metrics stay exact.
    """

    def __init__(
        self,
        controller: Controller,
        environment: OxygenSettings,
        start_heading_rad: float = 0.0,
        beat_clocks=((1.5, 0.0), (1.5, 0.0)),
        dt_comm_s: float = 0.01,
        hypoxia: tuple[float, float, float] = (0.0, 1.0, 0.5),
        sensor=None,
    ):
        self.controller = controller
        self.environment = environment
        self.start_heading_rad = start_heading_rad  # a linear field's axes follow it
        self.field = field_from(environment, start_heading_rad)
        self.beat_clocks = tuple((float(T), float(off)) for T, off in beat_clocks)
        self.dt_comm_s = dt_comm_s
        self.hypoxia = tuple(float(v) for v in hypoxia)
        self.sensor = sensor
        self._key = None
        self._value = (1.0, 1.0)
        self._o2_key = None
        self._o2 = None
        self._arm_key = None
        self._arm_factor = (1.0, 1.0)
        self._version = 0  # bumped whenever a parameter changes
        self._last_call_s = None
        self._last_beat = None
        self.timings = {"controller_s": 0.0, "controller_calls": 0}
        self.pacer = None  # controller.pacing: the master's stimuli (attach_pacer), which a command may pace
        # whether a run's handler takes SIGINT and SIGTERM (then a KeyboardInterrupt is the class's own)
        self.signals_caught = False
        self._make_law()

    # -- the controller ---------------------------------------------------------------------------
    def _make_law(self, t_s: float = 0.0) -> None:
        c = self.controller
        self.name = controller_name(c)
        try:
            self.law = make_controller(c, self.environment.O2_ref)  # a class or FMU that cannot be made
        except BiobotError as exc:
            if t_s <= 0.0:
                raise
            raise SimulationError(f"event: {exc}", t_s=t_s, participant="events") from None
        # a stateless law is called when what it reads changes: the field at the sensors, or the sensor's reading.
        # Only a built-in law is known to be one: a user's class is called at its rate whatever it declares
        self.builtin = isinstance(self.law, tuple(BUILT_IN.values()))
        self.stateless = self.builtin and bool(getattr(self.law, "stateless", False))
        self.rate = c.effective_rate()
        self.sensors_m = np.asarray(c.sensors_m, dtype=float).reshape(-1, 2) if c.sensors_m else None
        reset = getattr(self.law, "reset", None)
        if callable(reset):
            info = ControllerInfo(
                # a copy: the steering's own positions stay the run's whatever the controller does to it
                sensors_m=self.sensors_m.copy() if self.sensors_m is not None else np.full((2, 2), np.nan),
                beat_period_s=tuple(T for T, _ in self.beat_clocks),
                dt_comm_s=self.dt_comm_s,
                rate=self.rate,
                gain_max=c.gain_max,
                gain_min=c.gain_min,
                pacing=c.pacing,
                period_range_s=(c.period_min_s, c.period_max_s),
            )
            self._call(reset, t_s, info)
        self._last_call_s = None
        self._last_beat = None
        self._key = None
        self._reading_until_s = math.inf  # a noisy sensor's next reading (none: the field's values)

    def attach_pacer(self, pacer) -> None:
        """The master's pacing (``cosim.pacing.Pacer``): the beats a controller sees are its stimuli, and a
        command's periods go to it."""
        self.pacer = pacer

    def call_again(self) -> None:
        """The next communication point calls the controller whatever its rate (its command changed from
        outside: the Gymnasium environment)."""
        self._key = None
        self._last_beat = None

    def close(self) -> None:
        """Free what the controller holds (a controller FMU's instance)."""
        close = getattr(self.law, "close", None)
        if callable(close):
            try:
                close()
            except (Exception, SystemExit, GeneratorExit) as exc:  # the run (its rows) is kept: said, not raised
                warnings.warn(f"controller {self.name} raised in close: {type(exc).__name__}: {exc}", stacklevel=2)

    def _call(self, fn, t_s: float, arg):
        try:
            return fn(arg)
        except SimulationError as exc:
            if (getattr(exc, "participant", None) or "").startswith("controller"):
                raise  # already names it
            self._raised(fn, t_s, exc)
        except KeyboardInterrupt as exc:
            if not (self.signals_caught or CLASS_INTERRUPTS.get()):  # no handler: a real Ctrl-C, landing here
                raise
            self._raised(fn, t_s, exc)  # the run's handler takes the signals: this one the class raised
        except (Exception, SystemExit, GeneratorExit) as exc:  # the controller's own error (a sys.exit too), named
            self._raised(fn, t_s, exc)

    def _raised(self, fn, t_s: float, exc: BaseException):
        what = getattr(fn, "__name__", "call")
        text = error_line(exc)
        if isinstance(exc, SystemExit | KeyboardInterrupt):
            # in a run its rows are kept; at check (signals held, no run) there is nothing to keep
            text += " (a controller cannot stop the process" + (
                ": the run ends, its rows kept)" if self.signals_caught else ")"
            )
        raise SimulationError(
            f"controller {self.name} raised in {what}: {text}", t_s=t_s, participant=f"controller {self.name}"
        ) from None

    def set(self, section: str, key: str, value, t_s: float | None = None) -> None:
        """Change a controller or environment key (an event); a field that cannot be built (a grid
        file that does not load) ends the run, naming the event's time and key."""
        model = self.controller if section == "controller" else self.environment
        if section == "controller" and key == "gain_source":  # law's old name
            key = "law"
        if section == "controller" and key == "pacing" and bool(value) != self.controller.pacing:
            raise SimulationError(
                f"event controller.pacing = {value!r}: pacing is set for the whole run (the cells start on the "
                "master's stimuli or on their own clocks)",
                t_s=t_s,
                participant="events",
            )
        try:
            new = type(model).model_validate({**model.model_dump(), key: value})
            field = field_from(new, self.start_heading_rad) if section == "environment" else self.field
        except ValidationError as exc:
            why = "; ".join(e["msg"].removeprefix("Value error, ") for e in exc.errors())
            raise SimulationError(f"event {section}.{key} = {value!r}: {why}", t_s=t_s, participant="events") from None
        except ValueError as exc:  # a grid file that does not load
            raise SimulationError(f"event {section}.{key} = {value!r}: {exc}", t_s=t_s, participant="events") from None
        if section == "controller":
            old = self.controller
            self.controller = new
            same = (new.law, new.python, new.fmu, new.parameters, new.sensors_m)
            built_in = new.law in BUILT_IN and isinstance(self.law, BUILT_IN[new.law])
            if same != (old.law, old.python, old.fmu, old.parameters, old.sensors_m) or not built_in:
                # another controller, or a key of a class's or an FMU's (its constructor's or parameters'):
                # a new one, its memory empty
                self.close()
                self._make_law(t_s)
            else:
                self.law.c = new  # a built-in law's parameters; its memory kept
                self.rate = new.effective_rate()
                self._key = None
                # the command held until the law's next call (a beat away at rate "beat") under the new ceiling
                self._value = tuple(min(g, new.gain_max) for g in self._value)
        else:
            self.environment, self.field = new, field
            if self.builtin:  # a built-in law reads O2_ref; a user's class's attributes are its own
                self.law.O2_ref = new.O2_ref
        self._version += 1

    # -- at a communication point -----------------------------------------------------------------
    def gains(self, t_s: float, anterior_legs_m, legs_version: int, pose=None, arm_legs_m=None) -> tuple[float, float]:
        """(g_L, g_R) at t_s: the controller's command times the cells' own hypoxia factor.

        ``anterior_legs_m`` (left, right leg positions), ``pose`` (rod position, heading) and
        ``arm_legs_m`` (each arm's leg positions) are callables, called only when ``legs_version``
        (a kinematics refresh) has changed."""
        g = self._command(t_s, anterior_legs_m, legs_version, pose)
        if self.hypoxia[0] > 0.0:
            f = self._arm_hypoxia(t_s, arm_legs_m, legs_version)
            return g[0] * f[0], g[1] * f[1]
        return g

    def _command(self, t_s, anterior_legs_m, legs_version, pose):
        c = self.controller
        if not c.enabled or t_s < c.t_enable_s:
            return 1.0, 1.0
        clock = None
        if self.rate == "beat":  # once a beat of the left arm, whatever the law
            clock = self.beats(t_s)
            if clock[0][0] == self._last_beat:
                return self._value
            self._last_beat = clock[0][0]
        elif self.stateless:  # every step, but the same O2 gives the same command: only when it changed
            key = self._sample_key(legs_version)
            # (or a noisy sensor's reading: it takes a new one at each of its samples)
            if key == self._key and t_s < self._reading_until_s:
                return self._value
            self._key = key
            if self.sensor is not None:
                self._reading_until_s = self.sensor.next_reading_s(t_s)
        o2 = self.o2(t_s, anterior_legs_m, legs_version, pose)
        beat, phase = clock if clock is not None else self.beats(t_s)
        dt = 0.0 if self._last_call_s is None else t_s - self._last_call_s
        self._last_call_s = t_s
        # the controller's own copy of the sample: what it does to obs.o2 never reaches the next call
        seen = self.sensor.read(t_s, o2) if self.sensor is not None else np.array(o2, dtype=float)
        obs = Observation(t_s=t_s, o2=seen, beat=beat, beat_phase=phase, dt_s=dt)
        w0 = time.perf_counter()
        value = self._call(self.law.step, t_s, obs)
        self.timings["controller_s"] += time.perf_counter() - w0
        self.timings["controller_calls"] += 1
        periods_range = (c.period_min_s, c.period_max_s) if self.pacer is not None and c.pacing else None
        self._value, periods = checked_command_set(self.name, t_s, value, c.gain_max, periods_range)
        if periods is not None:
            self.pacer.command(periods)
        return self._value

    def beats(self, t_s: float) -> tuple[tuple[int, int], tuple[float, float]]:
        """Each arm's beats begun by t_s and its phase in the current one (the master's stimuli, where it
        paces the cells)."""
        if self.pacer is not None:
            return self.pacer.beats(t_s)
        counts, phases = [], []
        for T, off in self.beat_clocks:
            x = (t_s - off) / T
            n = math.floor(x + 1e-9)
            counts.append(n + 1 if x >= -1e-9 else 0)
            phases.append(min(max(x - n, 0.0), 1.0 - 1e-12))
        return (counts[0], counts[1]), (phases[0], phases[1])

    def _sample_key(self, legs_version: int) -> tuple[int, int]:
        # a uniform field has the same O2 wherever the legs are: sampled once per parameter change
        return (0 if getattr(self.field, "uniform", False) else legs_version, self._version)

    def o2(self, t_s: float, anterior_legs_m, legs_version: int, pose=None) -> np.ndarray:
        """The O2 at the sensors (by default the left and right anterior leg), sampled once per change of
        the legs (``legs_version``; the callables are called only then) or of a parameter, whether the
        controller is on or not (the mechanics FMU outputs it)."""
        key = self._sample_key(legs_version)
        if key != self._o2_key:
            if self.sensors_m is None or pose is None:
                points = np.asarray(anterior_legs_m())[:, :2]
            else:
                points = self.sensor_positions_m(*pose())
            self._o2 = self.o2_at(points, t_s)
            self._o2_key = key
        return self._o2

    def sensor_positions_m(self, rod_m, heading_rad: float) -> np.ndarray:
        """The sensors' world positions (n, 2) for the rod midpoint ``rod_m`` and the heading."""
        c, s = math.cos(heading_rad), math.sin(heading_rad)
        p = self.sensors_m
        return np.column_stack((rod_m[0] + c * p[:, 0] - s * p[:, 1], rod_m[1] + s * p[:, 0] + c * p[:, 1]))

    def o2_at(self, points: np.ndarray, t_s: float) -> np.ndarray:
        """The field's O2 at the world points (n, 2) [m] (t_s names the time in an error): no sensor's
        reading, nothing cached."""
        try:
            return np.asarray(self.field.value(points), dtype=float)
        except OutsideFieldError as exc:
            raise SimulationError(f"O2 field: {exc}", t_s=t_s, participant="environment") from None

    def _arm_hypoxia(self, t_s, arm_legs_m, legs_version):
        key = self._sample_key(legs_version)
        if key != self._arm_key and arm_legs_m is not None:
            o2 = self.o2_at(np.asarray(arm_legs_m())[:, :2], t_s)  # (2,): each arm's legs' mean position
            self._arm_o2 = o2
            self._arm_factor = tuple(hypoxia_factor(float(v), *self.hypoxia) for v in o2)
            self._arm_key = key
        return self._arm_factor
