"""The project's Python FMUs behave like any FMU in a user's own fmpy script (issue 28): several instances
and repeated load/free in one process with the same result each time, a plain script that exits 0 (no
status 134), tStart refused with a clear message (never shifted silently), a step within rounding of
zero or of the grid taken, and every output declared without direct feedthrough, so that a master sees
no algebraic loop through the mechanics."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
import zipfile

import pytest

from biobot_cosim.cli import main
from biobot_cosim.paths import PAPER_SCENARIOS

VS = PAPER_SCENARIOS["VS"]


@pytest.fixture(scope="module")
def fmus(land_fmus, tmp_path_factory):
    """{name: path} of the mechanics FMUs (FMI 2.0 and 3.0) and a robot FMU of VS."""
    from biobot_cosim.system.build import build_mechanics_fmus

    built, _ = build_mechanics_fmus()
    robot = tmp_path_factory.mktemp("robot") / "robot.fmu"
    assert main(["export-fmu", str(VS), "-o", str(robot), "--set", "simulation.duration_s=1"]) == 0
    return {"mechanics2": built[2], "mechanics3": built[3], "robot": robot}


def _script(tmp_path, body: str) -> subprocess.CompletedProcess:
    """``body`` as a user's own script, run in a fresh Python process (no child-process isolation)."""
    path = tmp_path / "user_script.py"
    path.write_text(textwrap.dedent(body))
    return subprocess.run([sys.executable, str(path)], capture_output=True, text=True, timeout=300)


def test_three_runs_in_a_loop_give_one_result_and_the_script_exits_0(fmus, tmp_path):
    done = _script(
        tmp_path,
        f"""
        from fmpy import simulate_fmu
        for name, fmu in {dict((k, str(v)) for k, v in fmus.items())!r}.items():
            ends = [simulate_fmu(fmu, stop_time=0.02, step_size=0.002, output_interval=0.002)["rod_x_m"][-1]
                    for _ in range(3)]
            print(name, *(repr(float(e)) for e in ends))
        """,
    )
    # pythonfmu 0.7 released the script module's namespace once per instance: the second instance failed
    # ("module has no attribute 'BiobotRobot'") and a process could abort at exit (134)
    assert done.returncode == 0, done.stderr[-2000:]
    lines = dict(line.split(" ", 1) for line in done.stdout.strip().splitlines())
    assert set(lines) == set(fmus)
    for name, ends in lines.items():
        values = [float(v) for v in ends.split()]
        assert len(values) == 3 and values[0] == values[1] == values[2], name  # the same run, to the bit
        assert abs(values[0]) > 1e-8, name  # it moved: the comparison is of something


def test_a_start_time_other_than_0_is_refused_with_its_reason(fmus, tmp_path):
    done = _script(
        tmp_path,
        f"""
        from fmpy import simulate_fmu
        for name, fmu in {dict((k, str(v)) for k, v in fmus.items())!r}.items():
            try:
                simulate_fmu(fmu, start_time=10.0, stop_time=10.02, step_size=0.002, output_interval=0.002)
                print(name, "ran")
            except Exception as exc:
                print(name, "refused", type(exc).__name__)
        """,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    said = dict(line.split(" ", 1) for line in done.stdout.splitlines() if line.split(" ", 1)[0] in fmus)
    assert said == {n: "refused FMICallException" for n in fmus}  # an FMI status, not a run from t = 0
    for model in ("BiobotMechanics", "BiobotRobot"):  # each says why, on stderr and in its FMI log
        assert f"tStart = 10.0 s: {model} starts at t = 0 s" in done.stderr


def test_a_step_within_rounding_of_zero_or_of_the_grid_is_taken(fmus, tmp_path):
    done = _script(
        tmp_path,
        f"""
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        path = {str(fmus["robot"])!r}
        md = read_model_description(path)
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier="BiobotRobot", instanceName="r")
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        t = 0.0
        for _ in range(10):  # a master's clock that sums its steps, as OMSimulator's does
            fmu.doStep(t, 0.002); t += 0.002
        fmu.doStep(t, 3.3e-13)  # its last step to the stop time: within rounding of zero
        fmu.doStep(t, 0.002 + 4e-16)  # within rounding of the grid
        print(repr(t))
        fmu.terminate(); fmu.freeInstance()
        """,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert float(done.stdout.strip()) != 0.02  # the running sum is off the grid: the case of the test
    from biobot_cosim.cosim.checks import load_checked
    from biobot_cosim.system.mechanics_model import MechanicsModel

    model = MechanicsModel(load_checked(VS).settings, [5e-4] * 8, [1.0] * 8)
    try:
        t = 0.0
        for _ in range(5):
            model.step(t, 0.002, [0.0] * 8)
            t += 0.002
        before = model.mech.rod_position_m.copy()
        model.step(t, 3.3e-13, [0.0] * 8)  # nothing happens
        assert (model.mech.rod_position_m == before).all()
        model.step(t + 6.6e-13, 0.002, [0.0] * 8)  # a clock off k dt by rounding: the same step
        with pytest.raises(ValueError, match="it steps forward only"):
            model.step(t, 0.002, [0.0] * 8)  # a repeated step is still refused
    finally:
        model.close()


@pytest.mark.parametrize("name", ["mechanics2", "mechanics3", "robot"])
def test_every_output_is_declared_without_direct_feedthrough(fmus, name):
    with zipfile.ZipFile(fmus[name]) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    structure = root.find("ModelStructure")
    unknowns = structure.findall("Outputs/Unknown") + structure.findall("Output")
    outputs = [v for v in root.iter() if v.get("causality") == "output"]
    assert len(unknowns) == len(outputs) >= 6
    assert all(u.get("dependencies") == "" for u in unknowns)  # no input acts within the step
    # nor at initialisation (without this list OMSimulator saw a loop of size 32 there)
    refs = {u.get("index") or u.get("valueReference") for u in unknowns}
    initial = structure.findall("InitialUnknowns/Unknown") + structure.findall("InitialUnknown")
    initial_outputs = [u for u in initial if (u.get("index") or u.get("valueReference")) in refs]
    assert len(initial_outputs) == len(outputs) and all(u.get("dependencies") == "" for u in initial_outputs)
