"""``biobot-cosim run``, ``check``, ``report``, ``compile`` and ``scenario-reference``: scenario files
in, result folders out. Argument handling, progress and the batch's process pool.

A batch (``--jobs N``) stops cleanly on SIGINT (Ctrl-C) or SIGTERM, to the command or to its whole
process group: every running scenario stops at its next communication point and writes its
metadata (incomplete), queued ones do not start, one message says so, and the exit status is 130.
A second interrupt abandons the running scenarios at once.
"""

from __future__ import annotations

import os
import signal
import sys
import time
import warnings
from pathlib import Path

from ..errors import BiobotError, ScenarioError

INTERRUPTED = 130  # the shell's status of a command ended by SIGINT
_STOP = {"event": None, "signalled": False}  # in each worker of a batch: the batch is being interrupted


def _worker_signal(signum, frame) -> None:
    _STOP["signalled"] = True  # outside a run (between runs): just do not start another


def _init_worker(event) -> None:
    """A batch worker: a signal between runs must not raise inside the pool's machinery (the run itself
    installs its own handlers, which stop it at the next communication point)."""
    _STOP["event"] = event
    signal.signal(signal.SIGINT, _worker_signal)
    signal.signal(signal.SIGTERM, _worker_signal)


def _stopping() -> bool:
    event = _STOP["event"]
    return _STOP["signalled"] or (event is not None and event.is_set())


def _load_checked(path: str, overrides: list[str]):
    from ..api.runs import checked_scenario  # a file, or a packaged name (paper:VS)

    return checked_scenario(path, overrides)


class RunProgress:
    """A run's progress on stderr: a bar on a terminal; else a line every 10 simulated seconds at most."""

    def __init__(self, name: str, duration_s: float, position: int, quiet: bool = False):
        self.name, self.duration, self.quiet = name, duration_s, quiet
        self.tty = sys.stderr.isatty() and not quiet
        self._last = -1
        self.bar = None
        if self.tty:
            from tqdm import tqdm

            self.bar = tqdm(
                total=int(round(duration_s)), desc=name, unit="sim s", position=position, leave=True, file=sys.stderr
            )

    def __call__(self, t_s: float) -> None:
        seconds = int(t_s)
        if self.bar is not None:
            if seconds != self.bar.n:  # a refresh per simulated second at most
                self.bar.n = seconds
                self.bar.refresh()
        elif not self.quiet and seconds // 10 != self._last // 10 and seconds > 0:
            self._last = seconds
            print(f"{self.name}: {seconds}/{self.duration:g} s simulated", file=sys.stderr, flush=True)

    def close(self, complete: bool) -> None:
        if self.bar is not None:
            if complete:
                self.bar.n = self.bar.total
            self.bar.close()


def _run_one(
    sc,
    out_root: str,
    overwrite: bool,
    position: int,
    gui: bool = False,
    quiet: bool = False,
) -> tuple[str, str, bool]:
    """Run the checked scenario ``sc`` (checked once, by cmd_run, before any run starts)."""
    from ..api.runs import execute  # the path the Python API's run takes

    if _stopping():  # queued before the interrupt: do not start
        return sc.name, "not started (batch interrupted)", False
    out_dir = Path(out_root) / sc.name
    progress = RunProgress(sc.name, sc.simulation.duration_s, position, quiet)
    try:
        holder = "biobot-cosim run " + " ".join(sys.argv[2:])[:200]
        result = execute(sc, out_dir, overwrite=overwrite, progress=progress, gui=gui, holder=holder)
    except BiobotError as exc:
        progress.close(False)
        return sc.name, f"failed: {exc}", False
    progress.close(result.complete)
    note = result.metrics.get("window_note")
    # the run's own words (metadata.json's), not the API's label of an interrupt
    message = result.metadata["message"] + f" (wall {result.timings_s['wall_s']:.1f} s) -> {out_dir}"
    return sc.name, message + (f"\n  note: {note}" if note else ""), result.complete


MAX_JOBS_PER_CORE = 4  # more processes than this per core only share the cores (and take memory)


def batch_jobs(requested: int, n_scenarios: int) -> int:
    """How many scenarios a batch runs at once: ``--jobs``, at most one per scenario (silently) and at
    most MAX_JOBS_PER_CORE per CPU core of this machine (with a warning).

    Raises:
        BiobotError: ``--jobs`` below 1.
    """
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    limit = MAX_JOBS_PER_CORE * cores
    if requested < 1:
        raise BiobotError(
            f"--jobs {requested}: must be a whole number of at least 1 (one scenario at a time); more than "
            f"{limit} ({MAX_JOBS_PER_CORE} per CPU core here) run {limit} at a time"
        )
    jobs = min(requested, n_scenarios)
    if jobs > limit:
        warnings.warn(
            f"--jobs {requested}: more than {MAX_JOBS_PER_CORE} per CPU core ({cores} here); running {limit} at a time",
            stacklevel=2,
        )
        jobs = limit
    return jobs


