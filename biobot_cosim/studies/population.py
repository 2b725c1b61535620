"""A population study's statistics (``design.kind = "population"``): per base scenario and setting of the other
variables, each metric's median, spread (quartiles) and a 95 % bootstrap interval of the median; where the
runs have a target, the arrival rate with its 95 % Wilson interval. SciPy's ``stats.bootstrap`` (seeded)
and ``stats.binomtest``; docs/variability.md."""

from __future__ import annotations

import numpy as np
import pandas as pd

from .study_file import POPULATION_VARIABLE

CONFIDENCE = 0.95
RESAMPLES = 2000


def median_interval(values: np.ndarray, seed: int = 0) -> tuple[float, float]:
    """The 95 % bootstrap (percentile) interval of the median of ``values`` (nan with fewer than 2)."""
    from scipy import stats

    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if len(v) < 2 or np.ptp(v) == 0:
        m = float(np.median(v)) if len(v) else float("nan")
        return m, m
    res = stats.bootstrap(
        (v,), np.median, confidence_level=CONFIDENCE, n_resamples=RESAMPLES, method="percentile", random_state=seed
    )
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def wilson_interval(k: int, n: int) -> tuple[float, float]:
    """The 95 % Wilson score interval of a rate k / n."""
    from scipy import stats

    ci = stats.binomtest(k, n).proportion_ci(confidence_level=CONFIDENCE, method="wilson")
    return float(ci.low), float(ci.high)


def population_summary(frame: pd.DataFrame, study, metrics: list[str]) -> pd.DataFrame:
    """One row per (scenario, other variables' values, metric): n, median, q25, q75, the median's interval;
    and an ``arrival`` row per group where the runs have a target (time_to_target_s), with its Wilson
    interval. Failed runs count in n and not as arrivals; every planned run of the group is a row of it."""
    others = [f"var.{v.name}" for v in study.design.variables if v.name != POPULATION_VARIABLE]
    rows = []
    for key, g in frame.groupby(["scenario", *others], dropna=False, sort=True):
        key = key if isinstance(key, tuple) else (key,)
        base = dict(zip(["scenario", *others], key, strict=True))
        ok = g[g.status == "complete"]
        for metric in metrics:
            column = f"metric.{metric}"
            if column not in g:
                continue
            v = ok[column].to_numpy(dtype=float)
            v = v[np.isfinite(v)]
            low, high = median_interval(v)
            rows.append(
                {
                    **base,
                    "metric": metric,
                    "robots": len(g),
                    "n": len(v),
                    "median": float(np.median(v)) if len(v) else float("nan"),
                    "q25": float(np.percentile(v, 25)) if len(v) else float("nan"),
                    "q75": float(np.percentile(v, 75)) if len(v) else float("nan"),
                    "ci_low": low,
                    "ci_high": high,
                }
            )
        if "metric.time_to_target_s" in g:
            rows.append(_arrival_row(base, g))
    from .navigation import heading_variable

    heading = heading_variable(study)
    if heading is not None and "metric.time_to_target_s" in frame:  # and over every start heading
        column = f"var.{heading}"
        rest = [c for c in others if c != column]
        for key, g in frame.groupby(["scenario", *rest], dropna=False, sort=True):
            key = key if isinstance(key, tuple) else (key,)
            rows.append(_arrival_row({**dict(zip(["scenario", *rest], key, strict=True)), column: "all"}, g))
    return pd.DataFrame(rows)


def _arrival_row(base: dict, runs: pd.DataFrame) -> dict:
    """The arrival rate of ``runs`` (every planned run counts; a failed one does not arrive), with its
    Wilson interval, as a row of the summary."""
    k = int(runs[runs.status == "complete"]["metric.time_to_target_s"].notna().sum())
    low, high = wilson_interval(k, len(runs))
    n = len(runs)
    return {**base, "metric": "arrival", "robots": n, "n": n, "median": k / n, "ci_low": low, "ci_high": high}


def summary_lines(table: pd.DataFrame) -> list[str]:
    """The summary as markdown."""
    if table.empty:
        return []
    keys = [c for c in table.columns if c == "scenario" or c.startswith("var.")]
    head = (
        "| "
        + " | ".join(k.removeprefix("var.") for k in keys)
        + " | metric | robots | complete | median | 25-75 % | median, 95 % interval |"
    )
    lines = [head, "|" + "---|" * (len(keys) + 6)]
    for r in table.to_dict("records"):
        spread = (
            f"{r['q25']:.4g}-{r['q75']:.4g}"
            if r["metric"] != "arrival"
            else f"{int(round(r['median'] * r['n']))} of {r['n']}"
        )
        lines.append(
            "| "
            + " | ".join(str(r[k]) for k in keys)
            + f" | {r['metric']} | {r['robots']} | {r['n']} | {r['median']:.4g} | {spread} | "
            f"{r['ci_low']:.4g}-{r['ci_high']:.4g} |"
        )
    return lines


def figure(frame: pd.DataFrame, study, metric: str, path, written: list, plt, save) -> None:
    """The distribution of ``metric`` over the robots, one box (and its points) per group; drawn with the
    report's ``plt`` and saved with its ``save``."""
    others = [f"var.{v.name}" for v in study.design.variables if v.name != POPULATION_VARIABLE]
    ok = frame[frame.status == "complete"]
    groups = list(ok.groupby(["scenario", *others], dropna=False, sort=True))
    fig, ax = plt.subplots(figsize=(max(4, 1.2 * len(groups)), 3.6))
    data = [g[f"metric.{metric}"].dropna().to_numpy(dtype=float) for _, g in groups]
    ax.boxplot(data, showfliers=False)
    for i, d in enumerate(data, start=1):
        ax.plot(np.full(len(d), i) + np.linspace(-0.15, 0.15, len(d)), d, ".", alpha=0.5)
    labels = [", ".join(str(x) for x in (k if isinstance(k, tuple) else (k,))) for k, _ in groups]
    ax.set_xticks(range(1, len(groups) + 1), labels, rotation=20)
    ax.set_ylabel(metric)
    ax.set_title(f"{study.name}: {metric} over the robots")
    save(fig, path, written)
