"""Published cell models in: a CellML (1.0, 1.1, 2.0) or Myokit ``.mmt`` model becomes a cell FMU
of the project's framework (``fmus/framework``), with the cell-model interface.

Owns reading the model (Myokit: it imports and validates CellML; no CellML parser here), the roles
(``lambda``, ``dlambda_dt``, ``tension`` of a contraction model; ``calcium`` of an electrophysiology
model), the units (factors from the model's own unit system, ``myokit.Unit.conversion_factor``,
to the interface's and to ``fmi/units.py``'s table), the embedded stimulus turned into pacing
(``T_period``, ``phase_offset``), the join of an electrophysiology model's Ca2+ with the project's
Land 2017 (``builtin:Land2017``), the generated ``variables.toml`` + ``model.c`` (equations only;
Rush-Larsen for the gating variables and forward Euler for the rest, or classical RK4), the build
(``fmi/build.py``), pre-pacing to a steady state and ``fmu check``. A model folder appears in the
output folder only when all of that succeeded (it is generated in a temporary folder and renamed).
See docs/cell-import.md.
"""

from __future__ import annotations

import math
import os
import re
import secrets
import shutil
import tomllib
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import FmuError
from ..fmi import build as fmu_build
from ..fmi.units import UNITS
from ..paths import BUILD_DIR, FMU_SOURCES
from ..toml_text import toml_literal
from .interface import ROLE_BY_NAME, check_fmu

DEFAULT_OUTPUT_DIR = BUILD_DIR / "imported"
MODELS_DIR = Path(__file__).resolve().parent / "models"
CONTRACTIONS = {"builtin:Land2017": MODELS_DIR / "Land2017.cellml"}
SOLVERS = {"rush-larsen": 0, "rk4": 1}
# the default internal step of each solver [s], chosen by the error budget of
# benchmarks/bench_cell_import.py (peak Ca and peak tension within 1 % of a 1 us reference)
DEFAULT_STEP_S = {"rush-larsen": 2e-5, "rk4": 1e-4}
# states stored over the last pre-paced beat: a joint starts at its phase of the limit cycle
LIMIT_CYCLE_SAMPLES = 100

# roles of the importer: the model variable that plays them and the unit the FMU gives them
ROLE_UNITS = {"lambda": "1", "dlambda_dt": "1/s", "tension": "kPa", "calcium": "uM"}
ROLE_GUESSES = {
    "lambda": ("lambda",),
    "dlambda_dt": ("dlambda_dt",),
    "tension": ("T_active", "Ta", "Tension", "tension"),
    "calcium": ("Cai", "Ca_i", "cai", "Ca"),
}
CALCIUM_OXMETA = "cytosolic_calcium_concentration"
# interface parameters that the generated FMU always has (the torque law, the solver)
GENERATED = {
    "tau_sign": (1.0, "1", "Torque sign of this joint (+1 for J1, J2; -1 for J3, J4)"),
    "A_film": (1e-7, "m2", "Thin-film cross-sectional area"),
    "moment_arm": (5e-4, "m", "Moment arm of the film about the joint"),
    "gamma_exp": (1.0, "1", "Exponent of alpha in the torque law"),
}
_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
# the longest NAME: C keeps 63 significant characters of an identifier (C11 5.2.4.1), and the FMI standard
# asks a modelIdentifier to be a C name (its functions may be prefixed with it)
NAME_MAX = 63
# folders the output folder holds beside the model folders (fmi/build.py: the FMUs, CMake's build, the
# generated headers; `fmu build`'s native helper): a model folder of that name would replace one
OUTPUT_FOLDERS = ("fmi2", "fmi3", "cmake", "generated", "native")
# the project's own FMUs, built into the same fmi2/ and fmi3/ folders (system/build.py: the mechanics)
PROJECT_FMUS = (*fmu_build.MODELS, "BiobotMechanics")
# keywords of C (C11) and Modelica (3.6): not a modelIdentifier or a Modelica class name
KEYWORDS = frozenset(
    """auto break case char const continue default do double else enum extern float for goto if inline int long
    register restrict return short signed sizeof static struct switch typedef union unsigned void volatile while
    _Alignas _Alignof _Atomic _Bool _Complex _Generic _Imaginary _Noreturn _Static_assert _Thread_local
    algorithm and annotation block break class connect connector constant constrainedby der discrete each else
    elseif elsewhen encapsulated end enumeration equation expandable extends external false final flow for
    function if import impure in initial inner input loop model not operator or outer output package parameter
    partial protected public pure record redeclare replaceable return stream then true type when while within
    """.split()
)
# the finest --step: a tenth of the 1 us reference of the error budget (the finest step any model here
# needs); at about 1 us of wall time per internal step (Beeler-Reuter 1977 + Land 2017), a joint at 1e-7 s
# costs 10 s per simulated second, a 60 s robot run of eight joints more than an hour
MIN_STEP_S = 1e-7
# the longest beat: the paper's runs last 60 s, and the metrics and films take the beat as their unit
MAX_PERIOD_S = 60.0
# the import's own runs (a beat or the pre-pacing, and a free model's search for its cycle), in internal
# steps of the solver: at about 1 us each (Beeler-Reuter 1977 + Land 2017 measured 0.7-0.9 us; more for a
# larger model) a warning beyond 1e7 (10 s), refused beyond 3e7 (30 s); the benchmark's reference, RK4
# at the budget's 1 us over 10 beats of 1.5 s, is 1.5e7
WARN_IMPORT_STEPS = 1e7
MAX_IMPORT_STEPS = 3e7
# a free model's search for its cycle stops after this much simulated time (_run_free)
FREE_LIMIT_S = 120.0
# the files a model folder holds (import_model writes them; an earlier import's folder is replaced)
MODEL_FILES = ("variables.toml", "model.c", "README.md")
_GENERATED_MARK = "generated by `biobot-cosim fmu import`"
LOCK_FILE = ".import.lock"
# the one state of an FMU of a model without states (fmi/build.py writes an FMI 2.0 <Derivatives> element,
# which must list one at least)
PLACEHOLDER_STATE = "no_state"


class ImportFailure(FmuError):
    """A model cannot be imported: names the model file and the variable or key."""


@dataclass
class ImportResult:
    name: str
    folder: Path  # the generated model folder (variables.toml, model.c, README.md)
    fmus: dict[int, Path]  # FMI version -> .fmu
    roles: dict[str, str]  # role -> model variable
    notes: list[str] = field(default_factory=list)
    beat: dict = field(default_factory=dict)  # figures of the last pre-paced beat


# -- reading -----------------------------------------------------------------------------------


def load_model(path: str | Path):
    """The model in ``path`` (``.mmt``, or CellML 1.0 / 1.1 / 2.0) and its protocol (or None)."""
    try:
        import myokit
        import myokit.formats
    except ImportError as exc:
        raise ImportFailure(
            f"{path}: importing a cell model needs Myokit: pip install 'biobot-cosim[cellml]' (or myokit)"
        ) from exc

    path = Path(path)
    if not path.is_file():
        raise ImportFailure(f"{path}: {'a folder, not a model file' if path.is_dir() else 'no such file'}")
    try:
        if path.suffix == ".mmt":
            model, protocol, _ = myokit.load(str(path))
            if model is None:
                raise ImportFailure(f"{path}: the file holds no [[model]] section")
        else:
            _check_units_network(path)
            _validate_cellml2(path)
            model, protocol = myokit.formats.importer("cellml").model(str(path)), None
        model.validate()
    except ImportFailure:
        raise
    except Exception as exc:  # myokit's parse, CellML validation and model errors
        if "bound to time" in str(exc) or isinstance(exc, myokit.MissingTimeVariableError):
            raise ImportFailure(f"{path}: the model has no time variable (no variable bound to time)") from exc
        what = "fails validation" if path.suffix != ".mmt" else "cannot be read"
        text = " ".join(str(exc).split())
        raise ImportFailure(f"{path}: {what}: {type(exc).__name__}: {text}") from exc
    if model.time() is None:
        raise ImportFailure(f"{path}: the model has no time variable (no variable bound to time / of integration)")
    if model.time().unit() is None:
        raise ImportFailure(f"{path}: time variable {model.time().qname()}: declares no unit (give it one, e.g. ms)")
    return model, protocol


def _local(tag) -> str:
    return tag.rpartition("}")[2] if isinstance(tag, str) else ""


