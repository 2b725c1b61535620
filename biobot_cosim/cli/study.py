"""``biobot-cosim study`` and ``study-report``: design studies on a Dask cluster."""

from __future__ import annotations

import sys
from pathlib import Path

MAX_RUNS = 20_000  # = studies.runner.MAX_RUNS (not imported here: --help answers without the study code)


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
    if summary.calibration is not None:
        c = summary.calibration
        if c.best_objective == float("inf"):
            print(f"no candidate scored: {c.message}")
            return 1
        values = ", ".join(f"{k} = {v:.6g}" for k, v in c.best_values.items())
        print(f"best objective {c.best_objective:.4f} at {values}")
    if args.report:
        for p in write_study_report(summary.folder):
            print(f"wrote {p}")
    return 0 if summary.failed == 0 else 1


def _cmd_report(args) -> int:
    from ..studies.report import write_study_report

    for p in write_study_report(Path(args.folder), Path(args.output) if args.output else None):
        print(f"wrote {p}")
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
