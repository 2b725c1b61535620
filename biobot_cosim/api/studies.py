"""``study``: a design study (a study file, or its tables as a dict) run on Dask; its table as a
pandas DataFrame. The work is ``studies.study.run_study``'s, as for ``biobot-cosim study``."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping
from pathlib import Path


def _study_text(settings: Mapping) -> str:
    """A study given as a dict, as the text of a study file (every table inline; paths as strings)."""
    from ..toml_text import toml_literal

    data = dict(settings)
    if isinstance(data.get("scenarios"), tuple):
        data["scenarios"] = list(data["scenarios"])
    lines = []
    for key, value in data.items():
        try:
            lines.append(f"{toml_literal(str(key))} = {toml_literal(value)}")
        except TypeError as exc:
            from ..errors import ScenarioError

            raise ScenarioError(f"study: {key}: {exc}") from None
    return "\n".join(lines) + "\n"


def study(
    path_or_object,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    output: str | os.PathLike | None = None,
    set: Mapping[str, object] | None = None,  # the CLI's word (shadows the builtin here)
    retry_failed: bool = False,
    quiet: bool = False,
):
    """Run a design study and return its table: one row per point and base scenario.

    Args:
        path_or_object: a study file (TOML; ``docs/studies.md``), or the same tables as a dict:
            ``{"name": "tref", "scenarios": ["paper:VS"], "duration_s": 3.0, "design": {"kind": "grid",
            "variables": [{"name": "T_ref", "key": "cell.parameters.T_ref", "values": [8.0, 10.0]}]}}``
            (relative scenario paths from the working folder).
        scheduler: a running Dask scheduler (``tcp://host:8786``); default an embedded LocalCluster.
        workers: the LocalCluster's process workers (default one per core; 1 starts fastest).
        output: the study's folder, kept (a rerun of the same study resumes there); None runs it in a
            temporary folder, removed once the table is read.
        set: key paths to values applied to every run, as ``--set`` (after the study's own ``set``).
        retry_failed: run an earlier try's failed runs again.
        quiet: nothing on stderr (neither the notes, the plan's size and adjustments, nor progress).

    Returns:
        A pandas DataFrame: ``point``, ``scenario``, ``hash``, ``var.<variable>`` (the design's values),
        ``status`` (``complete`` or ``failed``), ``message``, ``metric.<name>`` (flattened metrics:
        ``metric.speed_um_s``, ``metric.L_J1.peak_torque_uNm``), ``worker`` and ``wall_s``.
        ``.attrs``: ``folder`` (None for a temporary one), ``runs``, ``complete``, ``failed``, ``reused``.

    Raises:
        ScenarioError: the study or one of its points is invalid (every problem, before anything runs).
        OutputError: ``output`` is another study's or design's, is in use or cannot be written.
        ClusterError: the scheduler cannot be reached, or bad ``workers``.
        StudyInterrupted: Ctrl-C; what finished is kept in ``output`` (lost with a temporary folder).
    """
    from ..cosim.scenario import override_strings
    from ..errors import ScenarioError
    from ..studies.study import run_study
    from ..studies.study_file import API_WORDS, Study
    from ..studies.table import read_study_rows

    overrides = override_strings(set or {})
    with tempfile.TemporaryDirectory(prefix="biobot-study-") as tmp:
        if isinstance(path_or_object, Study):
            source, overrides = path_or_object.path, [*path_or_object.overrides, *overrides]
            base_dir = path_or_object.base_dir
        elif isinstance(path_or_object, Mapping):
            source = Path(tmp) / "study.toml"
            source.write_text(_study_text(path_or_object))
            base_dir = Path.cwd()  # its relative paths are the working folder's (its file is temporary)
        elif isinstance(path_or_object, str | os.PathLike):
            source, base_dir = Path(path_or_object), None
        else:
            raise ScenarioError(
                f"study: give a study file, a dict of its tables or a Study, not {type(path_or_object).__name__}"
            )
        folder = Path(output) if output is not None else Path(tmp) / "out"
        try:
            summary = run_study(
                source,
                folder,
                scheduler,
                workers,
                quiet=quiet,
                overrides=overrides,
                retry_failed=retry_failed,
                base_dir=base_dir,
                words=API_WORDS,  # the messages name output=, set=, ... (the CLI's name -o, --set)
            )
        except ScenarioError as exc:
            if not isinstance(path_or_object, Mapping):
                raise
            # the file is this call's temporary one: name the dict instead
            raise ScenarioError([p.replace(str(source), "study (dict)") for p in exc.problems]) from None
        table, note = read_study_rows(summary.folder)
        if {"point", "scenario"}.issubset(table.columns):
            table = table.sort_values(["point", "scenario"], kind="stable").reset_index(drop=True)
        table.attrs = {
            "folder": str(summary.folder) if output is not None else None,
            "runs": summary.runs,
            "complete": summary.complete,
            "failed": summary.failed,
            "reused": summary.reused,
            **({"note": note} if note else {}),
        }
    return table
