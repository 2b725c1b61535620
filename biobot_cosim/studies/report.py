"""The report of a study folder: figures that fit its design and a Markdown summary.

grid with one variable: response curves per base scenario; with two: heat maps; list and lhs:
each metric against each variable; sobol: first-order and total indices with their confidence
intervals (SALib); calibrate: the objective over the candidates, the best candidate's misses and
how each term of the objective moves with each variable. Reads the folder only (and rebuilds a
missing results.parquet from the journal, unless the study is still running: then the report is
labelled partial and the table is left to the study).

Sobol indices are flagged (``sobol_caveat``) where the sample is too small to trust them: a base
sample N below ``SOBOL_MIN_N``, an index outside [0, 1] beyond its confidence interval, or an
interval wider than the index (beyond ``SOBOL_CI_FLOOR``).
"""

from __future__ import annotations

import fnmatch
import math
import os
import platform
import re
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


SOBOL_MIN_N = 32  # below this base sample N the bootstrap intervals resample too few values to mean much
SOBOL_CI_FLOOR = 0.05  # an interval of at most +- this is narrow enough, whatever the index (a clear ~0)


def sobol_caveat(index: float, conf: float, n: int) -> str:
    """Why a Sobol index (with its 95 % interval ``index +- conf``, from base sample ``n``) is not to be
    trusted, or "": N below ``SOBOL_MIN_N``; the index outside [0, 1] beyond its interval (a true index
    lies in it), or outside by more than ``SOBOL_CI_FLOOR`` at all; the interval wider than the index
    (2 conf > |index|) and wider than +- ``SOBOL_CI_FLOOR``."""
    why = []
    if n < SOBOL_MIN_N:
        why.append(f"N = {n} < {SOBOL_MIN_N}")
    if not (math.isfinite(index) and math.isfinite(conf)):
        why.append("no interval")
    elif index - conf > 1 or index + conf < 0:
        why.append("outside [0, 1] beyond its interval")
    elif index > 1 + SOBOL_CI_FLOOR or index < -SOBOL_CI_FLOOR:
        why.append("outside [0, 1] (its interval reaches back in)")
    elif 2 * conf > abs(index) and conf > SOBOL_CI_FLOOR:
        why.append("interval wider than the index")
    return "; ".join(why)


def sobol_indices(frame: pd.DataFrame, study, metric: str) -> pd.DataFrame:
    """First-order and total Sobol indices of ``metric`` per base scenario (SALib; needs every point,
    complete: a failed run's metrics are of its cut-short part), each with its caveat (``sobol_caveat``)."""
    from SALib.analyze import sobol as sobol_analyze

    from .designs import sobol_problem

    problem = sobol_problem(study.design.variables)
    n = study.design.base_samples
    n_points = n * (len(study.design.variables) + 2)
    rows = []
    for scenario, group in frame.groupby("scenario"):
        group = group.sort_values("point")
        y = group[f"metric.{metric}"].to_numpy(dtype=float)
        complete = (group["status"] == "complete").to_numpy() if "status" in group else True  # a bare table: all
        usable = np.isfinite(y) & complete
        if len(y) != n_points or not usable.all() or sorted(group.point) != list(range(n_points)):
            rows.append(
                {
                    "scenario": scenario,
                    "metric": metric,
                    "variable": None,
                    "note": f"{int(usable.sum())} of {n_points} points complete with a value: indices need all of them",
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
                    "S1_caveat": sobol_caveat(s["S1"][i], s["S1_conf"][i], n),
                    "ST_caveat": sobol_caveat(s["ST"][i], s["ST_conf"][i], n),
                }
            )
    return pd.DataFrame(rows)


def running_holder(folder: Path) -> str | None:
    """Who runs the study in ``folder`` now (its lock's holder: ``pid N on HOST: ...``), or None: no
    lock, or one left by a process that is gone (a study killed outright). The lock is not taken: a
    report must not keep a study from starting."""
    from ..results.store import LOCK

    try:
        text = (Path(folder) / LOCK).read_text().strip()
    except OSError:
        return None
    m = re.match(r"pid (\d+) on (\S+?):", text)
    if not m:
        return text or None
    pid, host = int(m.group(1)), m.group(2)
    if host != platform.node():
        return text  # another machine's: it cannot be asked from here, and a finished study removes its lock
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return None
    except PermissionError:
        pass  # alive, another user's
    return text


