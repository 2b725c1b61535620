"""Published cell models in: a CellML (1.0, 1.1, 2.0) or Myokit ``.mmt`` model becomes a cell FMU
of the project's framework (``fmus/framework``), with the cell-model interface (docs/cell-import.md).

``import_model`` runs the stages in order, one module each:

- ``options``: the options and the FMU's name, checked before any work;
- ``read``: the model file through Myokit (which imports and validates CellML), unit cycles refused;
- ``roles``: the variables that play ``lambda``, ``dlambda_dt``, ``tension`` and ``calcium`` (``--map``,
  a mapping file, or by name), and the join with the project's Land 2017 (``builtin:Land2017``);
- ``units``: every factor from the model's own unit system; its constants and states as the FMU's
  parameters and states;
- ``pacing``: the embedded stimulus or protocol as ``T_period`` and ``phase_offset``, and the beat;
- ``solvers``: the gating variables (Rush-Larsen) and the solver and step;
- ``c_code`` (``model.c.template``) and ``model_folder``: the generated ``model.c``, ``variables.toml``
  and ``README.md``;
- ``build``: the FMUs through ``fmi/build.py``, in an output folder held by one import at a time, the
  model folder renamed into place only when all has passed;
- ``prepace``: the import's runs (a beat, the pre-pacing, a free model's cycle) whose states the FMU
  starts from.

``common`` holds what they share (``ImportFailure``, ``Prepared``, ``ImportResult``).
"""

from __future__ import annotations

from pathlib import Path

from . import build, model_folder, options, pacing, prepace, read, roles, solvers, units
from .build import (
    DEFAULT_OUTPUT_DIR,
    LOCK_FILE,
    OUTPUT_FOLDERS,
    PROJECT_FMUS,
    earlier_import_problem,
    output_folder_problem,
)
from .c_code import render_model_c
from .common import Exposed, ImportFailure, ImportResult, Prepared
from .model_folder import GENERATED, MODEL_FILES, render_variables
from .options import KEYWORDS, NAME_MAX, default_name, name_problem
from .pacing import MAX_PERIOD_S
from .prepace import FREE_LIMIT_S, LIMIT_CYCLE_SAMPLES, MAX_IMPORT_STEPS, WARN_IMPORT_STEPS
from .read import check_units_network, load_model, validate_cellml2
from .roles import (
    CALCIUM_OXMETA,
    CONTRACTIONS,
    MODELS_DIR,
    ROLE_GUESSES,
    ROLE_UNITS,
    parse_map_options,
    read_mapping_file,
)
from .solvers import DEFAULT_STEP_S, MIN_STEP_S, SOLVERS
from .units import conversion, table_unit

__all__ = [
    "CALCIUM_OXMETA",
    "CONTRACTIONS",
    "DEFAULT_OUTPUT_DIR",
    "DEFAULT_STEP_S",
    "FREE_LIMIT_S",
    "GENERATED",
    "KEYWORDS",
    "LIMIT_CYCLE_SAMPLES",
    "LOCK_FILE",
    "MAX_IMPORT_STEPS",
    "MAX_PERIOD_S",
    "MIN_STEP_S",
    "MODELS_DIR",
    "MODEL_FILES",
    "NAME_MAX",
    "OUTPUT_FOLDERS",
    "PROJECT_FMUS",
    "ROLE_GUESSES",
    "ROLE_UNITS",
    "SOLVERS",
    "WARN_IMPORT_STEPS",
    "Exposed",
    "ImportFailure",
    "ImportResult",
    "Prepared",
    "check_units_network",
    "conversion",
    "default_name",
    "earlier_import_problem",
    "import_model",
    "load_model",
    "name_problem",
    "output_folder_problem",
    "parse_map_options",
    "prepare",
    "read_mapping_file",
    "render_model_c",
    "render_variables",
    "table_unit",
    "validate_cellml2",
]


def prepare(path: str | Path, mapping: dict | None = None, contraction: str | None = None) -> Prepared:
    """Read the model, resolve its roles and units, its pacing, its parameters and states."""
    path = Path(path)
    mapping = dict(mapping or {})
    roles.check_contraction(contraction)
    model, protocol = read.load_model(path)
    roles.check_mapped_roles(mapping, path)
    notes: list[str] = []
    time_factor = units.time_factor(model, path)
    stimulus = pacing.find_pacing(model, protocol, path, notes)
    vm = roles.membrane_potential(model)  # the gates' voltage, and the FMU's V_m output
    gates = solvers.gating_variables(model, vm)  # before a contraction joins
    found = roles.find_roles(model, path, mapping, contraction, notes)
    factors = roles.role_factors(found, path, notes)
    parameters, states = units.exposed(model, found, stimulus, path, notes)
    return Prepared(model, path, found, factors, time_factor, stimulus, parameters, states, gates, vm, notes)


def import_model(
    path: str | Path,
    name: str | None = None,
    mapping: dict | None = None,
    contraction: str | None = None,
    prepace_beats: int = 0,
    output_dir: str | Path = DEFAULT_OUTPUT_DIR,
    solver: str | None = None,
    step_s: float | None = None,
    period_s: float | None = None,
) -> ImportResult:
    """Import the model in ``path`` into ``output_dir/<name>/`` and build its FMUs
    (``output_dir/fmi{2,3}/<name>.fmu``). Every option, the name and the output folder are checked before
    any work (docs/cell-import.md, "Bad input").

    Raises:
        ImportFailure: the model, a mapping, a unit or an option is unusable, or the model's state turns
            non-finite at the chosen step; nothing is left in ``output_dir/<name>``.
        OutputError: ``output_dir`` cannot be written or holds something the import would destroy.
    """
    path, out_dir = Path(path), Path(output_dir)
    given = options.check_options(path, prepace_beats, solver, step_s, period_s)
    name = options.checked_name(path, name, contraction)
    build.check_output_folder(path, out_dir, name)
    prep = prepare(path, mapping, contraction)
    period = pacing.checked_period(prep, path, period_s)
    solver, step_s = solvers.choose(prep, solver, step_s)
    prepace.check_runs(prep, path, prepace_beats, period, step_s, given)
    with build.Staging(out_dir, name, path) as staging:
        prep.notes.extend(staging.recovered)
        staging.write(model_folder.files(prep, name, solver, step_s, period_s))
        fmus = staging.build()
        beats = prepace.run(prep, fmus[2], path, prepace_beats, period, solver, step_s)
        if beats.overrides:  # the start values change: the binary (its token) does too
            staging.write(model_folder.files(prep, name, solver, step_s, period_s, beats))
            fmus = staging.build()
        build.check_interface(fmus)
        folder = staging.commit(fmus)
    roles_found = {role: var.qname() for role, var in prep.roles.items()}
    return ImportResult(name, folder, fmus, roles_found, prep.notes, beats.beat)
