"""``run`` and ``load_scenario``: a scenario (a file, a packaged name or a ``Scenario``) checked whole,
then run in this process, in memory or into a result folder. ``execute`` is the one path from a
checked scenario to a ``Result``; ``biobot-cosim run`` takes it too."""

from __future__ import annotations

import os
import sys
import threading
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path

from ..errors import OutputError
from .results import Result, in_memory

PACKAGED_PREFIXES = ("paper:", "packaged:")

# Runs in threads of one process take turns: a run changes process-wide state for moments (fmpy loads
# an FMU's library with the working folder changed, PyBullet connects with descriptors 1 and 2 at
# /dev/null), and the Python loop holds the GIL anyway; runs in parallel are processes (``study``,
# ``biobot-cosim run --jobs``). docs/errors.md, "One process, many users".
_RUN_LOCK = threading.RLock()


def scenario_file(reference: str | os.PathLike) -> Path:
    """The file of a scenario reference: ``paper:VS`` (one of the paper's four conditions, AS, VS, AG,
    VG), ``packaged:<path>`` (a scenario shipped with the package, e.g. ``packaged:hill_twitch.toml``)
    or a path, as given.

    Raises:
        ScenarioError: ``paper:`` with a name that is not one of the four.
    """
    if isinstance(reference, str) and not reference.strip():
        from ..errors import ScenarioError

        raise ScenarioError("an empty scenario name: give a scenario file or a packaged name ('paper:VS')")
    if isinstance(reference, str) and reference.startswith(PACKAGED_PREFIXES):
        from ..studies.study_file import scenario_path

        return scenario_path(reference, Path.cwd())
    return Path(reference).expanduser()  # "~/my.toml": the home folder's, as in a shell


def checked_scenario(reference: str | os.PathLike, overrides: list[str] | None = None):
    """A scenario that can run, from a file or packaged name and ``section.key=value`` overrides: read,
    validated and its cell models checked against their FMUs, every problem listed with the messages of
    ``biobot-cosim check`` (``checks.load_checked``).

    Raises:
        ScenarioError: every problem found.
    """
    from ..cosim.checks import load_checked

    return load_checked(scenario_file(reference), overrides)


def load_scenario(path: str | os.PathLike, set: Mapping[str, object] | None = None):  # set: the CLI's word
    """Read and check a scenario file (or a packaged name, ``"paper:VS"``) as ``biobot-cosim check`` does.

    Args:
        path: a scenario file (TOML; ``docs/scenario-reference.md``), ``paper:AS|VS|AG|VG`` or
            ``packaged:<path>``.
        set: key paths to values, applied as ``--set`` is: ``{"cell.parameters.T_ref": 12.0}``.

    Returns:
        The typed, immutable scenario (``biobot_cosim.Scenario``): its sections as attributes
        (``sc.simulation.duration_s``, ``sc.cell.preset``), ``sc.name``, ``sc.hash``, and ``sc.with_(...)``
        for an edited copy, validated again.

    Raises:
        ScenarioError: a missing or unreadable file, an unknown key, a wrong type, a value out of range,
            a cell model that does not fit its FMU: every problem, with the messages the CLI prints.
    """
    from ..cosim.overrides import override_strings
    from ..errors import ScenarioError
    from ..words import overrides_in_api_words

    if not isinstance(path, str | os.PathLike):
        raise TypeError(
            f"load_scenario: path must be a scenario file or a packaged name ('paper:VS'), not {type(path).__name__}"
        )
    changes = override_strings(set or {}, origin="set")
    try:
        return checked_scenario(path, changes)
    except ScenarioError as exc:  # the problems of set= named as the API's argument
        raise ScenarioError([overrides_in_api_words(p, changes) for p in exc.problems]) from None


