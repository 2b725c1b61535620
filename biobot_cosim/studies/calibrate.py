"""Calibration: the design variables that bring the runs nearest a target table.

The objective of a candidate is the weighted root-mean-square of the relative misses of its
metrics (each base scenario's, and ratios between them) against the targets, by default the
paper's (``results/paper_targets.toml``). SciPy's differential evolution searches the variables'
ranges (the unit cube inside), proposing a generation of candidates at a time; each generation
runs on the Dask client like any design (every candidate on every base scenario), and runs already
in the table are reused, so a calibration resumes where it stopped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ..results.targets import load_targets
from .designs import population_factor, unit_to_values
from .runner import Progress, execute, plan_runs
from .study_file import Study, Target
from .table import StudyTable


@dataclass
class Term:
    """One resolved term of the objective."""

    label: str
    target: float
    weight: float
    metric: str
    scenario: str | None = None  # None: a ratio
    numerator: str | None = None
    denominator: str | None = None

    def value(self, by_scenario: dict[str, dict]) -> float:
        """Our value of the term from the candidate's rows by scenario name (NaN where missing)."""
        if self.scenario is not None:
            return by_scenario.get(self.scenario, {}).get(f"metric.{self.metric}", math.nan)
        num = by_scenario.get(self.numerator, {}).get(f"metric.{self.metric}", math.nan)
        den = by_scenario.get(self.denominator, {}).get(f"metric.{self.metric}", math.nan)
        return num / den if den else math.nan


def resolve_terms(targets: list[Target]) -> list[Term]:
    """The objective's terms, with the paper's value where a target gives none."""
    paper = load_targets()
    ratios = {r.name: r for r in paper.ratios}
    terms = []
    for t in targets:
        if t.metric.startswith("ratio:"):
            name = t.metric.split(":", 1)[1]
            if name not in ratios:
                raise ValueError(f"targets: {t.metric!r}: the paper's ratios are {', '.join(ratios)}")
            r = ratios[name]
            terms.append(
                Term(
                    name,
                    t.value if t.value is not None else r.value,
                    t.weight,
                    r.metric,
                    numerator=r.numerator,
                    denominator=r.denominator,
                )
            )
            continue
        if t.scenario is None:
            raise ValueError(f"targets: {t.metric!r} needs a scenario")
        value = t.value
        if value is None:
            metric, _, joint_metric = t.metric.partition(".")
            if joint_metric:  # L_J3.peak_torque_uNm: the paper's per-joint tables (straight runs)
                table = paper.joints.get(t.scenario, {}).get(joint_metric)
                value = table[int(metric[-1]) - 1] if table else None
            else:
                value = paper.value(t.metric, t.scenario)
        if value is None:
            raise ValueError(f"targets: the paper has no {t.metric} for {t.scenario}; give a value")
        terms.append(Term(f"{t.scenario} {t.metric}", float(value), t.weight, t.metric, scenario=t.scenario))
    return terms


def target_problems(study: Study, base_names: set[str], metrics: set[str]) -> list[str]:
    """What is wrong with the calibration's targets, before anything runs: a ratio or metric that no run
    reports, a scenario that is not one of the bases, a target the paper does not give."""
    where = f"{study.path}: design.targets"
    problems = []
    paper = load_targets()
    ratios = {r.name: r for r in paper.ratios}
    for i, t in enumerate(study.design.targets):
        if t.metric.startswith("ratio:"):
            name = t.metric.split(":", 1)[1]
            r = ratios.get(name)
            if r is None:
                problems.append(f"{where}[{i}].metric: {t.metric!r}: the paper's ratios are {', '.join(ratios)}")
                continue
            missing = [s for s in (r.numerator, r.denominator) if s not in base_names]
            if missing:
                problems.append(
                    f"{where}[{i}]: {t.metric} needs the base scenarios {r.numerator} and {r.denominator}; "
                    f"{', '.join(missing)} is not among {', '.join(sorted(base_names))}"
                )
            continue
        if t.metric not in metrics:
            problems.append(f"{where}[{i}].metric: {t.metric!r} is not a metric of these runs (docs/studies.md)")
        if t.scenario is None:
            problems.append(f"{where}[{i}].scenario: {t.metric!r} needs the base scenario it is a metric of")
        elif t.scenario not in base_names:
            problems.append(
                f"{where}[{i}].scenario: {t.scenario!r} is not a base scenario (they are "
                f"{', '.join(sorted(base_names))})"
            )
    if not problems:
        try:
            resolve_terms(study.design.targets)
        except ValueError as exc:
            problems.append(f"{study.path}: design.{exc}")
    return problems


