"""What the mechanics FMU does, whichever wrapper packs it: its variables (declared once, through the
wrapper's own variable classes) and its life cycle around ``MechanicsModel``. ``mechanics_fmu``
(pythonfmu, FMI 2.0) and ``mechanics_fmu3`` (pythonfmu3, FMI 3.0) only adapt it."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from biobot_cosim.errors import BiobotError
from biobot_cosim.mechanics.robot import JOINT_IDS
from biobot_cosim.system.build import package_version, refuse_start_time
from biobot_cosim.system.mechanics_model import MechanicsModel, scalar_keys, settings_from
from biobot_cosim.system.wrapper_safety import WrapperSafe

MODEL_NAME = "BiobotMechanics"
# the scenario an SSP package packs into its copy of the mechanics FMU (resources/): the settings every
# master delivers (a String parameter some masters drop, OMSimulator among them)
PACKED_SCENARIO = "scenario.json"
DESCRIPTION = (
    "biobot-cosim H-robot mechanics (PyBullet + implicit contact and friction), film stretch and O2 "
    "steering; needs a Python host (fmpy, libcosimpy, OMSimulator's Python API) with biobot-cosim installed"
)

# make(name, python type, causality ("parameter", "input", "output"), description, getter, setter)
Make = Callable[[str, type, str, str, Callable, Callable | None], None]


def output_names() -> list[str]:
    """The FMU's outputs, in order."""
    per_joint = [f"{j}_{what}" for j in JOINT_IDS for what in ("lambda", "dlambda_dt", "angle_rad")]
    return per_joint + [
        "gain_L",
        "gain_R",
        "O2_L",
        "O2_R",
        "rod_x_m",
        "rod_y_m",
        "rod_z_m",
        "heading_rad",
        "work_J",
        "positive_work_J",
        "absolute_work_J",
    ]


