"""Units of FMU variables: the table of every unit the project's variable tables and the
cell-model interface use (SI base-unit exponents and factor), and conversion between them.

The FMU build writes ``<UnitDefinitions>`` from this table; the cell-model interface converts an
FMU's declared units to its own with ``unit_factor``.
"""

from __future__ import annotations

from ..errors import FmuError

UNITS: dict[str, tuple[dict[str, int], float]] = {
    "1": ({}, 1.0),
    "s": ({"s": 1}, 1.0),
    "ms": ({"s": 1}, 1e-3),
    "1/s": ({"s": -1}, 1.0),
    "m": ({"m": 1}, 1.0),
    "mm": ({"m": 1}, 1e-3),
    "m2": ({"m": 2}, 1.0),
    "uM": ({"mol": 1, "m": -3}, 1e-3),
    "kPa": ({"kg": 1, "m": -1, "s": -2}, 1e3),
    "Pa": ({"kg": 1, "m": -1, "s": -2}, 1.0),
    "N": ({"kg": 1, "m": 1, "s": -2}, 1.0),
    "N.m": ({"kg": 1, "m": 2, "s": -2}, 1.0),
    "%": ({}, 1e-2),
    "%/s": ({"s": -1}, 1e-2),
    # what imported electrophysiology models use (cells/importer.py): potentials, concentrations,
    # currents per capacitance or area, conductances, capacitances, constants
    "mV": ({"kg": 1, "m": 2, "s": -3, "A": -1}, 1e-3),
    "V": ({"kg": 1, "m": 2, "s": -3, "A": -1}, 1.0),
    "mM": ({"mol": 1, "m": -3}, 1.0),
    "M": ({"mol": 1, "m": -3}, 1e3),
    "nM": ({"mol": 1, "m": -3}, 1e-6),
    "mM/s": ({"mol": 1, "m": -3, "s": -1}, 1.0),
    "A/F": ({"kg": 1, "m": 2, "s": -4, "A": -1}, 1.0),
    "A": ({"A": 1}, 1.0),
    "A/m2": ({"A": 1, "m": -2}, 1.0),
    "S": ({"kg": -1, "m": -2, "s": 3, "A": 2}, 1.0),
    "S/m2": ({"kg": -1, "m": -4, "s": 3, "A": 2}, 1.0),
    "F": ({"kg": -1, "m": -2, "s": 4, "A": 2}, 1.0),
    "F/m2": ({"kg": -1, "m": -4, "s": 4, "A": 2}, 1.0),
    "C/mol": ({"s": 1, "A": 1, "mol": -1}, 1.0),
    "J/mol/K": ({"kg": 1, "m": 2, "s": -2, "mol": -1, "K": -1}, 1.0),
    "K": ({"K": 1}, 1.0),
    "m3": ({"m": 3}, 1.0),
    "1/m": ({"m": -1}, 1.0),
}


def unit_factor(from_unit: str | None, to_unit: str) -> float:
    """Factor f with value[to_unit] = f * value[from_unit]; ``FmuError`` if not convertible."""
    from_unit = from_unit or "1"
    if from_unit not in UNITS or to_unit not in UNITS:
        raise FmuError(f"unit {from_unit!r} or {to_unit!r} is unknown to biobot-cosim")
    (e1, f1), (e2, f2) = UNITS[from_unit], UNITS[to_unit]
    if e1 != e2:
        raise FmuError(f"unit {from_unit!r} cannot be converted to {to_unit!r}")
    return f1 / f2
