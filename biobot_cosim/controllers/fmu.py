"""A controller FMU (FMI 2.0 or 3.0, co-simulation; docs/controller-interface.md): the sensors' O2 in, the
two arms' gains out, driven through the FMI layer's ``FmuInstance`` as a cell FMU is.

The interface of such an FMU (``controller_fmu_problems`` names what is missing):
- one Real input per sensor, named ``O2_L``, ``O2_R`` for the default pair (the anterior legs) or
  ``O2_1`` .. ``O2_n`` for ``controller.sensors_m``;
- Real outputs ``gain_L``, ``gain_R``;
- parameters of its own (``controller.parameters`` sets them by name, each checked).

At each call (at the controller's rate) the master sets the inputs and steps the FMU from its time to the
call's time, then reads the gains: an FMU's outputs at t_k from its inputs at t_k (for a law without state,
exactly the built-in law's value). The first call initialises it at that time with the inputs set.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import FmuError, ScenarioError
from ..fmi.build import fmu_file
from ..fmi.description import load_model_description
from ..fmi.value_access import start_value_problem
from .interface import ControllerInfo, Observation
from .settings import SHARED_KEYS

OUTPUTS = ("gain_L", "gain_R")


def shared_parameters(settings) -> dict[str, float]:
    """The scenario's ``controller.k_p``, ``deadband``, ``gain_min``, ``gain_max`` and ``t_enable_s`` for the
    FMU's parameters of the same names (the paper's law as an FMU takes the scenario's values)."""
    try:
        names = {
            v.name for v in load_model_description(fmu_file(settings.fmu)).modelVariables if v.causality == "parameter"
        }
    except Exception:  # noqa: BLE001 - the FMU's own check says what is wrong with it
        return {}
    return {k: float(getattr(settings, k)) for k in SHARED_KEYS if k in names}


def input_names(n_sensors: int) -> tuple[str, ...]:
    """The O2 inputs a controller FMU needs for ``n_sensors`` sensors (2 by default: the anterior legs)."""
    return ("O2_L", "O2_R") if n_sensors == 0 else tuple(f"O2_{i + 1}" for i in range(n_sensors))


def controller_fmu_problems(path: str | Path, n_sensors: int = 0, parameters: dict | None = None) -> list[str]:
    """Every way the FMU at ``path`` misses the controller interface (empty: it conforms)."""
    try:
        md = load_model_description(path)
    except FmuError as exc:
        return [str(exc)]
    except Exception as exc:  # noqa: BLE001 - not an FMU at all
        return [f"{path}: not an FMU: {exc}"]
    problems = []
    if md.coSimulation is None:
        problems.append("no co-simulation interface (a controller FMU is stepped by the master)")
    by_name = {v.name: v for v in md.modelVariables}
    for name in input_names(n_sensors):
        v = by_name.get(name)
        if v is None:
            problems.append(f"input {name} is missing (the O2 at a sensor)")
        elif v.causality != "input" or v.type not in ("Real", "Float64"):
            problems.append(f"{name} must be a Real input, is {v.causality} {v.type}")
    for name in OUTPUTS:
        v = by_name.get(name)
        if v is None:
            problems.append(f"output {name} is missing (an arm's gain)")
        elif v.causality != "output" or v.type not in ("Real", "Float64"):
            problems.append(f"{name} must be a Real output, is {v.causality} {v.type}")
    for name, value in (parameters or {}).items():
        v = by_name.get(name)
        if v is None or v.causality != "parameter":
            what = f"no parameter {name}" if v is None else f"{name} as an {v.causality}, not a parameter"
            problems.append(f"controller.parameters.{name}: the FMU has {what}")
            continue
        why = start_value_problem(v.type, value)
        if why:
            problems.append(f"controller.parameters.{name} = {value!r}: {why} ({name} is a {v.type} parameter)")
    return problems


def check_controller_fmu(path: str | Path, n_sensors: int = 0) -> list[str]:
    """``controller_fmu_problems``, and then whether its binary loads and instantiates."""
    problems = controller_fmu_problems(path, n_sensors)
    if not problems:
        from ..fmi.instance import binary_problem

        why = binary_problem(path)
        if why:
            problems.append(why)
    return problems


class FmuController:
    """A controller FMU as a controller of the interface (``controller.law = "fmu"``)."""

    stateless = False

    def __init__(self, reference: str, parameters: dict | None = None, n_sensors: int = 0):
        path = fmu_file(reference)
        problems = controller_fmu_problems(path, n_sensors, parameters)
        if problems:  # a parameter's problem is named by its key first, the FMU's by controller.fmu
            raise ScenarioError(
                [
                    f"{p} (the FMU {reference})"
                    if p.startswith("controller.parameters.")
                    else f"controller.fmu: {reference}: {p}"
                    for p in problems
                ]
            )
        self.name = str(reference)
        self.path = path
        self.parameters = dict(parameters or {})
        self.inputs = input_names(n_sensors)
        self.instance = None
        self.time_s = None

    def reset(self, info: ControllerInfo | None) -> None:
        self.close()

    def initialisation_problem(self) -> str | None:
        """Why the FMU does not initialise with its parameters (None: it does), tried as a run's first call
        does (at t = 0, every O2 at 1) and closed again: ``check`` says it before any work."""
        try:
            self._open(Observation(t_s=0.0, o2=np.ones(len(self.inputs))))
        except FmuError as exc:
            return str(exc)
        finally:
            self.close()
        return None

    def _open(self, obs: Observation):
        from ..fmi.instance import FmuInstance

        self.instance = FmuInstance(self.path, "controller", inputs=self.inputs, outputs=OUTPUTS)
        self.instance.set(dict(zip(self.inputs, (float(v) for v in obs.o2), strict=True)))
        self.instance.initialize(obs.t_s, self.parameters)
        self.time_s = obs.t_s
        return tuple(self.instance.get(OUTPUTS).values())

    def step(self, obs: Observation):
        if len(obs.o2) != len(self.inputs):
            raise ValueError(f"{len(obs.o2)} sensor values for the FMU's {len(self.inputs)} inputs {self.inputs}")
        if self.instance is None:
            return self._open(obs)
        h = obs.t_s - self.time_s
        if h <= 0:  # a second call at one time: the outputs as they are
            return tuple(self.instance.get(OUTPUTS).values())
        out = self.instance.exchange(self.time_s, h, obs.o2)
        self.time_s = obs.t_s
        return float(out[0]), float(out[1])

    def close(self) -> None:
        if self.instance is not None:
            self.instance.close()
            self.instance = None
