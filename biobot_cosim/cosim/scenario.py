"""Scenario files: TOML, one per run, optionally extending a base file.

Owns reading (UTF-8, with ``extends`` chains resolved against the file that names them),
merging, ``--set key=value`` overrides, relative FMU paths (against the file that sets them;
an override's against the working folder), and validation against the schema that lists every
problem (unknown key, wrong type, out-of-range value, broken cross-key rule) with the file and
key path, before anything runs. It returns a validated ``Scenario``; it reads no FMU and runs
nothing (``checks.check_cell_models`` checks the FMUs).
"""

from __future__ import annotations

import copy
import hashlib
import math
import os
import re
import tomllib
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from fnmatch import fnmatchcase
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from ..cells.presets import PRESETS
from ..controllers.python_class import is_file_spec
from ..controllers.python_class import source_file as controller_source_file
from ..environment import oxygen
from ..errors import ScenarioError
from ..fmi.build import fmu_file, is_builtin
from ..mechanics.robot import build_layout
from ..toml_text import toml_literal  # noqa: F401 - re-exported: the scenario's override values
from . import recorder
from .schema import Event, ScenarioSettings, check_name

# keys whose values are FMU paths: a relative one is taken relative to the file that sets it
FMU_KEYS = ("fmu", "left_fmu", "right_fmu")


@dataclass(frozen=True)
class Scenario:
    """A validated scenario (immutable): what ``load`` (and ``biobot_cosim.load_scenario``) returns.

    Attributes:
        name: the run's name (its result folder's).
        path: the scenario file.
        settings: every key, defaults filled in (``cosim.schema.ScenarioSettings``); its sections are
            attributes here too: ``simulation``, ``robot``, ``friction``, ``cell``, ``environment``,
            ``controller``, ``output`` and ``events`` (``sc.simulation.duration_s``).
        sources: the files read (``extends`` bases first).
        text: their text and the overrides.
        overrides: the ``section.key=value`` overrides applied, in order.
        inputs: the files the settings name by path (cell FMUs, grid files), each with the SHA-256
            of its bytes when read ("missing" where there is none): ``hash`` (16 hex digits) is of
            ``text`` and these digests, so that a file replaced at the same path is another scenario
            (and the same files elsewhere, a checkout moved, the same one).

    ``with_`` returns an edited copy, validated again.
    """

    name: str
    path: Path
    settings: ScenarioSettings
    sources: tuple[Path, ...]
    text: str
    overrides: tuple[str, ...] = ()  # the ``section.key=value`` overrides applied to the file, in order
    inputs: tuple[tuple[str, str], ...] = ()  # (file, its SHA-256) of each file the settings name

    @property
    def hash(self) -> str:
        text = self.text
        if self.inputs:  # a scenario that names no file keeps the hash of its text alone
            # the files' bytes, not where they lie (the text says which key names which file): a checkout
            # moved elsewhere keeps its hashes, and its studies resume
            text += "\n# ---- inputs\n" + "\n".join(digest for _, digest in self.inputs)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def with_(self, changes: Mapping[str, object] | None = None, /, **keys) -> Scenario:
        """A new scenario: this one's file and overrides, then ``changes``, validated as ``--set`` is.

        Args:
            changes: key paths to values, e.g. ``{"cell.parameters.T_ref": 12.0}``; a value is any
                Python value TOML can hold (number, bool, string, list, dict: a table).
            **keys: more of the same, with ``__`` for the dots: ``with_(robot__E_Pa=5e4)``.

        Returns:
            The validated scenario; this one is left as it is (scenarios are immutable). The file is
            read again, so the new scenario's hash is the one ``biobot-cosim run FILE --set ...`` gives.

        Raises:
            ScenarioError: an unknown key, a wrong type or a value out of range, with the message
                ``--set`` gives (``<file>: --set 'key=value': key: ...``).
        """
        if changes is not None and not isinstance(changes, Mapping):
            raise ScenarioError(
                f"with_: a dict of key paths to values, e.g. {{'simulation.duration_s': 5.0}}, not "
                f"{type(changes).__name__}"
            )
        items = {**(changes or {}), **{k.replace("__", "."): v for k, v in keys.items()}}
        return self.reread(override_strings(items))

    def reread(self, overrides: list[str]) -> Scenario:
        """This scenario's file read again with its overrides and then ``overrides``; refused where the
        files no longer give this scenario (edited since it was read, or since a loaded result ran):
        an edit must not mix two inputs without a word.

        Raises:
            ScenarioError: the files changed (both hashes named) or cannot be read.
        """
        fresh = load(self.path, list(self.overrides))
        # a scenario rebuilt from a folder written before the hash covered the named files (no inputs):
        # its text is what it can be checked by
        old_record = not self.inputs and fresh.inputs and fresh.text == self.text
        if fresh.hash != self.hash and not old_record:
            raise ScenarioError(
                f"{self.path}: its files changed since this scenario was read (hash {self.hash}, now "
                f"{fresh.hash}): an edit of it would mix the two; read the file again (load_scenario)"
            )
        return load(self.path, [*self.overrides, *overrides]) if overrides else fresh

    # the sections, as attributes: scenario.simulation.dt_comm_s
    @property
    def simulation(self):
        return self.settings.simulation

    @property
    def robot(self):
        return self.settings.robot

    @property
    def friction(self):
        return self.settings.friction

    @property
    def cell(self):
        return self.settings.cell

    @property
    def environment(self):
        return self.settings.environment

    @property
    def controller(self):
        return self.settings.controller

    @property
    def output(self):
        return self.settings.output

    @property
    def events(self) -> list[Event]:
        return sorted(self.settings.events, key=lambda e: e.t_s)

    def _joint(self, side: str, joint: str | None):
        return getattr(self.cell.joints, f"{side}_{joint}") if joint else None

    def fmu_reference(self, side: str, joint: str | None = None) -> tuple[str, str]:
        """(the FMU reference, the key that set it) of arm ``side`` ("L"/"R") or one of its joints."""
        own = self._joint(side, joint)
        if own is not None and own.fmu:
            return own.fmu, f"cell.joints.{side}_{joint}.fmu"
        arm_key = "left_fmu" if side == "L" else "right_fmu"
        if getattr(self.cell, arm_key):
            return getattr(self.cell, arm_key), f"cell.{arm_key}"
        return self.cell.fmu, "cell.fmu"

    def fmu_path_for(self, side: str, joint: str | None = None) -> Path:
        """The FMU file of arm ``side`` or of one of its joints ("J1".."J4"): cell.joints.<side>_<joint>.fmu,
        else cell.left_fmu / cell.right_fmu, else cell.fmu; ``builtin:`` names are the project's built FMUs."""
        ref, _ = self.fmu_reference(side, joint)
        return fmu_file(ref)

    def preset_for(self, side: str, joint: str | None = None) -> str:
        own = self._joint(side, joint)
        return (
            (own.preset if own is not None else None)
            or (self.cell.left_preset if side == "L" else self.cell.right_preset)
            or self.cell.preset
        )

    def cell_parameters(self, side: str, joint: str | None = None) -> dict[str, float]:
        """Preset, then cell.parameters, the arm's and the joint's parameters, later ones winning."""
        cell = self.cell
        params = dict(PRESETS[self.preset_for(side, joint)])
        params.update(cell.parameters)
        params.update(cell.left_parameters if side == "L" else cell.right_parameters)
        own = self._joint(side, joint)
        params.update(own.parameters if own is not None else {})
        return params


