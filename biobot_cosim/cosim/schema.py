"""The scenario schema: every section and key a scenario file may hold, with its type, unit
(in the key's name), range, default and meaning, and the rules that join keys.

The one place where the defaults of a run live. The robot and friction sections are the
mechanics layer's own parameter models; the other sections are defined here. Validation,
defaults, the key reference (``docs/scenario-reference.md``, written by ``reference_markdown``)
and the checks of events all come from these models. Pure data: no files, no FMUs.
"""

from __future__ import annotations

import math
import re
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    TypeAdapter,
    ValidationError,
    create_model,
    model_validator,
)

from ..cells.presets import PRESETS
from ..controllers.settings import ControllerSettings
from ..environment.oxygen import OxygenSettings
from ..mechanics.force_laws import FrictionParameters
from ..mechanics.robot import JOINT_IDS, RobotParameters, build_layout
from .variability import VariabilitySettings, check_lag

CONFIG = ConfigDict(strict=True, allow_inf_nan=False, extra="forbid")
PRESET_NAMES = tuple(PRESETS)
MAX_COMMUNICATION_STEPS = 1e8  # more than a day of wall time at any step: surely a typo
MAX_SUBSTEPS = 1e6
NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+-]{0,99}$")


def _as_tuple(value):
    return tuple(value) if isinstance(value, list) else value


FourFloats = Annotated[tuple[float, float, float, float], BeforeValidator(_as_tuple)]


def _parameter_value(value):
    """An FMU parameter: a finite number, or true/false for a Boolean one."""
    if isinstance(value, bool) or (isinstance(value, int | float) and math.isfinite(value)):
        return value
    raise ValueError(f"expected a finite number (or true or false), got {value!r}")


ParameterValue = Annotated[Any, BeforeValidator(_parameter_value)]


# Named step settings. The defaults (2 ms steps, the legs' Jacobians every 6 ms, M every 84 ms) are the
# fastest that keep every headline metric of the four paper conditions within 0.5 % of "reference":
# the finest steps we can afford (benchmarks/accuracy_budget.py, docs/numerical-checks.md). The
# preset sets the keys below and may not be combined with them.
ACCURACY_PRESETS = {
    "default": {},
    "reference": {"dt_comm_s": 5e-5, "dt_physics_s": 5e-5, "kinematics_every": 1, "mass_matrix_every": 1},
}