def _check_units_network(path: Path) -> None:
    """Refuse a CellML file whose units are defined in terms of themselves (``uM`` of ``uM``, or
    ``uM`` -> ``nM`` -> ``uM``), read here before libCellML and Myokit see it: libCellML's validator
    recurses through such units without end (a segmentation fault, exit 139) where variables of those
    units are connected. A units reference resolves as CellML scopes it: a component's own units (CellML
    1.0 / 1.1), then the model's; other names are built in or undefined (the validators name those)."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ImportFailure(f"{path}: fails validation: not well-formed XML: {exc}") from None
    except OSError as exc:
        raise ImportFailure(f"{path}: cannot be read: {exc.strerror or exc}") from None

    def units_of(parent) -> dict:
        return {
            u.get("name"): [c.get("units") for c in u if _local(c.tag) == "unit"]
            for u in parent
            if _local(u.tag) == "units" and u.get("name")
        }

    model_units = units_of(root)
    tables = {None: model_units}
    tables.update({c.get("name"): units_of(c) for c in root if _local(c.tag) == "component" and c.get("name")})

    def resolve(scope, name):
        # the definition (scope, name) that a reference in ``scope`` names; None: built in or undefined
        if scope is not None and name in tables[scope]:
            return (scope, name)
        return (None, name) if name in model_units else None

    done: set = set()  # definitions whose every path ends in built-in units
    for scope, table in tables.items():
        for name in table:
            start = (scope, name)
            if start in done:
                continue
            # depth first: a definition met again on the current trail closes a cycle
            trail, on_trail = [start], {start}
            stack = [iter(table[name])]
            while stack:
                ref = next(stack[-1], None)
                if ref is None:
                    stack.pop()
                    done.add(trail[-1])
                    on_trail.discard(trail.pop())
                    continue
                target = resolve(trail[-1][0], ref)
                if target is None or target in done:
                    continue
                if target in on_trail:
                    names = [n for _, n in trail[trail.index(target) :]] + [target[1]]
                    where = f" of component {target[0]!r}" if target[0] is not None else ""
                    raise ImportFailure(
                        f"{path}: units {target[1]!r}{where}: defined in terms of itself "
                        f"({' -> '.join(names)}); define it from other units"
                    )
                trail.append(target)
                on_trail.add(target)
                stack.append(iter(tables[target[0]][target[1]]))


def _validate_cellml2(path: Path) -> None:
    """A CellML 2.0 file through libCellML's validator too, where libCellML is installed (Myokit's
    importer checks the structure; libCellML also checks units, connections and the mathematics)."""
    text = path.read_text(errors="replace")
    if "http://www.cellml.org/cellml/2.0#" not in text:
        return
    try:
        import libcellml
    except ImportError:
        return
    parser = libcellml.Parser(False)
    cellml_model = parser.parseModel(text)
    validator = libcellml.Validator()
    validator.validateModel(cellml_model)
    errors = [c.issue(i) for c in (parser, validator) for i in range(c.issueCount())]
    errors = [e for e in errors if e.level() == libcellml.Issue.Level.ERROR]
    if errors:
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        raise ImportFailure(f"{path}: fails validation (libCellML): {' '.join(errors[0].description().split())}{more}")


def read_mapping_file(path: str | Path) -> dict[str, str]:
    """``[roles]`` of a mapping file: role -> model variable."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ImportFailure(f"{path}: cannot read the mapping file: {exc}") from exc
    problems = [f"{path}: {k}: unknown key (known: roles)" for k in data if k != "roles"]
    roles = data.get("roles", {})
    if not isinstance(roles, dict):
        problems.append(f"{path}: roles: must be a table of ROLE = 'component.variable'")
        roles = {}
    problems += [
        f"{path}: roles.{k}: must be a string 'component.variable'" for k, v in roles.items() if not isinstance(v, str)
    ]
    if len(problems) == 1:
        raise ImportFailure(problems[0])
    if problems:
        raise ImportFailure(f"{path}: invalid mapping file", problems)
    return dict(roles)


def parse_map_options(items: list[str], path: str | Path | None = None) -> dict[str, str]:
    """``ROLE=component.variable`` options (``path``: the model file, named in the messages). A role
    given twice with two variables is refused (the later did not silently win)."""
    prefix = f"{path}: " if path is not None else ""
    out: dict[str, str] = {}
    for item in items:
        role, eq, var = item.partition("=")
        role, var = role.strip(), var.strip()
        if not eq or not role or not var:
            raise ImportFailure(f"{prefix}--map {item!r}: expected ROLE=component.variable")
        if out.get(role, var) != var:
            raise ImportFailure(f"{prefix}--map {role}={var}: {role} is already mapped (--map {role}={out[role]})")
        out[role] = var
    return out


# -- units ----------------------------------------------------------------------------------------

_BASES = ("kg", "m", "s", "A", "K", "mol", "cd")


def _myokit_unit(table_unit: str):
    import myokit.units as U

    exps, factor = UNITS[table_unit]
    unit = U.dimensionless
    for base, e in exps.items():
        unit = unit * getattr(U, base) ** e
    return unit * factor


def conversion(from_unit, to_unit) -> float | None:
    """Factor f with value[to_unit] = f * value[from_unit] (myokit units or table names), None if the
    dimensions differ."""
    import myokit

    a = _myokit_unit(from_unit) if isinstance(from_unit, str) else from_unit
    b = _myokit_unit(to_unit) if isinstance(to_unit, str) else to_unit
    try:
        return float(myokit.Unit.conversion_factor(a, b).value())
    except myokit.IncompatibleUnitError:
        return None


def table_unit(unit) -> tuple[str, float] | None:
    """The unit of ``fmi/units.py`` for a model unit: (name, factor model -> table); the one with factor
    1 where there is one, else the first of the same dimension; None if the table has none."""
    if unit is None:
        return "1", 1.0
    best = None
    for name in UNITS:
        f = conversion(unit, name)
        if f is None:
            continue
        if math.isclose(f, 1.0, rel_tol=1e-12):
            return name, 1.0
        if best is None:
            best = (name, f)
    return best


def _unit_text(unit) -> str:
    return "[no unit]" if unit is None else str(unit)


# -- the model, prepared --------------------------------------------------------------------------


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


def _find(model, path: Path, role: str, qname: str):
    try:
        return model.get(qname)
    except KeyError:
        near = [v.qname() for v in model.variables(deep=True) if v.name() == qname.rpartition(".")[2]]
        hint = f" (did you mean {', '.join(near[:3])}?)" if near else ""
        raise ImportFailure(f"{path}: --map {role}={qname}: the model has no variable {qname!r}{hint}") from None


def _guess_role(model, role: str) -> list:
    if role == "calcium":
        tagged = [v for v in model.variables(deep=True) if v.meta.get("oxmeta") == CALCIUM_OXMETA]
        if tagged:
            return tagged
    found = []
    for name in ROLE_GUESSES[role]:
        found = [v for v in model.variables(deep=True) if v.name() == name]
        if role == "calcium":
            found = [v for v in found if v.is_state()] or found
        if found:
            break
    return found


def _resolve_roles(model, path: Path, mapping: dict, wanted: tuple) -> dict:
    roles = {}
    for role in wanted:
        if role in mapping:
            roles[role] = _find(model, path, role, mapping[role])
            continue
        found = _guess_role(model, role)
        if len(found) == 1:
            roles[role] = found[0]
        elif len(found) > 1:
            names = ", ".join(v.qname() for v in found[:4])
            raise ImportFailure(f"{path}: {role}: several candidates ({names}): name one with --map {role}=VARIABLE")
        else:
            raise ImportFailure(
                f"{path}: {role}: no variable found for this role (looked for {', '.join(ROLE_GUESSES[role])}): "
                f"name it with --map {role}=component.variable"
            )
    return roles


def _pacing(model, protocol, path: Path, notes: list) -> dict | None:
    """The model's stimulus as pacing: its hard-coded stimulus (removed from the equations), or the
    protocol of an .mmt file; in model time units."""
    import myokit.lib.guess as guess

    embedded = guess.remove_embedded_protocol(model)
    if embedded is not None:
        protocol = embedded
        notes.append("the model's embedded stimulus became the FMU's pacing (T_period, phase_offset)")
    if model.binding("pace") is None:
        return None
    events = protocol.events() if protocol is not None else []
    if not events:
        raise ImportFailure(
            f"{path}: {model.binding('pace').qname()}: the model is paced (bind pace) but gives no stimulus "
            "(no protocol, no embedded stimulus)"
        )
    e = events[0]
    if not e.period():
        notes.append(f"the stimulus of {path.name} is not periodic: paced every 1 s unless --period says otherwise")
    return {"level": e.level(), "duration": e.duration(), "period": e.period() or None}


