"""Units: every factor from the model's own unit system (``myokit.Unit.conversion_factor``), none written
per model.

Takes the Myokit model and its roles; gives factors between units (``conversion``, ``table_unit``), the
time factor (model time per s), and the FMU parameters and states (``Exposed``): every
literal constant of the model, an interface parameter under its own name in the interface's unit
(``cells/interface.py``), any other in its unit of ``fmi/units.py``'s table, named by its qualified name.
A unit that does not convert is an ``ImportFailure`` that names the variable and both units.
"""

from __future__ import annotations

import math

from ...fmi.units import UNITS
from ..interface import ROLE_BY_NAME
from .common import Exposed, ImportFailure, table_names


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


def unit_text(unit) -> str:
    return "[no unit]" if unit is None else str(unit)


def time_factor(model, path) -> float:
    """Model time per second of the FMU's time."""
    time = model.time()
    factor = conversion("s", time.unit())
    if factor is None:
        raise ImportFailure(f"{path}: time variable {time.qname()}: its unit {unit_text(time.unit())} is not a time")
    return factor


def exposed(model, roles: dict, pacing: dict | None, path, notes: list) -> tuple[list, list]:
    """The FMU's parameters (the model's literal constants but the inputs; those whose unit is not in the
    table stay inside the FMU, said in a note) and states, each an ``Exposed``; a name that clashes with
    another or with the generated table's own is refused."""
    inputs = {roles["lambda"], roles["dlambda_dt"]}
    taken = table_names(pacing is not None)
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
        parameters.append(Exposed(v, name, tu[0], 1.0 / tu[1], f"{v.qname()} {unit_text(v.unit())}"))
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
                f"{path}: state {x.qname()}: its unit {unit_text(x.unit())} is not in biobot_cosim/fmi/units.py"
            )
        states.append(
            Exposed(x, x.qname().replace(".", "_"), tu[0], 1.0 / tu[1], f"state {x.qname()} {unit_text(x.unit())}")
        )
    all_names = [e.name for e in parameters + states]
    clash = sorted({n for n in all_names if all_names.count(n) > 1 or n in taken - names})
    if clash:
        raise ImportFailure(f"{path}: variable {clash[0]}: its FMU name clashes with another variable's")
    return parameters, states