class Simulation(BaseModel):
    """Time: how long, the communication and physics steps, and the coupling."""

    model_config = CONFIG

    accuracy: Literal[tuple(ACCURACY_PRESETS)] = Field(  # type: ignore[valid-type]
        "default",
        description="step settings: default (the fastest inside the error budget) or reference (the "
        "finest: 0.05 ms steps, M and J refreshed every step); reference sets dt_comm_s, "
        "dt_physics_s and kinematics_every",
    )

    @model_validator(mode="before")
    @classmethod
    def _apply_accuracy(cls, data):
        if not isinstance(data, dict) or not isinstance(data.get("accuracy"), str):
            return data
        preset = ACCURACY_PRESETS.get(data["accuracy"])
        if not preset:
            return data
        clash = sorted(k for k in preset if k in data)
        if clash:  # one problem, one message (no "; ": that would read as two)
            names = ", ".join(clash)
            raise ValueError(
                f"accuracy: {data['accuracy']!r} sets {names} itself: leave {names} out, or drop the preset"
            )
        return {**data, **preset}

    duration_s: float = Field(60.0, gt=0, description="simulated time")
    start_heading_deg: float = Field(
        0.0, ge=-360, le=360, description="the robot's heading at t = 0, from world +x towards +y (left)"
    )
    dt_comm_s: float = Field(
        2e-3, ge=1e-7, le=1.0, description="communication step: FMUs and mechanics exchange values every dt_comm_s"
    )
    dt_physics_s: float = Field(
        2e-3, ge=1e-7, le=1.0, description="physics step of the mechanics (dt_comm_s must be a whole multiple)"
    )
    stop_at_target: bool = Field(
        False,
        description=(
            "end the run (complete) at the communication point where the rod midpoint first comes within "
            "environment.target_radius_m of the target (a navigation benchmark needs no more)"
        ),
    )
    master: Literal["jacobi", "gauss-seidel"] = Field(
        "gauss-seidel",
        description="coupling: jacobi (both sides use the values at t_k) or gauss-seidel (the FMUs "
        "step first; the mechanics uses their torques at t_k+1)",
    )
    torque_hold: Literal["constant", "linear"] = Field(
        "constant",
        description="the FMU torque over the physics substeps: held, or interpolated (extrapolated with jacobi)",
    )
    kinematics_every: int = Field(
        3, ge=1, le=100000, description="the legs' positions and Jacobians are refreshed every this many physics steps"
    )
    mass_matrix_every: int = Field(
        42,
        ge=1,
        le=100000,
        description="the mass matrix and the bias forces are refreshed every this many physics "
        "steps (a whole multiple of kinematics_every)",
    )

    @model_validator(mode="after")
    def _steps_divide(self):
        problems = []
        ratio = self.dt_comm_s / self.dt_physics_s
        n = self.duration_s / self.dt_comm_s
        if ratio > MAX_SUBSTEPS:
            problems.append(
                f"dt_physics_s: {self.dt_physics_s} is more than {MAX_SUBSTEPS:g} times smaller than "
                f"dt_comm_s = {self.dt_comm_s}"
            )
        elif self.dt_comm_s < self.dt_physics_s or abs(ratio - round(ratio)) > 1e-9 * ratio:
            problems.append(
                f"dt_comm_s: {self.dt_comm_s} is not a whole multiple of dt_physics_s = {self.dt_physics_s}"
            )
        if n > MAX_COMMUNICATION_STEPS:
            problems.append(
                f"duration_s: {self.duration_s} s is more than {MAX_COMMUNICATION_STEPS:g} communication "
                f"steps of {self.dt_comm_s} s"
            )
        elif n < 1 - 1e-9:  # 1e-300 s is a whole number of steps too: none
            problems.append(
                f"duration_s: {self.duration_s} s is shorter than one communication step of {self.dt_comm_s} s"
            )
        elif abs(n - round(n)) > 1e-9 * max(n, 1):
            problems.append(
                f"duration_s: {self.duration_s} is not a whole number of communication steps of {self.dt_comm_s} s"
            )
        if self.mass_matrix_every % self.kinematics_every:
            problems.append(
                f"mass_matrix_every: {self.mass_matrix_every} is not a whole multiple of "
                f"kinematics_every = {self.kinematics_every}"
            )
        if problems:
            raise ValueError("; ".join(problems))
        return self

    @property
    def n_comm(self) -> int:
        return int(round(self.duration_s / self.dt_comm_s))

    @property
    def n_sub(self) -> int:
        return int(round(self.dt_comm_s / self.dt_physics_s))


class JointCell(BaseModel):
    """One joint's own cell model, over its arm's and the robot's."""

    model_config = CONFIG

    fmu: str | None = Field(None, description="this joint's FMU (a path, or builtin:<Model>)")
    preset: Literal[PRESET_NAMES] | None = Field(None, description="this joint's phenotype preset")  # type: ignore[valid-type]
    parameters: dict[str, ParameterValue] = Field(
        default_factory=dict, description="FMU parameters of this joint, over the arm's"
    )


JointCells = create_model(
    "JointCells", __config__=CONFIG, **{j: (JointCell | None, Field(None, description=f"joint {j}")) for j in JOINT_IDS}
)