def _join_land(model, path: Path, calcium, notes: list) -> dict:
    """Import the project's Land 2017 (its ``land`` component) into ``model``, driven by ``calcium``."""
    import myokit

    land_model, _ = load_model(CONTRACTIONS["builtin:Land2017"])
    if model.has_component("land"):
        raise ImportFailure(f"{path}: the model already has a component 'land': it cannot take builtin:Land2017")
    f = conversion(calcium.unit(), "uM") if calcium.unit() is not None else 1.0
    if f is None:
        raise ImportFailure(
            f"{path}: calcium ({calcium.qname()}): its unit {_unit_text(calcium.unit())} cannot be converted to [uM]"
        )
    if calcium.unit() is None:
        notes.append(f"calcium ({calcium.qname()}) declares no unit: taken as uM")
    comp = model.add_component_allow_renaming("contraction_coupling")
    ca = comp.add_variable("Ca_uM")
    ca.set_unit(myokit.parse_unit("uM"))
    ca.set_rhs(myokit.Multiply(myokit.Number(f), myokit.Name(calcium)))
    land_time = land_model.time()
    if conversion(land_time.unit(), model.time().unit()) != 1.0:
        land_time.convert_unit(model.time().unit())
    model.import_component(
        land_model.get("land"),
        var_map={land_model.get("calcium_transient.Ca"): ca, land_time: model.time()},
    )
    notes.append(f"builtin:Land2017 driven by {calcium.qname()} ({_unit_text(calcium.unit())} -> uM, factor {f:g})")
    return {
        r: model.get(f"land.{v}")
        for r, v in (("lambda", "lambda"), ("dlambda_dt", "dlambda_dt"), ("tension", "T_active"))
    }


def prepare(path: str | Path, mapping: dict | None = None, contraction: str | None = None) -> Prepared:
    """Read the model, resolve its roles and units, its pacing, its parameters and states."""
    import myokit.lib.guess as guess
    import myokit.lib.hh as hh

    path = Path(path)
    mapping = dict(mapping or {})
    if contraction is not None and contraction not in CONTRACTIONS:
        raise ImportFailure(f"--contraction {contraction!r}: unknown (known: {', '.join(CONTRACTIONS)})")
    model, protocol = load_model(path)
    unknown = [r for r in mapping if r not in ROLE_UNITS]
    if unknown:
        raise ImportFailure(
            f"{path}: --map {unknown[0]}={mapping[unknown[0]]}: {unknown[0]!r} is not a role "
            f"(known: {', '.join(ROLE_UNITS)})"
        )
    notes: list[str] = []
    time = model.time()
    time_factor = conversion("s", time.unit())
    if time_factor is None:
        raise ImportFailure(f"{path}: time variable {time.qname()}: its unit {_unit_text(time.unit())} is not a time")
    pacing = _pacing(model, protocol, path, notes)
    try:  # the gates' voltage, and the FMU's V_m output
        vm = guess.membrane_potential(model)
    except Exception:  # noqa: BLE001 - a guess; a model without one has no gates to find
        vm = None
    # the gating variables, found before the contraction joins (its states are not of that form)
    rl = {}
    if vm is not None:
        for x in model.states():
            if x is vm:
                continue
            try:
                ab = hh.get_alpha_and_beta(x, vm)
                it = None if ab else hh.get_inf_and_tau(x, vm)
            except Exception:  # noqa: BLE001 - myokit's shape checks raise on odd equations
                ab = it = None
            if ab:
                rl[x.qname()] = ("alpha_beta", ab[0], ab[1])
            elif it:
                rl[x.qname()] = ("inf_tau", it[0], it[1])
    if contraction is not None:
        roles = _resolve_roles(model, path, {k: v for k, v in mapping.items() if k == "calcium"}, ("calcium",))
        extra = [r for r in mapping if r != "calcium"]
        if extra:
            raise ImportFailure(
                f"{path}: --map {extra[0]}={mapping[extra[0]]}: with --contraction the contraction model gives "
                f"{extra[0]}"
            )
        roles.update(_join_land(model, path, roles["calcium"], notes))
    else:
        wanted = ("lambda", "dlambda_dt", "tension") + (
            ("calcium",) if "calcium" in mapping or _guess_role(model, "calcium") else ()
        )
        roles = _resolve_roles(model, path, mapping, wanted)
    factors = {}
    for role, var in roles.items():
        unit = var.unit()
        if unit is None:
            factors[role] = 1.0
            notes.append(f"{role} ({var.qname()}) declares no unit: taken as [{ROLE_UNITS[role]}]")
            continue
        if role in ("lambda", "dlambda_dt"):
            f = conversion(ROLE_UNITS[role], unit)  # FMU input -> model
        else:
            f = conversion(unit, ROLE_UNITS[role])  # model -> FMU output
        if f is None:
            raise ImportFailure(
                f"{path}: {role} ({var.qname()}): its unit {_unit_text(unit)} cannot be converted to "
                f"[{ROLE_UNITS[role]}]"
            )
        factors[role] = f
        if role in ("lambda", "dlambda_dt"):
            if var.is_state():
                raise ImportFailure(f"{path}: {role} ({var.qname()}): a state cannot be an input")
            notes.append(
                f"{role} ({var.qname()}): defined in the model by `{var.rhs().code()}`, overridden as an input"
            )
    inputs = {roles["lambda"], roles["dlambda_dt"]}
    taken = set(GENERATED) | {"lambda", "dlambda_dt", "gain", "tau", "T_active", "Ca", "alpha", "V_m"}
    taken |= {"dt_internal_max", "solver", PLACEHOLDER_STATE}
    if pacing is not None:
        taken |= {"T_period", "phase_offset", "stim_duration", "stim_level"}
    parameters, internal = [], []
    by_short: dict[str, list] = {}
    literals = [
        v
        for v in model.variables(deep=True)
        if v.is_literal() and not v.is_state() and v.binding() is None and v not in inputs
    ]
    for v in literals:
        by_short.setdefault(v.name(), []).append(v)
    names = set()
    for v in literals:
        role = ROLE_BY_NAME.get(v.name())
        if (
            role is not None
            and role.causality == "parameter"
            and v.name() not in taken
            and len(by_short[v.name()]) == 1
        ):
            f = conversion(v.unit(), role.unit) if v.unit() is not None else 1.0
            if f is not None:
                parameters.append(Exposed(v, v.name(), role.unit, 1.0 / f, f"{v.qname()} ({role.description})"))
                names.add(v.name())
                continue
        tu = table_unit(v.unit())
        if tu is None:
            internal.append(v)
            continue
        name = v.qname().replace(".", "_")
        parameters.append(Exposed(v, name, tu[0], 1.0 / tu[1], f"{v.qname()} {_unit_text(v.unit())}"))
        names.add(name)
    if internal:
        notes.append(
            f"{len(internal)} constant(s) kept inside the FMU (their units are not in biobot_cosim/fmi/units.py): "
            + ", ".join(v.qname() for v in internal[:6])
            + (" ..." if len(internal) > 6 else "")
        )
    states = []
    for x in model.states():
        tu = table_unit(x.unit())
        if tu is None:
            raise ImportFailure(
                f"{path}: state {x.qname()}: its unit {_unit_text(x.unit())} is not in biobot_cosim/fmi/units.py"
            )
        states.append(
            Exposed(x, x.qname().replace(".", "_"), tu[0], 1.0 / tu[1], f"state {x.qname()} {_unit_text(x.unit())}")
        )
    all_names = [e.name for e in parameters + states]
    clash = sorted({n for n in all_names if all_names.count(n) > 1 or n in taken - names})
    if clash:
        raise ImportFailure(f"{path}: variable {clash[0]}: its FMU name clashes with another variable's")
    return Prepared(model, path, roles, factors, time_factor, pacing, parameters, states, rl, vm, notes)


# -- code generation --------------------------------------------------------------------------------


def _c(x: float) -> str:
    return repr(float(x)) if math.isfinite(x) else ("INFINITY" if x > 0 else "(-INFINITY)")


def _cname(var) -> str:
    return "v_" + var.qname().replace(".", "_")


def _needed(prep: Prepared) -> set:
    """Every variable the derivatives, the outputs and the Rush-Larsen coefficients depend on."""
    import myokit

    todo = (
        list(prep.model.states()) + [prep.roles["tension"]] + [prep.roles[r] for r in ("calcium",) if r in prep.roles]
    )
    if prep.membrane_potential is not None:
        todo.append(prep.membrane_potential)
    for _, a, b in prep.rl.values():
        todo += [a, b]
    seen = set()
    inputs = {prep.roles["lambda"], prep.roles["dlambda_dt"]}
    while todo:
        v = todo.pop()
        if v in seen:
            continue
        seen.add(v)
        if v in inputs or v.binding() is not None:
            continue
        for ref in v.rhs().references():
            target = ref.var()
            if isinstance(ref, myokit.Derivative):
                target = ref.var()
            todo.append(target)
    return seen


