"""``biobot-cosim study`` and ``study-report``: design studies on a Dask cluster."""

from __future__ import annotations

import sys
from pathlib import Path

MAX_RUNS = 20_000  # = studies.plan.MAX_RUNS (not imported here: --help answers without the study code)


def _cmd_study(args) -> int:
    from ..studies.report import write_study_report
    from ..studies.runner import StudyInterrupted
    from ..studies.study import run_study

    def on_client(client):
        link = getattr(client, "dashboard_link", None)
        where = args.scheduler or "an embedded LocalCluster"
        print(
            f"Dask: {where}, {len(client.scheduler_info()['workers'])} worker(s)"
            + (f"; dashboard {link}" if link else ""),
            flush=True,
        )

    try:  # SIGTERM arrives as KeyboardInterrupt, as Ctrl-C does (cli.main): cancel, keep what finished
        summary = run_study(
            args.study,
            args.output,
            args.scheduler,
            args.workers,
            on_client=on_client,
            overrides=args.set,
            retry_failed=args.retry_failed,
            max_runs=args.max_runs,
        )
    except (StudyInterrupted, KeyboardInterrupt) as exc:
        print(
            str(exc) or "interrupted: what finished is kept; run the same command again to run the rest",
            file=sys.stderr,
        )
        return 130
    print(
        f"{summary.runs} runs: {summary.complete} complete, {summary.failed} failed, {summary.reused} from an "
        f"earlier run -> {summary.folder}"
    )
    if summary.failed:
        print(f"  the failed runs' messages: {summary.folder}/points.jsonl; run them again with --retry-failed")
    code = 0 if summary.failed == 0 else 1
    scored = True
    if summary.calibration is not None:
        c = summary.calibration
        if c.best_objective == float("inf"):
            print(c.message)  # what kept every candidate from scoring: failed runs or undefined metrics
            code, scored = 1, False
        else:
            values = ", ".join(f"{k} = {v:.6g}" for k, v in c.best_values.items())
            print(f"best objective {c.best_objective:.4f} at {values}")
    note = _sobol_note(summary.folder)
    if note:
        print(f"note: {note}")
    if args.report:  # also when no candidate scored: the runs, the candidates and why are still worth reading
        notes: list[str] = []
        for p in write_study_report(summary.folder, notes=notes):
            print(f"wrote {p}")
        for line in notes:
            if scored or "no candidate scored" not in line:  # said above already
                print(f"note: {line}")
    return code


def _sobol_note(folder) -> str | None:
    """The caveat of a Sobol study whose base sample is too small to trust its indices (None: none)."""
    from ..studies.report import SOBOL_MIN_N
    from ..studies.study import load_study_folder

    try:
        design = load_study_folder(folder)[0].design
    except Exception:  # noqa: BLE001 - a note only: the study ran, its folder is what the summary says
        return None
    if design.kind != "sobol" or design.base_samples >= SOBOL_MIN_N:
        return None
    return (
        f"a Sobol design of N = {design.base_samples} base samples (fewer than {SOBOL_MIN_N}): its indices and "
        "their intervals are from too small a sample; the report flags them (docs/studies.md)"
    )


def _cmd_report(args) -> int:
    from ..studies.report import write_study_report

    notes: list[str] = []
    for p in write_study_report(Path(args.folder), Path(args.output) if args.output else None, notes=notes):
        print(f"wrote {p}")
    for line in notes:  # a partial report of a running study, flagged Sobol indices, no candidate scored
        print(f"note: {line}")
    return 0


def add_commands(sub) -> None:
    p = sub.add_parser("study", help="run a design study (grid, list, lhs, sobol, calibrate) on Dask")
    p.add_argument("study", help="the study file (TOML; docs/studies.md)")
    p.add_argument("-o", "--output", help="the study's folder (default results/studies/<name>); a rerun resumes")
    p.add_argument("--scheduler", help="a running Dask scheduler, e.g. tcp://host:8786 (default: a LocalCluster)")
    p.add_argument("--workers", type=int, help="LocalCluster: process workers (default: one per core)")
    p.add_argument("--report", action="store_true", help="write the report when done")
    p.add_argument("--retry-failed", action="store_true", help="run the failed runs of an earlier try again")
    p.add_argument(
        "--max-runs",
        type=int,
        default=MAX_RUNS,
        metavar="N",
        help=f"refuse a study of more runs than this (default {MAX_RUNS}: planning costs a few ms a run)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a scenario override for every run, e.g. --set robot.corner_leg_attachment='\"inner\"'",
    )
    p.set_defaults(func=_cmd_study)
    p = sub.add_parser("study-report", help="figures and summary of a study folder")
    p.add_argument("folder", help="a study's folder (what `study -o` wrote)")
    p.add_argument("-o", "--output", help="where the report goes (default: <folder>/report)")
    p.set_defaults(func=_cmd_report)