class Cell(BaseModel):
    """The cell model: which FMU drives each joint, its parameters, and how its values convert."""

    model_config = CONFIG

    fmu: str = Field(
        "builtin:LandCardiomyocyte",
        description="the FMU of every joint: a .fmu path (relative to the scenario file that sets it) "
        "or builtin:<Model> / builtin:fmi3/<Model> for the project's own FMUs",
    )
    preset: Literal[PRESET_NAMES] = Field(
        "ventricular",
        description="phenotype preset (sets T_ref, tau_ttp, "  # type: ignore[valid-type]
        "tau_decay; none for other cell models)",
    )
    left_fmu: str = Field("", description="the left arm's FMU (empty: cell.fmu)")
    right_fmu: str = Field("", description="the right arm's FMU (empty: cell.fmu)")
    left_preset: Literal[("",) + PRESET_NAMES] = Field("", description="the left arm's preset (empty: cell.preset)")  # type: ignore[valid-type]
    right_preset: Literal[("",) + PRESET_NAMES] = Field("", description="the right arm's preset (empty: cell.preset)")  # type: ignore[valid-type]
    wave_speed_m_s: float = Field(
        4e-3,
        gt=0,
        le=10.0,
        description="speed of the activation wave: joint i starts joint_x_m[i] / wave_speed_m_s after J1",
    )
    joint_x_m: FourFloats = Field((0.0, 1e-3, 2e-3, 3e-3), description="positions of J1..J4 along the wave")
    tau_sign: FourFloats = Field((1.0, 1.0, -1.0, -1.0), description="torque sign of J1..J4 (+1 or -1)")
    stretch_sign: Literal["per-joint", "common"] = Field(
        "per-joint",
        description="film stretch: per-joint, lambda = 1 - tau_sign theta d / L (every film shortens "
        "under its own torque), or common, lambda = 1 - theta d / L for every joint (the "
        "anterior films, pushing their tips down, are lengthened)",
    )
    parameters: dict[str, ParameterValue] = Field(default_factory=dict, description="FMU parameters of every joint")
    left_parameters: dict[str, ParameterValue] = Field(
        default_factory=dict, description="FMU parameters of the left arm, over cell.parameters"
    )
    right_parameters: dict[str, ParameterValue] = Field(
        default_factory=dict, description="FMU parameters of the right arm"
    )
    joints: JointCells = Field(
        default_factory=JointCells,  # type: ignore[valid-type]
        description="per joint: [cell.joints.L_J3] fmu / preset / parameters",
    )
    mapping: dict[str, str] = Field(
        default_factory=dict, description="role -> FMU variable, for FMUs that name things differently"
    )
    torque_from_tension: bool = Field(
        False, description="the FMU gives T_active (a stress) and no torque: the orchestrator forms the torque"
    )
    fmi_interface: Literal["auto", "co-simulation", "model-exchange"] = Field(
        "auto", description="the FMI interface: co-simulation where the FMU has it (auto), else model exchange"
    )
    me_max_step_s: float = Field(
        1e-4,
        ge=1e-7,  # the finest step any model here needs (cells.importer.solvers.MIN_STEP_S); 1e-300 never ended
        le=1.0,
        description="model exchange: the longest RK4 step the orchestrator takes (1e-7 s at the finest)",
    )
    hypoxia_force_drop: float = Field(
        0.0,
        ge=0,
        le=1.0,
        description=(
            "the share of an arm's force its cells lose in hypoxia (0: none; docs/modelling-choices.md); "
            "every controller's command is multiplied by 1 - drop x the arm's hypoxia"
        ),
    )
    hypoxia_O2_normoxic: float = Field(1.0, ge=0, le=1e6, description="O2 at and above which the cells give full force")
    hypoxia_O2_hypoxic: float = Field(
        0.2,
        ge=0,
        le=1e6,
        description=(
            "O2 at and below which they lose hypoxia_force_drop (linear between; at most hypoxia_O2_normoxic: "
            "equal, a step from full force to the drop at that O2)"
        ),
    )
    A_film_m2: float = Field(1e-7, gt=0, le=1.0, description="film cross-section, for torque_from_tension")
    moment_arm_m: float = Field(
        5e-4, gt=0, le=1.0, description="film moment arm d (used where the FMU has no moment_arm of its own)"
    )

    @model_validator(mode="after")
    def _signs(self):
        if any(s not in (1.0, -1.0) for s in self.tau_sign):
            raise ValueError(f"tau_sign: {list(self.tau_sign)} must be +1 or -1 for each joint")
        if not self.fmu.strip():
            raise ValueError("fmu: empty: name an FMU file (relative to the scenario file) or builtin:<Model>")
        if self.hypoxia_O2_hypoxic > self.hypoxia_O2_normoxic:  # the ramp would switch the hypoxia off
            raise ValueError(
                f"hypoxia_O2_hypoxic: {self.hypoxia_O2_hypoxic:g} is above hypoxia_O2_normoxic = "
                f"{self.hypoxia_O2_normoxic:g}: the force falls from normoxic down to hypoxic (equal: a step there)"
            )
        return self


