"""The cell-model interface: the contract a cell FMU must meet to drive a robot joint.

Owns the list of required and optional variables (name, causality, unit), the check of an
FMU's model description against it (every problem listed at once) and unit conversion
factors taken from the FMU's declared units. It does not run FMUs.
See docs/cell-model-interface.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..errors import FmuError
from ..fmi.description import declared_unit, load_model_description
from ..fmi.units import unit_factor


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
    (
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
        Role("pace_source", "parameter", "1", False, "0 = own clock (T_period), 1 = the master's stimuli"),
        Role("t_stim", "input", "s", False, "time of the latest stimulus the master fired"),
        Role("t_stim_prev", "input", "s", False, "time of the stimulus before t_stim"),
        Role("A_film", "parameter", "m2", False, "film area"),
        Role("moment_arm", "parameter", "m", False, "film moment arm"),
        Role("gamma_exp", "parameter", "1", False, "alpha exponent in the torque"),
        Role("Ca_diastolic", "parameter", "uM", False, "diastolic Ca2+"),
        Role("Ca_systolic", "parameter", "uM", False, "systolic Ca2+"),
    )
    + tuple(
        Role(n, "parameter", u, False, "Land 2017 parameter")
        for n, u in [
            ("k_TRPN", "1/s"),
            ("n_TRPN", "1"),
            ("Ca50_ref", "uM"),
            ("TRPN50", "1"),
            ("k_u", "1/s"),
            ("n_Tm", "1"),
            ("k_uw", "1/s"),
            ("k_ws", "1/s"),
            ("r_w", "1"),
            ("r_s", "1"),
            ("gamma_s", "1/s"),
            ("gamma_w", "1/s"),
            ("phi", "1"),
            ("A_eff", "1"),
            ("beta0", "1"),
            ("beta1", "uM"),
        ]
    )
    + tuple(Role(n, "local", "1", False, "Land 2017 state") for n in ("CaTRPN", "B", "W", "S", "zeta_w", "zeta_s"))
)

ROLE_BY_NAME = {r.name: r for r in ROLES}


@dataclass(frozen=True)
class CellBinding:
    """How the orchestrator talks to one cell FMU: which FMU variable plays each role, and the
    factor from the interface unit to the FMU's unit (value_fmu = factor * value_interface)."""

    roles: dict  # role -> (FMU variable name, factor interface -> FMU)
    torque_from_tension: bool  # the FMU gives T_active; the orchestrator forms the torque

    def name(self, role: str) -> str | None:
        return self.roles[role][0] if role in self.roles else None

    def factor(self, role: str) -> float:
        return self.roles[role][1]


TENSION_ROLES = ("tau", "tau_sign", "gain")  # what the orchestrator supplies when it forms the torque


def bind(
    path: str | Path, mapping: dict[str, str] | None = None, torque_from_tension: bool = False, strict: bool = False
) -> tuple[CellBinding | None, list[str]]:
    """Resolve the interface roles in the FMU at ``path``; (binding, every problem found).

    Args:
        mapping: role -> FMU variable name for FMUs that name things differently (default: same name).
        torque_from_tension: the FMU provides ``T_active`` (any stress unit) and no torque; the
            orchestrator forms tau = tau_sign * T_active * A_film * moment_arm * gain.
        strict: also require the optional variables (the full LandCardiomyocyte contract).
    """
    mapping = dict(mapping or {})
    try:
        md = load_model_description(path)
    except FmuError as exc:
        return None, [str(exc)]
    variables = {v.name: v for v in md.modelVariables}
    problems = [
        f"mapping.{role}: {role!r} is not a role of the cell-model interface"
        for role in mapping
        if role not in ROLE_BY_NAME
    ]
    roles = {}
    for role in ROLES:
        required = role.required or strict or (torque_from_tension and role.name == "T_active")
        if torque_from_tension and role.name in TENSION_ROLES:
            required = False
        name = mapping.get(role.name, role.name)
        var = variables.get(name)
        label = role.name if name == role.name else f"{role.name} (mapped to {name!r})"
        if var is None:
            if required:
                problems.append(f"{label}: missing ({role.causality}, [{role.unit}], {role.description})")
            continue
        if var.causality != role.causality:
            problems.append(f"{label}: causality is {var.causality!r}, the interface needs {role.causality!r}")
            continue
        factor = 1.0
        if var.type in ("Real", "Float64"):
            unit = declared_unit(var)
            if unit is not None:  # FMI makes units optional: an FMU that declares none is taken at its word
                try:
                    factor = unit_factor(role.unit, unit)
                except FmuError as exc:
                    problems.append(f"{label}: {exc}")
                    continue
        roles[role.name] = (name, factor)
    return (None if problems else CellBinding(roles, torque_from_tension)), problems


def check_fmu(
    path: str | Path,
    strict: bool = False,
    mapping: dict[str, str] | None = None,
    torque_from_tension: bool = False,
    load_binary: bool = False,
) -> list[str]:
    """Every way the FMU at ``path`` misses the interface (with ``mapping``); empty if it conforms.
    ``load_binary``: also load its binary and instantiate it (a description can be fine and the
    binary broken)."""
    problems = bind(path, mapping, torque_from_tension, strict)[1]
    if load_binary and not any("not an FMU" in p or "not found" in p for p in problems):
        from ..fmi.instance import binary_problem

        why = binary_problem(path)
        if why:
            problems.append(why)
    return problems


def describe_fmu(path: str | Path) -> list[dict]:
    """The FMU's variables as rows: name, causality, variability, type, unit, start, description."""
    md = load_model_description(path)
    rows = []
    for v in md.modelVariables:
        rows.append(
            {
                "name": v.name,
                "causality": v.causality,
                "variability": v.variability,
                "type": v.type,
                "unit": declared_unit(v) or "",
                "start": v.start if v.start is not None else "",
                "description": v.description or "",
            }
        )
    return rows
