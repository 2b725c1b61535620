"""The navigation benchmark's part of a study report (docs/navigation.md): a study whose design varies
``simulation.start_heading_deg`` over runs with a target gets, per base scenario and setting of the other
variables, the arrival rate, the time to target (median and quartiles) and its ratio to the straight-line
time, the path ratio and the chemotactic index, and a figure: the fan of trajectories over the field,
green where the run arrived, red where it did not.

The benchmark is a documented study file pattern, not a design kind of its own: a grid over
``simulation.start_heading_deg`` (12 headings by default: 0, 30, ..., 330), optionally times start
distances (``environment.centre_x_m`` and ``target_x_m`` together, one variable with ``keys``) and field
seeds (``environment.noise_seed``), with ``timeseries = ["rod_x_m", "rod_y_m"]`` for the fan
(studies/navigate_*.toml).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

HEADING_KEY = "simulation.start_heading_deg"


def heading_variable(study) -> str | None:
    """The design variable that sets the start heading (None: not a navigation benchmark)."""
    for v in study.design.variables:
        if HEADING_KEY in v.key_paths():
            return v.name
    return None


def _quantiles(values: pd.Series) -> tuple[float, float, float]:
    v = values.dropna().to_numpy(dtype=float)
    if not len(v):
        return (math.nan,) * 3
    q = np.percentile(v, [25, 50, 75])
    return float(q[0]), float(q[1]), float(q[2])


def _groups(frame: pd.DataFrame, study):
    """(the names of the variables other than the heading, an iterator of (key, rows): one group per base
    scenario and setting of those variables, key = (scenario, *their values))."""
    heading = heading_variable(study)
    names = [v.name for v in study.design.variables if v.name != heading]
    columns = [f"var.{n}" for n in names]
    groups = (
        (key if isinstance(key, tuple) else (key,), g)
        for key, g in frame.groupby(["scenario", *columns], dropna=False, sort=True)
    )
    return names, groups


def _planned_counts(study, names: list[str]) -> dict[tuple, int] | None:
    """{(base scenario, *values of ``names``): the runs the design plans there} (None: not known, a
    calibration or bases that cannot be read now)."""
    from .designs import planned_values

    planned = planned_values(study)
    if planned is None:
        return None
    counts: dict[tuple, int] = {}
    for (_, base), values in planned.items():
        key = (base, *(values[n] for n in names))
        counts[key] = counts.get(key, 0) + 1
    return counts


def summary_rows(frame: pd.DataFrame, study) -> pd.DataFrame:
    """One row per base scenario and setting of the variables other than the heading: the benchmark's
    figures. A run that failed counts as not arrived (and is counted in ``failed``). ``planned``: the runs
    the design plans in the row, ``partial``: fewer have finished (an interrupted study; a group with
    none yet is a row of its own, with no rates), so that 2 arrivals of 2 finished runs never read as a
    rate over the benchmark."""
    names, groups = _groups(frame, study)
    counts = _planned_counts(study, names)
    out = []
    seen = set()
    for key, g in groups:
        seen.add(key)
        t = g.get("metric.time_to_target_s", pd.Series(dtype=float)).astype(float)
        arrived = g[(g.status == "complete") & np.isfinite(t)]
        q25, q50, q75 = _quantiles(arrived["metric.time_to_target_s"])
        row = {"scenario": key[0], **dict(zip(names, key[1:], strict=True))}
        row.update(
            runs=len(g),
            failed=int((g.status != "complete").sum()),
            arrived=len(arrived),
            arrival_rate=len(arrived) / len(g) if len(g) else math.nan,
            time_to_target_median_s=q50,
            time_to_target_q25_s=q25,
            time_to_target_q75_s=q75,
            time_ratio_median=_quantiles(arrived.get("metric.time_ratio", pd.Series(dtype=float)))[1],
            path_ratio_median=_quantiles(arrived.get("metric.path_ratio", pd.Series(dtype=float)))[1],
            chemotactic_index_mean=float(g["metric.chemotactic_index"].mean())
            if "metric.chemotactic_index" in g
            else math.nan,
            closest_approach_median_mm=_quantiles(g.get("metric.closest_approach_mm", pd.Series(dtype=float)))[1],
        )
        planned = counts.get(key, len(g)) if counts is not None else len(g)
        row.update(planned=planned, partial=bool(len(g) < planned))
        out.append(row)
    for key, planned in sorted((counts or {}).items(), key=lambda kv: tuple(map(str, kv[0]))):
        if key not in seen:  # planned, none finished yet
            row = {"scenario": key[0], **dict(zip(names, key[1:], strict=True))}
            row.update(runs=0, failed=0, arrived=0, arrival_rate=math.nan, planned=planned, partial=True)
            out.append(row)
    return pd.DataFrame(out)


def _fmt(v) -> str:
    if isinstance(v, float):
        return "-" if not math.isfinite(v) else f"{v:.3g}"
    return str(v)


def report_lines(frame: pd.DataFrame, study, folder: Path, out: Path, plt, save, written: list[Path]) -> list[str]:
    """The benchmark's table (also ``navigation.csv``) and fan figures for the report's summary.md; [] for
    a study that is not a navigation benchmark."""
    heading = heading_variable(study)
    if heading is None or "metric.time_to_target_s" not in frame or not len(frame):
        return []
    rows = summary_rows(frame, study)
    rows.to_csv(out / "navigation.csv", index=False)
    written.append(out / "navigation.csv")
    extra = [c for c in rows.columns if c not in _FIXED]
    cols = ["scenario", *extra, *(c for c in _FIXED[1:] if c != "partial")]  # partial: said in the rate
    heads = {
        "arrival_rate": "arrival rate",
        "time_to_target_median_s": "time to target, median (s)",
        "time_to_target_q25_s": "25 %",
        "time_to_target_q75_s": "75 %",
        "time_ratio_median": "time / straight-line time, median",
        "path_ratio_median": "path ratio, median",
        "chemotactic_index_mean": "chemotactic index, mean",
        "closest_approach_median_mm": "closest approach, median (mm)",
    }
    lines = [
        "## Navigation benchmark",
        "",
        f"Over the start headings of `{heading}`; a run arrives when the rod midpoint comes within the target's "
        "radius. Time ratio: the time to target over the straight-line time to the target's edge at the run's own "
        "mean speed; chemotactic index: the net approach over the path length (1: straight in), over every run.",
        "",
        "| " + " | ".join(heads.get(c, c) for c in cols) + " |",
        "|" + "---|" * len(cols),
    ]
    for r in rows.to_dict("records"):
        rate = "-" if not r["runs"] else f"{r['arrived']} of {r['runs']} ({100 * r['arrival_rate']:.0f} %)"
        if r["partial"]:
            rate += f", {r['runs']} of {r['planned']} planned runs finished: partial"
        cells = [rate if c == "arrival_rate" else _fmt(r[c]) for c in cols]
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    if rows["partial"].any():
        lines += [
            f"Partial: {int(rows['runs'].sum())} of {int(rows['planned'].sum())} planned runs have finished; run the "
            "study again to finish it (it resumes).",
            "",
        ]
    _fans(frame, study, folder, out, plt, save, written)
    return lines


_FIXED = [
    "scenario",
    "runs",
    "planned",
    "partial",
    "failed",
    "arrived",
    "arrival_rate",
    "time_to_target_median_s",
    "time_to_target_q25_s",
    "time_to_target_q75_s",
    "time_ratio_median",
    "path_ratio_median",
    "chemotactic_index_mean",
    "closest_approach_median_mm",
]


def _base_environments(study) -> dict[str, object]:
    """Each base scenario's name -> its environment settings (for the field behind the fan)."""
    from ..cosim.scenario import load
    from .study_file import common_overrides

    out = {}
    try:
        common, labels = common_overrides(study)
        for path in study.base_paths():
            sc = load(path, common, labels)
            out[sc.name] = sc.environment
    except Exception:  # noqa: BLE001 - the fan is drawn without its field
        pass
    return out


