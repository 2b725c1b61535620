"""One study, from its file to its folder: check and plan every run, run what is not done on a Dask
client, keep the table, and write the report on request.

The folder holds ``study.toml`` (the study file as it was run), ``study.json`` (where it came from,
so that its relative scenario paths resolve as they did; the ``--set`` overrides; the fingerprint of
its design; the number of runs planned), ``points.jsonl`` and ``results.parquet`` (``table``),
``timeseries/`` where the study keeps signals, ``calibration.parquet`` for a calibration, and
``report/``. The folder is locked while a study runs in it. A rerun of the same study resumes; a
rerun whose design, scenarios or overrides differ from those in the folder is refused (the table
would mix two designs).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import sys
from dataclasses import dataclass
from pathlib import Path

from ..errors import OutputError, ScenarioError
from ..fmi.instance import keep_extracted
from ..paths import ensure_writable_dir
from ..results.store import FolderLock
from ..words import CLI_WORDS, Words
from .calibrate import CalibrationResult, calibrate
from .cluster import ClusterError, dask_client, scheduler_problem, worker_count
from .designs import design_points, planned_values
from .plan import MAX_RUNS, Bases, check_study, plan_runs
from .runner import Progress, StudyInterrupted, execute
from .study_file import Study, load_study
from .table import DONE, JOURNAL, STAMP, StudyTable, foreign_note, latest_rows, read_journal, split_rows, study_stamp

META = "study.json"


@dataclass
class StudySummary:
    folder: Path
    runs: int
    complete: int
    failed: int
    reused: int
    dashboard: str | None
    calibration: CalibrationResult | None = None
    started_cluster: bool = False


@contextlib.contextmanager
def _given(client):
    yield client


def fingerprint(study: Study, bases: Bases) -> dict[str, str]:
    """What decides the rows of a study, part by part: a rerun into the folder must match every part."""

    def digest(value) -> str:
        return hashlib.sha256(json.dumps(value, sort_keys=True, default=str).encode()).hexdigest()[:16]

    settings = study.settings
    design = settings.design.model_dump(mode="json")
    named = _design_files(design)
    return {
        "design": digest(design),
        # the files the design's values name (a cell FMU per point): one replaced at its path is another
        # input too (the part only where there are some: a folder of a study that names none keeps its print)
        **({"design_files": digest(named)} if named else {}),
        # the base files themselves (and the files they extend), and the files they name (FMUs, grids:
        # one re-imported at the same path is another input); the overrides are parts of their own
        "scenarios": digest(
            {
                ref: [hashlib.sha256(p.read_bytes()).hexdigest() for p in sc.sources]
                + [digest for _, digest in sc.inputs]  # the bytes of the files they name, not their place
                for ref, sc in bases.scenarios.items()
            }
        ),
        "set": digest(list(settings.set)),
        "duration_s": digest(settings.duration_s),
        "metrics": digest(list(settings.metrics)),
        "timeseries": digest(list(settings.timeseries)),
    }


def _design_files(design: dict) -> list[list[str]]:
    """(file, SHA-256) of each file a design variable's values name: the values of a variable whose key
    is a file's (``cell.fmu``, ``cell.left_fmu``, ``cell.joints.<joint>.fmu``, ``environment.grid_file``),
    resolved as a point's override resolves them (from the working folder)."""
    from ..cosim.scenario_files import input_file_digest
    from ..fmi.build import is_builtin

    def is_file_key(key: str) -> bool:
        return key.strip().endswith(("fmu", "grid_file"))

    found: list[list[str]] = []
    for variable in design.get("variables") or []:
        keys = [variable.get("key")] if variable.get("key") else list(variable.get("keys") or {})
        if not any(isinstance(k, str) and is_file_key(k) for k in keys):
            continue
        name = variable.get("name")
        values = list(variable.get("values") or []) + [p.get(name) for p in design.get("points") or []]
        for value in values:
            if isinstance(value, str) and value and not is_builtin(value) and "\0" not in value:
                resolved = str(Path(value).resolve())
                found.append([resolved, input_file_digest(resolved)])
    return found


_PARTS = {
    "design": "design (its variables, values, ranges, samples or seed)",
    "design_files": "set of files its design's values name (an FMU or grid file replaced at its path)",
    "scenarios": "set of base scenarios (their files, the files they extend, or the FMU and grid files they "
    "name were edited or changed)",
    "set": "set of overrides (set in the file, or --set)",
    "duration_s": "duration_s",
    "metrics": "list of metrics kept",
    "timeseries": "list of signals kept",
}