def cmd_run(args) -> int:
    from ..results.store import output_dir_problem

    jobs = batch_jobs(args.jobs, len(args.scenarios))
    if args.gui:
        if jobs > 1:
            raise BiobotError("run --gui shows one run at a time: drop --jobs")
        from ..mechanics.bullet import gui_problem

        why = gui_problem()
        if why:
            raise BiobotError(
                f"run --gui: {why}; run without --gui and watch the film: biobot-cosim animate <result folder>"
            )
    problems, folders, checked = [], {}, {}
    for path in args.scenarios:  # validate everything, output folders included, before running anything
        try:
            sc = checked[path] = _load_checked(path, args.set)
        except ScenarioError as exc:
            problems += exc.problems
            continue
        out = Path(args.output) / sc.name
        if out in folders:
            problems.append(
                f"{path}: its results would go to {out}, as those of {folders[out]} (the same name "
                f"{sc.name!r}): give one of them another name"
            )
            continue
        folders[out] = path
        problem = output_dir_problem(out, args.overwrite)
        if problem:
            problems.append(problem)
    if problems:
        raise ScenarioError(problems)
    outcomes, interrupted = _run_batch(args, jobs, checked)
    status = 0
    for path in args.scenarios:
        name, message, complete = outcomes.get(path, (Path(path).stem, "not started (batch interrupted)", False))
        print(f"{name}: {message}")
        status |= 0 if complete else 1
    if interrupted:
        print(
            "interrupted: the running scenarios were stopped and saved (incomplete), the rest not started",
            file=sys.stderr,
        )
        return INTERRUPTED
    return status


def _run_batch(args, jobs: int, checked: dict) -> tuple[dict, bool]:
    """Run the scenarios, ``jobs`` at a time: (outcome by path, whether an interrupt came)."""
    outcomes: dict = {}
    if jobs == 1:
        try:
            for path in args.scenarios:
                outcomes[path] = _run_one(checked[path], args.output, args.overwrite, 0, args.gui, args.quiet)
                if "stopped by signal" in outcomes[path][1]:
                    return outcomes, True  # the run caught the signal: do not start the next
        except KeyboardInterrupt:  # between two runs
            return outcomes, True
        return outcomes, False
    import multiprocessing  # here: a run of one job at a time needs neither (about 20 ms of start-up)
    from concurrent.futures import CancelledError, ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool

    event = multiprocessing.get_context().Event()
    pool = ProcessPoolExecutor(max_workers=jobs, initializer=_init_worker, initargs=(event,))
    futures = {
        pool.submit(_run_one, checked[p], args.output, args.overwrite, i, False, args.quiet): p
        for i, p in enumerate(args.scenarios)
    }
    state = {"interrupts": 0}

    def on_signal(signum, frame):
        state["interrupts"] += 1
        event.set()
        for f in futures:
            f.cancel()
        workers = [p for p in list(getattr(pool, "_processes", {}).values()) if p.is_alive()]
        if state["interrupts"] == 1:  # stop the runs (also when only this process got the signal)
            print(
                "interrupting: the running scenarios stop at their next step and save; interrupt again to abandon them",
                file=sys.stderr,
                flush=True,
            )
            for proc in workers:
                os.kill(proc.pid, signal.SIGTERM)
        else:
            for proc in workers:
                os.kill(proc.pid, signal.SIGKILL)

    old = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        for f, path in futures.items():
            while True:
                try:
                    outcomes[path] = f.result(timeout=0.2)  # short waits: the handler runs between them
                    break
                except TimeoutError:
                    continue
                except CancelledError:
                    break
                except BrokenProcessPool:  # a worker died (killed, or a run ended its process: os._exit, a crash)
                    # and the pool stopped every run in flight with it: each says so, not only the one that died
                    outcomes[path] = (
                        Path(path).stem,
                        "abandoned: a worker process of the batch died (killed, or a run ended its process), which "
                        "stops every run then in flight; run this one again (--overwrite replaces its partial folder)",
                        False,
                    )
                    break
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        pool.shutdown(wait=state["interrupts"] < 2, cancel_futures=True)
        time.sleep(0)  # let the pool's threads finish their last words before the status is printed
    return outcomes, state["interrupts"] > 0


def cmd_check(args) -> int:
    """Every problem of every file, and (of several files) how many failed; exit 2 (bad input) if any."""
    failed = 0
    for path in args.scenarios:
        try:
            sc = _load_checked(path, args.set)
            print(f"{path}: OK ({sc.name}, hash {sc.hash})")
        except BiobotError as exc:
            failed += 1
            print(f"{path}: {len(getattr(exc, 'problems', [])) or 1} problem(s)")
            for p in getattr(exc, "problems", [str(exc)]):
                print(f"  - {p}")
    if len(args.scenarios) > 1:  # of one file, its own line says it all
        print(summary_line(failed, len(args.scenarios), "files", "failed", "OK"))
    return 2 if failed else 0


