"""Roles: which model variable plays ``lambda``, ``dlambda_dt``, ``tension`` (a contraction model) and
``calcium`` (an electrophysiology model), from ``--map`` / a mapping file or found by name; and the join
of an electrophysiology model's Ca2+ with the project's Land 2017 (``--contraction builtin:Land2017``).

Takes the Myokit model and the mapping (role -> ``component.variable``); gives role -> Myokit variable
(``find_roles``), their factors to and from the interface's units (``role_factors``, ``ROLE_UNITS``),
the membrane potential where Myokit finds one (``membrane_potential``: the gates'
voltage and the FMU's ``V_m``), and ``ImportFailure`` for a role not found, found twice, mapped to
nothing or to a variable of the wrong kind.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from .common import ImportFailure
from .read import load_model
from .units import conversion, unit_text

MODELS_DIR = Path(__file__).resolve().parent.parent / "models"
CONTRACTIONS = {"builtin:Land2017": MODELS_DIR / "Land2017.cellml"}

# roles of the importer: the model variable that plays them and the unit the FMU gives them
ROLE_UNITS = {"lambda": "1", "dlambda_dt": "1/s", "tension": "kPa", "calcium": "uM"}
ROLE_GUESSES = {
    "lambda": ("lambda",),
    "dlambda_dt": ("dlambda_dt",),
    "tension": ("T_active", "Ta", "Tension", "tension"),
    "calcium": ("Cai", "Ca_i", "cai", "Ca"),
}
CALCIUM_OXMETA = "cytosolic_calcium_concentration"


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


def check_contraction(contraction: str | None) -> None:
    if contraction is not None and contraction not in CONTRACTIONS:
        raise ImportFailure(f"--contraction {contraction!r}: unknown (known: {', '.join(CONTRACTIONS)})")


def check_mapped_roles(mapping: dict, path: Path) -> None:
    """Every key of ``mapping`` is a role."""
    unknown = [r for r in mapping if r not in ROLE_UNITS]
    if unknown:
        raise ImportFailure(
            f"{path}: --map {unknown[0]}={mapping[unknown[0]]}: {unknown[0]!r} is not a role "
            f"(known: {', '.join(ROLE_UNITS)})"
        )


def membrane_potential(model):
    """The model's membrane potential (Myokit's guess), or None."""
    import myokit.lib.guess as guess

    try:
        return guess.membrane_potential(model)
    except Exception:  # noqa: BLE001 - a guess; a model without one has no gates to find
        return None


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


def find_roles(model, path: Path, mapping: dict, contraction: str | None, notes: list) -> dict:
    """role -> Myokit variable: with ``contraction``, the model's ``calcium`` and the joined contraction's
    others; else the model's own ``lambda``, ``dlambda_dt``, ``tension`` and, where it has one,
    ``calcium``."""
    if contraction is not None:
        roles = _resolve_roles(model, path, {k: v for k, v in mapping.items() if k == "calcium"}, ("calcium",))
        extra = [r for r in mapping if r != "calcium"]
        if extra:
            raise ImportFailure(
                f"{path}: --map {extra[0]}={mapping[extra[0]]}: with --contraction the contraction model gives "
                f"{extra[0]}"
            )
        roles.update(join_land(model, path, roles["calcium"], notes))
        return roles
    wanted = ("lambda", "dlambda_dt", "tension") + (
        ("calcium",) if "calcium" in mapping or _guess_role(model, "calcium") else ()
    )
    return _resolve_roles(model, path, mapping, wanted)


def join_land(model, path: Path, calcium, notes: list) -> dict:
    """Import the project's Land 2017 (its ``land`` component) into ``model``, driven by ``calcium``."""
    import myokit

    land_model, _ = load_model(CONTRACTIONS["builtin:Land2017"])
    if model.has_component("land"):
        raise ImportFailure(f"{path}: the model already has a component 'land': it cannot take builtin:Land2017")
    f = conversion(calcium.unit(), "uM") if calcium.unit() is not None else 1.0
    if f is None:
        raise ImportFailure(
            f"{path}: calcium ({calcium.qname()}): its unit {unit_text(calcium.unit())} cannot be converted to [uM]"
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
    notes.append(f"builtin:Land2017 driven by {calcium.qname()} ({unit_text(calcium.unit())} -> uM, factor {f:g})")
    return {
        r: model.get(f"land.{v}")
        for r, v in (("lambda", "lambda"), ("dlambda_dt", "dlambda_dt"), ("tension", "T_active"))
    }


def role_factors(roles: dict, path, notes: list) -> dict:
    """role -> factor: FMU input -> model for ``lambda`` and ``dlambda_dt``, model -> FMU output for the
    others. A variable that plays an input is said to be overridden; a state cannot be one."""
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
                f"{path}: {role} ({var.qname()}): its unit {unit_text(unit)} cannot be converted to "
                f"[{ROLE_UNITS[role]}]"
            )
        factors[role] = f
        if role in ("lambda", "dlambda_dt"):
            if var.is_state():
                raise ImportFailure(f"{path}: {role} ({var.qname()}): a state cannot be an input")
            notes.append(
                f"{role} ({var.qname()}): defined in the model by `{var.rhs().code()}`, overridden as an input"
            )
    return factors