def _prepare(scenario, set, duration_s):
    """The checked scenario a run takes, with ``set`` then ``duration_s`` applied."""
    from ..cosim.checks import check_cell_models
    from ..cosim.overrides import blame_overrides, override_strings
    from ..cosim.scenario import Scenario
    from ..errors import ScenarioError
    from ..words import overrides_in_api_words

    changes = override_strings(set or {}, origin="set")
    named = {}  # overrides the API takes under an argument of its own
    if duration_s is not None:
        import numbers

        if isinstance(duration_s, bool) or not isinstance(duration_s, numbers.Real):  # NumPy's too
            raise ScenarioError(f"run: duration_s must be a number of seconds, not {duration_s!r}")
        if not isinstance(duration_s, int | float):  # a NumPy number: its Python value (TOML has no NumPy)
            duration_s = float(duration_s)
        (extra,) = override_strings({"simulation.duration_s": duration_s})
        named[extra] = f"duration_s={duration_s!r}"
        changes.append(extra)
    if not isinstance(scenario, str | os.PathLike | Scenario):
        raise TypeError(
            f"run: scenario must be a file path, a packaged name ('paper:VS') or a Scenario, "
            f"not {type(scenario).__name__}"
        )
    try:
        if not isinstance(scenario, Scenario):
            return checked_scenario(scenario, changes)
        # the files read again (refused if they changed since: a controller file or an FMU edited after the
        # scenario was loaded would run under the old one's hash), then the changes
        sc = scenario.reread(changes)
        problems = check_cell_models(sc)
        if problems:
            raise ScenarioError(blame_overrides(problems, str(sc.path), list(sc.overrides)))
        return sc
    except ScenarioError as exc:  # the problems of set= and duration_s= named as the API's arguments
        raise ScenarioError([overrides_in_api_words(p, changes, named) for p in exc.problems]) from None


def _progress_callback(progress, duration_s: float):
    """(callable(t_s), close()) of ``run``'s ``progress``: None, True (a bar: tqdm.auto, a widget in
    Jupyter) or a callable(t_s, duration_s)."""
    if progress is None or progress is False:
        return None, lambda complete: None
    if progress is True:
        from tqdm.auto import tqdm

        bar = tqdm(total=round(duration_s, 6), unit="sim s", bar_format="{l_bar}{bar}| {n:.1f}/{total:g} s")

        def update(t_s: float) -> None:
            bar.n = round(t_s, 6)
            bar.refresh()

        def close(complete: bool) -> None:
            if complete:
                bar.n = bar.total
            bar.close()

        return update, close
    if not callable(progress):
        raise TypeError(f"run: progress must be None, True or a callable(t_s, duration_s), not {progress!r}")
    return (lambda t_s: progress(t_s, duration_s)), (lambda complete: None)


def execute(
    scenario,
    out_dir: str | os.PathLike | None = None,
    *,
    overwrite: bool = False,
    progress: Callable[[float], None] | None = None,
    gui: bool = False,
    holder: str = "",
    words: dict | None = None,
) -> Result:
    """Run a checked scenario in this process: the one path from a scenario to a ``Result`` (``run``
    and ``biobot-cosim run`` take it).

    Runs in threads of one process take turns (one at a time; a second waits for the first).
    In memory (``out_dir`` None) the recorded rows are kept; with a folder they stream to its
    ``timeseries.csv`` (bounded memory) and the result reads them back when asked. A stop request
    (SIGINT, SIGTERM, a KeyboardInterrupt in the loop) ends the run at its next communication point
    with what it computed; the FMU instances are closed however the run ends.

    Args:
        scenario: a checked ``Scenario`` (``checked_scenario``, ``load_scenario``).
        out_dir: the result folder, or None.
        overwrite: replace results already in ``out_dir``.
        progress: called with the simulated time [s] every 0.1 s of it.
        gui: show the run in PyBullet's window.
        holder: who holds the folder's lock (named to a second writer).
        words: how a folder's problem says to go on (``words.CLI_WORDS``, the default, or ``API_WORDS``).

    Raises:
        ScenarioError: the cell models do not fit their FMUs.
        FmuError: an FMU fails to instantiate or initialise.
        OutputError: the folder holds results (not ``overwrite``), is in use or cannot be written.
    """
    from ..cosim.orchestrator import CoSimulation

    dt = scenario.simulation.dt_comm_s
    on_step = (lambda k, n: progress(k * dt)) if progress is not None else None
    folder = Path(out_dir).expanduser().absolute() if out_dir is not None else None
    with _RUN_LOCK, CoSimulation(scenario, folder, on_step, gui=gui) as cs:
        outcome = cs.run(overwrite=overwrite, holder=holder, keep_rows=folder is None, words=words)
        metadata = cs.metadata(outcome)
    return in_memory(outcome, metadata, scenario)