Environment = OxygenSettings  # the [environment] section: the O2 field and the target


Controller = ControllerSettings  # the [controller] section: controllers.settings


class Output(BaseModel):
    """What a run writes."""

    model_config = CONFIG

    signals: list[str] = Field(
        default_factory=lambda: ["*"],
        description="glob patterns of the signals written to timeseries.csv (t_s always); the metrics use all",
    )
    interval_s: float = Field(
        0.01,
        gt=0,
        description="a row of the time series every interval_s (a whole number "
        "of communication steps; the metrics see every communication point, whatever the interval)",
    )
    metrics_t_start_s: float = Field(5.0, ge=0, description="steady-state metrics over t >= this")


EVENT_SECTIONS = {"environment": Environment, "controller": Controller}


# keys no event may set (what the run's metrics are measured against)
FIXED_BY_EVENTS = ("environment.target_x_m", "environment.target_y_m", "environment.target_radius_m")


class Event(BaseModel):
    """At t_s, set an environment or controller key to value (``[[events]]``; not the target:
    ``FIXED_BY_EVENTS``)."""

    model_config = CONFIG

    t_s: float = Field(ge=0, description="when")
    set: str = Field(description="the key, as environment.<key> or controller.<key>")
    value: Any = Field(description="the new value, of the key's type")

    @model_validator(mode="after")
    def _names_a_key(self):
        section, _, key = self.set.partition(".")
        model = EVENT_SECTIONS.get(section)
        if model is None or key not in model.model_fields:
            fixed = (*FIXED_BY_EVENTS, "controller.pacing", "controller.gain_source")  # set for the whole run
            known = ", ".join(
                f"{s}.{k}" for s, m in EVENT_SECTIONS.items() for k in m.model_fields if f"{s}.{k}" not in fixed
            )
            raise ValueError(f"set: {self.set!r} is not an environment.* or controller.* key (known: {known})")
        if self.set in FIXED_BY_EVENTS:  # the run's arrival and every navigation metric measure from it
            raise ValueError(
                f"set: {self.set!r}: the target is the run's, fixed from its start (stop_at_target and the "
                "navigation metrics measure from it): set environment.target_* in the scenario, or move the "
                "field (environment.centre_x_m, ...) at the event"
            )
        try:  # the value must be of the key's type and in its range (the rules between keys: below)
            field = model.model_fields[key]
            TypeAdapter(Annotated[field.annotation, field]).validate_python(self.value, strict=True)
        except ValidationError as exc:
            why = exc.errors()[0]["msg"].removeprefix("Value error, ")
            raise ValueError(f"value: {self.value!r} is not a valid {self.set}: {why}") from None
        return self


