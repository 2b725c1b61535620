"""The checks of a scenario's cell models before a run: each joint's FMU there and meeting the cell-model
interface, every parameter a variable of its FMU and of its type, the presets' keys, and each FMU
initialised with its parameters as the run will (what the FMU itself refuses, named by the key that
set it). Every problem is listed, once (a problem of both arms is one line). ``load_checked`` is a
scenario read and checked; ``check_cell_models`` the check alone, found once a process per scenario and
FMU file versions. The coupling during a run is ``cosim.coupling``.
"""

from __future__ import annotations

import hashlib
import re
import warnings
from pathlib import Path

from ..cells.interface import bind
from ..cells.presets import PRESETS
from ..controllers import make_controller
from ..errors import FmuError, ScenarioError, SimulationError
from ..fmi.build import fmu_file
from ..fmi.description import load_model_description
from ..fmi.value_access import REAL_TYPES, start_value_problem
from ..mechanics.robot import JOINT_NAMES, SIDES
from .coupling import ARM_KEYS, PACE_ROLES, absent_preset_keys, open_joint
from .overrides import blame_overrides
from .scenario import Scenario, load


def _fmu_or_problem(scenario: Scenario, side: str, joint: str) -> tuple[Path | None, str, str | None]:
    ref, key = scenario.fmu_reference(side, joint)
    try:
        path = scenario.fmu_path_for(side, joint)
    except FmuError as exc:
        return None, key, str(exc)
    if not path.exists():
        hint = (
            "run `biobot-cosim fmu build` (or `make fmus`) to build the project's FMUs"
            if ref.startswith("builtin:")
            else "check the path (relative paths are taken from the scenario file that sets them, or, in an "
            "override, from the working folder)"
        )
        return None, key, f"FMU not found: {path}; {hint}"
    return path, key, None


_CHECKED: dict[tuple, list[str]] = {}  # check_cell_models' findings, by scenario and FMU file versions


def check_cell_models(scenario: Scenario) -> list[str]:
    """Every problem of the scenario's cell models: FMUs that are missing or miss the interface,
    parameters an FMU lacks, presets that set what an FMU lacks. Empty: the cells can run.

    Found once a process for a scenario (its file and its settings as they are now) and the versions
    of its FMU files (inode, size, modification and change times): ``run`` checks before it reports,
    and the run checks again (about 15 ms, two FMU instances initialised)."""
    versions = []
    for side in SIDES:
        for joint in JOINT_NAMES:
            fmu = _fmu_or_problem(scenario, side, joint)[0]
            st = fmu.stat() if fmu is not None else None
            versions.append((str(fmu), st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns) if st else None)
    settings = hashlib.sha256(scenario.settings.model_dump_json().encode()).digest()
    key = (str(scenario.path), settings, tuple(versions))
    if key not in _CHECKED:
        if len(_CHECKED) >= 64:  # a study plans thousands of scenarios: keep the latest few
            del _CHECKED[next(iter(_CHECKED))]
        _CHECKED[key] = _cell_model_problems(scenario)
        for note in _controller_notes(scenario):
            warnings.warn(note, stacklevel=1)
    return (
        list(_CHECKED[key])
        + controller_problems(scenario)
        + event_controller_problems(scenario)
        + variability_problems(scenario)
    )


def _controller_notes(scenario: Scenario) -> list[str]:
    """What is allowed but does nothing: a controller enabled at or after the run's end steers no step, where
    the scenario gives that time (the default 1 s under a short run is the default's: no word)."""
    c, end_s = scenario.settings.controller, scenario.settings.simulation.duration_s
    if (
        "t_enable_s" in c.model_fields_set
        and c.enabled
        and c.t_enable_s >= end_s
        and not any(ev.set == "controller.t_enable_s" for ev in scenario.settings.events)
    ):
        what = (
            "after the end of the run (simulation.duration_s = {end:g} s): the controller is never called (both "
            "commands stay 1)"
            if c.t_enable_s > end_s
            else "the end of the run: the controller is called once, for the last row, and steers no step"
        )
        return [f"{scenario.path}: controller.t_enable_s: {c.t_enable_s:g} s is {what.format(end=end_s)}"]
    return []


