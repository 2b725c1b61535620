"""The report of a study folder: figures that fit its design and a Markdown summary.

grid with one variable: response curves per base scenario; with two: heat maps; list and lhs:
each metric against each variable; sobol: first-order and total indices with their confidence
intervals (SALib); calibrate: the objective over the candidates, the best candidate's misses and
how each term of the objective moves with each variable. Reads the folder only.
"""

from __future__ import annotations

import fnmatch
from pathlib import Path

import numpy as np
import pandas as pd

from ..paths import make_output_dir


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path, written: list[Path]) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    written.append(path)


def sobol_indices(frame: pd.DataFrame, study, metric: str) -> pd.DataFrame:
    """First-order and total Sobol indices of ``metric`` per base scenario (SALib; needs every point)."""
    from SALib.analyze import sobol as sobol_analyze

    from .designs import sobol_problem

    problem = sobol_problem(study.design.variables)
    n_points = study.design.base_samples * (len(study.design.variables) + 2)
    rows = []
    for scenario, group in frame.groupby("scenario"):
        y = group.sort_values("point")[f"metric.{metric}"].to_numpy(dtype=float)
        if len(y) != n_points or not np.all(np.isfinite(y)):
            rows.append(
                {
                    "scenario": scenario,
                    "metric": metric,
                    "variable": None,
                    "note": f"{np.sum(np.isfinite(y))} of {n_points} points: indices need all of them",
                }
            )
            continue
        s = sobol_analyze.analyze(problem, y, calc_second_order=False, seed=study.design.seed)
        for i, name in enumerate(problem["names"]):
            rows.append(
                {
                    "scenario": scenario,
                    "metric": metric,
                    "variable": name,
                    "S1": s["S1"][i],
                    "S1_conf": s["S1_conf"][i],
                    "ST": s["ST"][i],
                    "ST_conf": s["ST_conf"][i],
                }
            )
    return pd.DataFrame(rows)


