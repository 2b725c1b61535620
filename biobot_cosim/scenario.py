"""Scenario files: TOML, one per run, optionally extending a base file.

Owns reading (with ``extends`` chains), merging, ``--set key=value`` overrides, phenotype
presets and validation that lists every problem (unknown key, wrong type, out-of-range value,
missing FMU, steps that do not divide) with the file and key path, before anything runs.
It returns a plain validated ``Scenario``; it does not run anything.
"""

from __future__ import annotations

import copy
import hashlib
import math
import tomllib
from dataclasses import dataclass, fields
from fnmatch import fnmatchcase
from pathlib import Path

from .errors import ScenarioError
from .friction import FrictionParameters
from .results import timeseries_columns
from .robot_model import JOINT_NAMES, SIDES, RobotParameters

JOINT_IDS = tuple(f"{s}_{j}" for s in SIDES for j in JOINT_NAMES)

PROJECT_ROOT = Path(__file__).resolve().parent.parent

# phenotype presets of the cell model (SPEC section 3); "atrial" uses Table 4's kinetics
PRESETS: dict[str, dict[str, float]] = {
    "none": {},  # for cell models other than LandCardiomyocyte: only cell.parameters apply
    "ventricular": {"T_ref": 9.2, "tau_ttp": 0.080, "tau_decay": 0.200},
    "atrial": {"T_ref": 4.7, "tau_ttp": 0.052, "tau_decay": 0.135},
    "atrial_table7": {"T_ref": 4.7, "tau_ttp": 0.040, "tau_decay": 0.100},
}

# the schema: section -> key -> (type, check, default); None default = required
_NUM = (int, float)


def _pos(x):
    return x > 0


def _nonneg(x):
    return x >= 0


SCHEMA: dict[str, dict[str, tuple]] = {
    "simulation": {
        "duration_s": (_NUM, _pos, 60.0),
        "dt_comm_s": (_NUM, _pos, 2e-4),
        "dt_physics_s": (_NUM, _pos, 2e-4),
        "master": (str, lambda s: s in ("jacobi", "gauss-seidel"), "gauss-seidel"),
        "torque_hold": (str, lambda s: s in ("constant", "linear"), "constant"),
        "kinematics_every": (int, _pos, 20),
    },
    "robot": {f.name: ((tuple, list) if "tuple" in str(f.type) else
                       (int, float, type(None)) if f.default is None else str if isinstance(f.default, str) else _NUM,
                       (lambda v: v in ("inner", "outer")) if f.name == "corner_leg_attachment" else None,
                       f.default) for f in fields(RobotParameters)},
    "friction": {f.name: (_NUM, _nonneg, f.default) for f in fields(FrictionParameters)},
    "cell": {
        "fmu": (str, None, "build/fmus/fmi2/LandCardiomyocyte.fmu"),
        "preset": (str, lambda s: s in PRESETS, "ventricular"),
        "left_fmu": (str, None, ""),  # "" = cell.fmu; set to drive the left arm with another cell model
        "right_fmu": (str, None, ""),
        "left_preset": (str, lambda s: s == "" or s in PRESETS, ""),  # "" = cell.preset
        "right_preset": (str, lambda s: s == "" or s in PRESETS, ""),
        "wave_speed_m_s": (_NUM, _pos, 4e-3),
        "joint_x_m": ((list,), None, [0.0, 1e-3, 2e-3, 3e-3]),
        "tau_sign": ((list,), None, [1.0, 1.0, -1.0, -1.0]),
        "parameters": (dict, None, {}),
        # role -> FMU variable, for FMUs that name things differently (docs/cell-model-interface.md)
        "mapping": (dict, None, {}),
        # the FMU gives T_active (a stress) and no torque: the orchestrator forms the torque
        "torque_from_tension": (bool, None, False),
        # which FMI interface to use: co-simulation where the FMU has it, else model exchange (the
        # orchestrator then integrates the FMU's states)
        "fmi_interface": (str, lambda s: s in ("auto", "co-simulation", "model-exchange"), "auto"),
        # model exchange: the longest RK4 step the orchestrator takes inside a communication step
        "me_max_step_s": (_NUM, _pos, 1e-4),
        "A_film_m2": (_NUM, _pos, 1e-7),
        "moment_arm_m": (_NUM, _pos, 5e-4),  # used when the FMU has no moment_arm of its own
        "left_parameters": (dict, None, {}),
        "right_parameters": (dict, None, {}),
        # per joint, over the arm's and the robot's: [cell.joints.L_J3] fmu / preset / parameters
        "joints": (dict, None, {}),
    },
    "environment": {
        "O2_ref": (_NUM, None, 1.0),
        "dO2_dx_per_m": (_NUM, lambda x: math.isfinite(x), 0.0),
        "dO2_dy_per_m": (_NUM, lambda x: math.isfinite(x), 0.0),
    },
    "controller": {
        "enabled": (bool, None, True),
        "k_p": (_NUM, _nonneg, 3.0),
        "deadband": (_NUM, _nonneg, 0.005),
        "gain_min": (_NUM, _nonneg, 0.3),
        "gain_max": (_NUM, _pos, 1.0),
        "t_enable_s": (_NUM, _nonneg, 1.0),
    },
    "output": {
        # glob patterns of the signals written to timeseries.csv (t_s always); the metrics use all
        "signals": ((list,), None, ["*"]),
        "decimation": (int, _pos, 10),
        "metrics_t_start_s": (_NUM, _nonneg, 5.0),
    },
}
TOP_LEVEL = set(SCHEMA) | {"extends", "name", "description", "events"}


