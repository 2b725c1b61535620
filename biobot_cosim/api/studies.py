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


def _check_arguments(path_or_object, scheduler, workers, output, set, retry_failed, quiet, workers_timeout_s):
    """Every argument of ``study`` checked before anything starts: the first wrong one raised, one line
    naming it as the API does (``workers=``, not ``--workers``)."""
    from ..errors import BiobotError, OutputError, ScenarioError
    from ..studies.cluster import ClusterError, scheduler_problem, timeout_problem
    from ..studies.study_file import Study
    from ..toml_text import toml_literal
    from ..words import API_WORDS

    def kind(value) -> str:  # "a str", "an int"
        name = type(value).__name__
        return f"{'an' if name[:1] in 'aeiou' else 'a'} {name}"

    if isinstance(path_or_object, bytes) or not isinstance(path_or_object, str | os.PathLike | Mapping | Study):
        raise ScenarioError(
            f"study: give a study file (a str or a path), a dict of its tables or a Study, not {kind(path_or_object)}"
        )
    if isinstance(path_or_object, str) and not path_or_object.strip():
        raise ScenarioError("study: '' names no study file; give its path")
    if scheduler is not None:
        if not isinstance(scheduler, str):
            raise ClusterError(
                f"scheduler={scheduler!r}: a running Dask scheduler's address as a string, 'tcp://HOST:PORT', "
                f"not {kind(scheduler)} (or None: an embedded cluster)"
            )
        why = scheduler_problem(scheduler)
        if why:
            raise ClusterError(API_WORDS.reword(why, [], scheduler))
    cores = os.cpu_count() or 1
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)):
        raise ClusterError(
            f"workers={workers!r}: a whole number of 1 or more, not {kind(workers)} "
            f"(default None: one per core, {cores} here)"
        )
    if workers is not None and workers < 1:
        raise ClusterError(f"workers={workers}: give 1 or more (default None: one per core, {cores} here)")
    if output is not None and (isinstance(output, bytes) or not isinstance(output, str | os.PathLike)):
        raise OutputError(
            f"output={output!r}: a folder, as a str or a pathlib.Path, not {kind(output)} (or None: a temporary one)"
        )
    if isinstance(output, str) and not output.strip():
        raise OutputError("output='': names no folder; give one (or None: a temporary one)")
    if set is not None and not isinstance(set, Mapping):
        raise ScenarioError(
            f"set={set!r}: a dict of key paths to values, e.g. {{'simulation.duration_s': 5.0}}, not {kind(set)}"
        )
    problems = []
    for key, value in (set or {}).items():
        if not isinstance(key, str):
            problems.append(f"set: {key!r}: a key path is a string, e.g. 'simulation.duration_s'")
            continue
        try:
            toml_literal(value)
        except TypeError as exc:
            problems.append(f"set[{key!r}]: {exc}")
    if problems:
        raise ScenarioError(problems)
    for name, value in (("retry_failed", retry_failed), ("quiet", quiet)):
        if not isinstance(value, bool):
            raise BiobotError(f"{name}={value!r}: True or False, not {kind(value)}")
    if workers_timeout_s is not None:
        why = timeout_problem(workers_timeout_s)
        if why:
            raise ClusterError(why)


def _finished_runs(folder: Path) -> tuple[int, int | None]:
    """(runs done, runs planned) of a study folder, from its journal and its study.json."""
    import json

    from ..studies.table import DONE, JOURNAL, latest_rows, read_journal

    try:
        rows, _ = read_journal(folder / JOURNAL)
    except OSError:
        rows = []
    try:
        planned = json.loads((folder / "study.json").read_text()).get("planned_runs")
    except (OSError, ValueError, AttributeError):
        planned = None
    return sum(r.get("status") in DONE for r in latest_rows(rows)), planned if isinstance(planned, int) else None


def _stopped_in_temporary(exc, folder: Path, done: int, planned: int | None) -> str:
    """The message of a study stopped early (interrupted, or its cluster lost its workers) in the
    temporary folder of ``output=None``: where its finished runs are (the folder is then kept), or that
    nothing was kept (it is removed)."""
    from ..studies.runner import StudyInterrupted

    interrupted = isinstance(exc, StudyInterrupted)
    head = "interrupted" if interrupted else str(exc).split("; ")[0]
    if not done:
        return f"{head}: no run had finished, so nothing is kept (output=None: its temporary folder is removed)"
    of = f" of {planned}" if planned is not None else ""
    resume = "pass" if interrupted else "start a worker and pass"
    return (
        f"{head}: {done}{of} runs are done and kept in {folder}, the temporary folder of output=None, kept "
        f"because the study stopped early (delete it when done); {resume} output={str(folder)!r} to run the rest"
    )