class ScenarioSettings(BaseModel):
    """A whole scenario file, after ``extends`` and ``--set``."""

    model_config = CONFIG

    name: str | None = Field(None, description="the run's name and its result folder (default: the file's stem)")
    description: str = Field("", description="free text")
    simulation: Simulation = Field(default_factory=Simulation)
    robot: RobotParameters = Field(default_factory=RobotParameters)
    friction: FrictionParameters = Field(default_factory=FrictionParameters)
    cell: Cell = Field(default_factory=Cell)
    environment: Environment = Field(default_factory=Environment)
    controller: Controller = Field(default_factory=Controller)
    output: Output = Field(default_factory=Output)
    variability: VariabilitySettings = Field(
        default_factory=VariabilitySettings,
        description="robots that differ: off unless seed is set (docs/variability.md)",
    )
    events: list[Event] = Field(default_factory=list, description="time-triggered changes (see [[events]])")

    @model_validator(mode="after")
    def _sensor_lag_fits_the_step(self):
        why = check_lag(self.variability, self.simulation.dt_comm_s)
        if why:
            raise ValueError(why)
        c, dt = self.controller, self.simulation.dt_comm_s
        if c.pacing and c.period_min_s < dt * (1 - 1e-9):  # the pacer fires at most one stimulus an arm a step
            raise ValueError(
                f"controller.period_min_s: {c.period_min_s:g} s is below the communication step "
                f"(simulation.dt_comm_s = {dt:g} s): the master paces a beat at most once a step"
            )
        given = self.variability.device.leg_friction
        if given:
            legs = [leg.name for leg in build_layout(self.robot).legs]
            unknown = sorted(set(given) - set(legs))
            if unknown:
                raise ValueError(
                    f"variability.device.leg_friction: {unknown[0]!r} is not a leg of this robot ({', '.join(legs)})"
                )
        return self

    @model_validator(mode="after")
    def _events_keep_the_rules(self):
        """Each event, applied in time order to the scenario's own sections, must leave them valid
        (a switch to a grid needs its file and extent, gain_min <= gain_max, ...) and fall in the run."""
        sections = {"environment": self.environment, "controller": self.controller}
        for k, ev in sorted(enumerate(self.events), key=lambda item: item[1].t_s):
            if ev.t_s > self.simulation.duration_s:
                raise ValueError(
                    f"events[{k}].t_s: {ev.t_s} is after the end of the run (simulation.duration_s = "
                    f"{self.simulation.duration_s}): the event would never apply"
                )
            section, _, key = ev.set.partition(".")
            if ev.set == "controller.pacing" and bool(ev.value) != self.controller.pacing:
                raise ValueError(
                    f"events[{k}].value: controller.pacing = {ev.value!r} at t = {ev.t_s:g} s: pacing is set for "
                    "the whole run (the cells start on the master's stimuli or on their own clocks); set "
                    "controller.pacing in the scenario"
                )
            model = sections[section]
            try:
                sections[section] = type(model).model_validate({**model.model_dump(), key: ev.value})
            except ValidationError as exc:
                why = "; ".join(e["msg"].removeprefix("Value error, ") for e in exc.errors())
                raise ValueError(f"events[{k}]: at t = {ev.t_s} s, {ev.set} = {ev.value!r}: {why}") from None
        return self

    @model_validator(mode="after")
    def _stop_at_a_target(self):
        if self.simulation.stop_at_target and self.environment.target_m is None:
            raise ValueError(
                "simulation.stop_at_target: there is no target to stop at (set environment.target_x_m and target_y_m)"
            )
        return self

    @model_validator(mode="after")
    def _local_gains_need_a_reference(self):
        if self.controller.law == "local" and self.environment.O2_ref <= 0:
            raise ValueError(
                "controller.law: 'local' divides the legs' O2 by environment.O2_ref, which is 0 "
                "(both arms would sit at gain_min)"
            )
        return self

    @model_validator(mode="after")
    def _output_on_the_communication_grid(self):
        ratio = self.output.interval_s / self.simulation.dt_comm_s
        if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise ValueError(
                f"output.interval_s: {self.output.interval_s} is not a whole number of communication "
                f"steps of simulation.dt_comm_s = {self.simulation.dt_comm_s}"
            )
        return self


SECTIONS = {
    name: f.annotation
    for name, f in ScenarioSettings.model_fields.items()
    if isinstance(f.annotation, type) and issubclass(f.annotation, BaseModel)
}


def check_name(name: Any) -> str | None:
    """Why ``name`` cannot be a run's name (a folder name), or None."""
    if not isinstance(name, str):
        return f"expected a string, got {name!r}"
    if not NAME_PATTERN.fullmatch(name) or name in (".", ".."):  # fullmatch: `$` lets "VS\n" pass
        return (
            f"{name!r} is not a usable folder name: 1-100 letters, digits and . _ + -, starting with a letter or digit"
        )
    return None


def _constraints(field) -> str:
    parts = []
    for m in field.metadata:
        for attr, sym in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
            v = getattr(m, attr, None)
            if v is not None:
                parts.append(f"{sym} {v:g}" if isinstance(v, float | int) else f"{sym} {v}")
    return ", ".join(parts)


def _type_name(annotation) -> str:
    """A reader's name for a field's type (no '|': the reference is a Markdown table)."""
    import typing

    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin is typing.Annotated:
        return _type_name(args[0])
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in args)
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        names = [_type_name(a) for a in args if a is not type(None)]
        return " or ".join(names) + (" (or unset)" if type(None) in args else "")
    if origin is tuple:
        return "list of numbers" if args[-1:] == (Ellipsis,) else f"{len(args)} numbers"
    if origin is list:
        inner = _type_name(args[0])
        return f"list of ({inner})" if inner.endswith("s") else f"list of {inner}s"  # of (2 numbers): pairs
    if origin is dict:
        return "table"
    return {float: "number", int: "integer", bool: "boolean", str: "string"}.get(
        annotation, getattr(annotation, "__name__", "?")
    )


