"""``Result``: one run, in memory or from its result folder (``load``), with its metrics, time series,
metadata and scenario, and the common figures and the film."""

from __future__ import annotations

import json
import math
import re
import tempfile
from pathlib import Path

import numpy as np

from ..errors import OutputError
from ..words import API_WORDS

_STOPPED = re.compile(r"^stopped by signal at t = (\S+) s")
FIGURES = ("displacement", "trajectory", "heading", "speed", "strides", "joints", "workloop", "calcium", "tension")


def _json_copy(value):
    """``value`` as the JSON files hold it (NaN: None, tuples: lists, NumPy scalars: numbers)."""
    from ..results.store import strict_json

    return json.loads(json.dumps(strict_json(value), allow_nan=False))


def _label(message: str) -> str:
    """The orchestrator's message, an interrupt's said as such (``interrupted at t = 1.2 s ...``)."""
    m = _STOPPED.match(message)
    if m:
        return f"interrupted at t = {m.group(1)} s (stopped by signal): a partial result up to that time"
    return message


def path_argument(value, where: str) -> Path:
    """``value`` (a str or path-like) as a Path, ``~`` expanded.

    Raises:
        TypeError: anything else, named as ``where`` (``load: result_dir``).
    """
    import os

    if isinstance(value, str | os.PathLike) and not isinstance(value, bytes):
        from ..paths import path_name_problem

        why = path_name_problem(value)
        if why:
            raise OutputError(f"{where}: {why}")
        return Path(value).expanduser()
    raise TypeError(f"{where} must be a folder path (a str or pathlib.Path), not {type(value).__name__}")


def units_of(columns) -> dict[str, str]:
    """The unit of each time-series column (``recorder.SIGNALS``, where each signal is declared once):
    ``{"rod_x_m": "m", "L_J1_tau_Nm": "N.m", "gain_L": "1", ...}``; "" for a column no signal declares."""
    from ..cosim.recorder import SIGNALS

    exact, suffixes = {}, []
    for group in SIGNALS:
        if "{}" in group.pattern:
            suffixes.append((group.pattern.split("{}", 1)[1], group.pattern.split("{}", 1)[0], group.unit))
        else:
            exact[group.pattern] = group.unit
    suffixes.sort(key=lambda s: -len(s[0]))  # the longest suffix first: _v_fwd_m_s before _m_s before _m
    out = {}
    for c in columns:
        if c in exact:
            out[c] = exact[c]
            continue
        out[c] = next((u for suffix, prefix, u in suffixes if c.startswith(prefix) and c.endswith(suffix)), "")
    return out