def run(
    scenario,
    *,
    set: Mapping[str, object] | None = None,  # the CLI's word (shadows the builtin here)
    duration_s: float | None = None,
    output: str | os.PathLike | None = None,
    overwrite: bool = False,
    progress=None,
) -> Result:
    """Run a scenario in this process and return its ``Result``.

    Everything is checked before the run starts (nothing is created on a problem): the scenario with
    ``set`` and ``duration_s`` applied, its cell models against their FMUs, and the output folder.

    Args:
        scenario: a scenario file (``"my.toml"``), a packaged name (``"paper:VS"``: the paper's AS, VS,
            AG or VG; ``"packaged:hill_twitch.toml"``) or a ``Scenario`` (``load_scenario``, ``with_``).
        set: key paths to values, as ``--set key=value`` on the command line, with the same checks and
            messages: ``{"cell.parameters.T_ref": 12.0, "robot": {"E_Pa": 5e4}}``. Values are Python
            values (numbers, bools, strings, lists, dicts: tables), written as TOML for you.
        duration_s: the simulated time [s] (``simulation.duration_s``; after ``set``).
        output: None keeps the result in memory only (no folder); a path is the result folder to
            write (``timeseries.csv``, ``metrics.json``, ``metadata.json``: what ``load``,
            ``biobot-cosim report`` and ``animate`` read). Unlike ``biobot-cosim run -o``, it is the
            run's own folder, not a folder of result folders.
        overwrite: replace the results already in ``output``.
        progress: None (quiet), True (a progress bar; a widget in Jupyter) or a callable
            ``progress(t_s, duration_s)`` called every 0.1 s of simulated time.

    Returns:
        The run's ``Result``. A run interrupted (Ctrl-C; Jupyter's interrupt button, which sends
        SIGINT) stops at its next communication point and returns a partial result: ``complete`` is
        False, ``interrupted`` True and ``message`` says ``interrupted at t = ... s``; a warning says
        so too. Its FMU instances are closed, and a result folder is marked incomplete. (An interrupt
        before the first step, while the FMUs load, raises KeyboardInterrupt: nothing ran.) A run
        that fails (a non-finite torque, a stalled implicit step, a full disk) also returns, ``message``
        saying why, with a warning that its metrics cover only the time it ran; check ``complete``.

    Raises:
        ScenarioError: a missing or unreadable file, an unknown key, a wrong type or a value out of
            range (also in ``set``), a cell model that does not fit its FMU: every problem, with the
            messages the CLI prints (``<file>: --set 'key=value': key: ...``).
        OutputError: ``output`` holds results (and not ``overwrite``), is in use or cannot be written.
        FmuError: an FMU fails to instantiate or initialise.
    """
    from ..results.store import output_dir_problem
    from ..words import API_WORDS

    if output is not None and not isinstance(output, str | os.PathLike):
        raise TypeError(f"run: output must be None or a folder path, not {type(output).__name__}")
    if isinstance(output, str) and not output.strip():
        raise OutputError("output='': names no folder (None keeps the run in memory only)")
    if not isinstance(overwrite, bool):
        raise TypeError(f"run: overwrite must be True or False, not {overwrite!r}")
    sc = _prepare(scenario, set, duration_s)
    if output is not None:
        output = Path(output).expanduser()  # "~/runs/x" is the home folder's, as in a shell
        why = output_dir_problem(output, overwrite, API_WORDS)  # in the API's words: its arguments
        if why:
            raise OutputError(why)
    update, close = _progress_callback(progress, sc.simulation.duration_s)
    complete = False
    try:
        holder = f"biobot_cosim.run({sc.name!r}) in pid {os.getpid()}" + (
            f" ({Path(sys.argv[0]).name})" if sys.argv and sys.argv[0] else ""
        )
        result = execute(sc, output, overwrite=overwrite, progress=update, holder=holder, words=API_WORDS)
        complete = result.complete
    finally:
        close(complete)
    if not result.complete:  # interrupted or failed: its metrics cover only the time it ran
        warnings.warn(
            f"{sc.name}: {result.message}; the result is partial: its metrics cover the {result.t_end_s:g} s "
            f"of {sc.simulation.duration_s:g} s it ran",
            stacklevel=2,
        )
    return result