class MechanicsSlave(WrapperSafe):
    """The wrapper-independent part of the mechanics FMU (a mixin before the wrapper's slave class),
    with the FMI life cycle both wrappers share. A wrapper sets the class attributes below to its FMI
    version's variable classes (by Python type), causalities, variabilities and error status, and
    calls ``_set_up()`` in its ``__init__``."""

    _types: dict = {}
    _causalities: dict = {}
    _variabilities: dict = {}  # by causality; the rest are continuous
    _continuous = None
    _error_status = None
    _start_values = False  # whether the variable classes take the start value (pythonfmu3's do)

    def _set_up(self) -> None:
        """The model's name, author, description and version (set on the instance: pythonfmu3's slave
        sets them to None in its own ``__init__``, so class attributes left its model description
        without them), and every variable."""
        self.modelName = MODEL_NAME
        self.author = "biobot-cosim"
        self.description = DESCRIPTION
        self.version = package_version()
        self._declare(self._make)

    def _make(self, name, kind, causality, description, getter, setter) -> None:
        """A ``Make``: the variable registered with the wrapper's classes."""
        extra = {"start": getter()} if self._start_values and causality != "output" else {}
        self.register_variable(
            self._types[kind](
                name,
                causality=self._causalities[causality],
                variability=self._variabilities.get(causality, self._continuous),
                description=description or None,
                getter=getter,
                setter=setter,
                **extra,
            ),
            nested=False,
        )

    def setup_experiment(self, start_time: float, stop_time=None, tolerance=None):
        """tStart other than 0 is refused (an error status and its message), never shifted silently."""
        why = refuse_start_time(start_time, MODEL_NAME)
        if why:
            self._error(why)
            raise ValueError(why)

    def exit_initialization_mode(self):
        self._ensure()

    def do_step(self, current_time: float, step_size: float) -> bool:
        return self._step(current_time, step_size)

    def terminate(self):
        self._close()

    def _declare(self, make: Make) -> None:
        """Set up the state and declare every variable through ``make`` (cheap: the wrappers instantiate
        the class to write the model description)."""
        self.scenario_json = ""
        self._overrides: dict[str, object] = {}
        self._model: MechanicsModel | None = None
        self._out: np.ndarray | None = None  # the outputs of the current time, computed once
        self._tau = np.zeros(len(JOINT_IDS))
        self._moment_arm = np.full(len(JOINT_IDS), 5e-4)
        self._torque_scale = np.ones(len(JOINT_IDS))
        make(
            "scenario_json",
            str,
            "parameter",
            "the scenario's settings as JSON (empty: the ones packed in resources/scenario.json, else the defaults)",
            lambda: self.scenario_json,
            self._set_json,
        )
        defaults = settings_from("", {})
        for name, kind in scalar_keys().items():
            section, key = name.split(".", 1)
            default = getattr(getattr(defaults, section), key)
            make(
                name,
                kind,
                "parameter",
                f"the scenario's {name} (set: it wins over scenario_json)",
                lambda name=name, default=default: self._overrides.get(name, default),
                lambda value, name=name: self._set_override(name, value),
            )
        for i, j in enumerate(JOINT_IDS):
            for label, array, what in (
                ("moment_arm_m", self._moment_arm, "the film's moment arm [m]"),
                ("torque_scale", self._torque_scale, "the torque input's factor to N.m"),
            ):
                make(
                    f"{j}_{label}",
                    float,
                    "parameter",
                    what,
                    lambda a=array, i=i: float(a[i]),
                    lambda v, a=array, i=i: self._set_item(a, i, v),
                )
            make(
                f"{j}_tau_Nm",
                float,
                "input",
                f"torque of joint {j} [N.m]",
                lambda i=i: float(self._tau[i]),
                lambda v, i=i: self._tau.__setitem__(i, v),
            )
        for k, name in enumerate(output_names()):
            make(name, float, "output", "", lambda k=k: float(self._outputs()[k]), None)

    # a parameter set after the model was built (a master that reads outputs in initialisation mode
    # before it sets everything) builds it again
    def _changed(self) -> None:
        if self._model is not None:
            self._model.close()
            self._model = None
        self._out = None

    def _set_override(self, name: str, value) -> None:
        self._overrides[name] = value
        self._changed()

    def _set_json(self, value: str) -> None:
        self.scenario_json = value
        self._changed()

    def _set_item(self, array: np.ndarray, i: int, value: float) -> None:
        array[i] = value
        self._changed()

    # -- the model, built once the parameters are in ---------------------------------------------
    def _scenario_text(self) -> str:
        """The settings' JSON: ``scenario_json`` where a master set it, else the one packed in this FMU's
        resources (``PACKED_SCENARIO``), else none (the defaults)."""
        if self.scenario_json.strip():
            return self.scenario_json
        resources = getattr(self, "resources", None)
        packed = Path(resources) / PACKED_SCENARIO if resources else None
        return packed.read_text() if packed is not None and packed.is_file() else ""

    def _ensure(self) -> MechanicsModel:
        if self._model is None:
            try:
                settings = settings_from(self._scenario_text(), self._overrides)
            except (ValueError, ValidationError) as exc:
                self._error(f"invalid parameters: {exc}")
                raise
            self._model = MechanicsModel(settings, self._moment_arm, self._torque_scale)
        return self._model

    def _outputs(self) -> np.ndarray:
        if self._out is None:
            self._out = self._compute_outputs()
        return self._out

    def _compute_outputs(self) -> np.ndarray:
        m = self._ensure()
        mech = m.mech
        o2 = m.o2_at_anterior_legs()
        per_joint = np.stack([m.stretch, m.rate, m.angles], axis=1).ravel()
        rod = mech.rod_position_m
        rest = [m.gains[0], m.gains[1], o2[0], o2[1], rod[0], rod[1], rod[2], mech.heading]
        return np.concatenate([per_joint, rest, [mech.work, mech.positive_work, mech.absolute_work]])

    def _step(self, current_time: float, step_size: float) -> bool:
        model = self._model
        if (model is None or model.t_s == 0.0) and refuse_start_time(current_time, MODEL_NAME):
            # FMI 3.0 (pythonfmu3) hands the FMU no tStart before the first step: refused there
            self._error(refuse_start_time(current_time, MODEL_NAME))
            return False
        try:
            self._out = None
            self._ensure().step(current_time, step_size, self._tau)
        except (BiobotError, ValueError) as exc:
            self._error(f"t = {current_time + step_size:.6g} s: {exc}")
            return False
        return True

    def _close(self) -> None:
        if self._model is not None:
            self._model.close()
            self._model = None
        self._out = None

    def _error(self, message: str) -> None:
        """To the FMI log (the wrapper's, with its error status) and to stderr: pythonfmu and pythonfmu3
        hand their log only to a host that enabled its categories (fmpy's simulate_fmu does not)."""
        self._log_error(message)
        print(f"error: {MODEL_NAME}: {message}", file=sys.stderr, flush=True)

    def _log_error(self, message: str) -> None:  # the wrapper's log call with its FMI version's status
        self.log(message, status=self._error_status)
