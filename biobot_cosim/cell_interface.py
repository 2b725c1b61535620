"""The cell-model interface: the contract a cell FMU must meet to drive a robot joint.

Owns the list of required and optional variables (name, causality, unit), the check of an
FMU's model description against it (every problem listed at once) and unit conversion
factors taken from the FMU's declared units. It does not run FMUs.
See docs/cell-model-interface.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .cell_fmu import load_model_description
from .errors import FmuError
from .fmu_build import UNITS


@dataclass(frozen=True)
class Role:
    name: str
    causality: str
    unit: str
    required: bool
    description: str


# What the orchestrator needs from every cell model (required) and what the full
# LandCardiomyocyte contract adds (optional for other models).
ROLES: tuple[Role, ...] = (
    Role("lambda", "input", "1", True, "film stretch ratio"),
    Role("dlambda_dt", "input", "1/s", True, "film stretch rate"),
    Role("gain", "input", "1", True, "steering gain of the arm"),
    Role("tau", "output", "N.m", True, "joint torque"),
    Role("phase_offset", "parameter", "s", True, "phase of this joint's activation"),
    Role("tau_sign", "parameter", "1", True, "torque sign of this joint"),
    Role("Ca_in", "input", "uM", False, "external Ca2+"),
    Role("T_active", "output", "kPa", False, "active tension"),
    Role("Ca", "output", "uM", False, "Ca2+ concentration"),
    Role("alpha", "output", "1", False, "normalised activation"),
    Role("ca_source", "parameter", "1", False, "0 = prescribed transient, 1 = Ca_in"),
    Role("T_ref", "parameter", "kPa", False, "reference tension"),
    Role("tau_ttp", "parameter", "s", False, "time to peak"),
    Role("tau_decay", "parameter", "s", False, "decay constant"),
    Role("T_period", "parameter", "s", False, "beating period"),
    Role("A_film", "parameter", "m2", False, "film area"),
    Role("moment_arm", "parameter", "m", False, "film moment arm"),
    Role("gamma_exp", "parameter", "1", False, "alpha exponent in the torque"),
    Role("Ca_diastolic", "parameter", "uM", False, "diastolic Ca2+"),
    Role("Ca_systolic", "parameter", "uM", False, "systolic Ca2+"),
) + tuple(
    Role(n, "parameter", u, False, "Land 2017 parameter")
    for n, u in [("k_TRPN", "1/s"), ("n_TRPN", "1"), ("Ca50_ref", "uM"), ("TRPN50", "1"), ("k_u", "1/s"),
                 ("n_Tm", "1"), ("k_uw", "1/s"), ("k_ws", "1/s"), ("r_w", "1"), ("r_s", "1"), ("gamma_s", "1/s"),
                 ("gamma_w", "1/s"), ("phi", "1"), ("A_eff", "1"), ("beta0", "1"), ("beta1", "uM")]
) + tuple(Role(n, "local", "1", False, "Land 2017 state") for n in ("CaTRPN", "B", "W", "S", "zeta_w", "zeta_s"))

ROLE_BY_NAME = {r.name: r for r in ROLES}


def unit_factor(from_unit: str | None, to_unit: str) -> float:
    """Factor f with value[to_unit] = f * value[from_unit]; ``FmuError`` if not convertible."""
    from_unit = from_unit or "1"
    if from_unit not in UNITS or to_unit not in UNITS:
        raise FmuError(f"unit {from_unit!r} or {to_unit!r} is unknown to biobot-cosim")
    (e1, f1), (e2, f2) = UNITS[from_unit], UNITS[to_unit]
    if e1 != e2:
        raise FmuError(f"unit {from_unit!r} cannot be converted to {to_unit!r}")
    return f1 / f2


def _declared_unit(var) -> str | None:
    if var.declaredType is not None and getattr(var.declaredType, "unit", None):
        return var.declaredType.unit
    return var.unit


def check_fmu(path: str | Path, strict: bool = False) -> list[str]:
    """Every way the FMU at ``path`` misses the interface; empty if it conforms.

    Args:
        path: the .fmu file.
        strict: also require the optional variables (the full LandCardiomyocyte contract).
    """
    try:
        md = load_model_description(path)
    except FmuError as exc:
        return [str(exc)]
    variables = {v.name: v for v in md.modelVariables}
    problems = []
    for role in ROLES:
        var = variables.get(role.name)
        if var is None:
            if role.required or strict:
                problems.append(f"{role.name}: missing ({role.causality}, [{role.unit}], {role.description})")
            continue
        if var.causality != role.causality:
            problems.append(f"{role.name}: causality is {var.causality!r}, the interface needs {role.causality!r}")
        if var.type in ("Real", "Float64"):
            unit = _declared_unit(var)
            if unit is None:  # FMI makes units optional: an FMU that declares none is taken at its word
                continue
            try:
                factor = unit_factor(unit, role.unit)
            except FmuError as exc:
                problems.append(f"{role.name}: {exc}")
                continue
            if factor != 1.0 and role.required:
                problems.append(f"{role.name}: unit {unit!r} differs from {role.unit!r} (factor {factor:g}); "
                                "role mapping is not supported yet: export the FMU in the interface's units")
    return problems


def describe_fmu(path: str | Path) -> list[dict]:
    """The FMU's variables as rows: name, causality, variability, type, unit, start, description."""
    md = load_model_description(path)
    rows = []
    for v in md.modelVariables:
        rows.append({"name": v.name, "causality": v.causality, "variability": v.variability, "type": v.type,
                     "unit": _declared_unit(v) or "", "start": v.start if v.start is not None else "",
                     "description": v.description or ""})
    return rows