def _merge(base: dict, over: dict, loc: tuple = ()) -> dict:
    """``over`` merged into ``base``: tables key by key, except that an empty free table (one that is
    not a section of the schema, e.g. ``cell.parameters = {}``) clears the base's (as swapping the cell
    model needs: the base's parameters would name variables the new FMU lacks)."""
    out = copy.deepcopy(base)
    for k, v in over.items():
        here = (*loc, k)
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            clear = not v and _model_at(here) is None and not _is_event_loc(here)
            out[k] = {} if clear else _merge(out[k], v, here)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _is_event_loc(loc: tuple) -> bool:
    return bool(loc) and loc[0] == "events"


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


def _read(path: Path, chain: tuple[Path, ...]) -> tuple[dict, list[Path], str]:
    from ..paths import path_name_problem

    why = path_name_problem(path) if not chain else None
    if why:
        raise ScenarioError(f"{path}: not a scenario file: {why}")
    try:
        path = path.resolve()
    except (RuntimeError, OSError, ValueError) as exc:  # a symlink loop (RuntimeError before Python 3.13)
        where = f"{chain[-1]}: extends: {path}" if chain else str(path)
        raise ScenarioError(f"{where}: cannot be read: {exc}") from None
    if path in chain:
        cycle = " -> ".join(str(p) for p in (*chain, path))
        raise ScenarioError(f"{path}: extends: cycle ({cycle})")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        if chain:  # a base: the file that extends it, and its key, are what to fix
            why = {FileNotFoundError: "no such file", IsADirectoryError: "a folder, not a scenario file"}.get(
                type(exc), exc.strerror
            )
            raise ScenarioError(f"{chain[-1]}: extends: {path}: {why}") from exc
        raise ScenarioError(f"{path}: cannot read the scenario file: {exc.strerror}") from exc
    try:
        text = raw.decode("utf-8").removeprefix("\ufeff")  # a byte-order mark (some Windows editors) is no key
    except UnicodeDecodeError as exc:
        raise ScenarioError(
            f"{path}: not a UTF-8 text file (byte {exc.start}: {raw[exc.start : exc.start + 1]!r})"
        ) from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: TOML syntax error: {exc}") from exc
    if not data and not chain:
        raise ScenarioError(f"{path}: the scenario file is empty (a run needs at least a name or an extends)")
    _resolve_fmu_paths(data, path.parent)
    sources = [path]
    if "extends" in data:
        ext = data.pop("extends")
        if not isinstance(ext, str):
            raise ScenarioError(f"{path}: extends: must be a file name (string), got {type(ext).__name__}")
        if not ext.strip():
            raise ScenarioError(f"{path}: extends: empty: name the base scenario file (relative to this one)")
        base, base_sources, base_text = _read(path.parent / ext, (*chain, path))
        data = _merge(base, data)  # the base's keys, then this file's
        sources = base_sources + sources
        text = base_text + "\n# ---- " + path.name + "\n" + text
    return data, sources, text