def _fans(frame, study, folder: Path, out: Path, plt, save, written) -> None:
    series = Path(folder) / "timeseries"
    if not series.is_dir():
        return
    from ..environment.oxygen import field_image

    envs = _base_environments(study)
    names, groups = _groups(frame, study)
    for key, g in groups:
        paths = [(series / f"{h}.parquet", t) for h, t in zip(g.hash, g["metric.time_to_target_s"], strict=True)]
        paths = [(p, t) for p, t in paths if p.exists()]
        if not paths:
            continue
        fig, ax = plt.subplots(figsize=(5.5, 5.5))
        env = envs.get(key[0])
        span = (-8.0, 14.0), (-11.0, 11.0)
        if env is not None:
            img = field_image(env, span[0], span[1])
            if img is not None:
                im = ax.imshow(img, origin="lower", extent=(*span[0], *span[1]), cmap="Blues_r", alpha=0.8)
                fig.colorbar(im, ax=ax, shrink=0.8, label="O2 (normalised)")
            if env.target_m is not None:
                tx, ty = (1e3 * v for v in env.target_m)
                ax.add_patch(plt.Circle((tx, ty), env.target_radius_m * 1e3, fill=False, color="k"))
        for p, t in paths:
            d = pd.read_parquet(p)
            ok = isinstance(t, float) and math.isfinite(t)
            ax.plot(1e3 * d.rod_x_m, 1e3 * d.rod_y_m, color="tab:green" if ok else "tab:red", lw=1.0)
        ax.plot([0], [0], "ko", ms=3)
        ax.set_xlim(*span[0])
        ax.set_ylim(*span[1])
        ax.set_aspect("equal")
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        label = ", ".join([str(key[0]), *(f"{n} {k:g}" for n, k in zip(names, key[1:], strict=True))])
        arrived = sum(1 for _, t in paths if isinstance(t, float) and math.isfinite(t))
        ax.set_title(f"{label}: {arrived} of {len(paths)} arrive (green)")
        name = "_".join([str(key[0]), *(f"{n}{k:g}" for n, k in zip(names, key[1:], strict=True))])
        save(fig, out / f"navigation_fan_{name}.png", written)