@dataclass
class Scenario:
    """A validated scenario: merged sections, its source files, text and hash."""

    name: str
    path: Path
    data: dict
    sources: list[Path]
    text: str

    @property
    def hash(self) -> str:
        return hashlib.sha256(self.text.encode()).hexdigest()[:16]

    def section(self, name: str) -> dict:
        return self.data[name]

    @property
    def fmu_path(self) -> Path:
        return self.fmu_path_for("L")

    def _joint(self, side: str, joint: str | None) -> dict:
        return self.data["cell"]["joints"].get(f"{side}_{joint}", {}) if joint else {}

    def fmu_path_for(self, side: str, joint: str | None = None) -> Path:
        """The FMU of arm ``side`` ("L" or "R"), or of one of its joints ("J1".."J4"):
        cell.joints.<side>_<joint>.fmu, else cell.left_fmu / cell.right_fmu, else cell.fmu."""
        cell = self.data["cell"]
        p = Path(self._joint(side, joint).get("fmu") or cell["left_fmu" if side == "L" else "right_fmu"]
                 or cell["fmu"])
        return p if p.is_absolute() else PROJECT_ROOT / p

    def preset_for(self, side: str, joint: str | None = None) -> str:
        cell = self.data["cell"]
        return (self._joint(side, joint).get("preset") or cell["left_preset" if side == "L" else "right_preset"]
                or cell["preset"])

    def cell_parameters(self, side: str, joint: str | None = None) -> dict[str, float]:
        """Preset, then cell.parameters, the arm's and the joint's parameters, later ones winning."""
        cell = self.data["cell"]
        params = dict(PRESETS[self.preset_for(side, joint)])
        params.update(cell["parameters"])
        params.update(cell["left_parameters" if side == "L" else "right_parameters"])
        params.update(self._joint(side, joint).get("parameters", {}))
        return params


def _merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _read(path: Path, chain: tuple[Path, ...]) -> tuple[dict, list[Path], str]:
    path = path.resolve()
    if path in chain:
        cycle = " -> ".join(str(p) for p in (*chain, path))
        raise ScenarioError(f"{path}: extends: cycle ({cycle})")
    try:
        text = path.read_text()
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read the scenario file: {exc.strerror}") from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: TOML syntax error: {exc}") from exc
    sources = [path]
    if "extends" in data:
        ext = data.pop("extends")
        if not isinstance(ext, str):
            raise ScenarioError(f"{path}: extends: must be a file name (string), got {type(ext).__name__}")
        base, base_sources, base_text = _read(path.parent / ext, (*chain, path))
        data = _merge(base, data)
        sources = base_sources + sources
        text = base_text + "\n# ---- " + path.name + "\n" + text
    return data, sources, text


def _parse_value(text: str):
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text  # a bare word: a string


