"""``biobot-cosim run``, ``check``, ``report`` and ``scenario-reference``: scenario files in,
result folders out. Argument handling, progress and the batch's process pool."""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
from concurrent.futures import CancelledError, ProcessPoolExecutor
from pathlib import Path

from ..errors import BiobotError, ScenarioError

_STOP_EVENT = None  # set in each worker of a parallel batch: the batch was interrupted


def _init_worker(event) -> None:
    global _STOP_EVENT
    _STOP_EVENT = event


def _load_checked(path: str, overrides: list[str]):
    from ..cosim.coupling import load_checked

    return load_checked(path, overrides)


def _run_one(path: str, out_root: str, overrides: list[str], overwrite: bool, position: int) -> tuple[str, str, bool]:
    from tqdm import tqdm

    from ..cosim.orchestrator import CoSimulation

    sc = _load_checked(path, overrides)
    if _STOP_EVENT is not None and _STOP_EVENT.is_set():  # queued before the interrupt: do not start
        return sc.name, "not started (batch interrupted)", False
    out_dir = Path(out_root) / sc.name
    bar = tqdm(
        total=int(round(sc.simulation.duration_s)),
        desc=sc.name,
        unit="sim s",
        position=position,
        leave=True,
        file=sys.stderr,
    )

    def progress(k, n):
        bar.n = int(k * sc.simulation.dt_comm_s)
        bar.refresh()

    with CoSimulation(sc, out_dir, progress) as cs:
        result = cs.run(overwrite=overwrite)
    bar.n = bar.total if result.complete else bar.n
    bar.close()
    return sc.name, result.message + f" (wall {result.timings_s['wall_s']:.1f} s) -> {out_dir}", result.complete


def cmd_run(args) -> int:
    from ..results.store import output_dir_problem

    problems = []
    for path in args.scenarios:  # validate everything, output folders included, before running anything
        try:
            sc = _load_checked(path, args.set)
        except ScenarioError as exc:
            problems += exc.problems
            continue
        problem = output_dir_problem(Path(args.output) / sc.name, args.overwrite)
        if problem:
            problems.append(problem)
    if problems:
        raise ScenarioError(problems)
    jobs = max(1, args.jobs)
    outcomes = _run_batch(args, jobs)
    status = 0
    for path in args.scenarios:
        name, message, complete = outcomes.get(path, (Path(path).stem, "not started (batch interrupted)", False))
        print(f"{name}: {message}")
        status |= 0 if complete else 1
    return status


def _run_batch(args, jobs: int) -> dict:
    """Run the scenarios, ``jobs`` at a time. SIGINT/SIGTERM stop every running scenario at its next
    communication point (each keeps its results) and start no new one."""
    outcomes: dict = {}
    stop = {"requested": False}
    if jobs == 1:
        for path in args.scenarios:
            outcomes[path] = _run_one(path, args.output, args.set, args.overwrite, 0)
            if "stopped by signal" in outcomes[path][1]:
                break  # the orchestrator caught the signal: do not start the next run
        return outcomes
    event = multiprocessing.get_context().Event()
    with ProcessPoolExecutor(max_workers=jobs, initializer=_init_worker, initargs=(event,)) as pool:
        futures = {
            pool.submit(_run_one, p, args.output, args.set, args.overwrite, i): p for i, p in enumerate(args.scenarios)
        }

        def forward(signum, frame):  # each worker stops its own run when it gets SIGTERM
            stop["requested"] = True
            event.set()
            for f in futures:
                f.cancel()
            for proc in list(getattr(pool, "_processes", {}).values()):
                if proc.is_alive():
                    os.kill(proc.pid, signal.SIGTERM)

        old = {sig: signal.signal(sig, forward) for sig in (signal.SIGINT, signal.SIGTERM)}
        try:
            for f, path in futures.items():
                try:
                    outcomes[path] = f.result()
                except CancelledError:
                    pass
        finally:
            for sig, handler in old.items():
                signal.signal(sig, handler)
    if stop["requested"]:
        print("interrupted: running scenarios were stopped and saved, the rest not started", file=sys.stderr)
    return outcomes


def cmd_check(args) -> int:
    status = 0
    for path in args.scenarios:
        try:
            sc = _load_checked(path, args.set)
            print(f"{path}: OK ({sc.name}, hash {sc.hash})")
        except BiobotError as exc:
            status = 1
            print(f"{path}: {len(getattr(exc, 'problems', [])) or 1} problem(s)")
            for p in getattr(exc, "problems", [str(exc)]):
                print(f"  - {p}")
    return status


def cmd_report(args) -> int:
    from ..results.report import write_report

    out = write_report([Path(p) for p in args.results], Path(args.output))
    for p in out:
        print(f"wrote {p}")
    return 0


def cmd_reference(args) -> int:
    from ..cosim.schema import reference_markdown

    text = reference_markdown()
    if args.output:
        Path(args.output).write_text(text)
        print(f"wrote {args.output}")
    else:
        print(text)
    return 0


def cmd_compile(args) -> int:
    """Run a 10 ms simulation: numba compiles the mechanics and the coupling kernels into the user's
    cache (biobot_cosim/compiled.py), or finds them there."""
    import time

    from ..cosim.coupling import load_checked
    from ..cosim.orchestrator import CoSimulation
    from ..paths import COMPILED_CACHE_DIR, PAPER_SCENARIOS

    t0 = time.perf_counter()
    with CoSimulation(load_checked(PAPER_SCENARIOS["VS"], ["simulation.duration_s=0.01"])) as cs:
        result = cs.run()
    print(f"compiled code ready in {COMPILED_CACHE_DIR} ({time.perf_counter() - t0:.1f} s)")
    return 0 if result.complete else 1


def add_commands(sub) -> None:
    p = sub.add_parser("run", help="run scenario files")
    p.add_argument("scenarios", nargs="+")
    p.add_argument("-o", "--output", default="results")
    p.add_argument("--jobs", type=int, default=1, help="scenarios run in parallel processes")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario key, e.g. --set simulation.duration_s=6",
    )
    p.add_argument("--overwrite", action="store_true", help="replace results already in the output folders")
    p.set_defaults(func=cmd_run)
    p = sub.add_parser("check", help="validate scenario files (and their FMUs) without running them")
    p.add_argument("scenarios", nargs="+")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.set_defaults(func=cmd_check)
    p = sub.add_parser("report", help="comparison table and figures from result folders")
    p.add_argument("results", nargs="+")
    p.add_argument("-o", "--output", default="results/report")
    p.set_defaults(func=cmd_report)
    p = sub.add_parser("compile", help="compile the numba kernels into the user's cache (the first run would)")
    p.set_defaults(func=cmd_compile)
    p = sub.add_parser("scenario-reference", help="the key reference of scenario files (Markdown)")
    p.add_argument("-o", "--output", help="write it to this file (default: print it)")
    p.set_defaults(func=cmd_reference)