def objective(terms: list[Term], by_scenario: dict[str, dict]) -> tuple[float, dict[str, float]]:
    """(weighted RMS of the relative misses, each term's relative miss); inf when a run failed."""
    misses, total, weights = {}, 0.0, 0.0
    for term in terms:
        ours = term.value(by_scenario)
        miss = (ours - term.target) / term.target if math.isfinite(ours) else math.inf
        misses[term.label] = miss
        total += term.weight * miss * miss
        weights += term.weight
    return (math.sqrt(total / weights) if weights and math.isfinite(total) else math.inf), misses


@dataclass
class CalibrationResult:
    best_values: dict[str, float]
    best_objective: float
    misses: dict[str, float]
    candidates: pd.DataFrame = field(repr=False)
    converged: bool = False
    message: str = ""
    reused: int = 0  # runs found in the table (an earlier try's), not run again


def calibrate(
    study: Study, client, table: StudyTable, bases=None, progress_label: str = "calibrate"
) -> CalibrationResult:
    """Differential evolution over the design's variables; every candidate recorded (calibration.parquet)."""
    from scipy.optimize import differential_evolution

    design = study.design
    variables = design.variables
    terms = resolve_terms(design.targets)
    names = [v.name for v in variables]
    candidates: list[dict] = []
    generation = [0]
    counts = {"reused": 0}

    def evaluate(_func, population):
        population = np.atleast_2d(np.array(list(population)))
        values = unit_to_values(population, variables)
        start = len(candidates)
        points = pd.DataFrame(values, columns=names)
        points.insert(0, "point", np.arange(start, start + len(points)))
        runs = plan_runs(study, points, bases)
        done = table.done()
        reused = sum(r.hash in done for r in runs)
        counts["reused"] += reused
        progress = Progress(len(runs), f"{progress_label}, generation {generation[0]}", reused=reused)
        try:
            rows = execute(
                runs,
                client,
                table,
                metrics=study.settings.metrics,
                progress=progress,
                extra=lambda r: {"generation": generation[0]},
            )
        finally:
            progress.close()
        by_point: dict[int, dict[str, dict]] = {}
        for run, row in zip(runs, rows, strict=True):
            if row.get("status") == "complete":  # a failed run's metrics (of its cut-short part) do not score
                by_point.setdefault(run.point, {})[run.name] = row
        scores = []
        for i, p in enumerate(points.itertuples(index=False)):
            score, misses = objective(terms, by_point.get(p.point, {}))
            candidates.append(
                {
                    "candidate": start + i,
                    "generation": generation[0],
                    "objective": score,
                    **{n: getattr(p, n) for n in names},
                    **{f"miss.{k}": v for k, v in misses.items()},
                }
            )
            scores.append(score if math.isfinite(score) else 1e9)
        generation[0] += 1
        pd.DataFrame(candidates).to_parquet(table.folder / "calibration.parquet", index=False)
        return scores

    d = len(variables)
    result = differential_evolution(
        lambda x: 0.0,
        bounds=[(0.0, 1.0)] * d,
        popsize=population_factor(design),
        maxiter=design.generations,
        seed=design.seed,
        tol=design.tolerance,
        init="latinhypercube",
        updating="deferred",
        workers=evaluate,
        polish=False,
    )
    frame = pd.DataFrame(candidates)
    scored = frame[np.isfinite(frame.objective)] if len(frame) else frame
    if not len(scored):
        return CalibrationResult(
            {n: math.nan for n in names},
            math.inf,
            {},
            frame,
            False,
            f"no candidate scored: every one of the {len(frame)} candidates had a failed run (see the table)",
            counts["reused"],
        )
    best = scored.loc[scored.objective.idxmin()]
    misses = {c[len("miss.") :]: float(best[c]) for c in frame.columns if c.startswith("miss.")}
    return CalibrationResult(
        {n: float(best[n]) for n in names},
        float(best.objective),
        misses,
        frame,
        bool(result.success),
        str(result.message),
        counts["reused"],
    )
