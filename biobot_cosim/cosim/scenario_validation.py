"""Validation of a scenario's merged data against the schema: every problem (unknown key, wrong type,
out-of-range value, broken rule between keys) as one line naming the file and the key path, pruned and
validated again until only what is wrong is left; the rules a field's check cannot see (events, the
start pose, the recorded signals)."""

from __future__ import annotations

import copy
import math
import re
import typing
from fnmatch import fnmatchcase

import numpy as np
from pydantic import ValidationError

from ..environment import oxygen
from ..mechanics.robot import build_layout
from . import recorder
from .schema import Event, ScenarioSettings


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
    problems += _friction_law_problems(data, where)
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


def _friction_law_problems(data: dict, where: str) -> list[str]:
    """friction.eps_m_s regularises the coulomb law only: given with the paper's law, it would change
    nothing (the paper's law keeps v_reg_m_s and v_reg_lat_m_s, which the coulomb law ignores: a paper
    scenario switched to the coulomb law keeps them, docs/mechanics.md)."""
    friction = data.get("friction")
    if not isinstance(friction, dict) or "eps_m_s" not in friction or friction.get("law", "paper") != "paper":
        return []
    return [
        f'{where}: friction.eps_m_s: regularises the coulomb law only (friction.law = "coulomb"); the paper\'s '
        "law is regularised by friction.v_reg_m_s and friction.v_reg_lat_m_s"
    ]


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
