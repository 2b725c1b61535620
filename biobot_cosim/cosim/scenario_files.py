"""The files a scenario names (cell FMUs, grid files, a controller's code or FMU, and those its events
switch to): relative paths resolved against the file that sets them, and each file's SHA-256, which
the scenario's hash counts."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from ..controllers.python_class import helper_files_cached as controller_helper_files
from ..controllers.python_class import is_file_spec
from ..controllers.python_class import source_file as controller_source_file
from ..fmi.build import is_builtin
from .schema import ScenarioSettings

# keys whose values are FMU paths: a relative one is taken relative to the file that sets it
FMU_KEYS = ("fmu", "left_fmu", "right_fmu")


_DIGESTS: dict[tuple, str] = {}  # a file's SHA-256 by its identity and version (a study plans thousands)


def input_file_digest(path: str) -> str:
    """The SHA-256 of a file a scenario names, as its hash counts it ("missing" if there is none: the
    checks say so)."""
    try:
        st = os.stat(path)
    except OSError:
        return "missing"
    key = (path, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)
    if key not in _DIGESTS:
        try:
            with open(path, "rb") as fh:
                digest = hashlib.file_digest(fh, "sha256").hexdigest()
        except OSError:
            return "unreadable"
        if len(_DIGESTS) >= 256:
            del _DIGESTS[next(iter(_DIGESTS))]
        _DIGESTS[key] = digest
    return _DIGESTS[key]


def named_files(settings: ScenarioSettings) -> list[str]:
    """The files the settings name by path, in a fixed order: the cell FMUs (``builtin:`` names are the
    project's own, built from its sources), the grid file and the grid files events switch to."""
    cell = settings.cell
    refs = [cell.fmu, cell.left_fmu, cell.right_fmu]
    refs += [getattr(getattr(cell.joints, j), "fmu", None) for j in sorted(type(cell.joints).model_fields)]
    files = [r for r in refs if isinstance(r, str) and r and not is_builtin(r)]
    env = settings.environment
    if env.kind == "grid" and env.grid_file:
        files.append(env.grid_file)
    files += [ev.value for ev in settings.events if ev.set == "environment.grid_file" and isinstance(ev.value, str)]
    c = settings.controller
    # the user's controller code (a file, or an importable module's) or FMU, and any an event switches to
    named = [("python", c.python)] if c.law == "python" else [("fmu", c.fmu)] if c.law == "fmu" else []
    named += [(ev.set.split(".", 1)[1], ev.value) for ev in settings.events if ev.set in _CONTROLLER_FILE_KEYS]
    for key, value in named:
        file = _controller_file(key, value)
        if file:
            files.append(file)
            if key == "python" and file.endswith(".py"):  # and the helpers beside it that it imports
                files += controller_helper_files(file)
    return sorted(dict.fromkeys(str(f) for f in files))


_CONTROLLER_FILE_KEYS = ("controller.python", "controller.fmu")


def _controller_file(key: str, value) -> str | None:
    """The file ``controller.<key>`` = value names (python: the class's source; fmu: an FMU that is no
    project FMU), or None."""
    if not isinstance(value, str) or not value:
        return None
    if key == "python":
        return controller_source_file(value)
    return None if is_builtin(value) else value


def _resolved_controller_value(key: str, value, folder: Path):
    """``controller.<key>`` = value with a relative file taken from ``folder`` (python: 'file.py:Class';
    fmu: a path that is no project FMU); anything else as it is."""
    if not isinstance(value, str) or not value:
        return value
    if key == "fmu":
        return value if is_builtin(value) or Path(value).is_absolute() else str((folder / value).resolve())
    where, sep, name = value.rpartition(":")
    if sep and is_file_spec(where) and not Path(where).is_absolute():
        return f"{(folder / where).resolve()}:{name}"
    return value


def input_digests(settings: ScenarioSettings) -> tuple[tuple[str, str], ...]:
    """(file, SHA-256) of each file the settings name (``named_files``)."""
    return tuple((f, input_file_digest(f)) for f in named_files(settings))


def _resolve_fmu_paths(data: dict, folder: Path) -> None:
    """Make the relative FMU and grid-file paths set in ``data`` absolute, against ``folder``."""
    env = data.get("environment")
    if isinstance(env, dict) and isinstance(env.get("grid_file"), str) and env["grid_file"]:
        env["grid_file"] = str((folder / env["grid_file"]).resolve())
    for event in data.get("events") or []:
        is_grid = isinstance(event, dict) and event.get("set") == "environment.grid_file"
        if is_grid and isinstance(event.get("value"), str):
            event["value"] = str((folder / event["value"]).resolve())
        if isinstance(event, dict) and event.get("set") in _CONTROLLER_FILE_KEYS and "value" in event:
            event["value"] = _resolved_controller_value(event["set"].split(".", 1)[1], event["value"], folder)
    ctl = data.get("controller")
    if isinstance(ctl, dict):
        for key in ("fmu", "python"):
            if key in ctl:
                ctl[key] = _resolved_controller_value(key, ctl[key], folder)
    cell = data.get("cell")
    if not isinstance(cell, dict):
        return
    tables = (
        [cell] + [j for j in (cell.get("joints") or {}).values() if isinstance(j, dict)]
        if isinstance(cell.get("joints"), dict)
        else [cell]
    )
    for table in tables:
        for key in FMU_KEYS:
            value = table.get(key)
            if isinstance(value, str) and value and not is_builtin(value) and not Path(value).is_absolute():
                table[key] = str((folder / value).resolve())