def _limit_cycle_c(cycle: list | None, period: float | None) -> str:
    if not cycle:
        return "#define LC_N 0 /* no stored limit cycle */\n"
    rows = ",\n".join("    {" + ", ".join(_c(x) for x in row) + "}" for row in cycle)
    return (
        f"/* the states over the last pre-paced beat (or the free model's last cycle) of {period!r} s, at\n"
        " * k LC_PERIOD / LC_N (FMU units) */\n"
        f"#define LC_N {len(cycle)}\n#define LC_PERIOD {_c(period)}\n"
        f"static const double LC_STATES[LC_N][N_X] = {{\n{rows}\n}};\n"
    )


def render_model_c(prep: Prepared, name: str, cycle: list | None = None, period: float | None = None) -> str:
    import myokit
    from myokit.formats.ansic import AnsiCExpressionWriter

    model = prep.model
    states = list(model.states())
    index = {x: i for i, x in enumerate(states)}
    exposed = {e.var: e for e in prep.parameters}
    needed = _needed(prep)
    inputs = {prep.roles["lambda"]: "lambda", prep.roles["dlambda_dt"]: "dlambda_dt"}

    def lhs(e):
        if isinstance(e, myokit.Derivative):
            return f"d_{_cname(e.var())[2:]}"
        return _cname(e.var())

    w = AnsiCExpressionWriter()
    w.set_lhs_function(lhs)
    body = []
    for e in prep.states:
        if e.var in needed:
            body.append(f"    const double {_cname(e.var)} = x[{index[e.var]}];")
            body.append(f"    (void){_cname(e.var)};")
    derivative_refs = set()
    for v in needed:
        if v.binding() is None and v not in inputs:
            for ref in v.rhs().references():
                if isinstance(ref, myokit.Derivative):
                    derivative_refs.add(ref.var())
    for eqs in model.solvable_order().values():
        for eq in eqs:
            var = eq.lhs.var()
            if isinstance(eq.lhs, myokit.Derivative):
                code = w.ex(eq.rhs)
                if var in derivative_refs:
                    body.append(f"    const double {lhs(eq.lhs)} = {code};")
                    code = lhs(eq.lhs)
                body.append(f"    dx[{index[var]}] = {code}; /* dot({var.qname()}) */")
                continue
            if var not in needed:
                continue
            if var in inputs:
                f = prep.role_factors[inputs[var]]
                body.append(f"    const double {_cname(var)} = P({inputs[var]}) * {_c(f)}; /* input */")
            elif var.binding() == "time":
                body.append(f"    const double {_cname(var)} = t * {_c(prep.time_factor)};")
            elif var.binding() == "pace":
                body.append(f"    const double {_cname(var)} = pace;")
            elif var.binding() is not None:
                body.append(f"    const double {_cname(var)} = 0.0; /* bound to {var.binding()} */")
            elif var in exposed:
                e = exposed[var]
                scale = "" if e.factor == 1.0 else f" * {_c(e.factor)}"
                body.append(f"    const double {_cname(var)} = P({e.name}){scale};")
            else:
                body.append(f"    const double {_cname(var)} = {w.ex(eq.rhs)};")
    rl_lines = []
    for q, (form, a, b) in prep.rl.items():
        i = index[model.get(q)]
        if form == "alpha_beta":
            rl_lines.append(f"    inf[{i}] = {_cname(a)} / ({_cname(a)} + {_cname(b)});")
            rl_lines.append(f"    tau[{i}] = 1.0 / ({_cname(a)} + {_cname(b)});")
        else:
            rl_lines.append(f"    inf[{i}] = {_cname(a)};")
            rl_lines.append(f"    tau[{i}] = {_cname(b)};")
    ca = prep.roles.get("calcium")
    out_lines = [
        f"    out[0] = {_cname(prep.roles['tension'])} * {_c(prep.role_factors['tension'])}; /* T_active [kPa] */"
    ]
    out_lines.append(
        f"    out[1] = {_cname(ca)} * {_c(prep.role_factors['calcium'])}; /* Ca [uM] */"
        if ca is not None
        else "    out[1] = 0.0;"
    )
    vm = prep.membrane_potential
    if vm is not None:
        f = conversion(vm.unit(), "mV") if vm.unit() is not None else 1.0
        out_lines.append(f"    out[2] = {_cname(vm)} * {_c(f or 1.0)}; /* V_m [mV] */")
    else:
        out_lines.append("    out[2] = 0.0;")
    if not states:  # the placeholder state of render_variables: constant
        body.append(f"    dx[0] = 0.0; /* {PLACEHOLDER_STATE}: the model has no states */")
    is_rl = ", ".join("1" if x.qname() in prep.rl else "0" for x in states) or "0"
    fmu_to_model = ", ".join(_c(e.factor) for e in prep.states) or "1.0"
    pacing = prep.pacing
    pace_fn = (
        """
/* The pacing: a stimulus of level stim_level for stim_duration at the start of each beat; beats start
 * at phase_offset + k T_period. */
static double pace_at(const ModelInstance *m, double t)
{
    double t_local = fmod(t - P(phase_offset), P(T_period));
    if (t_local < 0.0) {
        t_local += P(T_period);
    }
    return t_local < P(stim_duration) ? P(stim_level) : 0.0;
}
"""
        if pacing
        else """
static double pace_at(const ModelInstance *m, double t)
{
    (void)m;
    (void)t;
    return 0.0;
}
"""
    )
    has_ca = ca is not None
    alpha = (
        """    {
        double span = P(Ca_systolic) - P(Ca_diastolic);
        double a = span > 0.0 ? (out[1] - P(Ca_diastolic)) / span : 0.0;
        alpha = a < 0.0 ? 0.0 : (a > 1.0 ? 1.0 : a);
    }
    P(Ca) = out[1];
    P(alpha) = alpha;"""
        if has_ca
        else "    alpha = 1.0;"
    )
    vm_out = "    P(V_m) = out[2];" if vm is not None else ""
    validate = [
        'FW_CHECK(P(dt_internal_max) > 0.0, dt_internal_max, "must be > 0");',
        'FW_CHECK(P(A_film) >= 0.0, A_film, "must be >= 0");',
        'FW_CHECK(P(moment_arm) >= 0.0, moment_arm, "must be >= 0");',
        'FW_CHECK(P(gamma_exp) >= 0.0, gamma_exp, "must be >= 0");',
    ]
    if pacing:
        validate += [
            'FW_CHECK(P(stim_duration) > 0.0, stim_duration, "must be > 0");',
            'FW_CHECK(P(T_period) > P(stim_duration), T_period, "must be > stim_duration");',
        ]
    if has_ca:
        validate.append('FW_CHECK(P(Ca_systolic) >= P(Ca_diastolic), Ca_systolic, "must be >= Ca_diastolic");')
    next_event = (
        """    const double t = m->d.time, T = P(T_period), eps = 1e-12 * fmax(1.0, fabs(t));
    const double beat = P(phase_offset) + floor((t - P(phase_offset)) / T) * T;
    if (beat + P(stim_duration) > t + eps) {
        return beat + P(stim_duration);
    }
    return beat + T;"""
        if pacing
        else """    (void)m;
    return INFINITY;"""
    )
    src = f"""/* {name}: generated by biobot-cosim `fmu import` from {prep.source.name}; equations only.
 * Do not edit: regenerate it. The FMI state machine lives in the framework (fmus/framework). */
#include <math.h>
#include <string.h>

#include "cosim_framework.h"

#define P(name) (m->d.r[VR_##name])
#define SOLVER (m->d.i[VR_solver - INTEGER_VR_BASE])
#define N_X {max(len(states), 1)} /* a model without states has its placeholder: C has no arrays of length 0 */
#define N_OUT 3
_Static_assert(N_X == N_STATES, "the model's states are the table's continuous states");

/* 1: a gating variable, advanced by Rush-Larsen; 0: forward Euler */
static const unsigned char IS_RL[N_X] = {{{is_rl}}};
/* value in the FMU's unit * factor = value in the model's unit */
static const double STATE_FACTOR[N_X] = {{{fmu_to_model}}};
/* s -> the model's time unit */
#define TIME_FACTOR {_c(prep.time_factor)}
{_limit_cycle_c(cycle, period)}{pace_fn}
/* The model's right-hand side at t [s] and state x (model units, per model time unit); the Rush-Larsen
 * coefficients (inf, tau in model time) of the gating variables; out: T_active [kPa], Ca [uM], V [mV]. */
static void evaluate(const ModelInstance *m, double t, const double x[N_X], double dx[N_X], double inf[N_X],
                     double tau[N_X], double out[N_OUT])
{{
    const double pace = pace_at(m, t);
    (void)pace;
    (void)x;
    (void)dx;
    (void)inf;
    (void)tau;
{chr(10).join(body)}
{chr(10).join(rl_lines)}
{chr(10).join(out_lines)}
}}

static void load_states(const ModelInstance *m, double x[N_X])
{{
    int j;
    for (j = 0; j < N_X; j++) {{
        x[j] = m->d.r[STATE_VR[j]] * STATE_FACTOR[j];
    }}
}}

void model_outputs(ModelInstance *m)
{{
    double x[N_X], dx[N_X], inf[N_X] = {{0.0}}, tau[N_X] = {{0.0}}, out[N_OUT], alpha;
    load_states(m, x);
    evaluate(m, m->d.time, x, dx, inf, tau, out);
{alpha}
{vm_out}
    P(T_active) = out[0];
    /* kPa -> Pa once, here: tau [N.m] = T [Pa] * A [m2] * d [m] */
    P(tau) = P(tau_sign) * (1e3 * out[0]) * P(A_film) * P(moment_arm) * pow(alpha, P(gamma_exp)) * P(gain);
}}

int model_validate(ModelInstance *m)
{{
    int problems = 0;
    {(chr(10) + "    ").join(validate)}
    if (SOLVER != 0 && SOLVER != 1) {{
        fw_log(m, FW_ERROR, "logStatusError", "invalid parameter solver = %d: must be 0 (Rush-Larsen) or 1 (RK4)",
               (int)SOLVER);
        problems++;
    }}
    return problems;
}}

/* Advance x (model units) from t0 by h [s] in equal internal steps; FW_ERROR when a state turns
 * non-finite (logged). */
static FwStatus integrate(ModelInstance *m, double x[N_X], double t0, double h)
{{
    double dx[N_X], inf[N_X] = {{0.0}}, tau[N_X] = {{0.0}}, out[N_OUT];
    double k1[N_X], k2[N_X], k3[N_X], xt[N_X];
    int n = (int)ceil(h / P(dt_internal_max) - 1e-9), step, j;
    double dt, dtm;
    if (n < 1) {{
        n = 1;
    }}
    dt = h / n;
    dtm = dt * TIME_FACTOR;
    for (step = 0; step < n; step++) {{
        const double t = t0 + step * dt;
        if (SOLVER == 1) {{ /* classical RK4 */
            evaluate(m, t, x, k1, inf, tau, out);
            for (j = 0; j < N_X; j++) xt[j] = x[j] + 0.5 * dtm * k1[j];
            evaluate(m, t + 0.5 * dt, xt, k2, inf, tau, out);
            for (j = 0; j < N_X; j++) xt[j] = x[j] + 0.5 * dtm * k2[j];
            evaluate(m, t + 0.5 * dt, xt, k3, inf, tau, out);
            for (j = 0; j < N_X; j++) xt[j] = x[j] + dtm * k3[j];
            evaluate(m, t + dt, xt, dx, inf, tau, out);
            for (j = 0; j < N_X; j++) x[j] += dtm / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + dx[j]);
        }} else {{ /* Rush-Larsen for the gating variables, forward Euler for the rest */
            evaluate(m, t, x, dx, inf, tau, out);
            for (j = 0; j < N_X; j++) {{
                if (IS_RL[j] && tau[j] > 0.0) {{
                    x[j] = inf[j] + (x[j] - inf[j]) * exp(-dtm / tau[j]);
                }} else {{
                    x[j] += dtm * dx[j];
                }}
            }}
        }}
        for (j = 0; j < N_X; j++) {{
            if (!isfinite(x[j])) {{
                fw_log(m, FW_ERROR, "logStatusError",
                       "state %s became %g in the step from t = %.9g s to %.9g s (internal step %g s; lambda = %g, "
                       "dlambda_dt = %g 1/s)",
                       REAL_NAMES[STATE_VR[j]], x[j], t, t + dt, dt, P(lambda), P(dlambda_dt));
                return FW_ERROR;
            }}
        }}
    }}
    return FW_OK;
}}

static void store_states(ModelInstance *m, const double x[N_X])
{{
    int j;
    for (j = 0; j < N_X; j++) {{
        m->d.r[STATE_VR[j]] = x[j] / STATE_FACTOR[j];
    }}
}}

/* A paced model pre-paced at this T_period starts at its phase of the stored limit cycle: the state
 * of the beat time (t - phase_offset) mod T_period, from the sample before it and the solver over the
 * rest (a joint with phase_offset > 0 is late in its previous beat at t = 0). States the importer set
 * keep their values. */
void model_initialize(ModelInstance *m)
{{
#if LC_N > 0
    int j, k, user = 0;
    for (j = 0; j < N_X; j++) {{
        user |= m->d.user_set[STATE_VR[j]];
    }}
    if (!user && {"1" if prep.pacing is None else "fabs(P(T_period) - LC_PERIOD) <= 1e-12 * LC_PERIOD"}) {{
        const double T = LC_PERIOD, part = T / LC_N;
        double x[N_X], gap, s = fmod(m->d.time - P(phase_offset), T);
        if (s < 0.0) {{
            s += T;
        }}
        k = (int)floor(s / part);
        k = k < 0 ? 0 : (k >= LC_N ? LC_N - 1 : k);
        gap = s - k * part;
        for (j = 0; j < N_X; j++) {{
            x[j] = LC_STATES[k][j] * STATE_FACTOR[j];
        }}
        /* should the solver fail here, the start values stay (do_step then reports the failure) */
        if (gap <= 0.0 || integrate(m, x, m->d.time - gap, gap) == FW_OK) {{
            store_states(m, x);
        }}
    }}
#endif
    model_outputs(m);
}}

FwStatus model_do_step(ModelInstance *m, double h)
{{
    double x[N_X];
    const double t0 = m->d.time;
    FwStatus status;
    load_states(m, x);
    status = integrate(m, x, t0, h);
    if (status != FW_OK) {{
        return status;
    }}
    store_states(m, x);
    m->d.time = t0 + h;
    model_outputs(m);
    return FW_OK;
}}

/* Model exchange: the derivatives in the FMU's units per second. */
void model_derivatives(ModelInstance *m, double dx[])
{{
    double x[N_X], inf[N_X] = {{0.0}}, tau[N_X] = {{0.0}}, out[N_OUT];
    int j;
    load_states(m, x);
    evaluate(m, m->d.time, x, dx, inf, tau, out);
    for (j = 0; j < N_X; j++) {{
        dx[j] *= TIME_FACTOR / STATE_FACTOR[j];
    }}
}}

/* The stimulus switches on and off: time events. */
double model_next_event_time(const ModelInstance *m)
{{
{next_event}
}}
"""
    return src


