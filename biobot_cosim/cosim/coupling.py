"""The coupling of cells and joints: which FMU drives each joint, how the exchanged values
convert, and the film stretch a joint angle means.

Owns the eight FMU instances of a run (``CellBank``: instantiated, parameterised, exchanged in one
native batch call where it can, closed together), the conversions between interface and FMU
units, and ``FilmStretch`` (joint angle and rate -> lambda and dlambda/dt): what happens during a
run. The checks of a scenario's cell models before a run are ``cosim.checks``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..cells.interface import CellBinding, bind
from ..cells.presets import PRESETS
from ..compiled import njit
from ..errors import FmuError
from ..fmi.batch import BatchExchange
from ..fmi.description import load_model_description
from ..fmi.instance import FmuInstance
from ..mechanics.robot import JOINT_NAMES, SIDES
from .scenario import Scenario

ARM_KEYS = {"L": "left", "R": "right"}
EXTRA_OUTPUTS = ("alpha", "Ca", "T_active")  # recorded where the FMU has them (interface units 1, uM, kPa)


def absent_preset_keys(scenario: Scenario, side: str, joint: str) -> list[str]:
    """The keys the joint's preset sets that its FMU does not have (and no parameter table gives): an
    imported cell model has no prescribed transient, so ``tau_ttp`` of ``ventricular`` is left out."""
    preset = PRESETS[scenario.preset_for(side, joint)]
    if not preset:
        return []
    names = {v.name for v in load_model_description(scenario.fmu_path_for(side, joint)).modelVariables}
    own = getattr(scenario.cell.joints, f"{side}_{joint}")
    given = (
        set(scenario.cell.parameters)
        | set(getattr(scenario.cell, f"{ARM_KEYS[side]}_parameters"))
        | set(own.parameters if own else {})
    )
    return [n for n in preset if n not in names and n not in given]


@dataclass
class CellJoint:
    """One joint's FMU instance and how its values convert to and from the interface's."""

    name: str  # L_J1 .. R_J4
    fmu: FmuInstance
    in_factors: np.ndarray  # lambda, dlambda_dt[, gain]: interface -> FMU units
    gain_in_fmu: bool  # else the orchestrator applies the gain to the torque
    torque_scale: float  # FMU torque (or tension) output -> joint torque [N.m]
    extra_columns: np.ndarray  # output column of alpha, Ca, T_active (-1: the FMU has none)
    extra_scales: np.ndarray  # FMU units -> [1], [uM], [kPa]
    moment_arm_m: float
    clock_s: tuple[float, float] = (1.5, 0.0)  # its own (T_period, phase_offset) [s], the pacer's start
    stim_column: int = -1  # with controller.pacing: the input column of t_stim (t_stim_prev the next)
    stim_factor: float = 1.0  # [s] -> the FMU's unit of t_stim


PACE_ROLES = ("pace_source", "t_stim", "t_stim_prev")  # what controller.pacing needs of a cell FMU


def own_clock_s(values: dict, binding: CellBinding, start_of) -> tuple[float, float]:
    """A joint's own (T_period, phase_offset) [s]: the values a run sets, else the FMU's start values
    (``start_of(name)``), 1.5 s and 0 without either."""
    out = []
    for role, default in (("T_period", 1.5), ("phase_offset", 0.0)):
        name = binding.name(role) or role
        v = values.get(name)
        if v is None:
            v = start_of(name)
        out.append(float(v) / (binding.factor(role) if binding.name(role) else 1.0) if v is not None else default)
    return out[0], out[1]


def first_stimuli_s(T_s: float, offset_s: float) -> tuple[float, float]:
    """(t_stim, t_stim_prev) at t = 0 of a joint paced every T_s from offset_s: its own clock's latest beat
    at or before 0 and the one before (what the cell's own clock would be in)."""
    last = offset_s - math.ceil(offset_s / T_s - 1e-12) * T_s  # any sign of offset_s
    while last > 0:
        last -= T_s
    return last, last - T_s


def master_paces(scenario: Scenario) -> bool:
    """Whether the master's pacer fires the cells' stimuli: ``controller.pacing``, or a drawn beat jitter
    (the cells' own clocks cannot jitter)."""
    return bool(scenario.controller.pacing) or scenario.variability_draw.jitter_seed is not None


def description_start(path: Path):
    """``start_of(name)`` of an FMU file's start values (the SSP export's, which opens no instance)."""
    variables = {v.name: v for v in load_model_description(path).modelVariables}

    return lambda name: _start_value(variables.get(name))


def joint_start_values(
    scenario: Scenario, side: str, index: int, binding: CellBinding, start_of=lambda name: None
) -> dict[str, float]:
    """The FMU parameter values of joint ``index`` of arm ``side``: the preset's and the scenario's,
    the phase offset (the scenario's, plus the wave's x_i / v_C) and the torque sign, in the FMU's names
    and units (what a run sets; the SSP export writes the same); with ``[variability]``, times the drawn
    robot's multipliers, on the FMU's own start value (``start_of(name)``) where the scenario sets none."""
    cell = scenario.cell
    jname = JOINT_NAMES[index]
    values = dict(scenario.cell_parameters(side, jname))
    for name in absent_preset_keys(scenario, side, jname):  # noted by check_cell_models
        del values[name]
    drawn = scenario.variability_draw
    if scenario.variability.active:
        for name, m in drawn.cells.get(f"{side}_{jname}", {}).items():  # multiplied in cell_parameters if set
            if name not in values and (own := start_of(name)) is not None:
                values[name] = own * m
        if drawn.period_multiplier is not None:  # the robot's mean period: on T_period, set or the FMU's own
            name = binding.name("T_period") or "T_period"
            base = values.get(name, start_of(name))
            values[name] = (1.5 * binding.factor("T_period") if base is None else base) * drawn.period_of(side)
    # the arm's (or joint's) own phase_offset, set as a parameter (per-arm pacing), plus the wave's x_i / v_C
    own_offset = values.get(binding.name("phase_offset"), 0.0)
    v_C = cell.wave_speed_m_s * drawn.velocity_of(side)
    wave = cell.joint_x_m[index] / v_C * binding.factor("phase_offset")
    values[binding.name("phase_offset")] = wave + own_offset if own_offset else wave
    if binding.name("tau_sign"):
        values[binding.name("tau_sign")] = float(cell.tau_sign[index]) * binding.factor("tau_sign")
    return values


def open_joint(scenario: Scenario, side: str, index: int, binding: CellBinding) -> CellJoint:
    """One joint's FMU instance, parameterised and initialised, with its conversions."""
    cell = scenario.cell
    jname = JOINT_NAMES[index]
    names = ["lambda", "dlambda_dt"] + (["gain"] if binding.name("gain") else [])
    pacing = master_paces(scenario) and all(binding.name(r) for r in PACE_ROLES)
    stim_column = len(names) if pacing else -1
    inst = FmuInstance(
        scenario.fmu_path_for(side, jname),
        f"{side}_{jname}",
        inputs=[binding.name(r) for r in names + (["t_stim", "t_stim_prev"] if pacing else [])],
        interface=cell.fmi_interface,
        me_max_step_s=cell.me_max_step_s,
    )
    if pacing and inst.integrator is not None:  # model exchange: a new stimulus moves the next time event
        inst.integrator.event_inputs = (binding.name("t_stim"), binding.name("t_stim_prev"))
    try:
        start_of = lambda n: _start(inst, n)  # noqa: E731
        values = joint_start_values(scenario, side, index, binding, start_of)
        clock = own_clock_s(values, binding, start_of)
        if pacing:  # the master's stimuli from the start, where the joint's own clock would be at t = 0
            f = binding.factor("t_stim")
            first, before = first_stimuli_s(*clock)
            values[binding.name("pace_source")] = 1
            values[binding.name("t_stim")], values[binding.name("t_stim_prev")] = first * f, before * f
        torque_role = "T_active" if binding.torque_from_tension else "tau"
        outputs = [binding.name(torque_role)]
        columns, scales = [], []
        for role in EXTRA_OUTPUTS:  # read where the FMU has them, for the record
            if role == torque_role:
                columns.append(0)
            elif binding.name(role):
                columns.append(len(outputs))
                outputs.append(binding.name(role))
            else:
                columns.append(-1)
            scales.append(1.0 / binding.factor(role) if binding.name(role) else np.nan)
        inst.configure_exchange(inst.input_names, outputs)
        inst.initialize(0.0, values)
        sign = float(cell.tau_sign[index])
        # the film's moment arm: the FMU's own, else the scenario's (the paper's d = half the thickness)
        arm = inst.get(["moment_arm"])["moment_arm"] if "moment_arm" in inst.variables else cell.moment_arm_m
        if binding.torque_from_tension:  # tau = tau_sign * T_active [kPa -> Pa] * A_film * d * gain
            scale = sign * 1e3 * cell.A_film_m2 * arm / binding.factor("T_active")
        else:
            scale = 1.0 / binding.factor("tau")
        return CellJoint(
            f"{side}_{jname}",
            inst,
            np.array([binding.factor(r) for r in names]),
            # the FMU's gain scales its own tau; a torque made here from T_active takes the gain here
            bool(binding.name("gain")) and not binding.torque_from_tension,
            scale,
            np.array(columns),
            np.array(scales),
            arm,
            clock,
            stim_column,
            binding.factor("t_stim") if pacing else 1.0,
        )
    except BaseException:
        inst.close()
        raise


def _start(inst: FmuInstance, name: str) -> float | None:
    return _start_value(inst.variables.get(name))


def _start_value(v) -> float | None:
    """A parameter's start value as a number (None: it has none, is not a number, or the variable is not a
    parameter: an output's, a state's or an input's start is no value a run sets)."""
    if v is None or v.causality != "parameter":
        return None
    try:
        return float(v.start) if v.start is not None else None
    except (TypeError, ValueError):
        return None


class CellBank:
    """The eight cell-model instances of a run, exchanged together.

    Raises:
        FmuError: an FMU misses the interface, or fails to instantiate or initialise (every
            instance opened so far is closed again).
    """

    def __init__(self, scenario: Scenario):
        self.joints: list[CellJoint] = []
        try:
            bindings: dict[Path, CellBinding] = {}
            for side in SIDES:
                for i, jname in enumerate(JOINT_NAMES):
                    fmu = scenario.fmu_path_for(side, jname)
                    if fmu not in bindings:
                        binding, problems = bind(fmu, scenario.cell.mapping, scenario.cell.torque_from_tension)
                        if problems:
                            raise FmuError(f"{fmu} does not meet the interface", problems)
                        bindings[fmu] = binding
                    self.joints.append(open_joint(scenario, side, i, bindings[fmu]))
        except BaseException:
            self.close()
            raise
        n = len(self.joints)
        self.in_factors = np.zeros((n, 3))
        for i, j in enumerate(self.joints):
            self.in_factors[i, : len(j.in_factors)] = j.in_factors
        self.gain_in_fmu = np.array([j.gain_in_fmu for j in self.joints])
        self.torque_scale = np.array([j.torque_scale for j in self.joints])
        self.extra_columns = np.array([j.extra_columns for j in self.joints])
        self.extra_scales = np.array([j.extra_scales for j in self.joints])
        self.moment_arm_m = np.array([j.moment_arm_m for j in self.joints])
        # the master's pacing: each joint's own clock (the pacer's start) and where its stimulus inputs go
        self.clocks_s = np.array([j.clock_s for j in self.joints])
        self.paced = bool(self.joints) and all(j.stim_column >= 0 for j in self.joints)
        self._stim_rows = np.arange(n)
        self._stim_cols = np.array([j.stim_column for j in self.joints])
        self._stim_factors = np.array([j.stim_factor for j in self.joints])
        # the compiled input kernel writes the gain column (2) of every row: a joint whose t_stim sits there
        # (an FMU without a gain input) has its stimulus written again after it, at every step
        self._restim = self.paced and bool(np.any(self._stim_cols == 2))
        self._stim = None
        self.batch = BatchExchange.for_instances([j.fmu for j in self.joints])
        # the values of one exchange: inputs (in FMU units), outputs, and in interface units the stretch,
        # its rate, the torques and activations
        width_in = max(len(j.fmu.input_names) for j in self.joints)
        width_out = max(len(j.fmu.output_names) for j in self.joints)
        self._inputs = self.batch.inputs if self.batch is not None else np.zeros((n, width_in))
        self._outputs = np.zeros((n, width_out))
        self.stretch, self.rate = np.ones(n), np.zeros(n)
        self.tau_Nm = np.zeros(n)
        self.extras = np.full((n, len(EXTRA_OUTPUTS)), np.nan)  # alpha [1], Ca [uM], T_active [kPa] per joint
        self._gains = np.ones(n)
        self._torque_scale = self.torque_scale * np.where(self.gain_in_fmu, 1.0, self._gains)
        # the values at the start, as the FMUs give them after initialisation (what t = 0 records), under the
        # gains at t = 0: an FMI master hands the cells those in initialisation, and their torque is the gain
        # times the ungained one (docs/cell-model-interface.md): prepare scales it by them at its first call
        self._at_start = True
        for i, j in enumerate(self.joints):
            j.fmu.check(2, j.fmu.reals.get_outputs(), 0.0, 0.0)
            self._outputs[i, : len(j.fmu.reals.outputs)] = j.fmu.reals.outputs
        _cell_outputs(
            self._outputs, self._torque_scale, self.extra_columns, self.extra_scales, self.tau_Nm, self.extras
        )

    @property
    def instances(self) -> list[FmuInstance]:
        return [j.fmu for j in self.joints]

    def prepare(self, stretch: FilmStretch, angles_rad: np.ndarray, rates_rad_s: np.ndarray, arm_gains) -> None:
        """The inputs of the next exchange: ``self.stretch`` and ``self.rate`` (lambda, dlambda/dt [1/s]
        per joint, from the joint angles and rates) and the arms' gains, in FMU units."""
        if arm_gains[0] != self._gains[0] or arm_gains[1] != self._gains[-1]:
            self._gains[:4], self._gains[4:] = arm_gains[0], arm_gains[1]
            # the orchestrator applies the gain where the FMU takes none
            self._torque_scale = self.torque_scale * np.where(self.gain_in_fmu, 1.0, self._gains)
            if self._at_start:  # a command at t = 0 (controller.t_enable_s = 0): the torque at t = 0 is under it
                self.tau_Nm *= self._gains
        self._at_start = False
        _cell_inputs(
            angles_rad,
            rates_rad_s,
            stretch.per_rad_signed,
            self.in_factors,
            self._gains,
            self._inputs,
            self.stretch,
            self.rate,
        )
        if self._restim and self._stim is not None:
            self._write_stimuli()

    def set_stimuli(self, t_stim_s: np.ndarray, t_stim_prev_s: np.ndarray) -> None:
        """The master's stimuli (controller.pacing): each joint's latest stimulus time and the one before
        [s], the cells' t_stim and t_stim_prev inputs from the next exchange on."""
        self._stim = (np.asarray(t_stim_s, dtype=float), np.asarray(t_stim_prev_s, dtype=float))
        self._write_stimuli()

    def _write_stimuli(self) -> None:
        t_stim, t_prev = self._stim
        self._inputs[self._stim_rows, self._stim_cols] = t_stim * self._stim_factors
        self._inputs[self._stim_rows, self._stim_cols + 1] = t_prev * self._stim_factors

    def exchange(self, t_s: float, dt_s: float) -> int:
        """Step every FMU from t_s by dt_s with the prepared inputs; their torques [N.m] and activations
        go to ``tau_Nm`` and ``alpha``. Returns -1, or the index of the first joint whose torque is not
        finite (an FMU that said OK)."""
        if self.batch is not None:
            out = self.batch.exchange(t_s, dt_s)
        else:
            out = self._outputs
            for i, j in enumerate(self.joints):
                got = j.fmu.exchange(t_s, dt_s, self._inputs[i, : len(j.fmu.input_names)])
                out[i, : len(got)] = got
        return _cell_outputs(out, self._torque_scale, self.extra_columns, self.extra_scales, self.tau_Nm, self.extras)

    @property
    def alpha(self) -> np.ndarray:
        return self.extras[:, 0]

    def start_value(self, name: str) -> float | None:
        """The start value of parameter ``name`` in the first joint's FMU (None: it has none)."""
        v = self.joints[0].fmu.variables.get(name) if self.joints else None
        try:
            return float(v.start) if v is not None and v.start is not None else None
        except (TypeError, ValueError):
            return None

    def close(self) -> None:
        for j in self.joints:
            j.fmu.close()
        self.joints = []


@njit(aot="void(f8[:], f8[:], f8[:], f8[:, :], f8[:], f8[:, :], f8[:], f8[:])")
def _cell_inputs(angles, rates, per_rad_signed, in_factors, gains, inputs, stretch, rate):
    """lambda = 1 - s theta d / L and its rate per joint, and the FMU inputs (in FMU units)."""
    for i in range(angles.size):
        stretch[i] = 1.0 - per_rad_signed[i] * angles[i]
        rate[i] = -per_rad_signed[i] * rates[i]
        inputs[i, 0] = stretch[i] * in_factors[i, 0]
        inputs[i, 1] = rate[i] * in_factors[i, 1]
        if inputs.shape[1] > 2:
            inputs[i, 2] = gains[i] * in_factors[i, 2]


@njit(aot="i8(f8[:, :], f8[:], i8[:, :], f8[:, :], f8[:], f8[:, :])")
def _cell_outputs(outputs, torque_scale, extra_columns, extra_scales, tau, extras):
    """Torques [N.m] and the recorded extras (alpha, Ca, T_active) from the FMU outputs; the first joint
    with a non-finite torque, or -1."""
    bad = -1
    for i in range(tau.size):
        tau[i] = outputs[i, 0] * torque_scale[i]
        for k in range(extras.shape[1]):
            c = extra_columns[i, k]
            extras[i, k] = outputs[i, c] * extra_scales[i, k] if c >= 0 else np.nan
        if bad < 0 and not np.isfinite(tau[i]):
            bad = i
    return bad


class FilmStretch:
    """The film's stretch from the joint angle: lambda = 1 - s * theta * d / L_seg, s = +1 or -1 per joint.

    A film sits at the moment arm d from the joint's neutral axis, so an angle theta strains it by
    theta d / L_seg. With s = tau_sign every film shortens under its own torque; with s = 1 for every
    joint the films all lie on the same side (the anterior ones are lengthened as they push their
    tips down): ``cell.stretch_sign``.
    """

    def __init__(self, tau_sign, moment_arm_m: np.ndarray, segment_length_m: float):
        self.sign = np.asarray(tau_sign, dtype=float)
        self.per_rad = np.asarray(moment_arm_m, dtype=float) / segment_length_m
        self.per_rad_signed = self.sign * self.per_rad

    def __call__(self, angles_rad: np.ndarray, rates_rad_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lambda, dlambda/dt [1/s]) per joint."""
        return 1 - self.per_rad_signed * angles_rad, -self.per_rad_signed * rates_rad_s


@njit(aot="void(f8[:], f8, f8, f8[:], i8[:], f8[:], f8[:], f8[:], f8[:, :])")
def gather_metric_row(r, t, heading, state, index, scale, tau, stretch, extras):
    """The compact row the metrics read at a communication point (orchestrator ``_metric_row``): t,
    heading, ``state[index] * scale`` (rod x y, the works, corner normal forces), then each joint's
    torque, stretch and activation (``extras[:, 0]``). One compiled call: it runs at every step."""
    r[0] = t
    r[1] = heading
    k = 2
    for i in range(index.shape[0]):
        r[k + i] = state[index[i]] * scale[i]
    k += index.shape[0]
    n = tau.shape[0]
    for j in range(n):
        r[k + j] = tau[j]
        r[k + n + j] = stretch[j]
        r[k + 2 * n + j] = extras[j, 0]
