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
        """Our value of the term from the candidate's rows by scenario name (NaN where missing, or null:
        a row read back from the journal holds an undefined metric as null)."""

        def metric(scenario: str | None) -> float:
            v = by_scenario.get(scenario, {}).get(f"metric.{self.metric}")
            return math.nan if v is None else float(v)

        if self.scenario is not None:
            return metric(self.scenario)
        num, den = metric(self.numerator), metric(self.denominator)
        return num / den if den else math.nan

    @property
    def what(self) -> str:
        """The metric the term needs, with its scenario(s): ``VS stride_um``, ``speed_um_s of VS and AS``."""
        if self.scenario is not None:
            return f"{self.scenario} {self.metric}"
        return f"{self.metric} of {self.numerator} and {self.denominator}"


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


def no_score_message(candidates: pd.DataFrame) -> str:
    """Why no candidate of a calibration scored: failed runs, or target metrics that the complete runs
    leave undefined (null: no window for them, e.g. a stride in a run shorter than one beat), or both."""
    n = len(candidates)
    if not n:
        return "no candidate scored: the calibration proposed no candidate"
    failed = candidates.failed_runs > 0 if "failed_runs" in candidates else pd.Series(True, index=candidates.index)
    undefined = candidates.undefined[~failed] if "undefined" in candidates else pd.Series([], dtype=str)
    named = list(dict.fromkeys(t.strip() for text in undefined for t in str(text).split(",") if t.strip()))
    if failed.all():
        return f"no candidate scored: every one of the {n} candidates had a failed run (see the table)"
    said = ", ".join(named) or "a target metric"
    whose = f"{n} candidates" if not failed.any() else f"{int((~failed).sum())} candidates whose runs all completed"
    return (
        f"no candidate scored: the target metric {said} was undefined (null) for every one of the {whose}"
        + (f" ({int(failed.sum())} other(s) had a failed run)" if failed.any() else "; no run failed")
        + ": the runs do not give it (a metric is null where the run has no window for it, e.g. stride_um "
        "without a whole beat after output.metrics_t_start_s: lengthen duration_s; docs/studies.md)"
    )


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
        failed: dict[int, int] = {}
        for run, row in zip(runs, rows, strict=True):
            if row.get("status") == "complete":  # a failed run's metrics (of its cut-short part) do not score
                by_point.setdefault(run.point, {})[run.name] = row
            else:
                failed[run.point] = failed.get(run.point, 0) + 1
        scores = []
        for i, p in enumerate(points.to_dict("records")):  # any variable name: not itertuples
            score, misses = objective(terms, by_point.get(p["point"], {}))
            # why a candidate did not score: its failed runs, or the terms its complete runs leave undefined
            undefined = [t.what for t in terms if not math.isfinite(t.value(by_point.get(p["point"], {})))]
            candidates.append(
                {
                    "candidate": start + i,
                    "generation": generation[0],
                    "objective": score,
                    **{n: p[n] for n in names},
                    **{f"miss.{k}": v for k, v in misses.items()},
                    "failed_runs": failed.get(p["point"], 0),
                    "undefined": ", ".join(undefined) if not failed.get(p["point"]) else "",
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
            {n: math.nan for n in names}, math.inf, {}, frame, False, no_score_message(frame), counts["reused"]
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