def render_variables(
    prep: Prepared,
    name: str,
    step_s: float,
    solver: str,
    period_s: float | None,
    overrides: dict,
    free_cycle_s: float | None = None,
) -> str:
    """The generated ``variables.toml``; ``overrides``: start values (pre-paced states, Ca range)."""

    def row(vname, kind, start=None, unit="1", description="", vtype=None, extra=""):
        lines = ["[[variable]]", f"name = {toml_literal(vname)}", f'kind = "{kind}"']
        if vtype:
            lines.append(f'type = "{vtype}"')
        if start is not None:
            start = overrides.get(vname, start)
            lines.append(f"start = {int(start) if vtype == 'integer' else repr(float(start))}")
        lines.append(f"unit = {toml_literal(unit)}")
        lines.append("description = " + toml_literal(description))
        return "\n".join(lines) + extra + "\n"

    out = [
        f"# Variable table of {name}: generated by `biobot-cosim fmu import` from {prep.source.name}; regenerate, "
        "do not edit.",
        "[model]",
        f"identifier = {toml_literal(name)}",
        "description = "
        + toml_literal(f"{prep.model.name() or name}, imported by biobot-cosim from {prep.source.name}"),
        'version = "1.0.0"',
        "",
        row("time", "independent", unit="s", description="Simulation time"),
    ]
    gen = dict(GENERATED)
    for n, (start, unit, desc) in gen.items():
        out.append(row(n, "parameter", start, unit, desc))
    out.append(
        row("dt_internal_max", "parameter", step_s, "s", "Internal step of the solver (each doStep is split evenly)")
    )
    out.append(
        row(
            "solver",
            "parameter",
            SOLVERS[solver],
            "1",
            "0 = Rush-Larsen for the gating variables + forward Euler, 1 = RK4",
            "integer",
        )
    )
    if prep.pacing:
        tf = prep.time_factor
        period = period_s or (prep.pacing["period"] / tf if prep.pacing["period"] else 1.0)
        out.append(row("T_period", "parameter", period, "s", "Pacing period (the beat rate is 1 / T_period)"))
        out.append(row("phase_offset", "parameter", 0.0, "s", "Time of this joint's first stimulus (x_i / v_C)"))
        out.append(row("stim_duration", "parameter", prep.pacing["duration"] / tf, "s", "Stimulus duration"))
        out.append(
            row(
                "stim_level",
                "parameter",
                prep.pacing["level"],
                "1",
                "Stimulus level (multiplies the model's stimulus amplitude)",
            )
        )
    elif not any(e.name == "phase_offset" for e in prep.parameters):
        if free_cycle_s:
            out.append(
                row(
                    "T_cycle",
                    "parameter",
                    free_cycle_s,
                    "s",
                    "The model's own cycle length, measured at import (for the metrics' beat; setting it "
                    "changes nothing)",
                )
            )
        out.append(
            row(
                "phase_offset",
                "parameter",
                0.0,
                "s",
                f"Phase of this joint on the model's own cycle of {free_cycle_s:.6g} s (stored at import)"
                if free_cycle_s
                else "Phase of this joint (no effect: the model is not paced)",
            )
        )
    if "calcium" in prep.roles and not any(e.name == "Ca_diastolic" for e in prep.parameters):
        out.append(
            row(
                "Ca_diastolic",
                "parameter",
                0.0,
                "uM",
                "Diastolic Ca2+ of the normalised activation alpha (the pre-paced beat's minimum)",
            )
        )
        out.append(row("Ca_systolic", "parameter", 1.0, "uM", "Systolic Ca2+ of alpha (the pre-paced beat's maximum)"))
    for e in prep.parameters:
        out.append(row(e.name, "parameter", e.var.eval() / e.factor, e.unit, e.description))
    out.append(row("lambda", "input", 1.0, "1", f"Film stretch ratio ({prep.roles['lambda'].qname()})"))
    out.append(row("dlambda_dt", "input", 0.0, "1/s", f"Film stretch rate ({prep.roles['dlambda_dt'].qname()})"))
    out.append(row("gain", "input", 1.0, "1", "Steering gain of this joint's arm"))
    out.append(
        row(
            "tau",
            "output",
            unit="N.m",
            description="Joint torque tau_sign * T_active * A_film * moment_arm * alpha^gamma_exp * gain",
        )
    )
    out.append(row("T_active", "output", unit="kPa", description=f"Active tension ({prep.roles['tension'].qname()})"))
    if "calcium" in prep.roles:
        out.append(row("Ca", "output", unit="uM", description=f"Ca2+ concentration ({prep.roles['calcium'].qname()})"))
        out.append(
            row(
                "alpha",
                "output",
                unit="1",
                description="Normalised activation (Ca - Ca_diastolic) / (Ca_systolic - Ca_diastolic) in [0, 1]",
            )
        )
    if prep.membrane_potential is not None:
        out.append(
            row("V_m", "output", unit="mV", description=f"Membrane potential ({prep.membrane_potential.qname()})")
        )
    for e in prep.states:
        out.append(row(e.name, "state", e.var.initial_value(True) / e.factor, e.unit, e.description))
    if not prep.states:
        out.append(
            row(
                PLACEHOLDER_STATE,
                "state",
                0.0,
                "1",
                "A constant placeholder: the model has no states (the FMU build lists at least one derivative)",
            )
        )
    return "\n".join(out)