def read_meta(folder: Path) -> dict | None:
    """The folder's study.json (None: an older folder without one, or none at all)."""
    from ..results.store import read_json_object

    path = Path(folder) / META
    meta, why = read_json_object(path)
    if why and "JSON object" in why:
        raise OutputError(f"{path}: not a study's record (a JSON table was expected); use another -o")
    if why:
        raise OutputError(f"{path}: {why}; use another -o")
    return meta


def load_study_folder(folder: Path) -> tuple[Study, dict]:
    """The study of a study folder, its relative scenario paths resolved as when it ran, and its meta.

    Raises:
        OutputError: not a study folder, or its study cannot be read.
    """
    folder = Path(folder)
    copy = folder / "study.toml"
    if folder.exists() and not folder.is_dir():
        raise OutputError(f"{folder}: not a folder (give the folder a study wrote, -o)")
    if not folder.is_dir():
        raise OutputError(f"{folder}: no such study folder")
    if not copy.exists():
        raise OutputError(f"{folder}: not a study folder (no study.toml); give the folder a study wrote (-o)")
    meta = read_meta(folder) or {}
    overrides = meta.get("cli_set")
    if overrides is None and (folder / "study-set.json").exists():  # written by earlier versions
        overrides = json.loads((folder / "study-set.json").read_text())
    try:
        study = load_study(copy, overrides, base_dir=meta.get("base_dir"))
    except Exception as exc:  # noqa: BLE001 - any unreadable copy means: not ours to use
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise OutputError(f"{folder}: holds a study.toml that cannot be used ({first})") from None
    return study, meta


def finished_in_folder(
    study: Study,
    folder: Path,
    bases: Bases,
    retry_failed: bool = False,
    prints: dict | None = None,
    expected: dict | None = None,
) -> dict:
    """{(point, base scenario name): scenario hash} of the runs the folder's journal holds as done, when
    the folder is this study's with this design (its fingerprint): a rerun loads and validates only the
    other points. Only rows stamped by this study, with their point's values (``expected``: {(point,
    base scenario name): values}), count: any other row's run is planned and validated, and its hash
    checked against the journal's. Anything else (another design, no journal, a journal that cannot be
    read): {}, and every point is planned and validated (``prepare_folder`` then refuses a foreign folder)."""
    meta = read_meta(folder)
    prints = prints or fingerprint(study, bases)
    if not meta or meta.get("name") != study.name or meta.get("fingerprint") != prints:
        return {}
    try:
        rows, _ = read_journal(folder / JOURNAL)
    except OSError:
        return {}
    statuses = ("complete",) if retry_failed else DONE
    stamp = study_stamp(study.name, prints)
    mine, _ = split_rows(rows, stamp, expected)
    return {  # the last row of each run counts
        (r.get("point"), r.get("scenario")): r["hash"]
        for r in latest_rows(mine)
        if r.get("status") in statuses and r.get("hash") and r.get(STAMP) == stamp
    }


def prepare_folder(
    study: Study, folder: Path, bases: Bases, planned: int | None, holder: str, prints: dict | None = None
) -> FolderLock:
    """Lock the study's folder (new, or the same study's: a rerun resumes); another study's, or another
    design of this one, is refused with what differs and how to go on. The caller has checked that the
    folder can be written (``ensure_writable_dir``)."""
    lock = FolderLock(folder, holder, what="study folder", user="a running study")
    try:
        prints = prints or fingerprint(study, bases)
        copy = folder / "study.toml"
        meta = read_meta(folder)
        others = [p.name for p in folder.iterdir() if p.name not in (".lock",)] if folder.is_dir() else []
        if others and (meta is None or not meta.get("fingerprint")):
            what = "a study written by an earlier version (no study.json)" if copy.exists() else "other files"
            raise OutputError(
                f"{folder}: holds {what} ({', '.join(sorted(others)[:4])}): a study goes into a new or empty folder, "
                "or its own; use another -o"
            )
        if meta is not None:
            name = meta.get("name")
            if name != study.name:
                raise OutputError(f"{folder}: holds the results of study {name!r}, not {study.name!r}; use another -o")
            earlier = meta["fingerprint"]
            changed = [p for p in dict.fromkeys([*prints, *earlier]) if earlier.get(p) != prints.get(p)]
            if changed:
                raise OutputError(
                    f"{folder}: holds the results of study {study.name!r} run with a different "
                    f"{'; a different '.join(_PARTS.get(p, p) for p in changed)}: one table must not mix two designs; "
                    "use another -o for this one (or delete the folder to start again)"
                )
        copy.write_text(study.text)
        meta = {
            "name": study.name,
            "source": str(study.source),
            "base_dir": str(study.base_dir),
            "scenarios": {ref: str(sc.path) for ref, sc in bases.scenarios.items()},
            "cli_set": study.overrides,
            "fingerprint": prints,
            "planned_runs": planned,
        }
        (folder / META).write_text(json.dumps(meta, indent=1))
        (folder / "study-set.json").unlink(missing_ok=True)
    except BaseException:
        lock.close()
        raise
    return lock


