"""The comparison report: our metrics beside the paper's (Markdown and CSV) with each deviation,
the paper's ratios and per-joint tables, and the paper's figures as PNG: displacement, the J1 work
loop, heading and trajectory, the Ca2+ transient and active tension per joint over one beat,
torque and angle per joint, and stride per beat.

Reads result folders (and the paper's targets, ``targets``) only. A folder without metadata, an
incomplete run or a short one is reported as such, never dropped and never a traceback; two runs
of the same name are both kept, under their folders' names.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..doc_blocks import splice
from ..errors import OutputError
from ..paths import make_output_dir, write_text_file
from .store import folder_state, read_json_object, read_timeseries
from .targets import load_targets

JOINTS = tuple(f"L_{j}" for j in ("J1", "J2", "J3", "J4"))


@dataclass(eq=False)  # one record per folder: compared by identity (its DataFrame has no truth value)
class RunRecord:
    """What a result folder holds, as far as it can be read."""

    folder: Path
    name: str  # the scenario's name (the folder's if there is no metadata)
    label: str  # unique in the report
    state: str  # store.folder_state
    metadata: dict
    metrics: dict
    series: pd.DataFrame | None
    note: str  # what the reader must know: incomplete, killed, short, no metadata

    @property
    def usable(self) -> bool:
        return bool(self.metrics) and "error" not in self.metrics


def _read_json(path: Path) -> dict:
    return read_json_object(path)[0] or {}


def load_run(folder: Path) -> RunRecord:
    """The record of one result folder (whatever it holds)."""
    folder = Path(folder)
    state = folder_state(folder) if folder.is_dir() else "missing"
    meta = _read_json(folder / "metadata.json")
    metrics = _read_json(folder / "metrics.json")
    try:
        series, dropped = read_timeseries(folder / "timeseries.csv")
    except (OSError, ValueError):
        series, dropped = None, 0
    name = meta.get("scenario") or folder.name
    notes = {
        "missing": "no such folder",
        "empty": "no results",
        "running": "still running",
        "killed": "killed before it finished (no metrics)",
        "no metadata": "no metadata (a crashed run?)",
        "unreadable metadata": f"metadata.json {read_json_object(folder / 'metadata.json')[1]}",
        "incomplete": f"incomplete: {meta.get('message', '?')}",
    }
    note = notes.get(state, "")
    duration, t_end = meta.get("duration_s"), metrics.get("t_end_s")
    if state == "complete" and duration and t_end is not None and abs(t_end - 60.0) > 1e-6:
        note = f"{t_end:g} s run (the paper's are 60 s)"
    if metrics.get("error"):
        note = (note + "; " if note else "") + metrics["error"]
    if dropped:
        note = (note + "; " if note else "") + f"{dropped} damaged row(s) of timeseries.csv left out"
    return RunRecord(folder, name, name, state, meta, metrics if "error" not in metrics else {}, series, note)


def repeated_folder_problems(folders: list[Path]) -> list[str]:
    """A folder given twice (by any spelling of its path) would be two columns of one run: each such."""
    seen: dict[Path, Path] = {}
    problems = []
    for p in map(Path, folders):
        key = p.resolve()
        if key in seen:
            first = seen[key]
            problems.append(f"{p}: given twice" + (f" (also as {first})" if str(first) != str(p) else ""))
        else:
            seen[key] = p
    return list(dict.fromkeys(problems))


def check_result_folders(folders: list[Path]) -> None:
    """Refuse folders that cannot be reported: none such, not a run's result folder, given twice.

    Raises:
        OutputError: every such folder, named.
    """
    problems = []
    for p in map(Path, folders):
        if not p.is_dir():
            problems.append(f"{p}: no such folder")
        elif folder_state(p) == "empty":
            problems.append(f"{p}: not a run's result folder (no timeseries.csv, metadata.json or metrics.json)")
    problems += repeated_folder_problems(folders)
    if problems:
        raise OutputError("; ".join(problems))


def load_runs(folders: list[Path]) -> list[RunRecord]:
    runs = [load_run(f) for f in folders]
    names = [r.name for r in runs]
    for r in runs:
        if names.count(r.name) > 1:  # two runs of one name: both kept, told apart by their folders
            r.label = f"{r.name} ({r.folder.parent.name}/{r.folder.name})"
    return runs


def _fmt(value) -> str:
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return "-"
    return "0" if abs(value) < 1e-9 else f"{value:.4g}"  # rounding noise of a value that is zero


def _deviation(ours, paper) -> str:
    if ours is None or paper in (None, 0) or not np.isfinite(ours):
        return ""
    return f"{100 * (ours / paper - 1):+.0f} %"


def comparison_tables(runs: list[RunRecord]) -> tuple[pd.DataFrame, list[str]]:
    """(long table: metric, run, ours, paper, ratio; the Markdown lines of the comparison)."""
    targets = load_targets()
    rows = []
    for metric, paper in targets.metrics.items():
        for r in runs:
            ours = r.metrics.get(metric) if r.usable else None
            ref = paper.get(r.name)
            rows.append(
                {
                    "metric": metric,
                    "run": r.label,
                    "condition": r.name,
                    "ours": ours,
                    "paper": ref,
                    "ratio": (ours / ref) if (ours is not None and ref) else None,
                    "state": r.state,
                    "note": r.note,
                }
            )
    table = pd.DataFrame(rows)
    lines = ["| metric | " + " | ".join(r.label for r in runs) + " |", "|---|" + "---|" * len(runs)]
    for metric in targets.metrics:
        cells = []
        for r in runs:
            ours = r.metrics.get(metric) if r.usable else None
            ref = targets.metrics[metric].get(r.name)
            cell = f"{_fmt(ours)} / {_fmt(ref)}" if ref is not None else _fmt(ours)
            dev = _deviation(ours, ref) if ref is not None else ""
            cells.append(f"{cell} ({dev})" if dev else cell)
        lines.append(f"| {metric} | " + " | ".join(cells) + " |")
    by_name = {r.name: r for r in runs if r.usable}
    ratio_lines = []
    for ratio in targets.ratios:
        num, den = by_name.get(ratio.numerator), by_name.get(ratio.denominator)
        if num and den and den.metrics.get(ratio.metric):
            ours = num.metrics[ratio.metric] / den.metrics[ratio.metric]
            ratio_lines.append(f"| {ratio.name} | {ours:.3g} | {ratio.value:.3g} | {_deviation(ours, ratio.value)} |")
    if ratio_lines:
        lines += ["", "| ratio | ours | paper | deviation |", "|---|---|---|---|", *ratio_lines]
    lines += navigation_lines(runs)
    notes = [f"- {r.label}: {r.note}" for r in runs if r.note]
    if notes:
        lines += ["", "Notes on the runs:", *notes]
    window = sorted({(r.metrics.get("metrics_t_start_s"), r.metrics.get("t_end_s")) for r in runs if r.usable})
    if window:
        lines += [
            "",
            "Compared over "
            + "; ".join(f"t = {a:g}-{b:g} s" for a, b in window if a is not None)
            + " (the paper: t > 5 s of 60 s runs). Each cell: ours / the paper's (deviation).",
        ]
    return table, lines


NAVIGATION_COLUMNS = (
    ("start heading (deg)", None),
    ("start distance (mm)", "start_distance_mm"),
    ("time to target (s)", "time_to_target_s"),
    ("closest approach (mm)", "closest_approach_mm"),
    ("at t (s)", "closest_approach_t_s"),
    ("path ratio", "path_ratio"),
    ("mean abs heading error (deg)", "mean_abs_heading_error_deg"),
    ("turned (deg, +: right)", "final_heading_deg"),
    ("speed (um/s)", "speed_um_s"),
)


def _target_runs(runs: list[RunRecord]) -> list[RunRecord]:
    return [r for r in runs if r.usable and "closest_approach_mm" in r.metrics]


def navigation_lines(runs: list[RunRecord]) -> list[str]:
    """The navigation table of the runs that had a target ("-" in time to target: not reached)."""
    rs = _target_runs(runs)
    if not rs:
        return []
    header = "| run | " + " | ".join(c for c, _ in NAVIGATION_COLUMNS) + " |"
    lines = ["", "Navigation (runs with a target):", "", header]
    lines.append("|---|" + "---|" * len(NAVIGATION_COLUMNS))
    for r in rs:
        start = (r.metadata.get("settings") or {}).get("simulation", {}).get("start_heading_deg")
        cells = [_fmt(start) if key is None else _fmt(r.metrics.get(key)) for _, key in NAVIGATION_COLUMNS]
        lines.append(f"| {r.label} | " + " | ".join(cells) + " |")
    return lines


def joint_tables(runs: list[RunRecord]) -> tuple[pd.DataFrame, list[str]]:
    """The per-joint peaks of every run (CSV) and, for the runs the paper tabulates, ours beside its."""
    targets = load_targets()
    rows = [
        {"run": r.label, "joint": j, **r.metrics.get(j, {})}
        for r in runs
        if r.usable
        for j in [f"{s}_{k}" for s in ("L", "R") for k in ("J1", "J2", "J3", "J4")]
    ]
    lines = []
    for r in runs:
        paper = targets.joints.get(r.name)
        if not paper or not r.usable:
            continue
        lines += [
            f"Per joint, {r.label} (left arm; ours / the paper's):",
            "",
            "| joint | peak torque (uN.m) | peak stress (kPa) | peak strain (%) |",
            "|---|---|---|---|",
        ]
        for i, j in enumerate(JOINTS):
            m = r.metrics.get(j, {})
            cells = [
                f"{_fmt(m.get(k))} / {_fmt(paper[k][i])} ({_deviation(m.get(k), paper[k][i])})"
                for k in ("peak_torque_uNm", "peak_stress_kPa", "peak_strain_percent")
            ]
            lines.append(f"| {j[2:]} | " + " | ".join(cells) + " |")
        lines.append("")
    return pd.DataFrame(rows), lines


def write_report(folders: list[Path], out: Path, films: bool = False) -> list[Path]:
    """comparison.md / .csv, joints.csv and the figures of the runs in ``folders``; with ``films``, a
    film of each run too (films/<run>.mp4, at results.film's default speed: 12 frames per beat).

    Raises:
        OutputError: a folder given twice, or ``out`` cannot be written (both before any work).
    """
    repeated = repeated_folder_problems(folders)
    if repeated:
        raise OutputError("; ".join(repeated))
    out = make_output_dir(out, "report folder")
    runs = load_runs(folders)
    kept = _remove_earlier_report(out, films)  # a figure of the last report's runs must not stand beside these
    table, lines = comparison_tables(runs)
    joints, joint_lines = joint_tables(runs)
    table.to_csv(out / "comparison.csv", index=False)
    joints.to_csv(out / "joints.csv", index=False)
    (out / "comparison.md").write_text("\n".join(lines + [""] + joint_lines) + "\n")
    written = [out / "comparison.md", out / "comparison.csv", out / "joints.csv"]
    navigation = navigation_lines(runs)
    if navigation:  # the navigation table alone, for a page about navigation (report --docs-table)
        (out / "navigation.md").write_text("\n".join(navigation[2:]) + "\n")
        written.append(out / "navigation.md")
    written += write_figures([r for r in runs if r.series is not None and len(r.series) > 1], out)
    if films:
        written += write_films([r for r in runs if r.series is not None and len(r.series) > 1], out / "films")
    listed = [p.relative_to(out).as_posix() for p in written] + [k for k in kept if (out / k).is_file()]
    (out / REPORT_MANIFEST).write_text("".join(f"{name}\n" for name in dict.fromkeys(listed)))
    return written


REPORT_MANIFEST = ".report-files"  # what the last report into a folder wrote, one relative path a line


def _remove_earlier_report(out: Path, films: bool) -> list[str]:
    """The files the last report wrote into ``out`` (its manifest), removed: a report folder holds one
    report, and nothing else in it is touched. Its films stay where this report makes none (``make docs``
    refreshes the tables of ``make paper``'s report): their names, to list again. The manifest itself is
    replaced only when the new report is written."""
    manifest = out / REPORT_MANIFEST
    if not manifest.is_file():
        return []
    kept = []
    for line in manifest.read_text().splitlines():
        target = (out / line).resolve()
        if not line or out.resolve() not in target.parents or not target.is_file():
            continue
        if not films and line.startswith("films/"):
            kept.append(line)
            continue
        target.unlink()
    return kept


def write_films(runs: list[RunRecord], out: Path, speed: float | None = None, fps: float | None = None) -> list[Path]:
    """A film per run (at the film's default speed and frame rate unless given), rendered on up to one
    process per core; a run whose recording cannot make one is skipped with a warning."""
    import os
    from concurrent.futures import ProcessPoolExecutor

    jobs, taken = [], set()
    for r in runs:  # one file per run: labels that clean up alike ("a b", "a_b") get a number
        stem = re.sub(r"[^\w.-]+", "_", r.label)
        name, k = stem, 2
        while name in taken:
            name, k = f"{stem}-{k}", k + 1
        taken.add(name)
        jobs.append((r.label, r.folder, out / f"{name}.mp4", speed, fps))
    workers = min(len(jobs), os.cpu_count() or 1)
    if workers > 1:
        with ProcessPoolExecutor(workers) as pool:
            done = list(pool.map(_film_of, jobs))
    else:
        done = [_film_of(job) for job in jobs]
    made = []
    for (label, *_), (path, problem) in zip(jobs, done, strict=True):
        if problem:
            warnings.warn(f"no film of {label}: {problem}", stacklevel=2)
        else:
            made.append(path)
    return made


def _film_of(job) -> tuple[Path | None, str]:
    """(the film, "") or (None, why not) of one run: a worker process's task."""
    from . import film

    _label, folder, path, speed, fps = job
    try:
        return film.render(folder, path, speed=speed, fps=fps).path, ""
    except OutputError as exc:
        return None, str(exc)


BEGIN, END = "<!-- comparison: begin (written by biobot-cosim report --docs) -->", "<!-- comparison: end -->"


def update_docs(doc: Path, comparison: Path, command: str) -> None:
    """Put ``comparison.md`` between the markers of ``doc`` (added at its end the first time).

    Raises:
        OutputError: ``doc`` cannot be read or written.
    """
    doc = Path(doc)
    try:
        text = doc.read_text() if doc.exists() else ""
    except (OSError, UnicodeDecodeError) as exc:
        raise OutputError(f"{doc}: --docs file cannot be read: {getattr(exc, 'strerror', None) or exc}") from None
    block = (
        f"{BEGIN}\nGenerated by `{command}` on {pd.Timestamp.now():%Y-%m-%d}; do not edit by hand.\n\n"
        f"{comparison.read_text().rstrip()}\n{END}"
    )
    spliced = splice(text, BEGIN, END, block)
    write_text_file(doc, spliced if spliced is not None else text.rstrip() + "\n\n" + block + "\n", "--docs file")


# -- figures --------------------------------------------------------------------------------------
def _plt():
    """pyplot: with the backend already in use (a notebook's inline one: switching would close its open
    figures), or Agg where pyplot is not loaded yet (no display needed)."""
    import sys

    if "matplotlib.pyplot" in sys.modules:
        return sys.modules["matplotlib.pyplot"]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _has(runs: list[RunRecord], columns: tuple[str, ...], figure: str) -> list[RunRecord]:
    """The runs whose time series have ``columns`` (say which are skipped: output.signals)."""
    keep = [r for r in runs if all(c in r.series.columns for c in columns)]
    for r in runs:
        if r not in keep:
            print(f"{figure}: {r.label} left out (its time series lack {', '.join(columns)}; see output.signals)")
    return keep


def write_figures(runs: list[RunRecord], out: Path) -> list[Path]:
    plt = _plt()
    written: list[Path] = []

    def save(fig, name: str) -> None:
        fig.tight_layout()
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        written.append(out / name)

    straight = [r for r in runs if not r.name.endswith("G")] or runs
    gradient = [r for r in runs if r.name.endswith("G")] or runs
    if rs := _has(runs, ("rod_x_m", "rod_y_m"), "displacement.png"):
        fig, ax = plt.subplots(figsize=(7, 4))
        for r in rs:
            ts = r.series
            ax.plot(ts.t_s, np.hypot(ts.rod_x_m - ts.rod_x_m[0], ts.rod_y_m - ts.rod_y_m[0]) * 1e3, label=r.label)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("rod-midpoint displacement [mm]")
        ax.legend()
        save(fig, "displacement.png")
    if rs := _has(straight, ("L_J1_angle_rad", "L_J1_tau_Nm"), "workloop_J1.png"):
        fig, ax = plt.subplots(figsize=(5, 4))
        for r in rs:
            w = (r.series.t_s >= 30) & (r.series.t_s <= 31.5)
            if w.any():
                ax.plot(r.series.L_J1_angle_rad[w], r.series.L_J1_tau_Nm[w] * 1e6, label=r.label)
        ax.set_xlabel("J1 angle [rad]")
        ax.set_ylabel("J1 torque [uN.m]")
        ax.set_title("work loop, t = 30-31.5 s")
        if ax.lines:
            ax.legend()
        else:
            ax.text(0.5, 0.5, "no run reaches t = 31.5 s", transform=ax.transAxes, ha="center")
        save(fig, "workloop_J1.png")
    if rs := _has(_target_runs(runs), ("rod_x_m", "rod_y_m"), "navigation.png"):
        save(_navigation_figure(plt, rs), "navigation.png")
    if rs := _has(gradient, ("heading_rad", "rod_x_m", "rod_y_m"), "heading_trajectory.png"):
        fig, axes = plt.subplots(1, 2, figsize=(11, 4))
        for r in rs:
            ts = r.series
            axes[0].plot(ts.t_s, np.degrees(-ts.heading_rad), label=r.label)
            axes[1].plot((ts.rod_x_m - ts.rod_x_m[0]) * 1e3, -(ts.rod_y_m - ts.rod_y_m[0]) * 1e3, label=r.label)
        axes[0].set_xlabel("t [s]")
        axes[0].set_ylabel("heading towards low O2 [deg]")
        axes[1].set_xlabel("forward (initial heading) [mm]")
        axes[1].set_ylabel("lateral, towards low O2 [mm]")
        axes[1].set_aspect("equal", adjustable="datalim")
        for ax in axes:
            ax.legend()
        save(fig, "heading_trajectory.png")
    columns = tuple(f"{j}_{s}" for j in JOINTS for s in ("Ca_uM", "T_active_kPa"))
    if rs := _has(straight, columns, "beat.png"):
        rows = (("Ca_uM", 1.0, "Ca2+ [uM]"), ("T_active_kPa", 1.0, "T_active [kPa]"))
        save(_joint_panels(plt, rs, (30.0, 31.5), rows, "one beat (t = 30-31.5 s)", shift_s=30.0), "beat.png")
    columns = tuple(f"{j}_{s}" for j in JOINTS for s in ("tau_Nm", "angle_rad"))
    if rs := _has(straight, columns, "joints.png"):
        rows = (("tau_Nm", 1e6, "torque [uN.m]"), ("angle_rad", 180 / np.pi, "joint angle [deg]"))
        save(_joint_panels(plt, rs, (30.0, 33.0), rows, "t = 30-33 s"), "joints.png")
    if rs := _has(runs, ("rod_x_m", "rod_y_m"), "strides.png"):
        fig, ax = plt.subplots(figsize=(7, 4))
        for r in rs:
            period = r.metadata.get("metrics_context", {}).get("period_s", 1.5)
            ts = r.series
            marks = np.arange(0.0, ts.t_s.iloc[-1] + 1e-9, period)
            px, py = np.interp(marks, ts.t_s, ts.rod_x_m), np.interp(marks, ts.t_s, ts.rod_y_m)
            ax.plot(np.arange(1, len(marks)), np.hypot(np.diff(px), np.diff(py)) * 1e6, "o-", ms=3, label=r.label)
        ax.set_xlabel("beat")
        ax.set_ylabel("stride [um]")
        ax.legend()
        save(fig, "strides.png")
    return written


def _joint_panels(plt, runs: list[RunRecord], window_s, rows, title: str, shift_s: float = 0.0):
    """A column of panels per run, a row per (column suffix, scale, label), one line per joint."""
    fig, axes = plt.subplots(len(rows), len(runs), figsize=(4.5 * len(runs), 6), squeeze=False, sharex=True)
    for c, r in enumerate(runs):
        ts = r.series
        w = (ts.t_s >= window_s[0]) & (ts.t_s <= window_s[1])
        for k, (suffix, scale, label) in enumerate(rows):
            for j in JOINTS:
                axes[k][c].plot(ts.t_s[w] - shift_s, ts[f"{j}_{suffix}"][w] * scale, label=j[2:])
            axes[k][c].set_ylabel(label)
        axes[0][c].set_title(f"{r.label}: {title}")
        axes[-1][c].set_xlabel(f"t - {shift_s:g} s [s]" if shift_s else "t [s]")
        axes[0][c].legend()
    return fig


def _navigation_figure(plt, runs: list[RunRecord]):
    """The runs' trajectories over the first one's O2 field, with its target; beside them the heading
    error (the angle from the heading to the target's direction) over time."""
    from matplotlib.patches import Circle

    from ..environment.oxygen import field_image, heading_error_rad

    fig, (ax, ax_err) = plt.subplots(1, 2, figsize=(13, 6), gridspec_kw={"width_ratios": [1.2, 1]})
    xy = np.concatenate([np.column_stack([r.series.rod_x_m, r.series.rod_y_m]) for r in runs]) * 1e3
    env = dict((runs[0].metadata.get("settings") or {}).get("environment") or {})
    target = np.array([env["target_x_m"], env["target_y_m"]]) * 1e3
    pts = np.vstack([xy, target])
    lo, hi = pts.min(axis=0) - 1.0, pts.max(axis=0) + 1.0
    h0 = np.radians((runs[0].metadata.get("settings") or {}).get("simulation", {}).get("start_heading_deg", 0.0))
    values = field_image(env, (lo[0], hi[0]), (lo[1], hi[1]), n=200, start_heading_rad=h0)
    if values is not None:  # else no field to show (a grid file that moved, or a uniform field)
        im = ax.imshow(values, origin="lower", extent=(lo[0], hi[0], lo[1], hi[1]), cmap="RdYlBu", alpha=0.6)
        fig.colorbar(im, ax=ax, label="O$_2$ (normalised)", shrink=0.8)
    ax.add_patch(Circle(target, env.get("target_radius_m", 5e-4) * 1e3, fill=False, color="k", ls="--"))
    ax.plot(*target, "k+", ms=12)
    for r in runs:
        ts = r.series
        (line,) = ax.plot(ts.rod_x_m * 1e3, ts.rod_y_m * 1e3, label=r.label)
        ax.plot(ts.rod_x_m.iloc[0] * 1e3, ts.rod_y_m.iloc[0] * 1e3, "o", color=line.get_color())
        own = (r.metadata.get("settings") or {}).get("environment") or env
        aim = (own.get("target_x_m", env["target_x_m"]), own.get("target_y_m", env["target_y_m"]))
        err = heading_error_rad(ts.heading_rad.to_numpy(), np.column_stack([ts.rod_x_m, ts.rod_y_m]), aim)
        ax_err.plot(ts.t_s, np.degrees(err), color=line.get_color(), label=r.label)
    ax_err.axhline(0.0, color="0.5", lw=0.8)
    ax_err.set_xlabel("t [s]")
    ax_err.set_ylabel("heading error [deg] (+: target to the left)")
    ax_err.set_title("heading error over time")
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm, left)")
    ax.set_title("rod-midpoint trajectories (dot: start), target dashed")
    ax.legend(fontsize=8)
    return fig