# -- import ---------------------------------------------------------------------------------------


def _readme(prep: Prepared, name: str, result_notes: list, solver: str, step_s: float) -> str:
    lines = [
        f"# {name}",
        "",
        f"Generated by `biobot-cosim fmu import` from `{prep.source}` (model {prep.model.name()!r}).",
        "",
        "Roles: " + ", ".join(f"{r} = `{v.qname()}`" for r, v in prep.roles.items()),
        f"Solver: {solver}, internal step {step_s:g} s ({len(prep.rl)} of {prep.model.count_states()} states "
        "by Rush-Larsen).",
        "",
    ]
    lines += [f"- {n}" for n in result_notes]
    return "\n".join(lines) + "\n"


def _run_beats(fmu: Path, beats: int, period: float, sample_dt: float, states: list[str]) -> dict:
    """Run the FMU for ``beats`` beats at rest (lambda = 1); the states at the end and the figures of
    the last beat (Ca range, peak T_active and its time)."""
    import numpy as np

    from ..fmi.instance import FmuInstance

    outputs = ["T_active"] + (["Ca"] if "Ca" in _names(fmu) else [])
    with FmuInstance(fmu, "prepace", inputs=["lambda", "dlambda_dt"], outputs=outputs) as inst:
        inst.initialize(0.0)
        t = 0.0
        for _ in range(max(beats - 1, 0)):
            inst.exchange(t, period, np.array([1.0, 0.0]))
            t += period
        per = max(1, round(period / sample_dt / LIMIT_CYCLE_SAMPLES))
        n = per * LIMIT_CYCLE_SAMPLES
        rows, cycle = [], []
        for k in range(n):
            if k % per == 0:  # the state at the start of each of the cycle's equal parts
                cycle.append([inst.get([s])[s] for s in states])
            out = inst.exchange(t, period / n, np.array([1.0, 0.0]))
            t += period / n
            rows.append((t, *out))
        final = inst.get(states)
    arr = np.array(rows)
    k = int(np.argmax(arr[:, 1]))
    beat = {
        "peak_T_active_kPa": float(arr[k, 1]),
        "time_to_peak_s": float(arr[k, 0] - (t - period)),
    }
    if "Ca" in outputs:
        beat["Ca_min_uM"] = float(arr[:, 2].min())
        beat["Ca_max_uM"] = float(arr[:, 2].max())
    return {"states": final, "beat": beat, "cycle": cycle}


