"""Robots that differ: the ``[variability]`` section, the values it draws from one seed, and the O2 sensor
model through which a controller then reads the field.

Off by default (``variability.seed`` unset: every run is the deterministic robot, to the bit). With a seed,
one robot is drawn at the documented levels (docs/variability.md, ../shared/VARIABILITY.md):

- cells: per joint a lognormal multiplier, median 1, on named cell parameters (log sigma per parameter),
  correlated between the joints of one film (arm) and between the two arms of one robot;
- beats: a spread of the mean beat period between robots and of the conduction speed between films (start
  values of the cells), and each arm's beat-to-beat jitter (white plus a slow correlated part), which the
  master's pacer fires (``cosim.pacing``);
- sensors: what the controller reads of the O2 is the field sampled at the sensor's rate through a
  first-order lag, plus Gaussian noise, rounded to a resolution (the field itself and every metric of it
  stay exact);
- device: per-leg multipliers on the friction coefficients and per-arm multipliers on the joint stiffness.

Every drawn value is a plain number of ``Draw`` (written into metadata.json), and a run is repeated from
that record without the seed: ``variability.cells.multipliers``, ``variability.beats.period_multiplier``
(and ``velocity_multipliers``, ``jitter_seed``), ``variability.sensors.noise_seed`` and
``variability.device.leg_friction`` (and ``arm_stiffness``) set explicitly take the place of what the seed
would draw.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from ..mechanics.robot import JOINT_IDS

CONFIG = ConfigDict(strict=True, allow_inf_nan=False, extra="forbid")

# the default levels and their basis (docs/variability.md)
# Sobie-style sampling, sigma_log 0.1: the tension, the Ca2+ transient's amplitude and its two time constants
CELL_SIGMA_DEFAULT = {"T_ref": 0.1, "Ca_systolic": 0.1, "tau_ttp": 0.1, "tau_decay": 0.1}
RHO_FILM_DEFAULT = 0.8  # assumed: the joints of one film are one tissue (no source gives it)
RHO_ROBOT_DEFAULT = 0.5  # assumed: the two films of one robot come from one culture (no source gives it)
O2_NOISE_DEFAULT = 0.005  # 0.23 mmHg (an optical sensor's resolution, as 1 sigma) over 46 mmHg (O2 = 1)
O2_LAG_DEFAULT_S = 0.02  # tau = T90 / 2.3 of a fibre-optic sensor, T90 20-100 ms
O2_RESOLUTION_DEFAULT = 0.005  # 0.23 mmHg over 46 mmHg
O2_RATE_DEFAULT_HZ = 10.0  # one reading per T90 in liquid (100 ms): faster readings' noise is not independent
PERIOD_SIGMA_DEFAULT = 0.18  # inter-beat interval across chick ventricular clusters, CV 18 % (Clay & DeHaan 1979)
VELOCITY_SIGMA_DEFAULT = 0.13  # NRVM monolayers' longitudinal conduction velocity, 4.5 / 34.6 cm/s (Fast & Kleber 1994)
JITTER_SD_DEFAULT = 0.02  # beat-interval CV of single SA-node cells, 2 % (Wilders & Jongsma 1993): the white part
DRIFT_SD_DEFAULT = 0.02  # assumed: the slow part's size (1/f-like in monolayers, Kucera 2000; no number given)
DRIFT_BEATS_DEFAULT = 20.0  # assumed: its correlation time in beats ("much longer than a period")
LEG_FRICTION_SIGMA_DEFAULT = 0.1  # assumed: no source measures the spread of cast legs' friction
ARM_STIFFNESS_SIGMA_DEFAULT = 0.1  # assumed: E t^3, a 3 % spread of the cast arms' thickness (no source gives it)
ARMS = ("L", "R")


class CellVariability(BaseModel):
    model_config = CONFIG

    enabled: bool = Field(True, description="draw the cells' parameters (with variability.seed)")
    sigma: dict[str, float] = Field(
        default_factory=dict,
        description="log sigma of each cell parameter's lognormal multiplier (median 1), by the FMU's parameter "
        "name, over the defaults (T_ref, Ca_systolic, tau_ttp, tau_decay: 0.1, each where the joint's FMU has "
        "it); 0: not varied",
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
            if not (isinstance(s, float | int) and not isinstance(s, bool)) or not math.isfinite(s) or not 0 <= s <= 3:
                raise ValueError(f"sigma.{name}: {s!r} must be a finite number in [0, 3]")
        if not 0.0 <= self.rho_robot <= self.rho_film <= 1.0:
            raise ValueError(
                f"rho_robot ({self.rho_robot}) and rho_film ({self.rho_film}) must satisfy 0 <= rho_robot <= "
                "rho_film <= 1 (joints of one film are at least as alike as the two films)"
            )
        if self.multipliers is not None:
            missing = sorted(set(JOINT_IDS) - set(self.multipliers))
            if missing:  # a replay is the whole robot: a joint left out would silently lose its variability
                raise ValueError(
                    f"multipliers: no {missing[0]!r}: a replay gives every joint's multipliers "
                    "(metadata.json's variability.cells)"
                )
            unknown = sorted(set(self.multipliers) - set(JOINT_IDS))
            if unknown:
                raise ValueError(f"multipliers: {unknown[0]!r} is not a joint ({', '.join(JOINT_IDS)})")
            for joint, values in self.multipliers.items():
                for name, m in values.items():
                    if not math.isfinite(m) or m <= 0:
                        raise ValueError(f"multipliers.{joint}.{name}: {m!r} must be a finite number > 0")
        return self

    @property
    def sigmas(self) -> dict[str, float]:
        """The parameters varied and their log sigmas: the defaults, then ``sigma`` (0: left out)."""
        return {n: s for n, s in {**CELL_SIGMA_DEFAULT, **self.sigma}.items() if s > 0}

    @property
    def named(self) -> set[str]:
        """The parameters the scenario itself names (``sigma``, ``multipliers``): each must be one the joints'
        FMUs or parameters have; a default one an FMU lacks is not varied there."""
        return {n for n, s in self.sigma.items() if s > 0} | {n for m in (self.multipliers or {}).values() for n in m}


class SensorVariability(BaseModel):
    model_config = CONFIG

    enabled: bool = Field(True, description="read the O2 through the sensor model (with variability.seed)")
    noise_sd: float = Field(O2_NOISE_DEFAULT, ge=0, le=1, description="standard deviation of the O2 noise (O2 units)")
    lag_s: float = Field(O2_LAG_DEFAULT_S, ge=0, le=60, description="time constant of the sensor's first-order lag")
    resolution: float = Field(O2_RESOLUTION_DEFAULT, ge=0, le=1, description="the reading's step (0: none)")
    rate_hz: float = Field(
        O2_RATE_DEFAULT_HZ,
        gt=0,
        le=1e6,
        description="readings a second; the reading is held between them (at most the communication rate)",
    )
    noise_seed: int | None = Field(
        None, ge=0, description="the noise's own seed: a replay (metadata.json), in place of the one the seed draws"
    )


def _lognormal_field(default: float, what: str):
    return Field(default, ge=0, le=3, description=f"log sigma of {what} (lognormal, median 1; 0: none)")


def _check_multipliers(where: str, values: dict[str, float] | None, names=None) -> None:
    for name, m in (values or {}).items():
        if names is not None and name not in names:
            raise ValueError(f"{where}: {name!r} is not one of {', '.join(names)}")
        if not math.isfinite(m) or m <= 0:
            raise ValueError(f"{where}.{name}: {m!r} must be a finite number > 0")


class BeatVariability(BaseModel):
    model_config = CONFIG

    enabled: bool = Field(True, description="draw the beats (with variability.seed)")
    period_sigma: float = _lognormal_field(PERIOD_SIGMA_DEFAULT, "the mean beat period, one per robot")
    velocity_sigma: float = _lognormal_field(VELOCITY_SIGMA_DEFAULT, "the conduction speed, one per arm's film")
    jitter_sd: float = Field(
        JITTER_SD_DEFAULT, ge=0, le=0.5, description="sd of each beat interval's log, white, per arm (0: none)"
    )
    drift_sd: float = Field(
        DRIFT_SD_DEFAULT, ge=0, le=0.5, description="sd of the slow correlated part of the interval's log, per arm"
    )
    drift_beats: float = Field(
        DRIFT_BEATS_DEFAULT, ge=1, le=1e6, description="the slow part's correlation time, in beats (AR(1))"
    )
    period_multiplier: float | None = Field(
        None, gt=0, le=100, description="the robot's mean-period multiplier itself: a replay (metadata.json)"
    )
    velocity_multipliers: dict[str, float] | None = Field(
        None, description="each arm's (L, R) conduction-speed multiplier itself: a replay (metadata.json)"
    )
    jitter_seed: int | None = Field(None, ge=0, description="the jitter's own seed: a replay (metadata.json)")

    @model_validator(mode="after")
    def _valid(self):
        _check_multipliers("velocity_multipliers", self.velocity_multipliers, ARMS)
        return self

    @property
    def jitters(self) -> bool:
        return self.enabled and (self.jitter_sd > 0 or self.drift_sd > 0)


class DeviceVariability(BaseModel):
    model_config = CONFIG

    enabled: bool = Field(True, description="draw the device (with variability.seed)")
    leg_friction_sigma: float = _lognormal_field(
        LEG_FRICTION_SIGMA_DEFAULT, "each leg's multiplier on all its friction coefficients"
    )
    arm_stiffness_sigma: float = _lognormal_field(
        ARM_STIFFNESS_SIGMA_DEFAULT, "each arm's multiplier on its joints' stiffness (and their stop)"
    )
    leg_friction: dict[str, float] | None = Field(
        None, description="each leg's friction multiplier itself, by leg name: a replay (metadata.json)"
    )
    arm_stiffness: dict[str, float] | None = Field(
        None, description="each arm's (L, R) stiffness multiplier itself: a replay (metadata.json)"
    )

    @model_validator(mode="after")
    def _valid(self):
        _check_multipliers("leg_friction", self.leg_friction)  # the names: against the robot's legs (schema)
        _check_multipliers("arm_stiffness", self.arm_stiffness, ARMS)
        return self


class VariabilitySettings(BaseModel):
    """``[variability]``: off unless ``seed`` is set (or a replay's record is)."""

    model_config = CONFIG

    seed: int | None = Field(None, ge=0, description="draws one robot at the levels below; unset: no variability")
    cells: CellVariability = Field(
        default_factory=CellVariability, description="the cells' parameters, per joint (lognormal multipliers)"
    )
    beats: BeatVariability = Field(
        default_factory=BeatVariability, description="the beats: mean period, conduction speed, jitter"
    )
    sensors: SensorVariability = Field(
        default_factory=SensorVariability, description="the O2 sensor the controller reads through"
    )
    device: DeviceVariability = Field(
        default_factory=DeviceVariability, description="the device: each leg's friction, each arm's stiffness"
    )

    @property
    def active(self) -> bool:
        b, d = self.beats, self.device
        replays = (
            self.cells.multipliers,
            b.period_multiplier,
            b.velocity_multipliers,
            b.jitter_seed,
            self.sensors.noise_seed,
            d.leg_friction,
            d.arm_stiffness,
        )
        return self.seed is not None or any(r is not None for r in replays)


def check_lag(v: VariabilitySettings, dt_comm_s: float) -> str | None:
    """Why the sensor cannot be read on the communication step (None: it can): a lag shorter than the step,
    or a reading rate above the communication rate."""
    if not (v.active and v.sensors.enabled):
        return None
    s = v.sensors
    if 0.0 < s.lag_s < dt_comm_s:
        return (
            f"variability.sensors.lag_s: {s.lag_s:g} s is below the communication step "
            f"(simulation.dt_comm_s = {dt_comm_s:g} s): the controller reads the O2 once a step, so a faster lag "
            "is no lag (set 0 for none)"
        )
    if s.rate_hz * dt_comm_s > 1.0 + 1e-9:
        return (
            f"variability.sensors.rate_hz: {s.rate_hz:g} Hz is above the communication rate "
            f"(1 / simulation.dt_comm_s = {1.0 / dt_comm_s:g} Hz): the O2 is read at most once a step"
        )
    return None


class Draw(BaseModel):
    """The drawn robot: every value the seed gave (metadata.json's ``variability``)."""

    model_config = CONFIG

    seed: int | None
    cells: dict[str, dict[str, float]] = Field(default_factory=dict)  # joint -> parameter -> multiplier
    period_multiplier: float | None = None  # the robot's mean beat period
    velocity_multipliers: dict[str, float] = Field(default_factory=dict)  # arm -> conduction speed
    jitter_seed: int | None = None  # each arm's beat intervals (BeatJitter)
    sensor_noise_seed: int | None = None
    leg_friction: dict[str, float] = Field(default_factory=dict)  # leg name -> friction multiplier
    arm_stiffness: dict[str, float] = Field(default_factory=dict)  # arm -> joint stiffness multiplier

    def as_replay(self) -> list[str]:
        """The ``--set`` lines that repeat this robot without its seed."""

        def table(values: dict[str, float]) -> str:
            return "{ " + ", ".join(f"{k} = {m!r}" for k, m in sorted(values.items())) + " }"

        lines = []
        if self.cells:
            body = ", ".join(f"{j} = {table(v)}" for j, v in sorted(self.cells.items()))
            lines.append(f"variability.cells.multipliers={{ {body} }}")
        if self.period_multiplier is not None:
            lines.append(f"variability.beats.period_multiplier={self.period_multiplier!r}")
        if self.velocity_multipliers:
            lines.append(f"variability.beats.velocity_multipliers={table(self.velocity_multipliers)}")
        if self.jitter_seed is not None:
            lines.append(f"variability.beats.jitter_seed={self.jitter_seed}")
        if self.sensor_noise_seed is not None:
            lines.append(f"variability.sensors.noise_seed={self.sensor_noise_seed}")
        if self.leg_friction:
            lines.append(f"variability.device.leg_friction={table(self.leg_friction)}")
        if self.arm_stiffness:
            lines.append(f"variability.device.arm_stiffness={table(self.arm_stiffness)}")
        return lines

    def period_of(self, arm: str) -> float:
        """The multiplier on arm ``arm``'s beat period (1: none)."""
        return 1.0 if self.period_multiplier is None else self.period_multiplier

    def velocity_of(self, arm: str) -> float:
        """The multiplier on arm ``arm``'s conduction speed (1: none)."""
        return self.velocity_multipliers.get(arm, 1.0)


def _seed_of(ss: np.random.SeedSequence) -> int:
    return int(ss.generate_state(1)[0])


def _lognormal(rng, sigma: float, names) -> dict[str, float]:
    return {name: float(math.exp(sigma * rng.standard_normal())) for name in names}


def draw(v: VariabilitySettings, leg_names=()) -> Draw:
    """The values of one robot: from ``v.seed`` (numpy's Generator, one stream per source so that switching
    one source off leaves the others' draws as they were), or the replay's record where it is given.
    ``leg_names``: the robot's legs (``mechanics.robot.build_layout``), each drawn its friction multiplier."""
    if not v.active:
        return Draw(seed=None)
    root = np.random.SeedSequence(v.seed if v.seed is not None else 0)
    cells_ss, sensors_ss, beats_ss, device_ss = root.spawn(4)  # the first two as they were before beats, device
    seeded = v.seed is not None
    out = Draw(seed=v.seed)
    c = v.cells
    if c.enabled and c.multipliers is not None:
        out.cells = {j: dict(m) for j, m in c.multipliers.items()}
    elif c.enabled and seeded and c.sigmas:
        rng = np.random.default_rng(cells_ss)
        sigmas = c.sigmas
        for name in sorted(sigmas):  # sorted: the draw does not depend on the order the file lists them
            sigma = sigmas[name]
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
                out.cells.setdefault(joint, {})[name] = float(math.exp(sigma * z))
    b = v.beats
    if b.enabled:
        period_ss, velocity_ss, jitter_ss = beats_ss.spawn(3)
        if b.period_multiplier is not None:
            out.period_multiplier = b.period_multiplier
        elif seeded and b.period_sigma > 0:
            out.period_multiplier = _lognormal(np.random.default_rng(period_ss), b.period_sigma, ["T"])["T"]
        if b.velocity_multipliers is not None:
            out.velocity_multipliers = dict(b.velocity_multipliers)
        elif seeded and b.velocity_sigma > 0:
            out.velocity_multipliers = _lognormal(np.random.default_rng(velocity_ss), b.velocity_sigma, ARMS)
        if b.jitter_seed is not None and b.jitters:  # a replayed seed with the jitter's sizes at 0 is no jitter
            out.jitter_seed = b.jitter_seed
        elif seeded and b.jitters:
            out.jitter_seed = _seed_of(jitter_ss)
    s = v.sensors
    if s.enabled and s.noise_seed is not None:
        out.sensor_noise_seed = s.noise_seed
    elif s.enabled and seeded:
        out.sensor_noise_seed = _seed_of(sensors_ss)
    d = v.device
    if d.enabled:
        legs_ss, arms_ss = device_ss.spawn(2)
        if d.leg_friction is not None:
            out.leg_friction = dict(d.leg_friction)
        elif seeded and d.leg_friction_sigma > 0:
            out.leg_friction = _lognormal(np.random.default_rng(legs_ss), d.leg_friction_sigma, list(leg_names))
        if d.arm_stiffness is not None:
            out.arm_stiffness = dict(d.arm_stiffness)
        elif seeded and d.arm_stiffness_sigma > 0:
            out.arm_stiffness = _lognormal(np.random.default_rng(arms_ss), d.arm_stiffness_sigma, ARMS)
    return out


def draw_of(settings) -> Draw:
    """The robot ``settings`` (a ``Scenario``, whose draw is cached, or its ``ScenarioSettings``) draws."""
    cached = getattr(settings, "variability_draw", None)
    if cached is not None:
        return cached
    if not settings.variability.active:
        return Draw(seed=None)
    from ..mechanics.robot import build_layout

    return draw(settings.variability, [leg.name for leg in build_layout(settings.robot).legs])


class BeatJitter:
    """Each arm's beat intervals: the pacer's period times exp(w_k + d_k), w white (sd ``jitter_sd``), d an
    AR(1) with stationary sd ``drift_sd`` and correlation time ``drift_beats`` beats; one seeded stream per
    arm, its slow part started from its stationary law."""

    def __init__(self, settings: BeatVariability, seed: int):
        self.jitter_sd, self.drift_sd = settings.jitter_sd, settings.drift_sd
        self.phi = math.exp(-1.0 / settings.drift_beats)
        self.rngs = [np.random.default_rng(ss) for ss in np.random.SeedSequence(seed).spawn(len(ARMS))]
        self.drift = [self.drift_sd * rng.standard_normal() for rng in self.rngs]

    def factor(self, arm: int) -> float:
        """The next interval of arm ``arm`` (0: L, 1: R) over its period."""
        rng = self.rngs[arm]
        w, e = rng.standard_normal(2)
        self.drift[arm] = self.phi * self.drift[arm] + math.sqrt(1.0 - self.phi * self.phi) * self.drift_sd * e
        return math.exp(self.jitter_sd * w + self.drift[arm])


def beat_jitter(settings) -> BeatJitter | None:
    """The run's beat jitter (None: the arms beat at their periods), for the master's pacer."""
    d = draw_of(settings)
    return BeatJitter(settings.variability.beats, d.jitter_seed) if d.jitter_seed is not None else None


class SensorModel:
    """What a controller reads of the O2: the field sampled ``rate_hz`` times a second (the reading held
    between samples) through a first-order lag (time constant ``lag_s``), plus Gaussian noise
    (``noise_sd``), rounded to ``resolution``; one seeded stream per run."""

    def __init__(self, settings: SensorVariability, noise_seed: int):
        self.noise_sd, self.lag_s, self.resolution = settings.noise_sd, settings.lag_s, settings.resolution
        self.rate_hz = settings.rate_hz
        self.rng = np.random.default_rng(noise_seed)
        self._state = None
        self._t_s = None
        self._sample = None  # the index of the held reading
        self._held = None

    def sample_index(self, t_s: float) -> int:
        """The reading that is current at t_s (the k-th: k / rate_hz <= t_s)."""
        return math.floor(t_s * self.rate_hz + 1e-9)

    def next_reading_s(self, t_s: float) -> float:
        """When the reading after the one current at t_s is taken (``sample_index`` counts it from there)."""
        return (self.sample_index(t_s) + 1 - 1e-9) / self.rate_hz

    def read(self, t_s: float, o2: np.ndarray) -> np.ndarray:
        """The reading at t_s (a copy: the caller's own) of the field's values ``o2`` at the sensors."""
        k = self.sample_index(t_s)
        if k != self._sample:
            self._sample = k
            self._held = self._new_reading(t_s, np.asarray(o2, dtype=float))
        return self._held.copy()

    def _new_reading(self, t_s: float, o2: np.ndarray) -> np.ndarray:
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


def sensor_model(settings) -> SensorModel | None:
    """The run's sensor model (None: the controller reads the field as it is)."""
    d = draw_of(settings)
    v = settings.variability
    return SensorModel(v.sensors, d.sensor_noise_seed) if d.sensor_noise_seed is not None else None