def write_study_report(folder: Path, out: Path | None = None) -> list[Path]:
    """Figures (PNG) and summary.md of the study in ``folder``; returns the files written."""
    from .study import load_study_folder
    from .table import read_study_rows, write_table

    folder = Path(folder)
    study, meta = load_study_folder(folder)  # refuses a missing folder or one that is not a study's
    out = make_output_dir(Path(out) if out else folder / "report", "report folder")
    frame, note = read_study_rows(folder)  # the journal first: a killed study's table lags behind it
    if len(frame) and not (folder / "results.parquet").exists():
        write_table(frame, folder / "results.parquet")  # rebuilt from the journal, as a rerun would
    planned = meta.get("planned_runs")
    design = study.design
    names = [v.name for v in design.variables]
    metric_cols = [c[len("metric.") :] for c in frame.columns if c.startswith("metric.")]
    # each pattern of `plots` (a name or a glob, e.g. L_J*.peak_torque_uNm), each metric once
    plots = list(dict.fromkeys(m for p in study.settings.plots for m in metric_cols if fnmatch.fnmatchcase(m, p)))
    ok = frame[frame.status == "complete"] if len(frame) else frame
    written: list[Path] = []
    plt = _plt()
    lines = [
        f"# Study {study.name}",
        "",
        study.settings.description,
        "",
        f"Design: {design.kind} over {', '.join(names)}; base scenarios: "
        f"{', '.join(sorted(frame.scenario.unique())) if len(frame) else '-'}.",
        f"Runs: {len(frame)}{f' of {planned} planned' if planned is not None else ''} "
        f"({int((frame.status == 'complete').sum()) if len(frame) else 0} complete, "
        f"{int((frame.status != 'complete').sum()) if len(frame) else 0} failed or lost)"
        + (
            f"; {planned - len(frame)} not run yet (the study was interrupted: run it again to finish)."
            if planned is not None and len(frame) < planned
            else "."
        ),
        *([f"Note: {note}."] if note else []),
        "",
    ]
    if design.kind == "grid" and len(names) == 1:
        x = f"var.{names[0]}"
        for metric in plots:
            fig, ax = plt.subplots(figsize=(6, 4))
            for scenario, g in ok.groupby("scenario"):
                g = g.sort_values(x)
                ax.plot(g[x], g[f"metric.{metric}"], "o-", label=scenario)
            ax.set_xlabel(names[0])
            ax.set_ylabel(metric)
            ax.legend()
            _save(fig, out / f"{metric}_vs_{names[0]}.png", written)
    elif design.kind == "grid" and len(names) == 2:
        for metric in plots:
            for scenario, g in ok.groupby("scenario"):
                grid = g.pivot_table(index=f"var.{names[1]}", columns=f"var.{names[0]}", values=f"metric.{metric}")
                fig, ax = plt.subplots(figsize=(6, 4.5))
                im = ax.imshow(grid.to_numpy(), origin="lower", aspect="auto", cmap="viridis")
                ax.set_xticks(range(len(grid.columns)), [f"{c:g}" for c in grid.columns])
                ax.set_yticks(range(len(grid.index)), [f"{c:g}" for c in grid.index])
                ax.set_xlabel(names[0])
                ax.set_ylabel(names[1])
                ax.set_title(f"{scenario}: {metric}")
                fig.colorbar(im, ax=ax)
                _save(fig, out / f"{metric}_{scenario}_{names[0]}_{names[1]}.png", written)
    elif design.kind in ("grid", "list", "lhs"):
        for metric in plots:
            fig, axes = plt.subplots(1, len(names), figsize=(4 * len(names), 3.5), squeeze=False)
            for ax, n in zip(axes[0], names, strict=True):
                for scenario, g in ok.groupby("scenario"):
                    ax.plot(g[f"var.{n}"], g[f"metric.{metric}"], "o", label=scenario, alpha=0.7)
                ax.set_xlabel(n)
                ax.set_ylabel(metric)
            axes[0][0].legend()
            _save(fig, out / f"{metric}_scatter.png", written)
    elif design.kind == "sobol":
        tables = [sobol_indices(frame, study, m) for m in plots]
        indices = pd.concat(tables, ignore_index=True) if tables else pd.DataFrame()
        indices.to_csv(out / "sobol_indices.csv", index=False)
        written.append(out / "sobol_indices.csv")
        good = indices.dropna(subset=["variable"]) if "variable" in indices else indices
        for (scenario, metric), g in good.groupby(["scenario", "metric"]):
            fig, ax = plt.subplots(figsize=(6, 3.5))
            pos = np.arange(len(g))
            ax.bar(pos - 0.2, g.S1, 0.4, yerr=g.S1_conf, label="first order S1", capsize=3)
            ax.bar(pos + 0.2, g.ST, 0.4, yerr=g.ST_conf, label="total ST", capsize=3)
            ax.set_xticks(pos, g.variable, rotation=20)
            ax.set_title(f"{scenario}: Sobol indices of {metric}")
            ax.legend()
            _save(fig, out / f"sobol_{metric}_{scenario}.png", written)
        if len(indices):
            lines += ["| scenario | metric | variable | S1 | ST |", "|---|---|---|---|---|"]
            for r in indices.itertuples():
                if getattr(r, "variable", None):
                    lines.append(
                        f"| {r.scenario} | {r.metric} | {r.variable} | {r.S1:.3f} +- {r.S1_conf:.3f} | "
                        f"{r.ST:.3f} +- {r.ST_conf:.3f} |"
                    )
                else:
                    lines.append(f"| {r.scenario} | {r.metric} | - | {r.note} | |")
            lines.append("")
    elif design.kind == "calibrate" and (folder / "calibration.parquet").exists():
        cand = pd.read_parquet(folder / "calibration.parquet")
        cand = cand[np.isfinite(cand.objective)]
        if not len(cand):
            lines += ["No candidate scored: every candidate had a failed run (the failures are below).", ""]
    if design.kind == "calibrate" and (folder / "calibration.parquet").exists() and len(cand):
        fig, ax = plt.subplots(figsize=(6, 3.5))
        ax.scatter(cand.candidate, cand.objective, c=cand.generation, cmap="viridis", s=12)
        ax.plot(cand.candidate, cand.objective.cummin(), "k-", label="best so far")
        ax.set_xlabel("candidate")
        ax.set_ylabel("objective (weighted RMS of relative misses)")
        ax.set_yscale("log")
        ax.legend()
        _save(fig, out / "calibration_objective.png", written)
        misses = [c for c in cand.columns if c.startswith("miss.")]
        fig, axes = plt.subplots(
            len(misses), len(names), figsize=(2.6 * len(names), 1.8 * len(misses)), squeeze=False, sharex="col"
        )
        for i, m in enumerate(misses):
            for j, n in enumerate(names):
                ax = axes[i][j]
                ax.scatter(cand[n], 100 * cand[m], s=6, c=cand.objective, cmap="viridis_r")
                ax.axhline(0, color="k", lw=0.5)
                if j == 0:
                    ax.set_ylabel(m[len("miss.") :] + " [%]", fontsize=7)
                if i == len(misses) - 1:
                    ax.set_xlabel(n)
        _save(fig, out / "calibration_tradeoffs.png", written)
        best = cand.loc[cand.objective.idxmin()]
        lines += [
            f"Best of {len(cand)} candidates: objective {best.objective:.4f}",
            "",
            "| variable | value |",
            "|---|---|",
        ] + [f"| {n} | {best[n]:.6g} |" for n in names]
        lines += ["", "| term | miss |", "|---|---|"] + [
            f"| {m[len('miss.') :]} | {100 * best[m]:+.1f} % |" for m in misses
        ]
        lines.append("")
    if len(frame) and plots and design.kind != "sobol":
        cols = ["point", "scenario", *[f"var.{n}" for n in names], *[f"metric.{m}" for m in plots], "status"]
        head = frame[cols].sort_values(["scenario", "point"])
        lines += ["| " + " | ".join(c.split(".", 1)[-1] for c in cols) + " |", "|" + "---|" * len(cols)]
        for r in head.head(200).itertuples(index=False):
            lines.append("| " + " | ".join(f"{v:.4g}" if isinstance(v, float) else str(v) for v in r) + " |")
        lines.append("")
    failed = frame[frame.status != "complete"] if len(frame) else frame
    if len(failed):
        lines += [
            f"## Failed or lost runs ({len(failed)})",
            "",
            "| point | scenario | status | message |",
            "|---|---|---|---|",
        ]
        for r in failed.sort_values(["scenario", "point"]).head(200).itertuples(index=False):
            message = str(getattr(r, "message", "") or "").splitlines()
            text = (message[0] if message else "").replace("|", "\\|")[:300]
            lines.append(f"| {r.point} | {r.scenario} | {r.status} | {text} |")
        lines += ["", "Run them again: `biobot-cosim study STUDY.toml -o FOLDER --retry-failed`.", ""]
    lines += [f"![{p.name}]({p.name})" for p in written if p.suffix == ".png"]
    summary = out / "summary.md"
    summary.write_text("\n".join(lines) + "\n")
    return [summary, *written]