def study(
    path_or_object,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    output: str | os.PathLike | None = None,
    set: Mapping[str, object] | None = None,  # the CLI's word (shadows the builtin here)
    retry_failed: bool = False,
    quiet: bool = False,
    workers_timeout_s: float | None = None,
):
    """Run a design study and return its table: one row per point and base scenario.

    With the embedded cluster (no ``scheduler``), call it from a script under
    ``if __name__ == "__main__":``: Dask starts its worker processes by running the script again, and an
    unguarded call would start the study again in each. Such a call is refused before anything starts
    (``ClusterError`` naming the script's line); in a notebook, or with ``scheduler``, no guard is needed.

    Args:
        path_or_object: a study file (TOML; ``docs/studies.md``), or the same tables as a dict:
            ``{"name": "tref", "scenarios": ["paper:VS"], "duration_s": 3.0, "design": {"kind": "grid",
            "variables": [{"name": "T_ref", "key": "cell.parameters.T_ref", "values": [8.0, 10.0]}]}}``
            (relative scenario paths from the working folder).
        scheduler: a running Dask scheduler (``tcp://host:8786``); default an embedded LocalCluster.
        workers: the LocalCluster's process workers (default one per core; 1 starts fastest).
        output: the study's folder, kept (a rerun of the same study resumes there); None runs it in a
            temporary folder, removed once the table is read (kept, and named, when the study stops early
            with runs done).
        set: key paths to values applied to every run, as ``--set`` (after the study's own ``set``).
        retry_failed: run an earlier try's failed runs again.
        quiet: nothing on stderr (neither the notes, the plan's size and adjustments, nor progress).
        workers_timeout_s: how long to wait for a worker when the cluster has none (a scheduler without
            workers at the start, or whose last worker left during the study), said when it starts; default
            60 s, or the ``BIOBOT_COSIM_WORKERS_TIMEOUT_S`` environment variable.

    Returns:
        A pandas DataFrame: ``point``, ``scenario``, ``hash``, ``var.<variable>`` (the design's values),
        ``status`` (``complete`` or ``failed``), ``message``, ``metric.<name>`` (flattened metrics:
        ``metric.speed_um_s``, ``metric.L_J1.peak_torque_uNm``), ``worker`` and ``wall_s``.
        ``.attrs``: ``folder`` (None for a temporary one), ``runs``, ``complete``, ``failed``, ``reused``.

    Raises:
        ScenarioError: the study or one of its points is invalid (every problem, before anything runs);
            ``path_or_object`` or ``set`` of the wrong kind.
        OutputError: ``output`` is another study's or design's, is in use or cannot be written, or is no
            folder path.
        ClusterError: the scheduler cannot be reached; bad ``scheduler``, ``workers`` or
            ``workers_timeout_s``; an unguarded call from a script's top level (above); no worker for
            ``workers_timeout_s`` during the study (what finished is kept).
        StudyInterrupted: Ctrl-C (or SIGTERM while the runs are waited on); what finished is kept in
            ``output`` (with ``output=None``: in the temporary folder, then kept and named).
        BiobotError: ``retry_failed`` or ``quiet`` not True or False.
    """
    import shutil

    from ..cosim.overrides import override_strings
    from ..errors import ScenarioError
    from ..studies.cluster import ClusterError, refuse_unguarded_start, workers_timeout
    from ..studies.runner import StudyInterrupted
    from ..studies.study import planned_in_folder, run_study
    from ..studies.study_file import Study
    from ..studies.table import read_study_rows
    from ..words import API_WORDS

    _check_arguments(path_or_object, scheduler, workers, output, set, retry_failed, quiet, workers_timeout_s)
    if scheduler is None:
        refuse_unguarded_start("bc.study")
    overrides = override_strings(set or {}, origin="set")
    tmp = Path(tempfile.mkdtemp(prefix="biobot-study-"))
    keep = False  # the temporary folder, when it holds the runs of a study that stopped early
    try:
        if isinstance(path_or_object, Study):
            source, overrides = path_or_object.path, [*path_or_object.overrides, *overrides]
            base_dir = path_or_object.base_dir
        elif isinstance(path_or_object, Mapping):
            source = tmp / "study.toml"
            source.write_text(_study_text(path_or_object))
            base_dir = Path.cwd()  # its relative paths are the working folder's (its file is temporary)
        else:
            source, base_dir = Path(path_or_object).expanduser(), None
        folder = Path(output).expanduser() if output is not None else tmp / "out"  # "~/x": the home folder's
        try:
            with workers_timeout(workers_timeout_s):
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
        except (StudyInterrupted, ClusterError) as exc:
            if output is not None or str(tmp) not in str(exc):
                raise
            done, planned = _finished_runs(folder)
            keep = done > 0
            raise type(exc)(_stopped_in_temporary(exc, folder, done, planned)) from None
        table, note = read_study_rows(summary.folder, planned_in_folder(summary.folder))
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
    finally:
        if not keep:
            shutil.rmtree(tmp, ignore_errors=True)
    return table