def apply_overrides(data: dict, overrides: list[str], origin: str = "--set") -> dict:
    """Apply ``section.key=value`` strings (values in TOML syntax)."""
    data = copy.deepcopy(data)
    problems = []
    for item in overrides:
        if "=" not in item:
            problems.append(f"{origin} {item!r}: expected section.key=value")
            continue
        key, value = item.split("=", 1)
        parts = key.strip().split(".")
        node = data
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                problems.append(f"{origin} {item!r}: {p} is not a section")
                break
        else:
            node[parts[-1]] = _parse_value(value.strip())
    if problems:
        raise ScenarioError(problems)
    return data


def validate(data: dict, where: str) -> tuple[dict, list[str]]:
    """Fill defaults and check types and ranges; return (data, problems)."""
    problems = []
    out = {}
    for key in data:
        if key not in TOP_LEVEL:
            problems.append(f"{where}: {key}: unknown section (known: {', '.join(sorted(TOP_LEVEL))})")
    for section, schema in SCHEMA.items():
        given = data.get(section, {})
        if not isinstance(given, dict):
            problems.append(f"{where}: {section}: must be a table")
            given = {}
        sec = {}
        for key in given:
            if key not in schema:
                problems.append(f"{where}: {section}.{key}: unknown key (known: {', '.join(sorted(schema))})")
        for key, (types, check, default) in schema.items():
            value = given.get(key, default)
            if (types is _NUM and isinstance(value, bool)) or not isinstance(value, types):
                problems.append(f"{where}: {section}.{key}: expected {_type_name(types)}, got {value!r}")
                continue
            if isinstance(value, float) and not math.isfinite(value) and check is not None:
                problems.append(f"{where}: {section}.{key}: {value!r} is not finite")
                continue
            if check is not None and not check(value):
                problems.append(f"{where}: {section}.{key}: value {value!r} is out of range")
                continue
            sec[key] = tuple(value) if isinstance(value, list) and section == "robot" else value
        out[section] = sec
    sim = out["simulation"]
    if all(k in sim for k in ("dt_comm_s", "dt_physics_s", "duration_s")):
        ratio = sim["dt_comm_s"] / sim["dt_physics_s"]
        n = sim["duration_s"] / sim["dt_comm_s"]
        if not math.isfinite(ratio) or ratio > 1e6:
            problems.append(f"{where}: simulation.dt_physics_s: {sim['dt_physics_s']} is more than 1e6 times "
                            f"smaller than simulation.dt_comm_s = {sim['dt_comm_s']}")
        elif sim["dt_comm_s"] < sim["dt_physics_s"] or abs(ratio - round(ratio)) > 1e-9 * ratio:
            problems.append(f"{where}: simulation.dt_comm_s: {sim['dt_comm_s']} is not a whole multiple of "
                            f"simulation.dt_physics_s = {sim['dt_physics_s']}")
        if not math.isfinite(n) or n > 1e8:
            problems.append(f"{where}: simulation.duration_s: {sim['duration_s']} s is more than 1e8 communication "
                            f"steps of {sim['dt_comm_s']} s")
        elif abs(n - round(n)) > 1e-9 * max(n, 1):
            problems.append(f"{where}: simulation.duration_s: {sim['duration_s']} is not a whole number of "
                            f"communication steps of {sim['dt_comm_s']} s")
    cell = out["cell"]
    for key in ("joint_x_m", "tau_sign"):
        if key in cell and len(cell[key]) != 4:
            problems.append(f"{where}: cell.{key}: needs 4 values (J1..J4), got {len(cell[key])}")
    for k, pattern in enumerate(out["output"].get("signals", [])):
        if not isinstance(pattern, str):
            problems.append(f"{where}: output.signals[{k}]: expected a string, got {pattern!r}")
        elif not any(fnmatchcase(c, pattern) for c in timeseries_columns()):
            problems.append(f"{where}: output.signals[{k}]: {pattern!r} matches no signal (e.g. rod_x_m, "
                            f"L_J1_tau_Nm, leg0_Fn_N; patterns like 'L_J*_tau_Nm')")
    for name, joint in cell.get("joints", {}).items():
        if name not in JOINT_IDS:
            problems.append(f"{where}: cell.joints.{name}: unknown joint (known: {', '.join(JOINT_IDS)})")
        elif not isinstance(joint, dict):
            problems.append(f"{where}: cell.joints.{name}: must be a table")
        else:
            for key, value in joint.items():
                kind = {"fmu": str, "preset": str, "parameters": dict}.get(key)
                if kind is None:
                    problems.append(f"{where}: cell.joints.{name}.{key}: unknown key (known: fmu, parameters, preset)")
                elif not isinstance(value, kind):
                    problems.append(f"{where}: cell.joints.{name}.{key}: expected {kind.__name__}, got {value!r}")
                elif key == "preset" and value not in PRESETS:
                    problems.append(f"{where}: cell.joints.{name}.preset: {value!r} is not one of "
                                    f"{', '.join(PRESETS)}")
    events = data.get("events", [])
    if not isinstance(events, list):
        problems.append(f"{where}: events: must be an array of tables")
        events = []
    clean_events = []
    for i, ev in enumerate(events):
        if not isinstance(ev, dict) or set(ev) - {"t_s", "set", "value"} or not {"t_s", "set", "value"} <= set(ev):
            problems.append(f"{where}: events[{i}]: needs exactly t_s, set, value")
            continue
        target = str(ev["set"]).split(".")
        if len(target) != 2 or target[0] not in ("environment", "controller") or target[1] not in SCHEMA.get(
                target[0], {}):
            problems.append(f"{where}: events[{i}].set: {ev['set']!r} is not an environment.* or controller.* key")
            continue
        if not isinstance(ev["t_s"], _NUM) or not ev["t_s"] >= 0:
            problems.append(f"{where}: events[{i}].t_s: expected a time >= 0, got {ev['t_s']!r}")
            continue
        clean_events.append({"t_s": float(ev["t_s"]), "set": ev["set"], "value": ev["value"]})
    out["events"] = sorted(clean_events, key=lambda e: e["t_s"])
    return out, problems


