"""The points of a design: a table of variable values, one row per point.

grid (full factorial over each variable's values), list (the rows given), lhs (a Latin hypercube
through SciPy's quasi-Monte Carlo module, seeded) and sobol (Saltelli's sampling through SALib, so
that SALib can compute first-order and total indices from the results). Ranges may be sampled in
log. The calibration proposes its own points (``calibrate``).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pandas as pd

from .study_file import Design, Variable


def _scale(unit: np.ndarray, variables: list[Variable]) -> np.ndarray:
    """Unit-cube samples (n, d) to the variables' ranges (log where asked)."""
    out = np.empty_like(unit)
    for j, v in enumerate(variables):
        low, high = v.range
        if v.log:
            out[:, j] = np.exp(np.log(low) + unit[:, j] * (np.log(high) - np.log(low)))
        else:
            out[:, j] = low + unit[:, j] * (high - low)
    return out


def sobol_problem(variables: list[Variable]) -> dict:
    """SALib's problem description (in log for log variables: the indices are of log x)."""
    bounds = [[np.log(v.range[0]), np.log(v.range[1])] if v.log else list(v.range) for v in variables]
    return {"num_vars": len(variables), "names": [v.name for v in variables], "bounds": bounds}


def design_points(design: Design) -> pd.DataFrame:
    """The table of points (a column per variable, ``point`` = 0, 1, ...) of a grid, list, lhs or sobol design."""
    names = [v.name for v in design.variables]
    if design.kind in ("grid", "population"):
        rows = list(itertools.product(*(v.values for v in design.variables)))
        table = pd.DataFrame(rows, columns=names)
    elif design.kind == "list":
        table = pd.DataFrame([{n: p[n] for n in names} for p in design.points], columns=names)
    elif design.kind == "lhs":
        from scipy.stats import qmc

        unit = qmc.LatinHypercube(d=len(names), seed=design.seed).random(design.samples)
        table = pd.DataFrame(_scale(unit, design.variables), columns=names)
    elif design.kind == "sobol":
        from SALib.sample import sobol as sobol_sample

        raw = sobol_sample.sample(
            sobol_problem(design.variables), design.base_samples, calc_second_order=False, seed=design.seed
        )
        for j, v in enumerate(design.variables):
            if v.log:
                raw[:, j] = np.exp(raw[:, j])
        table = pd.DataFrame(raw, columns=names)
    else:
        raise ValueError(f"a {design.kind} design proposes its own points")
    table.insert(0, "point", np.arange(len(table)))
    return table


def unit_to_values(unit: np.ndarray, variables: list[Variable]) -> np.ndarray:
    """Points of the unit cube (n, d) as variable values (the calibration searches the unit cube)."""
    return _scale(np.atleast_2d(unit), variables)


def design_size(design: Design) -> int:
    """How many points the design has (a calibration: at most population x (generations + 1)), counted
    without making them."""
    if design.kind in ("grid", "population"):  # a population: a grid whose last variable is its robots' seeds
        return math.prod(len(v.values) for v in design.variables)
    if design.kind == "list":
        return len(design.points)
    if design.kind == "lhs":
        return design.samples
    if design.kind == "sobol":
        return design.base_samples * (len(design.variables) + 2)
    return population_factor(design) * len(design.variables) * (design.generations + 1)


def population_factor(design) -> int:
    """A calibration's population per generation over its variable count: SciPy's ``popsize`` (the
    population is popsize x variables, at least the design's ``population``)."""
    return max(1, math.ceil(design.population / len(design.variables)))


def planned_values(study) -> dict | None:
    """{(point, base scenario name): {variable: value}} of every run a grid, list, lhs or sobol study
    plans (None: a calibration, whose candidates are its own, or bases that cannot be read now): what a
    journal row of each run must hold (``table.foreign_reason``)."""
    from ..cosim.scenario import load
    from ..errors import ScenarioError
    from .study_file import common_overrides

    if study.design.kind == "calibrate":
        return None
    common, labels = common_overrides(study)
    try:
        bases = [load(p, common, labels).name for p in study.base_paths()]
    except ScenarioError:
        return None
    names = [v.name for v in study.design.variables]
    points = design_points(study.design).to_dict("records")
    return {(int(p["point"]), b): {n: p[n] for n in names} for b in bases for p in points}