def _parse_value(text: str):
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text  # a bare word: a string


def override_strings(changes: Mapping[str, object], origin: str = "--set") -> list[str]:
    """``{"section.key": value}`` as the ``section.key=value`` strings ``--set`` takes (``toml_literal``).

    Raises:
        ScenarioError: a key that is not a string, or a value TOML cannot hold (every such, named).
    """
    if not isinstance(changes, Mapping):
        raise ScenarioError(
            f"set: a dict of key paths to values, e.g. {{'simulation.duration_s': 5.0}}, not {type(changes).__name__}"
        )
    out, problems = [], []
    for key, value in changes.items():
        if not isinstance(key, str):
            problems.append(f"{origin} {key!r}: a key path is a string, e.g. 'simulation.duration_s'")
            continue
        try:
            out.append(f"{key}={toml_literal(value)}")
        except TypeError as exc:
            problems.append(f"{origin} {key}: {exc}")
    if problems:
        raise ScenarioError(problems)
    return out


def overrides_in_api_words(text: str, items, named: Mapping[str, str] | None = None) -> str:
    """``text`` (a message that names overrides as ``--set 'key=value'``) in the Python API's words: each
    of ``items`` (``section.key=value``) as ``set['key']``, or as ``named[item]`` where the API took it
    under an argument of its own (``duration_s=5.0``). A longer item first: no partial replacement."""
    named = named or {}
    for item in sorted(items, key=len, reverse=True):
        api = named.get(item, f"set[{item.split('=', 1)[0].strip()!r}]")
        text = text.replace(f"--set {item!r}", api).replace(f"--set {item}", api)
    return text


def _split_override(item: str) -> tuple[list[str], object]:
    """(the key path, the value) of ``section.key=value``.

    Raises:
        ValueError: no ``=``, or an empty key or key part (``=5``, ``a..b``).
    """
    if "=" not in item:
        raise ValueError("expected section.key=value")
    key, value = item.split("=", 1)
    parts = [p.strip() for p in key.strip().split(".")]
    if parts == [""]:
        raise ValueError("no key before '=' (expected section.key=value)")
    if not all(parts):
        raise ValueError(f"the key {key.strip()!r} has an empty part (expected section.key=value)")
    return parts, _parse_value(value.strip())


def _leaves(parts: list[str], value) -> list[str]:
    """The key paths an override sets: its own, or (a table value) each key of the table."""
    if isinstance(value, dict) and value:
        return [leaf for k, v in value.items() for leaf in _leaves([*parts, str(k)], v)]
    return [".".join(parts)]