def variability_problems(scenario: Scenario) -> list[str]:
    """What ``[variability]`` draws that a joint's cell FMU cannot take: a cell parameter that neither the
    joint's parameters set (the preset's or the scenario's) nor its FMU has, a period spread on an FMU
    without a ``T_period``, a beat jitter on one without the stimulus inputs (the master's pacer fires the
    jittered beats)."""
    v = scenario.settings.variability
    if not v.active:
        return []
    drawn = scenario.variability_draw
    # what is drawn of the cells, by the key that names it: the scenario's own names must reach every joint;
    # a default one (T_ref, ...) that a joint's FMU lacks is not varied there
    named = {}
    if drawn.cells:
        c = v.cells
        named = {f"cells.sigma.{n}": n for n in c.sigma if c.sigma[n] > 0}
        for joint, values in (c.multipliers or {}).items():
            named.update({f"cells.multipliers.{joint}.{n}": n for n in values})
    problems = []
    unset: dict[tuple, list[str]] = {}  # (key, parameter, FMU, a variable of it) -> the joints it does not reach
    b = v.beats
    period_key = "period_multiplier" if b.period_multiplier is not None else "period_sigma"
    jitter_key = "jitter_seed" if b.jitter_seed is not None else "jitter_sd"
    seen: dict = {}  # FMU -> (binding, what it misses, its variables' names, the real parameters)
    for side in SIDES:
        for joint in JOINT_NAMES:
            fmu, _, missing = _fmu_or_problem(scenario, side, joint)
            if missing:
                continue  # named by the cell-model check
            if fmu not in seen:  # the joints share their FMUs: each read once
                binding, unbound = bind(fmu, scenario.cell.mapping, scenario.cell.torque_from_tension)
                variables = load_model_description(fmu).modelVariables
                # what a multiplier can scale: a real parameter (not an output, a state or an input)
                scalable = {v.name for v in variables if v.causality == "parameter" and v.type in REAL_TYPES}
                seen[fmu] = (binding, unbound, {v.name for v in variables}, scalable)
            binding, unbound, names, scalable = seen[fmu]
            if unbound:
                continue
            given = scenario.cell_parameters(side, joint, drawn=False)
            for where, name in named.items():
                if name not in given and name not in scalable:
                    unset.setdefault((where, name, fmu.name, name in names), []).append(f"{side}_{joint}")
            if drawn.period_multiplier is not None and not (binding.name("T_period") or "T_period" in names):
                fix = "set period_sigma = 0" if period_key == "period_sigma" else "leave period_multiplier out"
                problems.append(
                    f"{scenario.path}: variability.beats.{period_key}: the cell FMU {fmu.name} has no "
                    f"T_period (a free-running model keeps its own rate): {fix}"
                )
            lacks = [r for r in PACE_ROLES if not binding.name(r)]
            if drawn.jitter_seed is not None and lacks and not scenario.controller.pacing:
                problems.append(
                    f"{scenario.path}: variability.beats.{jitter_key}: the cell FMU {fmu.name} has no "
                    f"{', '.join(lacks)} (the stimulus inputs the master's pacer fires the jittered beats "
                    "through): "
                    + ("set jitter_sd = 0 and drift_sd = 0" if jitter_key == "jitter_sd" else "leave jitter_seed out")
                )
    for (where, name, fmu_name, is_variable), joints in unset.items():
        what = "is not a real parameter of" if is_variable else "is no variable of"
        problems.append(
            f"{scenario.path}: variability.{where}: {name!r} {what} the cell FMU {fmu_name}, and the cell "
            f"parameters of {', '.join(joints)} do not set it: a multiplier scales a real parameter"
        )
    return list(dict.fromkeys(problems))  # one line for each, not one per joint of an FMU that lacks it


def controller_problems(scenario: Scenario) -> list[str]:
    """A user's controller class that does not load or cannot be made with its parameters, or a controller
    FMU that misses the interface (named by its key, before any work); the built-in laws need no check."""
    c = scenario.settings.controller
    if c.law not in ("python", "fmu"):
        return []
    if c.law == "python":  # made as a run makes it, its reset(info) called: a reset that raises is refused here
        from ..controllers.python_class import signals_held
        from .robot_parts import steering_and_events

        try:
            with signals_held():  # a KeyboardInterrupt the class raises is its error, not a Ctrl-C
                steering, _ = steering_and_events(scenario.settings)
        except ScenarioError as exc:
            return [f"{scenario.path}: {p}" for p in exc.problems]
        except SimulationError as exc:
            return [f"{scenario.path}: controller.python: {str(exc).split(' (t = ')[0]}"]
        steering.close()
        return []
    try:
        law = make_controller(c, scenario.environment.O2_ref)
    except ScenarioError as exc:
        return [f"{scenario.path}: {p}" for p in exc.problems]
    except FmuError as exc:  # a builtin: name of no project FMU
        return [f"{scenario.path}: controller.fmu: {exc}"]
    why = law.initialisation_problem()  # the parameters it refuses (k_p = -5), before the run's first call
    if why:
        return [f"{scenario.path}: controller.parameters: the FMU {c.fmu} does not initialise with them: {why}"]
    return []


