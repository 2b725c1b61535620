"""Bad FMU files, faults during a run, mechanical divergence and unusable output folders: each is
reported clearly, and what was computed is kept."""

import json
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from biobot_cosim.cosim import scenario
from biobot_cosim.cosim.orchestrator import CoSimulation
from biobot_cosim.errors import FmuError, OutputError, SimulationError
from biobot_cosim.fmi import build as fmu_build
from biobot_cosim.fmi.description import load_model_description
from biobot_cosim.fmi.instance import FmuInstance
from biobot_cosim.mechanics.robot import RobotParameters
from biobot_cosim.mechanics.world import Mechanics
from biobot_cosim.paths import FMU_SOURCES, PAPER_SCENARIOS
from biobot_cosim.results.store import prepare_output_dir

FAULT = """    if (m->d.time > 0.5) { /* injected by tests/test_faults.py */
        x[X_CaTRPN] = NAN;
    }
"""


def _build_with_injection(tmp_path_factory, name: str, anchor: str, code: str, after_statement: bool) -> Path:
    """The LandCardiomyocyte FMI 2.0 FMU built from a copy of fmus/ with ``code`` inserted before
    ``anchor`` (or after the statement that starts there)."""
    root = tmp_path_factory.mktemp(name)
    src = root / "fmus"
    shutil.copytree(FMU_SOURCES, src)
    model_c = src / "LandCardiomyocyte" / "model.c"
    text = model_c.read_text()
    assert anchor in text
    at = text.index(anchor)
    if after_statement:
        at = text.index("\n", text.index(";", at)) + 1
    model_c.write_text(text[:at] + code + text[at:])
    built = fmu_build.build(models=("LandCardiomyocyte",), build_dir=root / "build", sources=src)  # the one it needs
    return built[("LandCardiomyocyte", 2)]


@pytest.fixture(scope="module")
def faulty_fmu(tmp_path_factory):
    """The cell FMU with a state that turns NaN after t = 0.5 s."""
    return _build_with_injection(
        tmp_path_factory,
        "faulty",
        "    for (j = 0; j < N_X; j++) {\n        if (!isfinite(x[j])) {",
        FAULT,
        after_statement=False,
    )


@pytest.fixture(scope="module")
def nan_torque_fmu(tmp_path_factory):
    """The cell FMU reporting a NaN torque after t = 0.5 s while its status stays OK."""
    return _build_with_injection(
        tmp_path_factory,
        "nan_torque",
        "    P(tau) = P(tau_sign)",
        "    if (m->d.time > 0.5) { P(tau) = NAN; } /* injected by tests/test_faults.py */\n",
        after_statement=True,
    )


def test_a_nan_from_an_fmu_that_says_ok_is_caught(nan_torque_fmu, tmp_path):
    sc = scenario.load(PAPER_SCENARIOS["VS"], ["simulation.duration_s=1", f'cell.fmu="{nan_torque_fmu}"'])
    with CoSimulation(sc, tmp_path / "run") as cs:
        result = cs.run()
    assert not result.complete
    assert "non-finite torque from the cell model" in result.message and "L_J1" in result.message
    assert "t = 0.5" in result.message and "tau_Nm = nan" in result.message
    assert json.loads((tmp_path / "run" / "metadata.json").read_text())["complete"] is False


def test_an_fmu_fault_stops_the_run_and_keeps_the_results(faulty_fmu, tmp_path):
    sc = scenario.load(PAPER_SCENARIOS["VS"], ["simulation.duration_s=1", f'cell.fmu="{faulty_fmu}"'])
    with CoSimulation(sc, tmp_path / "run") as cs:
        result = cs.run()
    assert not result.complete
    # the message names the time, the instance and the variable that went wrong
    assert "t = 0.5" in result.message and "instance 'L_J1'" in result.message
    assert "state CaTRPN became nan" in result.message
    meta = json.loads((tmp_path / "run" / "metadata.json").read_text())
    # t_end_s: the last communication point reached (the step from t = 0.5002.. failed), not the last row written
    assert meta["complete"] is False and 0.45 <= meta["t_end_s"] <= 0.5025
    rows = (tmp_path / "run" / "timeseries.csv").read_text().strip().splitlines()
    assert len(rows) > 40  # the first 0.5 s are on disk (every 10 ms)