def apply_overrides(data: dict, overrides: list[str], origin: str = "--set") -> dict:
    """Apply ``section.key=value`` strings (values in TOML syntax; relative FMU paths against the
    working folder). A table value for a section of the schema is merged into it (``robot={E_Pa=5e4}``
    changes E_Pa and keeps the other robot keys); one for a free table, such as an FMU's parameters,
    replaces it (``cell.parameters={}`` clears them)."""
    data = copy.deepcopy(data)
    problems = []
    for item in overrides:
        try:
            parts, value = _split_override(item)
        except ValueError as exc:
            problems.append(f"{origin} {item!r}: {exc}")
            continue
        node = data
        for k, p in enumerate(parts[:-1]):
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                problems.append(f"{origin} {item!r}: {'.'.join(parts[: k + 1])} is not a section")
                break
        else:
            old = node.get(parts[-1])
            # a section of the schema (robot = {...}) is merged; a free table (cell.parameters = {}) replaced
            merge = isinstance(old, dict) and isinstance(value, dict) and _model_at(parts) is not None
            node[parts[-1]] = _merge(old, value, tuple(parts)) if merge else value
    if problems:
        raise ScenarioError(problems)
    _resolve_fmu_paths(data, Path.cwd())  # absolute paths from the files are left as they are
    return data


def blame_overrides(
    problems: list[str], where: str, overrides: list[str], origin: str = "--set", labels: list[str] | None = None
) -> list[str]:
    """Name the override in each problem that concerns a key it set (``<file>: --set 'x=1': x: ...``),
    the last such override where several did; other problems are left as they are. ``labels``: where
    each override comes from (default ``origin`` for all; a study names its file's keys)."""
    sets = []
    for i, item in enumerate(overrides):
        try:
            sets.append((labels[i] if labels else origin, item, _leaves(*_split_override(item))))
        except ValueError:
            continue
    out = []
    for problem in problems:
        key = _key_of(problem, where)
        culprit = None
        for label, item, leaves in sets:
            if any(leaf == key or leaf.startswith(key + ".") or key.startswith(leaf + ".") for leaf in leaves):
                culprit = (label, item)
        if culprit is None or not key or not problem.startswith(f"{where}: "):
            out.append(problem)
        else:
            out.append(f"{where}: {culprit[0]} {culprit[1]!r}: {problem.removeprefix(f'{where}: ')}")
    return out


# -- validation -----------------------------------------------------------------------------------
def _loc_text(loc) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (("." if out else "") + str(part))
    return out


def _model_at(loc, root=ScenarioSettings):
    """The schema model that holds the key at ``loc`` (None where the path leaves the models)."""
    model = root
    for part in loc:
        field = model.model_fields.get(part) if isinstance(part, str) else None
        if field is None:
            return None
        ann = field.annotation
        args = [a for a in typing.get_args(ann) if isinstance(a, type)] or [ann]
        model = next((a for a in args if isinstance(a, type) and hasattr(a, "model_fields")), None)
        if model is None:
            return None
    return model


_KINDS = {
    "float_type": "a number",
    "int_type": "a whole number",
    "bool_type": "true or false",
    "string_type": "a string",
    "dict_type": "a table",
    "list_type": "an array",
    "tuple_type": "an array",
    "int_from_float": "a whole number",
    "float_parsing": "a number",
    "model_type": "a table",
    "model_attributes_type": "a table",
}
_BOUNDS = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<", "less_than_equal": "<="}


def describe_problem(err: dict, where: str, prefix: tuple = (), root=ScenarioSettings) -> list[str]:
    """One pydantic error as this project's messages: ``file: section.key: what is wrong``."""
    loc = prefix + tuple(err["loc"])
    key, kind, value = _loc_text(loc), err["type"], err.get("input")
    if kind == "extra_forbidden":
        if loc[:2] == ("cell", "joints") and len(loc) == 3:
            from ..mechanics.robot import JOINT_IDS

            return [f"{where}: {key}: unknown joint (known: {', '.join(JOINT_IDS)})"]
        parent = _model_at(loc[:-1], root)
        known = ", ".join(sorted(parent.model_fields)) if parent is not None else ""
        what = "unknown section" if len(loc) == 1 and root is ScenarioSettings else "unknown key"
        return [f"{where}: {key}: {what}" + (f" (known: {known})" if known else "")]
    if kind in ("model_type", "model_attributes_type") and len(loc) == 1:
        return [f"{where}: {key}: must be a table"]
    if kind in _KINDS:
        return [f"{where}: {key}: expected {_KINDS[kind]}, got {value!r}"]
    if kind == "literal_error":
        return [f"{where}: {key}: {value!r} is not one of {err['ctx']['expected']}"]
    if kind in _BOUNDS:
        limit = next(iter(err["ctx"].values()))
        return [f"{where}: {key}: value {value!r} is out of range (must be {_BOUNDS[kind]} {limit:g})"]
    if kind == "finite_number":
        return [f"{where}: {key}: {value!r} is not finite"]
    if kind in ("too_short", "too_long"):
        return [f"{where}: {key}: needs {_expected_length(loc)} values, got {err['ctx'].get('actual_length')}"]
    if kind == "missing" and loc and isinstance(loc[-1], int):  # an array too short
        parent = _loc_text(loc[:-1])
        got = len(value) if isinstance(value, list | tuple) else "?"
        return [f"{where}: {parent}: needs {_expected_length(loc[:-1])} values, got {got}"]
    if kind == "missing":
        return [f"{where}: {key}: required"]
    if kind == "value_error":  # a rule of the schema: "key: why[; key: why]" (a model's) or "why" (a key's)
        text = str(err["ctx"]["error"]) if "ctx" in err else err["msg"]
        out = []
        for part in text.split("; "):
            if key and re.match(r"^[A-Za-z_][\w.\[\]]*: ", part):
                out.append(f"{where}: {key}.{part}")
            else:
                out.append(f"{where}: {key + ': ' if key else ''}{part}")
        return out
    return [f"{where}: {key}: {err['msg']} (got {value!r})"]


