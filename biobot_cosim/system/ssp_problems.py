"""What an SSP package cannot carry, refused before it is written, each with the key named: a grid O2
field, a model-exchange cell FMU, unit conversions on the exchanged values, a cell FMU without a gain
input, ``cell.torque_from_tension``, a Python controller, pacing, a controller FMU the package cannot
hold (``export_problems``: every problem of a scenario, for ``export-ssp`` and the robot FMU alike)."""

from __future__ import annotations

from ..cells.interface import bind
from ..cosim.scenario import Scenario
from ..fmi.description import load_model_description
from ..mechanics.robot import JOINT_NAMES, SIDES


def grid_problems(scenario: Scenario, why: str) -> list[str]:
    """A grid O2 field (a file) cannot travel into an exported FMU or package: each place that asks for
    one (the environment, an event), naming its key and ``why``."""
    where, env, out = str(scenario.path), scenario.environment, []
    if env.kind == "grid":
        out.append(
            f"{where}: environment.grid_file: a grid O2 field ({env.grid_file}) cannot be exported: {why}; "
            "use a linear or radial field"
        )
    for i, ev in enumerate(scenario.settings.events):
        if ev.set == "environment.grid_file" or (ev.set == "environment.kind" and ev.value == "grid"):
            out.append(f"{where}: events[{i}]: {ev.set} = {ev.value!r}: a grid O2 field cannot be exported")
    return out


def python_controller_problems(scenario: Scenario, why: str) -> list[str]:
    """A user's Python controller class (a file, or a module of this machine) cannot travel into an
    exported FMU or package: the key, and ``why``."""
    c = scenario.settings.controller
    if c.law != "python":
        return []
    return [f"{scenario.path}: controller.python: {c.python} cannot be exported: {why}; use a built-in law"]


def pacing_problems(scenario: Scenario, why: str) -> list[str]:
    """The master's pacing (controller.pacing, or the beat jitter ``[variability]`` fires through it) lives in
    the orchestrator (cosim.pacing): it cannot be exported."""
    out = []
    if scenario.settings.controller.pacing:
        out.append(f"{scenario.path}: controller.pacing: true cannot be exported: {why}; set it to false")
    if scenario.variability_draw.jitter_seed is not None:
        out.append(
            f"{scenario.path}: variability.beats: a beat jitter cannot be exported: {why} (the master's pacer fires "
            "the jittered beats); set variability.beats.jitter_sd = 0 and drift_sd = 0"
        )
    return out


def controller_fmu_problems_in_package(scenario: Scenario) -> list[str]:
    """What keeps a controller FMU from being a component of its own in the package (a built-in law runs in
    the mechanics FMU, on any sensors): sensors other than the anterior legs (the mechanics FMU outputs
    O2_L and O2_R only), the cells' own hypoxia (the mechanics FMU applies it to its own gains, which the
    cells then do not take), an events switch of the law."""
    c, where = scenario.settings.controller, str(scenario.path)
    if c.law != "fmu":  # a built-in law runs inside the mechanics FMU, on its own sensors
        return []
    out = []
    if c.sensors_m:  # the mechanics FMU outputs two O2 samples, O2_L and O2_R
        out.append(
            f"{where}: controller.sensors_m: the package's mechanics FMU outputs the O2 at the anterior legs "
            "(O2_L, O2_R) only, the inputs of a controller FMU; leave sensors_m empty to export"
        )
    if scenario.cell.hypoxia_force_drop > 0:
        out.append(
            f"{where}: cell.hypoxia_force_drop: with a controller FMU the cells take its gains, without the cells' "
            "own hypoxia (applied in the mechanics FMU); set it to 0 to export"
        )
    if any(ev.set.startswith("controller.") for ev in scenario.settings.events):
        out.append(f"{where}: events: an event that sets a controller key cannot reach a controller FMU in a package")
    return out


def export_problems(scenario: Scenario) -> list[str]:
    """Why the scenario cannot become an SSP package, each naming its key (empty: it can)."""
    where = str(scenario.path)
    cell = scenario.cell
    problems = grid_problems(scenario, "the mechanics FMU reads no file from the package")
    problems += python_controller_problems(scenario, "the package's mechanics FMU carries no Python code of the user's")
    problems += controller_fmu_problems_in_package(scenario)
    problems += pacing_problems(scenario, "the stimuli are fired by this tool's orchestrator, which no package holds")
    if cell.torque_from_tension:
        problems.append(
            f"{where}: cell.torque_from_tension: true cannot be exported: the orchestrator makes the torque "
            "from T_active and multiplies it by the arm's gain, which an SSP connection cannot do (use a cell "
            "FMU with a tau output)"
        )
    if cell.fmi_interface == "model-exchange":
        problems.append(
            f"{where}: cell.fmi_interface: 'model-exchange' cannot be exported: an SSP's masters step "
            "co-simulation FMUs (leave it at auto or co-simulation)"
        )
    for side in SIDES:
        for joint in JOINT_NAMES:
            ref, key = scenario.fmu_reference(side, joint)
            path = scenario.fmu_path_for(side, joint)
            md = load_model_description(path)
            if md.coSimulation is None:
                problems.append(f"{where}: {key}: {path.name} has no co-simulation interface; an SSP needs one")
            binding, bad = bind(path, cell.mapping, cell.torque_from_tension)
            if bad or binding is None:
                continue  # check_cell_models says what
            if not binding.name("gain"):
                problems.append(
                    f"{where}: {key}: {path.name} has no gain input: the orchestrator scales its torque by the arm "
                    "gain itself, which an SSP connection cannot do"
                )
            for role in ("lambda", "dlambda_dt", "gain"):
                if binding.name(role) and binding.factor(role) != 1.0:
                    problems.append(
                        f"{where}: cell.mapping.{role}: {path.name}'s {binding.name(role)} takes another unit "
                        f"(factor {binding.factor(role):g}); an exported SSP passes values unconverted"
                    )
    return list(dict.fromkeys(problems))


def stop_at_target_note(scenario: Scenario, what: str) -> list[str]:
    """An exported run cannot end at its target as the native run does (``simulation.stop_at_target``)."""
    sim = scenario.simulation
    if not (sim.stop_at_target and scenario.environment.target_m is not None):
        return []
    return [
        f"simulation.stop_at_target: {what} has no way to end a run early; a master runs to its stop time "
        f"({sim.duration_s:g} s), past the arrival that ends the native run"
    ]
