"""A calibration's targets: the objective's terms (``Term``, ``resolve_terms``: the paper's value where a
target gives none) and the checks of the targets before anything runs (``target_problems``). Takes the
study file's targets and the paper's table (``results/paper_targets.toml``); used by the planning
(``runner.check_study``) and the search (``calibrate``), neither of which the other needs for it."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..results.targets import load_targets
from .study_file import Study, Target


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