def run_study(
    path: str | Path,
    out_dir: str | Path | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
    quiet: bool = False,
    on_client=None,
    client=None,
    overrides: list[str] | None = None,
    retry_failed: bool = False,
    max_runs: int | None = MAX_RUNS,
    say=None,
    base_dir: str | Path | None = None,
    words: Words = CLI_WORDS,
) -> StudySummary:
    """Run the study at ``path`` into ``out_dir`` (default results/studies/<name>) and return what ran.

    The study is checked whole, and every point's scenario validated, before anything is submitted
    (``ScenarioError`` lists every problem, naming the study file and key). No cluster is started when
    every run is done already. ``on_client(client)`` is called once the Dask client is up (e.g. to
    print the dashboard). ``client``: an existing Dask client to use instead of making one.
    ``overrides``: scenario overrides for every run, after the study's own ``set``. ``retry_failed``:
    run the failed runs again. ``max_runs``: refuse a larger study (None: no limit). ``say``: a
    callable for one-line notes (the plan's size, adjustments), default stderr. ``base_dir``: where the
    study's relative scenario paths start (default: the study file's folder; a study folder's kept
    study.toml: as when it ran, and ``out_dir`` defaults to that folder). ``words``: how the caller names
    these options in the messages (``words.CLI_WORDS``: ``-o``, ``--set``; ``API_WORDS``: ``output=``,
    ``set=``).

    Raises:
        ScenarioError: the study or one of its points is invalid.
        OutputError: the folder is another study's or design's, is in use, or cannot be written.
        ClusterError: the scheduler cannot be reached, or bad --workers.
        StudyInterrupted: Ctrl-C; what finished is in the folder and a rerun resumes.
    """
    given = list(overrides or [])
    tell = say or (lambda text: None if quiet else print(text, file=sys.stderr, flush=True))
    try:
        return _run_study(
            path,
            out_dir,
            scheduler,
            workers,
            quiet,
            on_client,
            client,
            overrides,
            retry_failed,
            max_runs,
            lambda text: tell(words.reword(text, given, scheduler)),
            base_dir,
        )
    except (ScenarioError, OutputError, ClusterError, StudyInterrupted) as exc:
        if not words.api:
            raise
        if isinstance(exc, ScenarioError):
            raise ScenarioError([words.reword(p, given, scheduler) for p in exc.problems]) from None
        raise type(exc)(words.reword(str(exc), given, scheduler)) from None


def _run_study(
    path, out_dir, scheduler, workers, quiet, on_client, client, overrides, retry_failed, max_runs, say, base_dir
) -> StudySummary:
    """``run_study``, its messages in the command line's words."""
    if max_runs is not None and max_runs < 1:
        raise ScenarioError(f"--max-runs {max_runs}: give 1 or more")
    if scheduler is not None:  # checked before anything else, also when nothing is left to run
        why = scheduler_problem(scheduler)
        if why:
            raise ClusterError(why)
    if workers is not None and scheduler is None:
        worker_count(workers, 1)  # a bad --workers is refused before the study's folder is touched
    study = load_study(path, overrides, base_dir)
    folder = Path(out_dir) if out_dir else study.kept_in or Path("results") / "studies" / study.name
    ensure_writable_dir(folder, "study folder")
    with keep_extracted():  # each point's FMU check instantiates its FMU: one unzip for the plan, not per point
        bases = check_study(study, max_runs)
        calibrating = study.design.kind == "calibrate"
        points = None if calibrating else design_points(study.design)
        if points is not None:
            n_bases = len(bases.scenarios)
            say(f"{study.name}: {len(points)} points x {n_bases} base scenario(s) = {len(points) * n_bases} runs")
        prints = fingerprint(study, bases)  # once: the rerun's plan and the folder's check compare it
        expected = _expected(points, study, bases) if points is not None else None
        finished = finished_in_folder(study, folder, bases, retry_failed, prints, expected) if expected else {}
        runs = plan_runs(study, points, bases, finished) if points is not None else []
    holder = "biobot-cosim study " + " ".join(sys.argv[2:])[:200] if sys.argv[1:2] == ["study"] else "a study"
    lock = prepare_folder(study, folder, bases, None if calibrating else len(runs), holder, prints)
    try:
        return _run_in_folder(
            study, folder, bases, runs, client, scheduler, workers, on_client, retry_failed, say, quiet
        )
    except (KeyboardInterrupt, StudyInterrupted) as exc:
        try:  # an interrupt can cut the table's last rewrite short: the table as the journal has it
            with StudyTable(folder):
                pass
        except OutputError:
            pass
        if isinstance(exc, StudyInterrupted):
            raise
        raise StudyInterrupted(  # outside the loop that handles it (starting or closing the cluster)
            f"interrupted: what finished is kept in {folder}; run the same command again to run the rest"
        ) from None
    finally:
        lock.close()


