"""The ``[controller]`` keys: which law steers, its parameters, its sensors and how often it is called.

Pure data (pydantic), as the mechanics' ``RobotParameters`` and the environment's ``OxygenSettings``;
``cosim.schema`` puts it in the scenario as the ``controller`` section. docs/controller-interface.md
says what each law does with these keys.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, model_validator

CONFIG = ConfigDict(strict=True, allow_inf_nan=False, extra="forbid")
LAWS = ("difference", "local", "temporal", "bilateral", "python", "fmu")
MAX_SENSORS = 16


# the scenario's controller keys a controller FMU takes as its parameters of the same names, where it has them
SHARED_KEYS = ("k_p", "deadband", "gain_min", "gain_max", "t_enable_s")


def _sensor(value):
    if isinstance(value, list):
        value = tuple(value)
    if not (isinstance(value, tuple) and len(value) == 2):
        raise ValueError(f"a sensor is [x_m, y_m] in the robot's frame, got {value!r}")
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or abs(v) > 0.1:
            raise ValueError(f"a sensor is [x_m, y_m] in the robot's frame, within 0.1 m of the rod, got {value!r}")
    return tuple(float(v) for v in value)


Sensor = Annotated[tuple[float, float], BeforeValidator(_sensor)]


def _parameter(value):
    """A user controller's parameter: a finite number, a Boolean or a string (a TOML scalar)."""
    if isinstance(value, bool | str) or (isinstance(value, int | float) and math.isfinite(value)):
        return value
    raise ValueError(f"expected a finite number, a Boolean or a string, got {value!r}")


