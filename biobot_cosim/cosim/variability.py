"""Robots that differ: the ``[variability]`` section, the values it draws from one seed, and the O2 sensor
model through which a controller then reads the field.

Off by default (``variability.seed`` unset: every run is the deterministic robot, to the bit). With a seed,
one robot is drawn at the documented levels (docs/variability.md, ../shared/VARIABILITY.md):

- cells: per joint a lognormal multiplier, median 1, on named cell parameters (log sigma per parameter),
  correlated between the joints of one film (arm) and between the two arms of one robot;
- sensors: what the controller reads of the O2 is the field through a first-order lag, plus Gaussian
  noise, rounded to a resolution (the field itself and every metric of it stay exact).

Every drawn value is a plain number of ``Draw`` (written into metadata.json), and a run is repeated from
that record without the seed: ``variability.cells.multipliers`` and ``variability.sensors.noise_seed``
set explicitly take the place of what the seed would draw.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from ..mechanics.robot import JOINT_IDS

CONFIG = ConfigDict(strict=True, allow_inf_nan=False, extra="forbid")

# the default levels and their basis (docs/variability.md)
CELL_SIGMA_DEFAULT = {"T_ref": 0.1, "tau_ttp": 0.1, "tau_decay": 0.1}  # Sobie-style sampling, sigma_log 0.1
RHO_FILM_DEFAULT = 0.8  # assumed: the joints of one film are one tissue (no source gives it)
RHO_ROBOT_DEFAULT = 0.5  # assumed: the two films of one robot come from one culture (no source gives it)
O2_NOISE_DEFAULT = 0.005  # 0.23 mmHg (an optical sensor's resolution, as 1 sigma) over 46 mmHg (O2 = 1)
O2_LAG_DEFAULT_S = 0.02  # tau = T90 / 2.3 of a fibre-optic sensor, T90 20-100 ms
O2_RESOLUTION_DEFAULT = 0.005  # 0.23 mmHg over 46 mmHg


class CellVariability(BaseModel):
    model_config = CONFIG

    enabled: bool = Field(True, description="draw the cells' parameters (with variability.seed)")
    sigma: dict[str, float] = Field(
        default_factory=lambda: dict(CELL_SIGMA_DEFAULT),
        description="log sigma of each cell parameter's lognormal multiplier (median 1), by the FMU's parameter name",
    )
    rho_film: float = Field(
        RHO_FILM_DEFAULT,
        ge=-1,
        le=1,
        description="correlation of a parameter's log multiplier between joints of one arm",
    )
    rho_robot: float = Field(
        RHO_ROBOT_DEFAULT, ge=-1, le=1, description="correlation of a parameter's log multiplier between the arms"
    )
    multipliers: dict[str, dict[str, float]] | None = Field(
        None,
        description="the multipliers themselves, per joint (L_J1..R_J4) and parameter: a replay of a drawn robot "
        "(metadata.json's variability.cells), in place of what the seed draws",
    )

    @model_validator(mode="after")
    def _valid(self):
        for name, s in self.sigma.items():
            if not (isinstance(s, float | int) and not isinstance(s, bool)) or not math.isfinite(s) or s < 0:
                raise ValueError(f"sigma.{name}: {s!r} must be a finite number >= 0")
        if not 0.0 <= self.rho_robot <= self.rho_film <= 1.0:
            raise ValueError(
                f"rho_robot ({self.rho_robot}) and rho_film ({self.rho_film}) must satisfy 0 <= rho_robot <= "
                "rho_film <= 1 (joints of one film are at least as alike as the two films)"
            )
        if self.multipliers is not None:
            unknown = sorted(set(self.multipliers) - set(JOINT_IDS))
            if unknown:
                raise ValueError(f"multipliers: {unknown[0]!r} is not a joint ({', '.join(JOINT_IDS)})")
            for joint, values in self.multipliers.items():
                for name, m in values.items():
                    if not math.isfinite(m) or m <= 0:
                        raise ValueError(f"multipliers.{joint}.{name}: {m!r} must be a finite number > 0")
        return self


class SensorVariability(BaseModel):
    model_config = CONFIG

    enabled: bool = Field(True, description="read the O2 through the sensor model (with variability.seed)")
    noise_sd: float = Field(O2_NOISE_DEFAULT, ge=0, le=1, description="standard deviation of the O2 noise (O2 units)")
    lag_s: float = Field(O2_LAG_DEFAULT_S, ge=0, le=60, description="time constant of the sensor's first-order lag")
    resolution: float = Field(O2_RESOLUTION_DEFAULT, ge=0, le=1, description="the reading's step (0: none)")
    noise_seed: int | None = Field(
        None, ge=0, description="the noise's own seed: a replay (metadata.json), in place of the one the seed draws"
    )


class VariabilitySettings(BaseModel):
    """``[variability]``: off unless ``seed`` is set (or a replay's record is)."""

    model_config = CONFIG

    seed: int | None = Field(None, ge=0, description="draws one robot at the levels below; unset: no variability")
    cells: CellVariability = Field(
        default_factory=CellVariability, description="the cells' parameters, per joint (lognormal multipliers)"
    )
    sensors: SensorVariability = Field(
        default_factory=SensorVariability, description="the O2 sensor the controller reads through"
    )

    @property
    def active(self) -> bool:
        return self.seed is not None or self.cells.multipliers is not None or self.sensors.noise_seed is not None


def check_lag(v: VariabilitySettings, dt_comm_s: float) -> str | None:
    """Why the sensor lag cannot be integrated on the communication step (None: it can)."""
    if v.active and v.sensors.enabled and 0.0 < v.sensors.lag_s < dt_comm_s:
        return (
            f"variability.sensors.lag_s: {v.sensors.lag_s:g} s is below the communication step "
            f"(simulation.dt_comm_s = {dt_comm_s:g} s): the controller reads the O2 once a step, so a faster lag "
            "is no lag (set 0 for none)"
        )
    return None


class Draw(BaseModel):
    """The drawn robot: every value the seed gave (metadata.json's ``variability``)."""

    model_config = CONFIG

    seed: int | None
    cells: dict[str, dict[str, float]] = Field(default_factory=dict)  # joint -> parameter -> multiplier
    sensor_noise_seed: int | None = None

    def as_replay(self) -> list[str]:
        """The ``--set`` lines that repeat this robot without its seed."""
        lines = []
        if self.cells:
            body = ", ".join(
                f"{j} = {{ " + ", ".join(f"{k} = {m!r}" for k, m in sorted(v.items())) + " }"
                for j, v in sorted(self.cells.items())
            )
            lines.append(f"variability.cells.multipliers={{ {body} }}")
        if self.sensor_noise_seed is not None:
            lines.append(f"variability.sensors.noise_seed={self.sensor_noise_seed}")
        return lines


def draw(v: VariabilitySettings) -> Draw:
    """The values of one robot: from ``v.seed`` (numpy's Generator, one stream per source so that switching
    one source off leaves the others' draws as they were), or the replay's record where it is given."""
    if not v.active:
        return Draw(seed=None)
    root = np.random.SeedSequence(v.seed if v.seed is not None else 0)
    cells_ss, sensors_ss = root.spawn(2)
    out = Draw(seed=v.seed)
    c = v.cells
    if c.enabled and c.multipliers is not None:
        out.cells = {j: dict(m) for j, m in c.multipliers.items()}
    elif c.enabled and v.seed is not None and c.sigma:
        rng = np.random.default_rng(cells_ss)
        for name in sorted(c.sigma):  # sorted: the draw does not depend on the order the file lists them
            z_robot = rng.standard_normal()
            z_arm = rng.standard_normal(2)
            z_joint = rng.standard_normal(len(JOINT_IDS))
            for k, joint in enumerate(JOINT_IDS):
                arm = 0 if joint.startswith("L") else 1
                z = (
                    math.sqrt(c.rho_robot) * z_robot
                    + math.sqrt(c.rho_film - c.rho_robot) * z_arm[arm]
                    + math.sqrt(1.0 - c.rho_film) * z_joint[k]
                )
                out.cells.setdefault(joint, {})[name] = float(math.exp(c.sigma[name] * z))
    s = v.sensors
    if s.enabled and s.noise_seed is not None:
        out.sensor_noise_seed = s.noise_seed
    elif s.enabled and v.seed is not None:
        out.sensor_noise_seed = int(sensors_ss.generate_state(1)[0])
    return out


class SensorModel:
    """What a controller reads of the O2: the field's values through a first-order lag (time constant
    ``lag_s``), plus Gaussian noise (``noise_sd``), rounded to ``resolution``; one seeded stream per run."""

    def __init__(self, settings: SensorVariability, noise_seed: int):
        self.noise_sd, self.lag_s, self.resolution = settings.noise_sd, settings.lag_s, settings.resolution
        self.rng = np.random.default_rng(noise_seed)
        self._state = None
        self._t_s = None

    def read(self, t_s: float, o2: np.ndarray) -> np.ndarray:
        o2 = np.asarray(o2, dtype=float)
        if self._state is None or self.lag_s <= 0.0:
            self._state = o2.copy()
        else:
            a = 1.0 - math.exp(-(t_s - self._t_s) / self.lag_s)
            self._state = self._state + a * (o2 - self._state)
        self._t_s = t_s
        out = self._state + self.noise_sd * self.rng.standard_normal(o2.shape)
        if self.resolution > 0.0:
            out = np.round(out / self.resolution) * self.resolution
        return out


def sensor_model(v: VariabilitySettings) -> SensorModel | None:
    """The run's sensor model (None: the controller reads the field as it is)."""
    d = draw(v)
    return SensorModel(v.sensors, d.sensor_noise_seed) if d.sensor_noise_seed is not None else None