def _copy_fmu(src, dst, drop=None, replace=None):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            if drop and drop in item.filename:
                continue
            data = zin.read(item.filename)
            if replace and item.filename == "modelDescription.xml":
                data = replace(data)
            zout.writestr(item, data)
    return dst


def test_an_fmu_without_a_binary_for_this_platform(land_fmus, tmp_path):
    bad = _copy_fmu(land_fmus[2], tmp_path / "NoBinary.fmu", drop="binaries/")
    with pytest.raises(FmuError, match="no binary for this platform"):
        load_model_description(bad)


def test_a_model_description_that_does_not_parse(land_fmus, tmp_path):
    bad = _copy_fmu(land_fmus[2], tmp_path / "BadXml.fmu", replace=lambda d: d[: len(d) // 2])
    with pytest.raises(FmuError, match="model description cannot be read"):
        load_model_description(bad)


def test_an_fmu_that_fails_to_instantiate(land_fmus, tmp_path):
    # a model description whose GUID does not match the binary: the FMU refuses to instantiate
    bad = _copy_fmu(land_fmus[2], tmp_path / "WrongGuid.fmu", replace=lambda d: d.replace(b'guid="{', b'guid="{0'))
    with pytest.raises(FmuError, match="could not be instantiated"):
        FmuInstance(bad, "x")


def test_mechanical_divergence_is_detected():
    # 1000 times the paper's torque on the rear joints: the tips swing past 90 degrees within a few
    # ms, and the error names the time and the joint. The corner legs sit on the inner segments here,
    # so the tip segment swings free (with them on the tip, the leg is driven into the ground and the
    # implicit step fails first, which is also a SimulationError)
    with Mechanics(RobotParameters(corner_leg_attachment="inner"), dt_s=1e-4, kinematics_every=5) as m:
        m.set_joint_torques([0.3e-3, 0, 0, 0] * 2)
        with pytest.raises(SimulationError, match="mechanics diverged") as info:
            m.advance(2000)
    assert info.value.t_s < 0.05
    j1 = [v for k, v in info.value.last_values.items() if k.endswith("_J1_rad")]
    assert j1 and abs(j1[0]) > np.pi / 2


def test_a_very_soft_contact_sinks_but_starts_above_ground():
    with Mechanics(
        RobotParameters(contact_stiffness_N_m=2e-6, contact_damping_N_s_m=0.0), dt_s=1e-4, kinematics_every=5
    ) as m:
        assert np.max(m.depth) <= 0.15 + 1e-9  # at most a leg radius (mm) at the start
        with pytest.raises(SimulationError, match="mechanics diverged") as info:
            m.advance(50000)  # free fall through a contact a million times too soft
    assert info.value.last_values["max_leg_depth_m"] > 20 * 0.65e-3


def test_an_output_folder_that_cannot_be_written(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OutputError, match="cannot be written"):
        prepare_output_dir(blocker / "out", overwrite=False)


def test_a_cli_run_with_a_bad_scenario_exits_non_zero_with_the_message(tmp_path, capsys):
    from biobot_cosim.cli import main

    f = tmp_path / "bad.toml"
    f.write_text("[simulation]\nduration_s = -1\n")
    assert main(["run", str(f), "-o", str(tmp_path / "o")]) == 2
    assert "simulation.duration_s" in capsys.readouterr().err
    assert not np.any([p.name == "o" for p in tmp_path.iterdir()])  # nothing was started


def test_a_batch_with_one_occupied_output_folder_starts_nothing(land_fmus, tmp_path, capsys):
    from biobot_cosim.cli import main

    (tmp_path / "VS").mkdir()
    (tmp_path / "VS" / "timeseries.csv").write_text("t_s\n")
    code = main(
        [
            "run",
            str(PAPER_SCENARIOS["AS"]),
            str(PAPER_SCENARIOS["VS"]),
            "-o",
            str(tmp_path),
            "--set",
            "simulation.duration_s=0.01",
        ]
    )
    assert code == 2
    err = capsys.readouterr().err
    assert f"{tmp_path / 'VS'}: output folder already holds results" in err and "--overwrite" in err
    assert not (tmp_path / "AS").exists()  # checked before anything ran
