"""What the stages of the import share.

Takes nothing; gives ``ImportFailure`` (a model that cannot be imported, raised by every stage), the
prepared model (``Prepared``, with its ``Exposed`` parameters and states) that reading, roles, units,
pacing and the solver fill in (``importer.prepare``) and that the writers (``c_code``,
``model_folder``) and the runs (``prepace``) read, and ``ImportResult``, what ``import_model`` returns.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ...errors import FmuError


class ImportFailure(FmuError):
    """A model cannot be imported: names the model file and the variable or key."""


@dataclass
class Exposed:
    var: object  # myokit.Variable
    name: str  # FMU name
    unit: str  # FMU unit (table)
    factor: float  # FMU value * factor = model value
    description: str


@dataclass
class Prepared:
    model: object
    source: Path
    roles: dict  # role -> myokit.Variable
    role_factors: dict  # role -> factor FMU (interface) value -> model value (inputs) or model -> FMU (outputs)
    time_factor: float  # model time = time_factor * t [s]
    pacing: dict | None  # level, duration_s, period_s (from the model's stimulus)
    parameters: list  # Exposed
    states: list  # Exposed
    rl: dict  # state qname -> ("inf_tau" | "alpha_beta", var1, var2)
    membrane_potential: object | None
    notes: list


@dataclass
class ImportResult:
    name: str
    folder: Path  # the generated model folder (variables.toml, model.c, README.md)
    fmus: dict[int, Path]  # FMI version -> .fmu
    roles: dict[str, str]  # role -> model variable
    notes: list[str] = field(default_factory=list)
    beat: dict = field(default_factory=dict)  # figures of the last pre-paced beat


# the variables the generated table always has (their start, unit, description): no model variable may
# take their names
GENERATED = {
    "tau_sign": (1.0, "1", "Torque sign of this joint (+1 for J1, J2; -1 for J3, J4)"),
    "A_film": (1e-7, "m2", "Thin-film cross-sectional area"),
    "moment_arm": (5e-4, "m", "Moment arm of the film about the joint"),
    "gamma_exp": (1.0, "1", "Exponent of alpha in the torque law"),
}


def table_names(paced: bool) -> set:
    """The FMU names the generated table gives its own variables."""
    taken = set(GENERATED) | {"lambda", "dlambda_dt", "gain", "tau", "T_active", "Ca", "alpha", "V_m"}
    taken |= {"dt_internal_max", "solver"}
    if paced:
        taken |= {"T_period", "phase_offset", "stim_duration", "stim_level", "pace_source", "t_stim", "t_stim_prev"}
    return taken