def _expected_length(loc) -> str:
    return {"joint_x_m": "4 (J1..J4)", "tau_sign": "4 (J1..J4)", "corner_leg_x_m": "2 (rear, front)"}.get(
        loc[-1] if loc else "", "more"
    )


def _prune(data, loc) -> bool:
    """Drop the value at ``loc`` (so that a second pass reports the problems it hid); whether it was there.
    An array element takes its whole array with it."""
    if any(isinstance(p, int) for p in loc):
        loc = loc[: next(i for i, p in enumerate(loc) if isinstance(p, int))]
    node = data
    for part in loc[:-1]:
        if not isinstance(node, dict) or not isinstance(node.get(part), dict):
            return False
        node = node[part]
    if isinstance(node, dict) and loc and loc[-1] in node:
        del node[loc[-1]]
        return True
    return False


def validate(data: dict, where: str) -> tuple[ScenarioSettings | None, list[str]]:
    """Check ``data`` against the schema; (settings, []) or (None, every problem found)."""
    data = copy.deepcopy(data)
    problems: list[str] = []
    events = data.get("events", [])
    if not isinstance(events, list):
        problems.append(f"{where}: events: must be an array of tables ([[events]])")
        events = []
    good_events = []
    for i, ev in enumerate(events):  # each on its own, so that every message keeps its index
        try:
            good_events.append(Event.model_validate(ev).model_dump())
        except ValidationError as exc:
            for err in exc.errors():
                problems += describe_problem(err, where, ("events", i))
    data["events"] = good_events
    settings = None
    reported: set[str] = set()
    for _ in range(20):  # validate; drop what failed; again, until only rules between keys are left
        try:
            settings = ScenarioSettings.model_validate(data)
            break
        except ValidationError as exc:
            pruned = False
            for err in exc.errors():
                found = describe_problem(err, where)
                # a rule between keys that names a key already reported (and dropped) says nothing new
                problems += [p for p in found if _key_of(p, where) not in reported]
                reported.update(_key_of(p, where) for p in found)
                pruned |= _prune(data, tuple(err["loc"]))
            if not pruned:
                break
    if settings is not None:
        problems += _signal_problems(settings, where)
        problems += _field_problems(settings, where)
    problems = list(dict.fromkeys(problems))
    return (settings if not problems else None), problems


def _key_of(problem: str, where: str) -> str:
    """The key path a problem names ("section.key" of "<file>: section.key[0]: ...")."""
    return problem.removeprefix(f"{where}: ").split(": ", 1)[0].split("[", 1)[0]


def _field_problems(settings: ScenarioSettings, where: str) -> list[str]:
    """A grid field's file must load (before anything runs): the scenario's own, and every one an
    event switches to."""
    return _start_field_problems(settings, where) + _event_field_problems(settings, where)


def _grid_of(env: oxygen.OxygenSettings) -> tuple:
    return (env.grid_file, env.grid_x_m, env.grid_y_m)