def event_controller_problems(scenario: Scenario) -> list[str]:
    """Every event that switches to a controller class or FMU that does not load, named by its index and
    time, before any work (as the start's controller is)."""
    from ..controllers.fmu import controller_fmu_problems
    from ..controllers.python_class import load_class

    problems = []
    n_sensors = len(scenario.settings.controller.sensors_m)
    for k, ev in enumerate(scenario.settings.events):
        at = f"{scenario.path}: events[{k}]: at t = {ev.t_s:g} s, {ev.set} = {ev.value!r}"
        if ev.set == "controller.python" and isinstance(ev.value, str) and ev.value:
            try:
                load_class(ev.value)
            except ScenarioError as exc:
                problems += [f"{at}: {p.removeprefix('controller.python: ')}" for p in exc.problems]
        elif ev.set == "controller.fmu" and isinstance(ev.value, str) and ev.value:
            try:
                problems += [f"{at}: {p}" for p in controller_fmu_problems(fmu_file(ev.value), n_sensors)]
            except FmuError as exc:
                problems.append(f"{at}: {exc}")
    return problems + _event_parameter_problems(scenario)


def _event_parameter_problems(scenario: Scenario) -> list[str]:
    """An event that sets ``controller.parameters`` or ``sensors_m`` (or switches the law to a class or an
    FMU) with values the controller cannot be made with (an FMU's inputs for the sensors), as the start's
    are checked: the controller as the events leave it, made."""
    from pydantic import ValidationError

    c = scenario.settings.controller
    problems = []
    for k, ev in sorted(enumerate(scenario.settings.events), key=lambda item: item[1].t_s):
        section, _, key = ev.set.partition(".")
        if section != "controller" or key == "pacing":
            continue
        try:
            c = type(c).model_validate({**c.model_dump(), key: ev.value})
        except ValidationError:
            continue  # the schema refused it already
        if key not in ("parameters", "law", "sensors_m") or c.law not in ("python", "fmu"):
            continue
        at = f"{scenario.path}: events[{k}]: at t = {ev.t_s:g} s, {ev.set} = {ev.value!r}"
        try:
            law = make_controller(c, scenario.environment.O2_ref)
        except (ScenarioError, FmuError) as exc:
            problems += [f"{at}: {p}" for p in getattr(exc, "problems", None) or [str(exc)]]
            continue
        close = getattr(law, "close", None)
        if callable(close):
            close()
    return problems


def _cell_model_problems(scenario: Scenario) -> list[str]:
    where, cell = str(scenario.path), scenario.cell
    problems: list[str] = []
    checked: dict[Path, tuple] = {}  # FMU -> (binding, problems)
    notes: list[str] = []
    for side in SIDES:
        for joint in JOINT_NAMES:
            jid = f"{side}_{joint}"
            fmu, key, missing = _fmu_or_problem(scenario, side, joint)
            if missing:
                problems.append(f"{where}: {key}: {missing}")
                continue
            if fmu not in checked:
                checked[fmu] = bind(fmu, cell.mapping, cell.torque_from_tension)
                problems += [f"{where}: {key} ({fmu}): {p}" for p in checked[fmu][1]]
            binding, missed = checked[fmu]
            if missed:
                continue
            if scenario.controller.pacing:
                lacks = [r for r in PACE_ROLES if not binding.name(r)]
                if lacks:
                    problems.append(
                        f"{where}: controller.pacing: {key} ({fmu.name}) has no {', '.join(lacks)} (the stimulus "
                        "inputs of the cell-model interface): a cell FMU built before them, or an imported model "
                        "that is not paced, beats only on its own clock (rebuild it, or set controller.pacing = false)"
                    )
                    continue
                period = scenario.cell_parameters(side, joint).get("T_period")
                lo, hi = scenario.controller.period_min_s, scenario.controller.period_max_s
                if isinstance(period, int | float) and not lo <= period <= hi:
                    problems.append(
                        f"{where}: {_key_setting(scenario, side, joint, 'T_period')}: T_period = {period:g} s is "
                        f"outside [controller.period_min_s = {lo:g}, period_max_s = {hi:g}], the periods the "
                        "pacer beats at (widen that range, or set the cells' period inside it)"
                    )
            variables = {v.name: v for v in load_model_description(fmu).modelVariables}
            names = set(variables)
            own = getattr(cell.joints, jid)
            sources = [
                ("parameters", cell.parameters, f"arm {side}"),
                (f"{ARM_KEYS[side]}_parameters", getattr(cell, f"{ARM_KEYS[side]}_parameters"), f"arm {side}"),
                (f"joints.{jid}.parameters", own.parameters if own else {}, f"joint {jid}"),
            ]
            for source, given, whose in sources:
                problems += [
                    f"{where}: cell.{source}.{name}: the FMU {fmu.name} has no variable {name!r} ({whose})"
                    for name in given
                    if name not in names
                ]
                problems += [
                    f"{where}: cell.{source}.{name}: {why} ({whose})"
                    for name, value in given.items()
                    if name in names and (why := value_type_problem(variables[name], value, fmu.name))
                ]
            preset = scenario.preset_for(side, joint)
            absent = absent_preset_keys(scenario, side, joint)
            if not any(name in names for name in PRESETS[preset]):  # a preset for another kind of model
                problems += [
                    f"{where}: cell.preset: {preset!r} sets {name!r}, which {fmu.name} does not have "
                    '(use preset = "none")'
                    for name in absent
                ]
            elif absent:  # an imported model lacks the prescribed transient's keys: noted, not applied
                notes.append(
                    f"{where}: cell.preset {preset!r} sets {', '.join(absent)}, which {fmu.name} does not have: "
                    "not applied (its own values hold)"
                )
    for note in dict.fromkeys(notes):  # one line for all joints that share it
        warnings.warn(note, stacklevel=1)  # one place: said once per process as well
    problems = list(dict.fromkeys(problems))  # a shared parameter missing in one FMU: said once
    return merge_arms(problems or _initialisation_problems(scenario))  # a problem of both arms: one line