class ControllerSettings(BaseModel):
    """The steering controller: the law, its sensors and its rate (docs/controller-interface.md)."""

    model_config = CONFIG

    enabled: bool = Field(True, description="steer (else both gains stay 1)")
    law: Literal[LAWS] = Field(  # type: ignore[valid-type]
        "difference",
        description=(
            "difference: the paper's law on O2_R - O2_L; local: each arm's gain its own sensor's O2 / O2_ref; "
            "temporal: one sensor, O2 compared over successive beats (run while it falls fast, else turn); "
            "bilateral: O2_R - O2_L with integral action and hysteresis; python: the class controller.python; "
            "fmu: the controller FMU controller.fmu"
        ),
    )
    gain_source: Literal["difference", "local"] | None = Field(
        None, description="the old name of controller.law (its first two laws); set, it must agree with law"
    )
    k_p: float = Field(3.0, ge=0, le=1e6, description="proportional gain on delta = O2_R - O2_L")
    deadband: float = Field(0.005, ge=0, le=1e6, description="|delta| below this counts as 0")
    gain_min: float = Field(0.3, ge=0, le=10.0, description="lowest arm gain")
    gain_max: float = Field(
        1.0, gt=0, le=10.0, description="highest arm gain (every law's ceiling; a user controller's too)"
    )
    t_enable_s: float = Field(1.0, ge=0, description="steering starts at this time")
    pacing: bool = Field(
        False,
        description=(
            "the master paces the cells: each arm beats when the master stimulates it (the cells' t_stim input), "
            "every T_period until the controller commands another period (period_L_s, period_R_s); needs cell "
            "FMUs with the stimulus inputs (docs/cell-model-interface.md)"
        ),
    )
    period_min_s: float = Field(
        0.33, gt=0, le=60.0, description="pacing: the shortest beat period a command may hold [s] (3 Hz)"
    )
    period_max_s: float = Field(
        6.0, gt=0, le=600.0, description="pacing: the longest beat period a command may hold [s] (a skipped beat)"
    )
    rate: Literal["auto", "step", "beat"] = Field(
        "auto",
        description=(
            "when the law is called: step (every communication step), beat (once per beat of the left arm), "
            "auto (the law's own: beat for temporal, step for the others)"
        ),
    )
    sensors_m: list[Sensor] = Field(
        default_factory=list,
        max_length=MAX_SENSORS,
        description=(
            "O2 sensors [x_m, y_m] in the robot's frame (x forward, y left, from the rod midpoint); "
            "empty: the two anterior corner legs (left, right); the bilateral law takes them in (left, right) pairs"
        ),
    )
    k_i_per_s: float = Field(0.0, ge=0, le=1e6, description="bilateral: integral gain on delta [1/s]")
    integral_limit: float = Field(1.0, ge=0, le=10.0, description="bilateral: |integral term| at most this")
    hysteresis: float = Field(
        0.0,
        ge=0,
        le=1e6,
        description=(
            "bilateral: turn fully (weak arm at gain_min) once |delta| exceeds this, and keep turning until "
            "delta changes sign (0: no latch, the proportional law)"
        ),
    )
    turn_when_rising: bool = Field(
        False,
        description=(
            "bilateral: also latch a full turn (to turn_side) when the sensors' mean O2 rose over the last beat "
            "while their difference is inside the hysteresis (the core straight behind: a temporal tie-break); "
            "kept, as any latch, until delta changes sign"
        ),
    )
    run_fraction: float = Field(
        0.7,
        ge=0,
        le=1.0,
        description=(
            "temporal: run straight while the O2 falls per beat at least this fraction of the fastest fall "
            "remembered, else turn"
        ),
    )
    memory_beats: float = Field(
        20.0, gt=0, le=1e6, description="temporal: the remembered fastest fall decays over this many beats"
    )
    turn_side: Literal["left", "right"] = Field(
        "right", description="temporal, and bilateral's turn_when_rising: the side it turns to"
    )
    python: str = Field(
        "",
        description=(
            "python: the controller class, 'module.path:Class' or 'file.py:Class' (beside the scenario); "
            "its code runs in the simulation, as an FMU's does"
        ),
    )
    fmu: str = Field(
        "",
        description=(
            "fmu: the controller FMU (a path, relative to the scenario, or builtin:DifferenceController); "
            "O2 inputs O2_L, O2_R (or O2_1..O2_n for sensors_m), outputs gain_L, gain_R"
        ),
    )
    parameters: dict[str, Annotated[Any, BeforeValidator(_parameter)]] = Field(
        default_factory=dict,
        description="python: keyword arguments of the class; fmu: parameters of the FMU, by name",
    )

    @model_validator(mode="before")
    @classmethod
    def _old_name(cls, data):
        if isinstance(data, dict) and data.get("gain_source") is not None:
            law = data.get("law")
            if law is not None and law != data["gain_source"]:
                raise ValueError(
                    f"gain_source = {data['gain_source']!r} and law = {law!r} disagree (gain_source is law's old name)"
                )
            data = {**data, "law": data["gain_source"], "gain_source": None}
        return data

    @model_validator(mode="after")
    def _rules(self):
        if self.gain_min > self.gain_max:
            raise ValueError(
                f"gain_min: {self.gain_min} is greater than gain_max = {self.gain_max} (steering would do nothing)"
            )
        if self.period_min_s > self.period_max_s:
            raise ValueError(f"period_min_s: {self.period_min_s} is greater than period_max_s = {self.period_max_s}")
        if self.law == "python" and not self.python:
            raise ValueError("python: law = 'python' needs controller.python = 'module:Class' or 'file.py:Class'")
        if self.python and self.law != "python":
            raise ValueError(f"python: set, but law = {self.law!r} (set law = 'python' to use it)")
        if self.parameters and self.law not in ("python", "fmu"):
            raise ValueError("parameters: only a python or fmu controller takes parameters")
        shared = [k for k in SHARED_KEYS if k in self.parameters]
        if self.law == "fmu" and shared:  # the master hands the FMU these keys
            raise ValueError(
                f"parameters.{shared[0]}: the scenario's controller.{shared[0]} is the FMU's {shared[0]} "
                f"(set controller.{shared[0]} instead)"
            )
        if self.turn_when_rising and self.law == "bilateral" and self.hysteresis <= 0:
            raise ValueError("turn_when_rising: the tie-break latches a turn, so it needs hysteresis > 0")
        if self.law == "fmu" and not self.fmu:
            raise ValueError("fmu: law = 'fmu' needs controller.fmu = 'file.fmu' or 'builtin:DifferenceController'")
        if self.fmu and self.law != "fmu":
            raise ValueError(f"fmu: set, but law = {self.law!r} (set law = 'fmu' to use it)")
        n = len(self.sensors_m)
        if self.law in ("difference", "local") and n not in (0, 2):
            raise ValueError(f"sensors_m: the {self.law} law needs two sensors (left, right), got {n}")
        if self.law == "bilateral" and n % 2:
            raise ValueError(f"sensors_m: the bilateral law needs its sensors in (left, right) pairs, got {n} sensors")
        if self.law in ("difference", "local", "bilateral"):  # a swapped pair would steer the wrong way
            for k in range(0, n, 2):
                (_, y_left), (_, y_right) = self.sensors_m[k], self.sensors_m[k + 1]
                if y_left <= y_right:
                    raise ValueError(
                        f"sensors_m[{k}], sensors_m[{k + 1}]: a (left, right) pair, but the left sensor's y_m "
                        f"{y_left:g} is not greater than the right's {y_right:g} (y points left)"
                    )
        return self

    def effective_rate(self) -> str:
        if self.rate != "auto":
            return self.rate
        return "beat" if self.law == "temporal" else "step"