def _event_field_problems(settings: ScenarioSettings, where: str) -> list[str]:
    """The field after each environment event (in time order, as the run applies them) must be one
    that can be built: a grid's file loads and its values are finite (the legs' positions then are
    not known: their coverage is checked during the run)."""
    env = settings.environment
    built = {_grid_of(env)} if env.kind == "grid" else set()  # the start's: checked on its own
    problems = []
    for k, ev in sorted(enumerate(settings.events), key=lambda item: item[1].t_s):
        section, _, key = ev.set.partition(".")
        if section != "environment":
            continue
        env = type(env).model_validate({**env.model_dump(), key: ev.value})  # valid: the schema checked it
        if env.kind != "grid" or _grid_of(env) in built:
            continue
        built.add(_grid_of(env))
        try:
            oxygen.field_from(env)
        except ValueError as exc:
            problems.append(f"{where}: events[{k}]: at t = {ev.t_s} s, {ev.set} = {ev.value!r}: {exc}")
    return problems


def _start_field_problems(settings: ScenarioSettings, where: str) -> list[str]:
    """The field at the start: a grid's file loads and the grid covers the robot."""
    env = settings.environment
    if env.kind != "grid":
        return []
    try:
        field = oxygen.field_from(env)
    except ValueError as exc:
        return [f"{where}: environment.grid_file: {exc}"]
    # the grid must cover the robot where it starts (the corners of its outline, rod midpoint at 0)
    h = math.radians(settings.simulation.start_heading_deg)
    half_l, half_w = 0.5 * settings.robot.arm_length_m, 0.5 * settings.robot.arm_spacing_m
    forward, left = np.array([math.cos(h), math.sin(h)]), np.array([-math.sin(h), math.cos(h)])
    corners = [a * half_l * forward + b * half_w * left for a in (-1, 1) for b in (-1, 1)]
    try:
        field.value(np.array(corners))
    except oxygen.OutsideFieldError as exc:
        return [f"{where}: environment.grid_x_m: the grid does not cover the robot's start: {exc}"]
    return []


def _signal_problems(settings: ScenarioSettings, where: str) -> list[str]:
    names = recorder.signal_names(build_layout(settings.robot))
    out = []
    for k, pattern in enumerate(settings.output.signals):
        if not any(fnmatchcase(c, pattern) for c in names):
            out.append(
                f"{where}: output.signals[{k}]: {pattern!r} matches no signal (e.g. rod_x_m, L_J1_tau_Nm, "
                f"L_corner_front_Fn_N; patterns like 'L_J*_tau_Nm')"
            )
    return out


def _is_study_text(path: Path) -> bool:
    """Whether the TOML file at ``path`` has a study's top-level ``design`` and ``scenarios``."""
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, ValueError):
        return False
    return "design" in data and "scenarios" in data


def load(path: str | Path, overrides: list[str] | None = None, labels: list[str] | None = None) -> Scenario:
    """Read, merge, override and validate a scenario; ``ScenarioError`` lists every problem.
    ``labels``: where each override comes from, to name in its problems (default ``--set``)."""
    path = Path(path)
    where = str(path)
    data, sources, text = _read(path, ())
    if overrides:
        try:
            data = apply_overrides(data, overrides)
        except ScenarioError as exc:
            raise ScenarioError([f"{where}: {p}" for p in exc.problems]) from None
        text += "\n# ---- --set\n" + "\n".join(overrides)
    unknown = [k for k in data if k not in ScenarioSettings.model_fields]
    problems = [
        f"{where}: {k}: unknown section (known: {', '.join(sorted(ScenarioSettings.model_fields))})" for k in unknown
    ]
    if {"design", "scenarios"} <= set(unknown):
        study_files = [s for s in sources if _is_study_text(s)]
        if study_files and study_files[0].resolve() != path.resolve():  # it extends one
            problems = [
                f"{where}: extends {study_files[0]}, a study file (it has [design] and scenarios): a scenario "
                "cannot extend a study; a study names its base scenarios in its `scenarios` list"
            ]
        else:
            problems = [
                f"{where}: this is a study file (it has [design] and scenarios): run it with `biobot-cosim study`"
            ]
    for k in unknown:
        del data[k]
    settings, more = validate(data, where)
    problems += more
    name = data.get("name", path.stem)
    why = check_name(name) if isinstance(name, str) or "name" not in data else None
    if why:
        origin = "name" if "name" in data else f'name (from the file name {path.name!r}; set name = "...")'
        problems.append(f"{where}: {origin}: {why}")
    if problems:
        raise ScenarioError(list(dict.fromkeys(blame_overrides(problems, where, overrides or [], labels=labels))))
    return Scenario(
        name, path.resolve(), settings, tuple(sources), text, tuple(overrides or ()), input_digests(settings)
    )