def _default_text(field) -> str:
    if field.default_factory is not None:
        value = field.default_factory()
        return "" if isinstance(value, BaseModel) else repr(value)
    if field.is_required():
        return "required"
    value = field.default
    return repr(list(value)) if isinstance(value, tuple) else repr(value)


UNIT_SUFFIXES = {  # the unit a key name ends with, longest first
    "_N_m_s_rad": "N.m.s/rad",
    "_N_m_rad": "N.m/rad",
    "_N_s_m": "N.s/m",
    "_kg_m3": "kg/m^3",
    "_per_m": "1/m",
    "_per_s": "1/s",
    "_m_s2": "m/s^2",
    "_N_m": "N/m",
    "_m_s": "m/s",
    "_m2": "m^2",
    "_kPa": "kPa",
    "_Pa": "Pa",
    "_deg": "deg",
    "_rad": "rad",
    "_kg": "kg",
    "_uM": "uM",
    "_s": "s",
    "_m": "m",
    "_N": "N",
}
UNITS = {  # keys whose name carries no unit
    "T_ref": "kPa",
    "O2_ref": "1 (normalised O2)",
    "O2_min": "1 (normalised O2)",
    "k_p": "1 (per unit of O2)",
    "deadband": "1 (normalised O2)",
    "grid_file": "path",
    "fmu": "path",
    "left_fmu": "path",
    "right_fmu": "path",
}


def unit_of(name: str, annotation=None) -> str:
    """The unit of a key, from its name's suffix (``_m_s`` -> m/s), else from ``UNITS``; "1" for a
    number without one, "" for text and choices."""
    if name in UNITS:
        return UNITS[name]
    for suffix, unit in UNITS_BY_SUFFIX:
        if name.endswith(suffix):
            return unit
    return "1" if _type_name(annotation).split(" ")[0] in ("number", "integer", "list", "4", "2") else ""


UNITS_BY_SUFFIX = sorted(UNIT_SUFFIXES.items(), key=lambda kv: -len(kv[0]))


def reference_markdown() -> str:
    """The key reference: every section and key with type, unit, range, default and meaning."""
    lines = [
        "# Scenario key reference",
        "",
        "Generated from the schema (`biobot_cosim/cosim/schema.py`) by "
        "`biobot-cosim scenario-reference -o docs/scenario-reference.md`; a test fails when this file is stale.",
        'Units are in the key names (`_s`, `_m`, `_N_m`, ...) and in the unit column; "1" marks a ratio or count.',
        "",
    ]
    top = [(n, f) for n, f in ScenarioSettings.model_fields.items() if n not in SECTIONS]
    lines += ["## Top level", "", "| key | type | unit | range | default | meaning |", "|---|---|---|---|---|---|"]
    for name, f in top:
        lines.append(f"| `{name}` | {_type_name(f.annotation)} | | | {_default_text(f)} | {f.description or ''} |")
    lines += [
        "",
        "Each `[[events]]` entry: `t_s` (>= 0), `set` (`environment.<key>` or `controller.<key>`) and "
        "`value` (of that key's type).",
        "",
    ]
    for section, model in SECTIONS.items():
        lines += [
            f"## [{section}]",
            "",
            (model.__doc__ or "").strip().replace("\n    ", " ").replace("``", "`"),
            "",
            "| key | type | unit | range | default | meaning |",
            "|---|---|---|---|---|---|",
        ]
        for name, f in model.model_fields.items():
            if section == "cell" and name == "joints":
                lines.append(f"| `joints.<L_J1..R_J4>` | table: fmu, preset, parameters | | | | {f.description} |")
                continue
            lines.append(
                f"| `{name}` | {_type_name(f.annotation)} | {unit_of(name, f.annotation)} | {_constraints(f)} | "
                f"{_default_text(f)} | {f.description or ''} |"
            )
        lines.append("")
    return "\n".join(lines)
