"""``export-fmu``: the scenario as one FMU (``robot_fmu.BiobotRobot``), its cell FMUs inside.

The FMU's resources hold a two-line script importing the class from the installed package, the
scenario's settings and text (``robot_fmu.SETTINGS_FILE``) and a copy of each cell FMU; written
to a temporary file and renamed, so an FMU that is there is complete.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path

from ..cosim.checks import check_cell_models
from ..cosim.scenario import Scenario
from ..errors import FmuError, OutputError, ScenarioError
from ..mechanics.robot import JOINT_IDS
from ..paths import ensure_writable_file, refuse_to_replace
from .build import SLAVE_PRELUDE, pythonfmu_missing, wrapper_imports_undone, write_completed_fmu
from .robot_fmu import MODEL_NAME, SETTINGS_FILE
from .ssp_problems import grid_problems, pacing_problems, python_controller_problems

_SCRIPT = (
    '''"""The biobot-cosim robot FMU: the class lives in the installed package (pip install biobot-cosim)."""

'''
    + SLAVE_PRELUDE
    + f"""
from biobot_cosim.system.robot_fmu import {MODEL_NAME}  # noqa: F401
"""
)


def export_robot_fmu(scenario: Scenario, out: Path, overwrite: bool = False) -> Path:
    """Write the robot of ``scenario`` as one co-simulation FMU at ``out`` (a file already there only
    with ``overwrite``).

    Raises:
        ScenarioError: the scenario's cell models do not fit their FMUs.
        FmuError: pythonfmu is missing or the FMU did not build.
        OutputError: ``out`` cannot be written.
    """
    missing = pythonfmu_missing()
    if missing:
        raise FmuError(f"the robot FMU cannot be built: {missing}")
    from pythonfmu import FmuBuilder

    problems = check_cell_models(scenario) + grid_problems(
        scenario, "the robot FMU would read the file from this machine's disk"
    )
    problems += python_controller_problems(scenario, "the robot FMU would run code from this machine's disk")
    problems += pacing_problems(scenario, "the robot FMU's cells run on their own clocks")
    if scenario.settings.controller.law == "fmu":
        problems.append(
            f"{scenario.path}: controller.fmu: a controller FMU cannot be carried inside the robot FMU (an FMU in an "
            "FMU); export an SSP package instead (export-ssp: the controller is a component of its own)"
        )
    if problems:
        raise ScenarioError(problems)
    out = Path(out)
    if out.suffix != ".fmu":
        raise OutputError(f"{out}: an FMU's file name ends in .fmu")
    refuse_to_replace(out, "robot FMU", overwrite)
    out = ensure_writable_file(out, "robot FMU")
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="biobot_robot_fmu_", dir=out.parent) as tmp:
        work = Path(tmp)
        script = work / f"{MODEL_NAME}.py"
        script.write_text(_SCRIPT)
        cells = work / "cells"
        cells.mkdir()
        rel: dict[str, str] = {}
        names: dict[Path, str] = {}
        for jid in JOINT_IDS:
            path = scenario.fmu_path_for(jid[0], jid[2:]).resolve()
            if path not in names:
                names[path] = f"{path.stem}_{len(names)}.fmu"
                shutil.copyfile(path, cells / names[path])
            rel[jid] = f"cells/{names[path]}"
        packed = {
            "name": scenario.name,
            "text": scenario.text,
            "settings": scenario.settings.model_dump(mode="json"),
            "cell_fmus": rel,
        }
        (work / SETTINGS_FILE).write_text(json.dumps(packed, indent=1))
        dest = work / "out"
        dest.mkdir()
        try:
            with wrapper_imports_undone():
                built = FmuBuilder.build_FMU(
                    script, dest=dest, project_files=[work / SETTINGS_FILE, cells], needsExecutionTool="true"
                )
        except Exception as exc:  # noqa: BLE001 - pythonfmu raises what its steps raise; the message says which
            raise FmuError(f"the robot FMU did not build: {type(exc).__name__}: {exc}") from exc
        try:
            tmp_out = work / "robot.fmu.tmp"
            write_completed_fmu(Path(built), tmp_out)
            tmp_out.replace(out)
        except OSError as exc:
            raise OutputError(f"{out}: cannot write the FMU: {exc.strerror or exc}") from exc
    return out