class Result:
    """One run: what ``run`` returns and ``load`` reads back from a result folder.

    Attributes:
        name: the scenario's name.
        metrics: the run's metrics, as ``metrics.json`` holds them (a dict; a value that could not be
            computed, e.g. over too short a run, is None; ``{"error": why}`` when none could be).
        metadata: what ``metadata.json`` holds: the scenario's text and hash, the FMUs and their
            GUIDs, package versions, timings, ``status``, ``complete`` and the run's own ``message``.
        scenario: the scenario as it ran (a ``Scenario``; None for a folder whose settings no longer
            validate).
        complete: whether the run reached its end.
        message: how it ended: ``complete``, ``failed at t = ...: why`` or, stopped by Ctrl-C or a
            Jupyter interrupt, ``interrupted at t = ... s (stopped by signal): a partial result ...``.
        folder: the result folder (None: the run was kept in memory only).
    """

    def __init__(
        self,
        *,
        name: str,
        metrics: dict,
        metadata: dict,
        scenario=None,
        complete: bool,
        message: str,
        folder: Path | None = None,
        frame=None,
    ):
        self.name = name
        self.metrics = metrics
        self.metadata = metadata
        self.scenario = scenario
        self.complete = bool(complete)
        self.message = _label(message)
        self.folder = Path(folder) if folder is not None else None
        self._frame = frame  # the time series (DataFrame), made on first use from the folder if None
        self._dropped = 0

    # -- what the run holds -----------------------------------------------------------------------
    @property
    def interrupted(self) -> bool:
        """Whether the run was stopped by a signal (Ctrl-C, a Jupyter interrupt, SIGTERM): a partial result."""
        return self.message.startswith("interrupted at t =")

    @property
    def t_end_s(self) -> float:
        """The simulated time the run reached [s] (its duration when complete)."""
        t = self.metrics.get("t_end_s") if isinstance(self.metrics, dict) else None
        if t is None:
            t = self.metadata.get("t_end_s")
        if t is None and self.timeseries.index.size:
            t = float(self.timeseries.index[-1])
        return float(t) if t is not None else 0.0

    @property
    def duration_s(self) -> float | None:
        """The simulated time the scenario asked for [s]."""
        return self.metadata.get("duration_s")

    @property
    def timings_s(self) -> dict:
        """Wall time of the run and its parts [s] (``wall_s``, ``fmu_s``, ``mechanics_s``, ...)."""
        return dict(self.metadata.get("timings_s") or {})

    @property
    def timeseries(self):
        """The recorded signals: a pandas DataFrame with the time ``t_s`` [s] as its index, one column per
        signal (``output.signals``), the unit last in each name (``rod_x_m``, ``L_J1_tau_Nm``) and in
        ``.attrs["units"]`` (``{"rod_x_m": "m", ...}``). Rows every ``output.interval_s``; the end state
        always. From a folder, damaged rows (a killed run's last line) are left out
        (``.attrs["dropped_rows"]`` says how many)."""
        if self._frame is None:
            self._frame = self._read_frame()
        return self._frame

    def _read_frame(self):
        import pandas as pd

        from ..results.store import read_timeseries

        csv = self.folder / "timeseries.csv" if self.folder is not None else None
        if csv is None or not csv.is_file():
            return _frame(pd.DataFrame({"t_s": []}), self.name, self.complete, 0)
        try:
            df, dropped = read_timeseries(csv)
        except (OSError, ValueError) as exc:
            raise OutputError(f"{csv}: cannot read the time series: {exc}") from None
        return _frame(df, self.name, self.complete, dropped)

    def __repr__(self) -> str:
        where = str(self.folder) if self.folder is not None else "in memory"
        speed = self.metrics.get("speed_um_s") if isinstance(self.metrics, dict) else None
        state = "complete" if self.complete else self.message
        parts = [f"{self.t_end_s:g} of {self.duration_s:g} s" if self.duration_s else f"{self.t_end_s:g} s"]
        if isinstance(speed, float) and math.isfinite(speed):
            parts.append(f"speed {speed:.4g} um/s")
        return f"<Result {self.name}: {state}; {', '.join(parts)}; {where}>"

    # -- keeping it ---------------------------------------------------------------------------------
    def save(self, folder: str | Path, overwrite: bool = False) -> Path:
        """Write this result as a result folder (``timeseries.csv``, ``metrics.json``, ``metadata.json``:
        what ``biobot-cosim report``, ``animate`` and ``load`` read); the folder, as a Path.

        Raises:
            OutputError: the folder holds results (and not ``overwrite``), is in use or cannot be written.
        """
        from ..results import store

        folder = path_argument(folder, "Result.save: folder")
        df = self.timeseries  # read before the folder is cleared: it may be this result's own
        with store.RunFolder(folder, overwrite, f"Result.save of {self.name}", words=API_WORDS):
            writer = store.TimeSeriesWriter(folder / "timeseries.csv", [df.index.name or "t_s", *df.columns])
            data = np.column_stack([df.index.to_numpy(dtype=float), df.to_numpy(dtype=float)])
            for row in data:
                writer.append(row)
            writer.close()
            store.write_json_atomic(folder / "metrics.json", self.metrics)
            store.write_json_atomic(folder / "metadata.json", self.metadata)
        return folder

    def _on_disk(self, stack) -> Path:
        """A folder holding this result: its own, or (in memory) a temporary copy closed with ``stack``."""
        if self.folder is not None:
            return self.folder
        tmp = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="biobot-result-"))) / self.name
        return self.save(tmp)

    # -- figures and films --------------------------------------------------------------------------
    def plot(self, kind: str = "displacement", ax=None, **style):
        """Draw one of the common figures of a run on a matplotlib Axes; the Axes.

        Several results drawn on one Axes compare them: ``ax = vs.plot(); as_.plot(ax=ax)``.

        Args:
            kind: ``displacement`` (rod-midpoint distance from the start [mm] over t), ``trajectory``
                (the rod midpoint's path [mm], start dot), ``heading`` [deg] over t, ``speed`` (speed
                over each beat [um/s]), ``strides`` (stride per beat [um]), ``joints`` (torque of the left
                arm's joints [uN.m]), ``workloop`` (J1 torque over J1 angle, its last beat),
                ``calcium`` (Ca2+ of the left joints [uM]) or ``tension`` (their active tension [kPa]).
            ax: the Axes to draw on (default: a new figure's).
            **style: passed to matplotlib's ``plot`` (colour, line style, label, ...).

        Raises:
            ValueError: an unknown ``kind``, or a time series without the signals it needs (named,
                with the ``output.signals`` pattern that records them).
        """
        from . import figures

        return figures.draw(self, kind, ax, style)

    def figures(self, out_dir: str | Path) -> list[Path]:
        """The report's figures of this run as PNG files in ``out_dir`` (as ``biobot-cosim report``
        draws them); the files written.

        Raises:
            OutputError: ``out_dir`` cannot be written.
        """
        import contextlib

        from ..paths import make_output_dir
        from ..results import report

        out = make_output_dir(path_argument(out_dir, "Result.figures: out_dir"), "figure folder")
        with contextlib.ExitStack() as stack:
            record = report.load_run(self._on_disk(stack))
            if record.series is None or len(record.series) < 2:
                return []
            return report.write_figures([record], out)

    def film(
        self,
        path: str | Path | None = None,
        *,
        speed: float | None = None,
        fps: float | None = None,
        colour_by="force",
        overwrite: bool = False,
    ):
        """Render a film of this run (MP4 or GIF, by the suffix of ``path``; default ``<folder>/film.mp4``,
        which an in-memory result has not: give ``path``); the file, as a Path.

        ``speed``: simulated seconds per second of film (default 2.5: a 1.5 s beat on 12 frames); ``fps``:
        frames per second (default 20); a file already at ``path`` only with ``overwrite``; ``colour_by``:
        ``force`` or ``slip`` (the legs' colours). As ``biobot-cosim animate``.

        Raises:
            OutputError: no film data (``output.signals`` left out the arms or legs), a bad format,
                speed or fps, or the file cannot be written.
        """
        import contextlib

        from ..results import film

        if path is None and self.folder is None:
            raise OutputError(f"{self.name}: an in-memory result has no folder for film.mp4: give the film's path")
        with contextlib.ExitStack() as stack:
            made = film.render(
                self._on_disk(stack),
                path,
                speed=speed,
                fps=fps,
                colour_by=colour_by,
                overwrite=overwrite,
                words=API_WORDS,
            )
        return made.path


