"""Scenario files: TOML, one per run, optionally extending a base file, read into a validated ``Scenario``.

Owns reading (UTF-8, with ``extends`` chains resolved against the file that names them) and the
``Scenario`` itself. The merging and the ``--set key=value`` overrides are ``overrides``', the
relative paths and digests of the files a scenario names ``scenario_files``', and the validation
against the schema that lists every problem with the file and key path ``scenario_validation``'s;
all of it before anything runs. It reads no FMU and runs nothing (``checks.check_cell_models``
checks the FMUs).
"""

from __future__ import annotations

import hashlib
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from ..cells.presets import PRESETS
from ..errors import ScenarioError
from ..fmi.build import fmu_file
from .overrides import _merge, apply_overrides, blame_overrides, override_strings
from .scenario_files import _resolve_fmu_paths, input_digests
from .scenario_validation import validate
from .schema import Event, ScenarioSettings, check_name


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
            # moved elsewhere keeps its hashes, and its studies resume. An absolute path in the text (a
            # study's set, whose relative paths are made absolute from its folder) is its file's digest
            for name, digest in sorted(self.inputs, key=lambda item: -len(item[0])):
                text = text.replace(name, f"<file {digest[:16]}>")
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
    def variability(self):
        return self.settings.variability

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

    def cell_parameters(self, side: str, joint: str | None = None, drawn: bool = True) -> dict[str, float]:
        """Preset, then cell.parameters, the arm's and the joint's parameters, later ones winning; with
        ``drawn`` (and ``[variability]`` on) times the drawn robot's multipliers."""
        cell = self.cell
        params = dict(PRESETS[self.preset_for(side, joint)])
        params.update(cell.parameters)
        params.update(cell.left_parameters if side == "L" else cell.right_parameters)
        own = self._joint(side, joint)
        params.update(own.parameters if own is not None else {})
        if drawn and joint is not None and self.settings.variability.active:  # the drawn robot's multipliers
            for name, m in self.variability_draw.cells.get(f"{side}_{joint}", {}).items():
                if name in params:
                    params[name] = params[name] * m
        return params

    @property
    def variability_draw(self):
        """The values ``[variability]`` draws for this scenario (``variability.draw``; the same every call)."""
        from .variability import draw_of

        cached = self.__dict__.get("_variability_draw")
        if cached is None:
            cached = draw_of(self.settings)
            object.__setattr__(self, "_variability_draw", cached)
        return cached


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