def _run_in_folder(
    study, folder, bases, runs, client, scheduler, workers, on_client, retry_failed, say, quiet=False
) -> StudySummary:
    """The study in its locked folder: what is left to run, on the client (nothing started when
    nothing is left)."""
    calibrating = study.design.kind == "calibrate"
    expected = None if calibrating else {(r.point, r.name): r.values for r in runs}
    with StudyTable(folder, retry_failed=retry_failed, expected=expected) as table:
        if table.damaged_lines:
            say(f"{table.journal}: {table.damaged_lines} damaged line(s) skipped (their runs run again)")
        if table.foreign:
            keys = {(r.get("point"), r.get("scenario")) for r, _ in table.foreign}
            keys = {k for k in keys if expected is None or k in expected}  # the runs of this study they stood for
            again = sum(table.row_of(*k) is None for k in keys)
            kept = f"this study's own rows of {len(keys) - again} of those runs are kept" if again < len(keys) else ""
            more = f"{again} run(s) of this study's that they stood for run again" if again else ""
            say("; ".join(x for x in (f"{table.folder}: {foreign_note(table.foreign)}", kept, more) if x))
        done_before = table.done()
        todo = {r.hash for r in runs if r.hash not in done_before}
        if not calibrating and not todo:
            rows = execute(runs, None, table, metrics=study.settings.metrics)
            return _summary(folder, runs, rows, done_before, None, False)
        if scheduler:
            n_workers = None
            if workers is not None:
                say(f"--workers {workers}: ignored with --scheduler (the scheduler's workers run the points)")
        else:
            n_workers = worker_count(workers, study.design.population if calibrating else len(todo), say)
        with _given(client) if client is not None else dask_client(scheduler, n_workers, say=say) as client:
            if on_client is not None:
                on_client(client)
            dashboard = getattr(client, "dashboard_link", None)
            if calibrating:
                result = calibrate(study, client, table, bases)
                frame = table.frame()
                return StudySummary(
                    folder,
                    len(frame),
                    int((frame.status == "complete").sum()),
                    int((frame.status != "complete").sum()),
                    result.reused,
                    dashboard,
                    result,
                    True,
                )
            reused = sum(r.hash in done_before for r in runs)
            progress = Progress(len(runs), study.name, reused=reused, quiet=quiet)
            try:
                rows = execute(
                    runs,
                    client,
                    table,
                    signals=study.settings.timeseries,
                    metrics=study.settings.metrics,
                    timeseries_dir=folder / "timeseries",
                    progress=progress,
                )
            finally:
                progress.close()
        return _summary(folder, runs, rows, done_before, dashboard, True)


def _expected(points, study: Study, bases: Bases) -> dict:
    """{(point, base scenario name): {variable: value}} of the design's points on every base."""
    names = [v.name for v in study.design.variables]
    records = points.to_dict("records")
    return {(int(p["point"]), sc.name): {n: p[n] for n in names} for sc in bases.scenarios.values() for p in records}


def _summary(folder, runs, rows, done_before, dashboard, started) -> StudySummary:
    complete = sum(r["status"] == "complete" for r in rows)
    reused = sum(r.hash in done_before for r in runs)
    return StudySummary(folder, len(runs), complete, len(rows) - complete, reused, dashboard, None, started)


def planned_in_folder(folder: Path) -> dict | None:
    """``designs.planned_values`` of the study in ``folder`` (None: it cannot be read: the journal's stamps
    alone say which lines are its), what ``table.read_study_rows`` checks each line against."""
    try:
        return planned_values(load_study_folder(folder)[0])
    except OutputError:
        return None
