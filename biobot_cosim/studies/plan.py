"""Plans a study's runs: the study checked once (its size, each base scenario with the common overrides,
each design variable's key on each base, the metric, signal and plot patterns, the calibration targets)
and every point on every base scenario loaded and validated before anything is submitted, every
problem listed (the points that share one named once)."""

from __future__ import annotations

import fnmatch
from dataclasses import dataclass

import pandas as pd

from ..cosim.checks import check_cell_models
from ..cosim.recorder import signal_names
from ..cosim.scenario import Scenario, load
from ..errors import ScenarioError
from ..mechanics.robot import build_layout
from ..results.metrics import metric_names
from .designs import design_size
from .study_file import Study, common_overrides
from .targets import target_problems

MAX_RUNS = 20_000  # a study plans at most this many runs unless asked (--max-runs): planning costs ~5 ms a run


@dataclass(frozen=True)
class PlannedRun:
    """One point of the design on one base scenario, validated; or (``scenario`` None) one that a
    rerun found finished in the study's journal, which is not loaded or validated again."""

    point: int
    values: dict
    scenario: Scenario | None
    base_name: str = ""  # the base scenario's name (the table's ``scenario`` column)
    known_hash: str = ""  # the finished run's scenario hash, from the journal

    @property
    def hash(self) -> str:
        return self.scenario.hash if self.scenario is not None else self.known_hash

    @property
    def name(self) -> str:
        return self.scenario.name if self.scenario is not None else self.base_name


@dataclass
class Bases:
    """The study's base scenarios, each loaded once with the study's common overrides."""

    scenarios: dict[str, Scenario]  # by the reference in the study file
    common: list[str]
    labels: list[str]  # where each of ``common`` comes from


def check_study(study: Study, max_runs: int | None = MAX_RUNS) -> Bases:
    """Everything about the study that can be checked once, before any point is planned: its size, each
    base scenario with the common overrides (and their names: each a column value of its own), each
    design variable's key on each base, the metric, signal and plot patterns, the calibration targets.
    ``ScenarioError`` names the study file and key, once per problem."""
    where = str(study.path)
    settings, design = study.settings, study.design
    n_points, n_bases = design_size(design), len(settings.scenarios)
    if max_runs is not None and n_points * n_bases > max_runs:
        what = "at most" if design.kind == "calibrate" else ""
        raise ScenarioError(
            f"{where}: design: {what + ' ' if what else ''}{n_points} points x {n_bases} base scenario(s) = "
            f"{n_points * n_bases} runs, more than the limit of {max_runs}; raise it with --max-runs N if you mean it"
        )
    common, labels = common_overrides(study)
    problems: list[str] = []
    bases: dict[str, Scenario] = {}
    for ref, path in zip(settings.scenarios, study.base_paths(), strict=True):
        try:
            bases[ref] = load(path, common, labels)
        except ScenarioError as exc:
            problems += [f"{where}: scenarios: {ref}: {p}" for p in exc.problems]
    if problems:
        raise ScenarioError(list(dict.fromkeys(problems)))
    by_name: dict[str, str] = {}
    for ref, sc in bases.items():
        if sc.name in by_name:
            problems.append(
                f"{where}: scenarios: {ref!r} and {by_name[sc.name]!r} are both named {sc.name!r}, and the table "
                "tells base scenarios apart by name: give one of them another name (a file that extends it "
                'with name = "...")'
            )
        by_name[sc.name] = ref
    # each variable on each base at its first value, with the FMU's check of its parameters: a key the
    # scenarios or their cell models do not have is the study's (once, not once per point and arm)
    for i, v in enumerate(design.variables):
        first = design.points[0][v.name] if design.kind == "list" else v.values[0] if v.values else v.range[0]
        mine = v.overrides(first)
        for ref, path in zip(settings.scenarios, study.base_paths(), strict=True):
            try:
                found = check_cell_models(load(path, common + mine, labels + [f"design.variables[{i}]"] * len(mine)))
            except ScenarioError as exc:
                found = exc.problems
            if found:
                at = f"{where}: design.variables[{i}] ({v.name}) = {first!r} on {ref}"
                problems += [f"{at}: {p}" for p in found]
                break
    metrics, signals = set(), set()
    for sc in bases.values():
        columns = signal_names(build_layout(sc.settings.robot))
        metrics |= set(metric_names(columns, sc.environment.target_m is not None))
        signals |= set(columns)
    for key in ("metrics", "plots", "timeseries"):
        known = signals if key == "timeseries" else metrics
        for j, pattern in enumerate(getattr(settings, key)):
            if not any(fnmatch.fnmatchcase(name, pattern) for name in known):
                problems.append(
                    f"{where}: {key}[{j}]: {pattern!r} matches no {'signal' if key == 'timeseries' else 'metric'} "
                    f"of these scenarios (e.g. {', '.join(sorted(known)[:4])}; docs/studies.md)"
                )
    if design.kind == "calibrate":
        problems += target_problems(study, set(by_name), metrics)
    if problems:
        raise ScenarioError(list(dict.fromkeys(problems)))
    return Bases(bases, common, labels)


def plan_runs(
    study: Study, points: pd.DataFrame, bases: Bases | None = None, finished: dict | None = None
) -> list[PlannedRun]:
    """Every point on every base scenario; ``ScenarioError`` lists every problem of every point first.
    ``finished``: {(point, base scenario name): scenario hash} of the runs a rerun finds done in the
    study's journal (the same study and design: ``study.finished_in_folder``); those are not loaded or
    validated again."""
    bases = bases or check_study(study, max_runs=None)
    finished = finished or {}
    variables = study.design.variables
    runs, problems, checked = [], [], {}
    for ref, base in zip(study.settings.scenarios, study.base_paths(), strict=True):
        base_name = bases.scenarios[ref].name
        for row in points.to_dict("records"):  # any variable name (spaces, dashes): not itertuples
            values = {v.name: row[v.name] for v in variables}
            done_hash = finished.get((int(row["point"]), base_name))
            if done_hash:
                runs.append(PlannedRun(int(row["point"]), values, None, base_name, done_hash))
                continue
            mine = [(f"design.variables[{i}]", o) for i, v in enumerate(variables) for o in v.overrides(values[v.name])]
            try:
                sc = load(base, bases.common + [o for _, o in mine], bases.labels + [label for label, _ in mine])
            except ScenarioError as exc:
                problems += [(f"point {row['point']} {values}", p) for p in exc.problems]
                continue
            # the FMU checks depend on the cell models, which the designs rarely change: once per set-up
            key = (str(base), sc.cell.model_dump_json())
            if key not in checked:
                checked[key] = check_cell_models(sc)
            problems += [(f"point {row['point']} {values}", p) for p in checked[key]]
            runs.append(PlannedRun(int(row["point"]), values, sc))
    if problems:
        raise ScenarioError(_collapse(problems))
    return runs


def _collapse(problems: list[tuple[str, str]]) -> list[str]:
    """(point label, problem) pairs as lines, one per problem: the points that share it listed once."""
    by_problem: dict[str, list[str]] = {}
    for label, p in problems:
        by_problem.setdefault(p, [])
        if label not in by_problem[p]:
            by_problem[p].append(label)
    out = []
    for p, labels in by_problem.items():
        if len(labels) == 1:
            out.append(f"{labels[0]}: {p}")
        else:
            shown = ", ".join(labels[:3]) + (f" and {len(labels) - 3} more" if len(labels) > 3 else "")
            out.append(f"{len(labels)} points ({shown}): {p}")
    return out
