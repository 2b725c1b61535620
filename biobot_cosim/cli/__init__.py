"""Command line: ``biobot-cosim <command>``. Parses arguments, prints and sets the exit status;
the work is in the layers below. Each command group has its module here, and each module imports
what it needs only when its command runs, so that ``--help`` answers at once.

Exit status: 0 done; 1 a run or check that did not succeed (a run stopped early or failed, an
FMU that misses the interface, tools that disagree); 2 bad input (a scenario, FMU or folder that
cannot be used), with ``error: ...`` on stderr; 130 interrupted (Ctrl-C), with ``interrupted: ...``.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import warnings

from ..cosim.overrides import first_overlap
from ..errors import BiobotError, ScenarioError
from . import film, fmu, interop, run, study, system

COMMAND_GROUPS = (fmu, run, film, study, interop, system)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="biobot-cosim",
        description="FMI co-simulation of cardiomyocyte-driven "
        "biohybrid microrobots: cell-model FMUs + PyBullet mechanics.",
    )
    from ..version import __version__

    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for group in COMMAND_GROUPS:
        group.add_commands(sub)
    return parser


def _warning_line(message, category, filename, lineno, line=None) -> str:
    return f"warning: {message}\n"


def main(argv: list[str] | None = None) -> int:
    warnings.formatwarning = _warning_line  # one line, without the source line it came from
    parser = build_parser()
    args = parser.parse_args(argv)
    old_term = _sigterm_as_interrupt()
    try:
        _refuse_a_key_set_twice(getattr(args, "set", None))
        output = getattr(args, "output", None)
        if isinstance(output, str) and not output.strip():  # "" is no path: it would be the working folder
            raise BiobotError(f"-o {output!r}: names no folder or file; give one, or leave -o out for the default")
        return int(args.func(args) or 0)
    except BiobotError as exc:
        problems = getattr(exc, "problems", None)
        if isinstance(exc, ScenarioError) and problems and len(problems) > 1:  # one error line per problem
            print("\n".join(f"error: {p}" for p in problems), file=sys.stderr)
        else:
            print(f"error: {exc}", file=sys.stderr)
        return exc.exit_status  # 2: bad input; 1: work that started did not finish (a failed run, a lost cluster)
    except (OSError, ValueError) as exc:  # a path no check caught (a name too long, a NUL byte): one line
        if isinstance(exc, ValueError) and "null byte" not in str(exc):
            raise
        import errno

        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        print(f"error: {where}{getattr(exc, 'strerror', None) or exc}", file=sys.stderr)
        bad_input = isinstance(exc, ValueError) or exc.errno in (
            errno.ENAMETOOLONG,
            errno.ENOENT,
            errno.ENOTDIR,
            errno.EISDIR,
            errno.EACCES,
            errno.EPERM,
        )
        return 2 if bad_input else 1
    except KeyboardInterrupt:  # a command without its own handling (run, study and animate have theirs)
        print(f"interrupted: {args.command} stopped", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the output went to `head` or similar, which stopped reading
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - Python flushes stdout at exit
        return 0
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)


def _refuse_a_key_set_twice(items: list[str] | None) -> None:
    """Two ``--set`` of one key on one command line (``controller.k_p=2`` and ``controller={k_p=3.0}`` too):
    refused (which was meant?), as a study's ``set`` refuses it; a later override of a file's key is what
    ``--set`` is for."""
    items = list(items or [])
    both = first_overlap(items)
    if both:
        later, earlier = (items[k] for k in both)
        raise BiobotError(f"--set {later!r}: sets what --set {earlier!r} sets on this command line: give each key once")


def _raise_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def _sigterm_as_interrupt():
    """SIGTERM stops a command as Ctrl-C does (each command cleans up on KeyboardInterrupt; a run and a
    batch install their own handlers while they run). The handler it replaced (None: not the main
    thread, where signals cannot be set)."""
    try:
        return signal.signal(signal.SIGTERM, _raise_interrupt)
    except ValueError:
        return None


def console_main() -> None:
    """The ``biobot-cosim`` command."""
    sys.exit(main())