def summary_line(failed: int, total: int, things: str, bad: str, good: str) -> str:
    """The last line of a check of several things: "1 of 50 files failed" or "all 50 files OK"."""
    return f"{failed} of {total} {things} {bad}" if failed else f"all {total} {things} {good}"


def cmd_report(args) -> int:
    from ..errors import OutputError
    from ..paths import ensure_writable_file
    from ..results.report import check_result_folders, update_docs, write_report

    check_result_folders([Path(p) for p in args.results])  # everything checked before the work
    if args.docs:
        ensure_writable_file(args.docs, "--docs file")
    out = write_report([Path(p) for p in args.results], Path(args.output), films=args.films)
    for p in out:
        print(f"wrote {p}")
    if args.docs:
        table = Path(args.output) / f"{args.docs_table}.md"
        if not table.exists():
            raise OutputError(f"--docs-table {args.docs_table}: these runs have no {args.docs_table} table")
        update_docs(Path(args.docs), table, "biobot-cosim report " + " ".join(sys.argv[2:]))
        print(f"updated the {args.docs_table} table in {args.docs}")
    return 0


def cmd_reference(args) -> int:
    from ..cosim.schema import reference_markdown
    from ..paths import write_text_file

    text = reference_markdown()
    if args.output:
        if args.output.endswith(("/", "\\")) or Path(args.output).is_dir():
            from ..errors import OutputError

            raise OutputError(f"{args.output}: a folder; give the file to write, e.g. {Path(args.output) / 'keys.md'}")
        write_text_file(args.output, text, "reference file")  # missing folders made; checked first
        print(f"wrote {args.output}")
    else:
        print(text)
    return 0


def cmd_compile(args) -> int:
    """Compile the kernels (cosim.kernels): the AOT module, numba's cache, and the check."""
    from ..cosim.kernels import compile_kernels

    r = compile_kernels(force=args.force)
    used = sum(r["aot"].values())
    if r["unavailable"]:
        print(f"numba's cache ready ({r['seconds']:.1f} s); no AOT module: {r['unavailable']}")
        return 0 if r["complete"] else 1
    state = "built" if r["built"] else "up to date"
    print(
        f"compiled code ready in {r['folder']} ({state}, {r['seconds']:.1f} s): "
        f"{used} of {len(r['aot'])} kernels ahead of time" + ("" if r["numba_imported"] else ", a run imports no numba")
    )
    return 0 if r["complete"] and used == len(r["aot"]) else 1


def add_commands(sub) -> None:
    p = sub.add_parser("run", help="run scenario files")
    p.add_argument("scenarios", nargs="+", metavar="SCENARIO", help="scenario files (TOML; docs/scenario-reference.md)")
    p.add_argument(
        "-o", "--output", default="results", help="where the result folders go, one per scenario (default results)"
    )
    p.add_argument(
        "--jobs", type=int, default=1, help="scenarios run at once, each in its own process (1 up; default 1)"
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario key, e.g. --set simulation.duration_s=6",
    )
    p.add_argument("--overwrite", action="store_true", help="replace results already in the output folders")
    p.add_argument("--gui", action="store_true", help="watch the run live in PyBullet's window (needs a display)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bars or progress lines (the outcome still)")
    p.set_defaults(func=cmd_run)
    p = sub.add_parser("check", help="validate scenario files (and their FMUs) without running them")
    p.add_argument("scenarios", nargs="+", metavar="SCENARIO", help="scenario files (TOML)")
    p.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="override a scenario key, as for run"
    )
    p.set_defaults(func=cmd_check)
    p = sub.add_parser("report", help="comparison table and figures from result folders")
    p.add_argument("results", nargs="+", metavar="RESULT_DIR", help="runs' result folders (what run -o wrote)")
    p.add_argument("-o", "--output", default="results/report", help="the report's folder (default results/report)")
    p.add_argument("--docs", help="also put the comparison into this Markdown file (between its markers)")
    p.add_argument("--films", action="store_true", help="also a short film of each run (films/<run>.mp4)")
    p.add_argument(
        "--docs-table",
        choices=("comparison", "navigation"),
        default="comparison",
        help="which table --docs writes (navigation: runs with a target)",
    )
    p.set_defaults(func=cmd_report)
    p = sub.add_parser("compile", help="compile the kernels ahead of time and into numba's cache (make fmus does)")
    p.add_argument(
        "--force", action="store_true", help="rebuild the AOT module even if it was built from these sources"
    )
    p.set_defaults(func=cmd_compile)
    p = sub.add_parser("scenario-reference", help="the key reference of scenario files (Markdown)")
    p.add_argument("-o", "--output", help="write it to this file (default: print it)")
    p.set_defaults(func=cmd_reference)