def _run_free(fmu: Path, cycles: int, states: list[str], dt: float = 1e-3, limit_s: float = 120.0) -> dict | None:
    """Run a free (spontaneously beating) model at rest through ``cycles`` upstrokes of its V_m after a
    10 s probe; the state at the last upstroke (phase 0), the cycle length, the states over one cycle
    from there and that cycle's figures. None if it does not beat by itself within ``limit_s``."""
    import numpy as np

    from ..fmi.instance import FmuInstance

    outputs = ["V_m", "T_active"] + (["Ca"] if "Ca" in _names(fmu) else [])
    with FmuInstance(fmu, "free", inputs=["lambda", "dlambda_dt"], outputs=outputs) as inst:
        inst.initialize(0.0)
        probe = round(10.0 / dt)
        v = np.array([inst.exchange(k * dt, dt, np.array([1.0, 0.0]))[0] for k in range(probe)])
        late = v[probe // 2 :]
        if late.max() - late.min() < 1.0:  # mV: no action potentials
            return None
        threshold = 0.5 * (late.max() + late.min())
        t, last, ups = probe * dt, v[-1], []
        while len(ups) < max(cycles, 2):
            if t > limit_s:
                return None
            now = inst.exchange(t, dt, np.array([1.0, 0.0]))[0]
            t += dt
            if last < threshold <= now:
                ups.append(t)
            last = now
        period = ups[-1] - ups[-2]
        start = inst.get(states)
        per = max(1, round(period / dt / LIMIT_CYCLE_SAMPLES))
        n, rows, cycle = per * LIMIT_CYCLE_SAMPLES, [], []
        for k in range(n):
            if k % per == 0:
                cycle.append([inst.get([s])[s] for s in states])
            rows.append((t + period / n, *inst.exchange(t, period / n, np.array([1.0, 0.0]))))
            t += period / n
    arr = np.array(rows)
    k = int(np.argmax(arr[:, 2]))
    beat = {"peak_T_active_kPa": float(arr[k, 2]), "time_to_peak_s": float(arr[k, 0] - (t - period)), "cycle_s": period}
    if "Ca" in outputs:
        beat["Ca_min_uM"], beat["Ca_max_uM"] = float(arr[:, 3].min()), float(arr[:, 3].max())
    return {"states": start, "beat": beat, "cycle": cycle, "period": period}


def _names(fmu: Path) -> set:
    from ..fmi.description import load_model_description

    return {v.name for v in load_model_description(fmu).modelVariables}


def default_name(path: Path, contraction: str | None) -> str:
    base = re.sub(r"[^A-Za-z0-9_]", "_", path.stem)
    base = base if base[:1].isalpha() else "M_" + base
    return base + ("_Land2017" if contraction else "")


def _shown_name(name: str) -> str:
    return repr(name) if len(name) <= 40 else f"{name[:24]!r}... ({len(name)} characters)"


def name_problem(name: str) -> str | None:
    """Why ``name`` cannot be an imported model's name (its FMU's modelIdentifier, its folder and FMU
    files in the output folder), or None."""
    if not name:
        return "empty: give the FMU's model identifier"
    if len(name) > NAME_MAX:
        return f"longer than {NAME_MAX} characters (the significant length of a C identifier)"
    if not _NAME.match(name):
        return "must be a C identifier (letters, digits, _; a letter first)"
    if name in KEYWORDS:
        return "a keyword of C or Modelica, not an identifier"
    if name.lower() in OUTPUT_FOLDERS:
        return (
            f"the output folder's own {name.lower()}/ folder has this name: the model folder would replace it "
            "(names taken: " + ", ".join(OUTPUT_FOLDERS) + ")"
        )
    if name.lower() in {m.lower() for m in PROJECT_FMUS}:
        return "a project FMU has this name (" + ", ".join(PROJECT_FMUS) + ")"
    return None


def _earlier_import_problem(folder: Path) -> str | None:
    """Why ``folder`` (``DIR/<NAME>``) may not be replaced by the import, or None: absent, empty, or an
    earlier import's model folder (only the files an import writes, its variables.toml an import's)."""
    if folder.is_symlink():
        return f"{folder} is a link, not an imported model's folder"
    if not folder.exists():
        return None
    if not folder.is_dir():
        return f"{folder} is a file, not an imported model's folder"
    names = sorted(p.name for p in folder.iterdir())
    if not names:
        return None
    others = [n for n in names if n not in MODEL_FILES]
    if others:
        listed = ", ".join(others[:3]) + (f" and {len(others) - 3} more" if len(others) > 3 else "")
        return f"{folder} holds files that no import wrote ({listed}), which the import would delete"
    try:
        first = (folder / "variables.toml").read_text(errors="replace").partition("\n")[0]
    except OSError:
        first = ""
    if _GENERATED_MARK not in first:
        return f"{folder} holds a model folder that no import wrote (its variables.toml is not generated)"
    return None


def output_folder_problem(out_dir: Path) -> str | None:
    """Why FMUs may not be built into ``out_dir`` (``fmu import -o``, ``fmu build --build-dir``), without
    creating anything, or None: it cannot be written, it lies in the project's FMU sources, a folder the
    build writes is a file there, or its ``cmake/`` folder holds another CMake project's build (which
    fmi/build.py would discard as a moved cache)."""
    from ..paths import writable_dir_problem

    why = writable_dir_problem(out_dir)
    if why:
        return f"cannot be written: {why}"
    try:
        resolved, sources = out_dir.resolve(), FMU_SOURCES.resolve()
    except OSError as exc:
        return f"cannot be resolved: {exc.strerror or exc}"
    if resolved == sources or sources in resolved.parents:
        return f"lies in the project's FMU sources ({FMU_SOURCES}): choose a folder outside them"
    for sub in ("fmi2", "fmi3", "cmake", "generated"):
        p = out_dir / sub
        if (p.exists() or p.is_symlink()) and not p.is_dir():
            return f"{p} is a file, not a folder (the build writes its {sub}/ folder there)"
    cache = out_dir / "cmake" / "CMakeCache.txt"
    if cache.is_file():
        text = cache.read_text(errors="replace")
        if "CMAKE_PROJECT_NAME:STATIC=" in text and "CMAKE_PROJECT_NAME:STATIC=biobot_cell_fmus" not in text:
            return f"{cache.parent} holds another CMake project's build, which the FMU build would discard"
    return None


def _beat_period(prep: Prepared, period_s: float | None) -> float:
    """The beat [s] of the import's runs: --period, the model's stimulus period, its own T_period, or 1 s
    (as the generated table's T_period and import_model's runs take it)."""
    if prep.pacing:
        if period_s:
            return period_s
        return prep.pacing["period"] / prep.time_factor if prep.pacing["period"] else 1.0
    own = [e for e in prep.parameters if e.name == "T_period"]
    return float(own[0].var.eval() / own[0].factor) if own else 1.0


def _runs_free(prep: Prepared, prepace_beats: int) -> bool:
    """Whether the import runs the model free in search of its own cycle (_run_free)."""
    own_phase = any(e.name == "phase_offset" for e in prep.parameters)  # a model with its own phase
    return prepace_beats > 0 and prep.pacing is None and prep.membrane_potential is not None and not own_phase


def _check_runs(prep: Prepared, path: Path, prepace_beats: int, period_s, step_s: float, given: list) -> None:
    """The period and the work of the import's runs, before any: the beat is longer than the stimulus
    and at most MAX_PERIOD_S, and the runs take at most MAX_IMPORT_STEPS internal steps (a warning from
    WARN_IMPORT_STEPS)."""
    period = _beat_period(prep, period_s)
    what = f"--period {period_s:g}" if period_s else "the model's beat"
    if not math.isfinite(period) or period <= 0:
        raise ImportFailure(f"{path}: {what}: {period:g} s is not a beat period (give --period)")
    if period > MAX_PERIOD_S:
        raise ImportFailure(
            f"{path}: {what}: {period:g} s is longer than {MAX_PERIOD_S:g} s (a robot run of the paper lasts 60 s "
            "and its metrics count beats)" + ("" if period_s else ": give --period")
        )
    if prep.pacing:
        stim = prep.pacing["duration"] / prep.time_factor
        if not period > stim:
            raise ImportFailure(f"{path}: {what}: {period:g} s must be longer than the model's stimulus ({stim:g} s)")
    beats = max(prepace_beats, 1)
    sim = beats * period
    runs = f"{beats} beat(s) of {period:g} s"
    if _runs_free(prep, prepace_beats):
        sim += FREE_LIMIT_S
        runs += f" and up to {FREE_LIMIT_S:g} s of the free model's search for its cycle"
    steps = sim / min(step_s, 1e-3)  # the runs sample every 1 ms at most: one internal step at least each
    options = " ".join(given) or f"--step {step_s:g} (the default)"
    text = f"the import's runs ({runs}) take {'up to ' if 'up to' in runs else ''}{steps:.3g} internal steps"
    if steps > MAX_IMPORT_STEPS:
        raise ImportFailure(
            f"{path}: {options}: {text}, more than {MAX_IMPORT_STEPS:.0e} (about {MAX_IMPORT_STEPS * 1e-6:.0f} s "
            "at 1 us a step): choose a larger --step or fewer --prepace-beats"
        )
    if steps > WARN_IMPORT_STEPS:
        warnings.warn(
            f"{path}: {options}: {text}: about {steps * 1e-6:.0f} s at 1 us a step", UserWarning, stacklevel=3
        )


class _ImportLock:
    """An exclusive lock on the output folder (``.import.lock``, flock) for one import: two imports into
    one folder share its cmake/ and generated/ folders and its build.log."""

    def __init__(self, out_dir: Path, path: Path):
        import fcntl

        try:
            self._fh = (out_dir / LOCK_FILE).open("a+")
        except OSError as exc:
            raise ImportFailure(f"{path}: -o {out_dir}: {LOCK_FILE} cannot be opened: {exc.strerror or exc}") from None
        try:
            fcntl.flock(self._fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._fh.seek(0)
            who = self._fh.read().strip() or "another process"
            self._fh.close()
            raise ImportFailure(
                f"{path}: -o {out_dir}: another import is building in this folder ({who}); wait for it or "
                "choose another -o"
            ) from None
        self._fh.seek(0)
        self._fh.truncate()
        self._fh.write(f"pid {os.getpid()}: fmu import {path}\n")
        self._fh.flush()

    def close(self) -> None:
        import fcntl

        if not self._fh.closed:
            fcntl.flock(self._fh, fcntl.LOCK_UN)
            self._fh.close()


def _recover_killed_import(out_dir: Path, name: str) -> list[str]:
    """What an import of ``name`` killed outright (SIGKILL) left behind, undone under the lock: its
    temporary model folder removed, the FMUs of the last complete import put back."""
    notes = []
    for p in out_dir.glob(f".{name}.*"):
        if p.is_dir() and not p.is_symlink() and re.fullmatch(rf"\.{name}\.[A-Za-z0-9_]{{8}}", p.name):
            shutil.rmtree(p, ignore_errors=True)
    for version in fmu_build.FMI_VERSIONS:
        target = fmu_build.fmu_path(name, version, out_dir)
        kept = target.with_suffix(".fmu.previous")
        if kept.is_file():
            kept.replace(target)
            notes.append(f"{target.name} (FMI {version}.0) of the last complete import put back (an import was killed)")
    return notes


def _make_temporary_folder(out_dir: Path, name: str) -> Path:
    """``out_dir/.<name>.<8 hex>``, made as any folder (its mode follows the umask: it becomes the model
    folder; tempfile.mkdtemp makes 0700)."""
    while True:
        tmp = out_dir / f".{name}.{secrets.token_hex(4)}"
        try:
            tmp.mkdir()
        except FileExistsError:
            continue
        return tmp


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
    from ..errors import OutputError
    from ..paths import make_output_dir

    path = Path(path)
    given = []
    if prepace_beats < 0:
        raise ImportFailure(f"{path}: --prepace-beats {prepace_beats}: must be >= 0")
    if prepace_beats:
        given.append(f"--prepace-beats {prepace_beats}")
    if solver is not None and solver not in SOLVERS:
        raise ImportFailure(f"{path}: --solver {solver!r}: must be one of {', '.join(SOLVERS)}")
    if step_s is not None:
        if not (math.isfinite(step_s) and step_s > 0):
            raise ImportFailure(f"{path}: --step {step_s!r}: must be a number > 0 s")
        if step_s < MIN_STEP_S:
            raise ImportFailure(
                f"{path}: --step {step_s:g}: finer than {MIN_STEP_S:g} s, a tenth of the error budget's 1 us "
                "reference: no model needs it, and each joint would cost 10 s or more per simulated second"
            )
        given.append(f"--step {step_s:g}")
    if period_s is not None:
        if not (math.isfinite(period_s) and period_s > 0):
            raise ImportFailure(f"{path}: --period {period_s!r}: must be a number > 0 s")
        given.append(f"--period {period_s:g}")
    if name is None:
        name = default_name(path, contraction)
        why = name_problem(name)
        if why:
            raise ImportFailure(f"{path}: the FMU name {_shown_name(name)} (from the file name): {why}; give --name")
    else:
        why = name_problem(name)
        if why:
            raise ImportFailure(f"{path}: --name {_shown_name(name)}: {why}")
    out_dir = Path(output_dir)
    why = output_folder_problem(out_dir)
    if why:
        raise OutputError(f"{path}: -o {out_dir}: {why}")
    final = out_dir / name
    why = _earlier_import_problem(final)
    if why:
        raise OutputError(f"{path}: --name {name}: {why}: choose another --name or -o")
    for version in fmu_build.FMI_VERSIONS:
        target = fmu_build.fmu_path(name, version, out_dir)
        if target.is_dir() or (target.is_symlink() and not target.exists()):
            raise OutputError(f"{path}: --name {name}: {target} is not an FMU file: choose another --name or -o")
    prep = prepare(path, mapping, contraction)
    if prep.pacing is None and period_s is not None:
        raise ImportFailure(f"{path}: --period: the model is not paced (no stimulus)")
    if solver == "rush-larsen" and not prep.rl:
        prep.notes.append(
            "--solver rush-larsen: the model has no gating variables: every state advances by forward Euler"
        )
    solver = solver or ("rush-larsen" if prep.rl else "rk4")
    step_s = step_s or DEFAULT_STEP_S[solver]
    _check_runs(prep, path, prepace_beats, period_s, step_s, given)
    if prepace_beats > 0 and not prep.states:
        prep.notes.append(f"--prepace-beats {prepace_beats}: the model has no states: there is nothing to pre-pace")
    out_dir = make_output_dir(out_dir, "import folder")
    lock = _ImportLock(out_dir, path)
    try:
        prep.notes.extend(_recover_killed_import(out_dir, name))
        tmp = _make_temporary_folder(out_dir, name)
        return _import_into(prep, path, name, out_dir, tmp, prepace_beats, solver, step_s, period_s)
    finally:
        lock.close()


def _import_into(
    prep: Prepared,
    path: Path,
    name: str,
    out_dir: Path,
    tmp: Path,
    prepace_beats: int,
    solver: str,
    step_s: float,
    period_s: float | None,
) -> ImportResult:
    """The work of import_model, once everything is checked and the output folder locked: generate into
    ``tmp``, build, run, check, and rename ``tmp`` to ``out_dir/<name>``."""
    final = out_dir / name
    notes = list(prep.notes)
    built: dict = {}
    # the FMUs of an earlier import of this name: put back should this one fail
    previous = {v: fmu_build.fmu_path(name, v, out_dir) for v in fmu_build.FMI_VERSIONS}
    previous = {v: p for v, p in previous.items() if p.exists()}
    for p in previous.values():
        p.replace(p.with_suffix(".fmu.previous"))
    try:
        model_c = render_model_c(prep, name)
        (tmp / "model.c").write_text(model_c)
        (tmp / "variables.toml").write_text(render_variables(prep, name, step_s, solver, period_s, {}))
        (tmp / "README.md").write_text(_readme(prep, name, notes, solver, step_s))
        built = fmu_build.build((name,), out_dir, fmu_build.FMU_SOURCES, {name: tmp})
        # a beat (or the pre-pacing): the state stays finite at this step; the Ca range of alpha
        period = _start(tmp, "T_period") or 1.0
        state_names = [e.name for e in prep.states]
        try:
            run = _run_beats(built[(name, 2)], max(prepace_beats, 1), period, min(1e-3, period / 100), state_names)
        except FmuError as exc:
            m = re.search(r"state (\w+) became (\S+) in the step from t = (\S+) s", str(exc))
            if m:
                state = {e.name: e.var.qname() for e in prep.states}.get(m.group(1), m.group(1))
                other = "rk4" if solver == "rush-larsen" else "rush-larsen"
                raise ImportFailure(
                    f"{path}: state {state} became {m.group(2)} at t = {m.group(3)} s with the {solver} solver "
                    f"at an internal step of {step_s:g} s: choose a smaller --step (or --solver {other})"
                ) from None
            raise
        overrides, free = {}, None
        if _runs_free(prep, prepace_beats):
            free = _run_free(built[(name, 2)], prepace_beats, state_names)
            if free is None:
                notes.append("the model is not paced and does not beat by itself: it starts at its start values")
            else:
                run = free
                overrides.update(free["states"])
                notes.append(
                    f"the model beats by itself every {free['period']:.4g} s ({1 / free['period']:.3g} Hz): "
                    f"run through {max(prepace_beats, 2)} upstrokes, it starts at the last one; phase_offset moves "
                    f"each joint along this stored cycle ({LIMIT_CYCLE_SAMPLES} states)"
                )
        elif prepace_beats > 0 and prep.states:
            overrides.update(run["states"])
            notes.append(
                f"pre-paced for {prepace_beats} beat(s) of {period:g} s: the states start at the end of the last"
            )
        if "Ca_min_uM" in run["beat"] and not any(e.name == "Ca_diastolic" for e in prep.parameters):
            overrides["Ca_diastolic"] = run["beat"]["Ca_min_uM"]
            overrides["Ca_systolic"] = run["beat"]["Ca_max_uM"]
            notes.append(
                f"Ca_diastolic, Ca_systolic of alpha: {run['beat']['Ca_min_uM']:.4g}, "
                f"{run['beat']['Ca_max_uM']:.4g} uM "
                "(the range of the "
                + ("last cycle)" if free else "last pre-paced beat)" if prepace_beats else "first beat)")
            )
        if free is not None and prep.states:
            (tmp / "model.c").write_text(render_model_c(prep, name, free["cycle"], free["period"]))
        if prepace_beats > 0 and prep.pacing is not None and prep.states:
            (tmp / "model.c").write_text(render_model_c(prep, name, run["cycle"], period))
            notes.append(
                f"each joint starts at its phase of the last pre-paced beat ({LIMIT_CYCLE_SAMPLES} stored states), "
                f"while T_period = {period:g} s"
            )
        if overrides:  # the start values change: the binary (its token) does too
            cycle_s = free["period"] if free is not None else None
            (tmp / "variables.toml").write_text(
                render_variables(prep, name, step_s, solver, period_s, overrides, cycle_s)
            )
            (tmp / "README.md").write_text(_readme(prep, name, notes, solver, step_s))
            built = fmu_build.build((name,), out_dir, fmu_build.FMU_SOURCES, {name: tmp})
        for version in fmu_build.FMI_VERSIONS:
            problems = check_fmu(built[(name, version)], load_binary=True)
            if problems:
                raise ImportFailure(f"{built[(name, version)]}: the generated FMU misses the interface", problems)
        missing = [str(p) for p in built.values() if not p.is_file()]
        if missing:  # nothing but this import writes them while it holds the lock
            raise ImportFailure(f"{path}: the build did not leave {', '.join(missing)}")
        if final.exists():  # an earlier import's folder (import_model checked it)
            shutil.rmtree(final)
        tmp.rename(final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        for version in fmu_build.FMI_VERSIONS:  # no FMU of a failed import (an earlier one's was moved aside)
            target = fmu_build.fmu_path(name, version, out_dir)
            target.unlink(missing_ok=True)
            target.with_suffix(".fmu.tmp").unlink(missing_ok=True)
        for p in previous.values():  # the earlier import's FMUs, with its folder, stay as they were
            p.with_suffix(".fmu.previous").replace(p)
        raise
    for p in previous.values():
        p.with_suffix(".fmu.previous").unlink(missing_ok=True)
    return ImportResult(
        name,
        final,
        {v: built[(name, v)] for v in fmu_build.FMI_VERSIONS},
        {r: v.qname() for r, v in prep.roles.items()},
        notes,
        run["beat"],
    )


def _start(folder: Path, variable: str) -> float | None:
    data = tomllib.loads((folder / "variables.toml").read_text())
    for v in data["variable"]:
        if v["name"] == variable:
            return float(v["start"])
    return None
