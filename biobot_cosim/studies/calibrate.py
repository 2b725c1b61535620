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

from .designs import population_factor, unit_to_values
from .plan import plan_runs
from .runner import Progress, execute
from .study_file import Study
from .table import StudyTable
from .targets import Term, resolve_terms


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