def _frame(df, name: str, complete: bool, dropped: int):
    """The time series, indexed by time, with its units in ``attrs``."""
    df = df.set_index("t_s") if "t_s" in df.columns else df
    df.index.name = "t_s"
    df.attrs = {"units": {"t_s": "s", **units_of(df.columns)}, "scenario": name, "complete": complete}
    if dropped:
        df.attrs["dropped_rows"] = dropped
    return df


def in_memory(run_result, metadata: dict, scenario) -> Result:
    """The ``Result`` of an orchestrator ``RunResult`` kept in memory (its rows: the signals of
    ``output.signals``, as a folder would hold them; a run written to a folder reads them from there
    when asked, so pandas is not imported for it)."""
    frame = None
    if run_result.out_dir is None:
        import pandas as pd

        from ..results.store import select_signals

        keep = select_signals(run_result.columns, scenario.output.signals)
        columns = [run_result.columns[i] for i in keep]
        data = run_result.data[:, keep] if len(run_result.data) else np.zeros((0, len(columns)))
        frame = _frame(pd.DataFrame(data, columns=columns), scenario.name, run_result.complete, 0)
    return Result(
        name=scenario.name,
        metrics=_json_copy(run_result.metrics),
        metadata=_json_copy(metadata),
        scenario=scenario,
        complete=run_result.complete,
        message=run_result.message,
        folder=run_result.out_dir,
        frame=frame,
    )