def _rows(table: pd.DataFrame, most: int) -> list[str]:
    """Markdown rows of ``table`` (numbers to 4 digits), at most ``most``, and a last row saying how many
    more the table has (results.parquet holds them all): none dropped without a word."""
    out = []
    for r in table.head(most).itertuples(index=False):
        out.append("| " + " | ".join(f"{v:.4g}" if isinstance(v, float) else str(v) for v in r) + " |")
    if len(table) > most:
        rest = " |" * (table.shape[1] - 1)
        out.append(f"| ... {len(table) - most} more rows: every one is in results.parquet |{rest}")
    return out


def _base_names(study, frame) -> str:
    """The study's base scenarios: the table's where it has rows, else the study file's (a study killed
    before any run finished has them too)."""
    if len(frame):
        return ", ".join(sorted(frame.scenario.unique()))
    return ", ".join(study.settings.scenarios) or "-"


def write_study_report(folder: Path, out: Path | None = None, notes: list[str] | None = None) -> list[Path]:
    """Figures (PNG) and summary.md of the study in ``folder``; returns the files written. ``notes``: a
    list that gets the one-line notes a reader must see (a partial report of a running study, flagged
    Sobol indices, a calibration that scored no candidate)."""
    from .calibrate import no_score_message
    from .designs import planned_values
    from .navigation import report_lines as navigation_lines
    from .study import load_study_folder
    from .table import read_study_rows, write_table

    folder = Path(folder)
    notes = notes if notes is not None else []
    study, meta = load_study_folder(folder)  # refuses a missing folder or one that is not a study's
    out = make_output_dir(Path(out) if out else folder / "report", "report folder")
    holder = running_holder(folder)  # still running: what is done so far, labelled partial
    # the journal first (a killed study's table lags behind it); lines of another study or point left out
    frame, note = read_study_rows(folder, planned_values(study))
    if len(frame) and not holder and not (folder / "results.parquet").exists():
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
    if holder:
        left = f"; {planned - len(frame)} not done yet" if planned is not None and len(frame) < planned else ""
        state = f"{left}. Partial: the study is still running ({holder}); run study-report again when it has finished."
        notes.append(
            f"{folder}: the study is still running ({holder}): this report is partial, of the "
            f"{len(frame)}{f' of {planned}' if planned is not None else ''} runs done so far"
        )
    elif planned is not None and len(frame) < planned:
        state = f"; {planned - len(frame)} not run yet (the study was interrupted: run it again to finish)."
    else:
        state = "."
    lines = [
        f"# Study {study.name}" + (" (partial: still running)" if holder else ""),
        "",
        study.settings.description,
        "",
        f"Design: {design.kind} over {', '.join(names)}; base scenarios: {_base_names(study, frame)}.",
        f"Runs{' so far' if holder else ''}: {len(frame)}{f' of {planned} planned' if planned is not None else ''} "
        f"({int((frame.status == 'complete').sum()) if len(frame) else 0} complete, "
        f"{int((frame.status != 'complete').sum()) if len(frame) else 0} failed or lost)" + state,
        *([f"Note: {note}."] if note else []),
        "",
    ]
    if design.kind == "population":
        from . import population

        table = population.population_summary(frame, study, plots)
        table.to_csv(out / "population.csv", index=False)
        written.append(out / "population.csv")
        lines += ["## The population", "", *population.summary_lines(table), ""]
        for metric in plots:
            population.figure(frame, study, metric, out / f"population_{metric}.png", written, plt, _save)
    elif design.kind == "grid" and len(names) == 1:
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
        good = indices.dropna(subset=["variable"]) if "variable" in indices else pd.DataFrame()
        n = design.base_samples
        for (scenario, metric), g in good.groupby(["scenario", "metric"]):
            fig, ax = plt.subplots(figsize=(6, 3.5))
            pos = np.arange(len(g))
            ax.bar(pos - 0.2, g.S1, 0.4, yerr=g.S1_conf, label="first order S1", capsize=3)
            ax.bar(pos + 0.2, g.ST, 0.4, yerr=g.ST_conf, label="total ST", capsize=3)
            ax.set_xticks(pos, g.variable, rotation=20)
            rough = f"\n(N = {n} < {SOBOL_MIN_N}: too small a sample, rough)" if n < SOBOL_MIN_N else ""
            ax.set_title(f"{scenario}: Sobol indices of {metric}{rough}")
            ax.legend()
            _save(fig, out / f"sobol_{metric}_{scenario}.png", written)
        if len(good):
            caveats = [c for c in (*good.S1_caveat, *good.ST_caveat) if c]
            if caveats:
                said = f"{len(caveats)} of {2 * len(good)} Sobol indices (S1, ST) are from too small a sample"
                lines += [
                    f"Caveat: {said} (marked below: {'; '.join(dict.fromkeys(caveats))}); the rule is in "
                    "docs/studies.md; a larger base_samples narrows the intervals.",
                    "",
                ]
                notes.append(f"{said}: see {out / 'summary.md'}")
        if len(indices):
            lines += ["| scenario | metric | variable | S1 | ST | caveat |", "|---|---|---|---|---|---|"]
            for r in indices.to_dict("records"):
                if isinstance(r.get("variable"), str):
                    marks = "; ".join(f"{k}: {r[f'{k}_caveat']}" for k in ("S1", "ST") if r.get(f"{k}_caveat"))
                    lines.append(
                        f"| {r['scenario']} | {r['metric']} | {r['variable']} | {r['S1']:.3f} +- {r['S1_conf']:.3f} | "
                        f"{r['ST']:.3f} +- {r['ST_conf']:.3f} | {marks} |"
                    )
                else:
                    lines.append(f"| {r['scenario']} | {r['metric']} | - | {r['note']} | | |")
            lines.append("")
    elif design.kind == "calibrate" and (folder / "calibration.parquet").exists():
        every = pd.read_parquet(folder / "calibration.parquet")
        cand = every[np.isfinite(every.objective)]
        if not len(cand):
            why = no_score_message(every)
            lines += [why[0].upper() + why[1:] + ".", ""]
            notes.append(why)
            cols = ["candidate", "generation", *names, *[c for c in ("failed_runs", "undefined") if c in every]]
            lines += [f"## Candidates ({len(every)})", "", "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
            lines += _rows(every[cols], 200)
            lines.append("")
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
    lines += navigation_lines(frame, study, folder, out, plt, _save, written)  # a navigation benchmark's
    if len(frame) and plots and design.kind != "sobol":
        cols = ["point", "scenario", *[f"var.{n}" for n in names], *[f"metric.{m}" for m in plots], "status"]
        head = frame[cols].sort_values(["scenario", "point"])
        lines += ["| " + " | ".join(c.split(".", 1)[-1] for c in cols) + " |", "|" + "---|" * len(cols)]
        lines += _rows(head, 200)
        lines.append("")
    failed = frame[frame.status != "complete"] if len(frame) else frame
    if len(failed):
        lines += [
            f"## Failed or lost runs ({len(failed)})",
            "",
            "| point | scenario | status | message |",
            "|---|---|---|---|",
        ]
        for r in failed.sort_values(["scenario", "point"]).head(200).to_dict("records"):
            message = str(r.get("message", "") or "").splitlines()
            text = (message[0] if message else "").replace("|", "\\|")[:300]
            lines.append(f"| {r['point']} | {r['scenario']} | {r['status']} | {text} |")
        if len(failed) > 200:
            lines.append(f"| ... | | | {len(failed) - 200} more: every one is in results.parquet |")
        lines += [
            "",
            "Run them again: `biobot-cosim study STUDY.toml -o FOLDER --retry-failed` "
            "(in Python: `bc.study(STUDY, output=FOLDER, retry_failed=True)`); lost runs run again without it.",
            "",
        ]
    lines += [f"![{p.name}]({p.name})" for p in written if p.suffix == ".png"]
    if holder:
        lines += ["", f"Partial: written while the study was still running ({holder})."]
    summary = out / "summary.md"
    summary.write_text("\n".join(lines) + "\n")
    return [summary, *written]
