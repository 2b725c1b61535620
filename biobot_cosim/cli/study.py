"""``biobot-cosim study`` and ``study-report``: design studies on a Dask cluster."""

from __future__ import annotations

import signal
import sys
from pathlib import Path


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

    def terminate(signum, frame):  # SIGTERM like Ctrl-C: cancel, keep what finished
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, terminate)
    try:
        summary = run_study(
            args.study, args.output, args.scheduler, args.workers, on_client=on_client, overrides=args.set
        )
    except (StudyInterrupted, KeyboardInterrupt) as exc:
        print(str(exc) or "interrupted", file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, old)
    print(
        f"{summary.runs} runs: {summary.complete} complete, {summary.failed} failed, {summary.reused} from an "
        f"earlier run -> {summary.folder}"
    )
    if summary.calibration is not None:
        c = summary.calibration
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
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a scenario override for every run, e.g. --set robot.corner_leg_attachment='\"inner\"'",
    )
    p.set_defaults(func=_cmd_study)
    p = sub.add_parser("study-report", help="figures and summary of a study folder")
    p.add_argument("folder")
    p.add_argument("-o", "--output", help="default: <folder>/report")
    p.set_defaults(func=_cmd_report)