def _scenario_of(meta: dict, folder: Path):
    """The scenario as it ran, from a folder's metadata (None where it cannot be rebuilt)."""
    from pydantic import ValidationError

    from ..cosim.scenario import Scenario
    from ..cosim.schema import ScenarioSettings

    settings = meta.get("settings")
    if not isinstance(settings, dict):
        return None
    try:
        valid = ScenarioSettings.model_validate(settings)
    except (ValidationError, ValueError, TypeError):
        return None
    path = Path(meta.get("scenario_file") or folder)
    text = meta.get("scenario_text") or ""
    overrides = meta.get("overrides")
    if not isinstance(overrides, list):  # a folder written before metadata listed them: from the text
        marker = "\n# ---- --set\n"  # scenario.load's: the overrides follow the files' text
        overrides = text.split(marker, 1)[1].splitlines() if marker in text else []
    overrides = tuple(str(o) for o in overrides)
    files = meta.get("input_files")
    inputs = tuple((str(k), str(v)) for k, v in files.items()) if isinstance(files, dict) else ()
    return Scenario(meta.get("scenario") or folder.name, path, valid, (path,), text, overrides, inputs)


def load(result_dir: str | Path) -> Result:
    """A result folder (what ``run(..., output=...)`` or ``biobot-cosim run`` wrote) as a ``Result``.

    A folder of an incomplete run loads too: ``complete`` is False and ``message`` says why (a run
    that was killed: ``killed before it finished``; one still running: ``still running``); its time
    series holds what was recorded, without a damaged last row.

    Raises:
        OutputError: no such folder, or not a run's result folder (none of its three files).
    """
    from ..results.report import check_result_folders
    from ..results.store import folder_state, read_json_object

    folder = path_argument(result_dir, "load: result_dir")
    if folder.is_file():
        raise OutputError(f"{folder}: is a file, not a run's result folder (give the folder that holds metadata.json)")
    check_result_folders([folder])
    state = folder_state(folder)
    meta = _read_json(folder / "metadata.json")
    metrics = _read_json(folder / "metrics.json")
    message = meta.get("message") or ""
    if state == "killed":
        message = "killed before it finished (no metrics; the time series as far as it was written)"
    elif state == "running":
        message = "still running (the time series as far as it is written)"
    elif state == "no metadata":
        message = "no metadata.json (a crashed run?)"
    elif state == "unreadable metadata":
        message = f"metadata.json {read_json_object(folder / 'metadata.json')[1]}: how the run ended is unknown"
    return Result(
        name=meta.get("scenario") or folder.name,
        metrics=metrics,
        metadata=meta,
        scenario=_scenario_of(meta, folder),
        complete=state == "complete",
        message=message,
        folder=folder,
    )


def _read_json(path: Path) -> dict:
    """The JSON object in ``path``; {} where there is none or it cannot be used (``folder_state`` and
    the message say which)."""
    from ..results.store import read_json_object

    return read_json_object(path)[0] or {}
