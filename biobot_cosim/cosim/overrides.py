"""Merging scenario tables and ``--set section.key=value`` overrides: a base file's tables merged key by
key with the file that extends it, the overrides parsed (values in TOML syntax) and applied, and each
problem blamed on the override that set its key."""

from __future__ import annotations

import copy
import re
import tomllib
from collections.abc import Mapping
from pathlib import Path

from ..errors import ScenarioError
from ..toml_text import toml_literal
from .scenario_files import _resolve_fmu_paths
from .scenario_validation import _key_of, _model_at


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
    both = first_overlap(out)
    if both:
        later, earlier = (list(changes)[k] for k in both)
        raise ScenarioError(f"{origin} {later!r}: sets what {origin} {earlier!r} sets too: give each key once")
    return out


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


def overlaps(a: str, b: str) -> bool:
    """Whether two scenario key paths set the same value (equal, or one a table holding the other)."""
    a, b = a.strip(), b.strip()
    return a == b or a.startswith(b + ".") or b.startswith(a + ".")


def override_leaves(item: str) -> list[str]:
    """The key paths ``section.key=value`` sets: its key, or each key of a table value
    (``controller={k_p=3.0}`` sets controller.k_p); the key as written where the value does not parse."""
    try:
        parts, value = _split_override(item)
        if isinstance(value, dict) and not value and _model_at(parts) is not None:
            return []  # an empty table for a section of the schema is merged: it sets nothing (simulation={})
        return _leaves(parts, value)
    except ValueError:
        return [item.split("=", 1)[0].strip()] if "=" in item else []


def first_overlap(items: list[str]) -> tuple[int, int] | None:
    """(i, j), j < i: the first override that sets a value an earlier one set (``controller.k_p=2`` and
    ``controller={k_p=3.0}``: which was meant?), or None."""
    seen: list[tuple[int, list[str]]] = []
    for i, item in enumerate(items):
        leaves = override_leaves(item)
        for j, earlier in seen:
            if any(overlaps(a, b) for a in leaves for b in earlier):
                return i, j
        seen.append((i, leaves))
    return None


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
        culprit = named = None
        for label, item, leaves in sets:
            if any(overlaps(leaf, key) for leaf in leaves):
                culprit = (label, item)
                # a rule of a whole section ("controller: sensors_m[0], ..."): the override its text names
                if any(
                    leaf.startswith(key + ".") and re.search(rf"\b{re.escape(leaf.rpartition('.')[2])}\b", problem)
                    for leaf in leaves
                ):
                    named = culprit
        culprit = named or culprit
        if culprit is None and key:  # a rule between two keys, named by the other ("gain_min: ... gain_max = x")
            section = key.rpartition(".")[0]
            for label, item, leaves in sets:
                if any(
                    leaf.rpartition(".")[0] == section and f" {leaf.rpartition('.')[2]} = " in problem
                    for leaf in leaves
                ):
                    culprit = (label, item)
        if culprit is None or not key or not problem.startswith(f"{where}: "):
            out.append(problem)
        else:
            out.append(f"{where}: {culprit[0]} {culprit[1]!r}: {problem.removeprefix(f'{where}: ')}")
    return out


def override_with_paths_from(item: str, folder: Path) -> str:
    """``section.key=value`` with the relative paths in it taken from ``folder`` (a study file's ``set``:
    its paths are the file's, as its scenarios' are), by the rule a scenario file's own keys follow
    (``_resolve_fmu_paths``: the controller's class or FMU, cell FMUs, grid files, in a table value or
    an event too). Any other item, or one that does not parse (its problem is said where it is
    applied), as it is."""
    try:
        parts, value = _split_override(item)
    except ValueError:
        return item
    data: dict = {}
    node = data
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    node[parts[-1]] = copy.deepcopy(value)
    _resolve_fmu_paths(data, folder)
    for p in parts[:-1]:
        data = data[p]
    new = data[parts[-1]]
    return item if new == value else f"{'.'.join(parts)}={toml_literal(new)}"