def _type_name(types) -> str:
    if types is _NUM:
        return "a number"
    if isinstance(types, tuple):
        return " or ".join(t.__name__ for t in types)
    return types.__name__


def load(path: str | Path, overrides: list[str] | None = None, check_fmu: bool = True) -> Scenario:
    """Read, merge, override and validate a scenario; ``ScenarioError`` lists every problem."""
    path = Path(path)
    data, sources, text = _read(path, ())
    if overrides:
        data = apply_overrides(data, overrides)
        text += "\n# ---- --set\n" + "\n".join(overrides)
    validated, problems = validate(data, str(path))
    scenario = Scenario(data.get("name", path.stem), path, validated, sources, text)
    if check_fmu and not problems:
        from .cell_fmu import load_model_description
        from .cell_interface import check_fmu as check

        checked: dict[Path, list[str]] = {}
        for side, side_key in (("L", "left"), ("R", "right")):
            for joint in JOINT_NAMES:
                jkey = f"{side}_{joint}"
                own = scenario.data["cell"]["joints"].get(jkey, {})
                fmu = scenario.fmu_path_for(side, joint)
                where = (f"cell.joints.{jkey}.fmu" if own.get("fmu") else
                         f"cell.{side_key}_fmu" if scenario.data["cell"][f"{side_key}_fmu"] else "cell.fmu")
                if fmu not in checked:
                    checked[fmu] = check(fmu, mapping=scenario.data["cell"]["mapping"],
                                         torque_from_tension=scenario.data["cell"]["torque_from_tension"])
                    problems += [f"{path}: {where} ({fmu}): {p}" for p in checked[fmu]]
                if checked[fmu]:
                    continue
                # every parameter the scenario sets for this joint must exist in its FMU
                names = {v.name for v in load_model_description(fmu).modelVariables}
                sources = [("parameters", scenario.data["cell"]["parameters"], f"arm {side}"),
                           (f"{side_key}_parameters", scenario.data["cell"][f"{side_key}_parameters"], f"arm {side}"),
                           (f"joints.{jkey}.parameters", own.get("parameters", {}), f"joint {jkey}")]
                for key, given, whose in sources:
                    for name in given:
                        if name not in names:
                            problems.append(f"{path}: cell.{key}.{name}: the FMU {fmu.name} has no variable "
                                            f"{name!r} ({whose})")
                preset = scenario.preset_for(side, joint)
                for name in PRESETS[preset]:
                    if name not in names:
                        problems.append(f"{path}: cell.preset: {preset!r} sets {name!r}, which {fmu.name} "
                                        f"does not have (use preset = \"none\")")
        problems = list(dict.fromkeys(problems))  # a shared parameter missing in one FMU: say it once
    if problems:
        raise ScenarioError(problems)
    return scenario