def value_type_problem(variable, value, fmu_name: str) -> str | None:
    """Why ``value`` cannot be the start value of the FMU's ``variable`` (None: it can), as
    ``start_value_problem`` says, with the value and the variable named."""
    why = start_value_problem(variable.type, value)
    if why is None:
        return None
    shown = "true" if value is True else "false" if value is False else repr(value)
    return f"{why}, got {shown} ({variable.name} is a {variable.type} variable of {fmu_name})"


def _key_setting(scenario: Scenario, side: str, joint: str, name: str) -> str:
    """The scenario key that gives joint ``side_joint`` its parameter ``name``."""
    cell, jid = scenario.cell, f"{side}_{joint}"
    own = getattr(cell.joints, jid)
    if own is not None and name in own.parameters:
        return f"cell.joints.{jid}.parameters.{name}"
    arm = f"{ARM_KEYS[side]}_parameters"
    if name in getattr(cell, arm):
        return f"cell.{arm}.{name}"
    if name in cell.parameters:
        return f"cell.parameters.{name}"
    if name in PRESETS[scenario.preset_for(side, joint)]:
        return f"cell.preset ({scenario.preset_for(side, joint)!r} sets {name})"
    return f"cell (the FMU's {name})"


def _initialisation_problems(scenario: Scenario) -> list[str]:
    """Every joint's FMU instantiated and initialised with its parameters, as a run would: what the FMU
    itself refuses (its parameter checks), named by the scenario key that set the value."""
    where, problems = str(scenario.path), []
    seen: set = set()
    for side in SIDES:
        for i, joint in enumerate(JOINT_NAMES):
            fmu = scenario.fmu_path_for(side, joint)
            key = (fmu, tuple(sorted(scenario.cell_parameters(side, joint).items())))
            if key in seen:  # the same FMU with the same parameters: the same answer
                continue
            seen.add(key)
            binding, _ = bind(fmu, scenario.cell.mapping, scenario.cell.torque_from_tension)
            try:
                open_joint(scenario, side, i, binding).fmu.close()
            except FmuError as exc:
                bad = re.findall(r"invalid parameter (\w+) = ([^:]+): ([^\n]+)", str(exc))
                if bad:
                    problems += [
                        f"{where}: {_key_setting(scenario, side, joint, n)}: {n} = {v} is refused by "
                        f"{fmu.name}: {why.strip()}"
                        for n, v, why in bad
                    ]
                else:
                    problems.append(f"{where}: cell: {side}_{joint}'s FMU {fmu.name} does not initialise: {exc}")
    return list(dict.fromkeys(problems))


def load_checked(path: str | Path, overrides: list[str] | None = None) -> Scenario:
    """A scenario that can run: ``scenario.load`` and ``check_cell_models``; ``ScenarioError`` lists
    every problem of either (one that both arms share once; one of a key ``--set`` gave names it)."""
    sc = load(path, overrides)
    problems = check_cell_models(sc)
    if problems:  # the cell-model checks name the file by its resolved path
        raise ScenarioError(blame_overrides(problems, str(sc.path), overrides or []))
    return sc


def merge_arms(problems: list[str]) -> list[str]:
    """One line for a problem that the FMU checks report once per arm (``... (arm L)``, ``... (arm R)``)."""
    arms: dict[str, list[str]] = {}
    for p in problems:
        m = re.match(r"(.*) \(arm ([LR])\)$", p)
        text, arm = (m.group(1), m.group(2)) if m else (p, None)
        arms.setdefault(text, [])
        if arm:
            arms[text].append(arm)
    return [f"{t} (arm{'s' if len(a) > 1 else ''} {', '.join(a)})" if a else t for t, a in arms.items()]
