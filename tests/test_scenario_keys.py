"""Every key is checked before a run: the cases that once passed `check` and then crashed or ran
nonsense, each now a problem that names the file and the key."""

import pytest

from biobot_cosim.cosim import scenario
from biobot_cosim.cosim.checks import load_checked
from biobot_cosim.errors import ScenarioError
from biobot_cosim.paths import PAPER_SCENARIOS

CASES = [
    ("robot.leg_radius_m=0", "robot.leg_radius_m: value 0 is out of range (must be > 0)"),
    ("robot.leg_radius_m=nan", "robot.leg_radius_m: nan is not finite"),
    ("robot.n_segments=0", "robot.n_segments: 0 is not one of 5"),
    ("robot.n_segments=2", "robot.n_segments: 2 is not one of 5"),
    ("robot.n_segments=4.5", "robot.n_segments: 4.5 is not one of 5"),
    ("robot.corner_leg_x_m=[1]", "robot.corner_leg_x_m: needs 2 (rear, front) values, got 1"),
    ("robot.arm_length_m=1e9", "robot.arm_length_m: value 1000000000.0 is out of range (must be <= 0.1)"),
    ("friction.v_reg_m_s=0", "friction.v_reg_m_s: value 0 is out of range (must be > 0)"),
    ("controller.gain_min=2", "controller.gain_min: 2.0 is greater than gain_max = 1.0"),
    ("cell.me_max_step_s=1e-300", "cell.me_max_step_s: value 1e-300 is out of range (must be >= 1e-07)"),
    ('cell.joint_x_m=["a", 0.001, 0.002, 0.003]', "cell.joint_x_m[0]: expected a number, got 'a'"),
    ('cell.parameters.T_ref="abc"', "cell.parameters.T_ref: expected"),
    ("environment.O2_ref=nan", "environment.O2_ref: nan is not finite"),
    ('simulation.master="newton"', "simulation.master: 'newton' is not one of 'jacobi' or 'gauss-seidel'"),
    ('cell.preset="martian"', "cell.preset: 'martian' is not one of 'none', 'ventricular', 'atrial'"),
    (
        "robot.support_leg_x_m=[4.5e-3]",
        "robot.support_leg_x_m: [0.0045] must be one or more positions on the middle segment",
    ),
    ("robot.corner_leg_x_m=[3e-3, 4e-3]", "robot.corner_leg_x_m: [0.003, 0.004] must be one rear leg and one front"),
    ("cell.tau_sign=[1, 1, -1, 0.5]", "cell.tau_sign: [1.0, 1.0, -1.0, 0.5] must be +1 or -1"),
]


@pytest.mark.parametrize("override, message", CASES)
def test_a_bad_key_is_named(override, message):
    with pytest.raises(ScenarioError) as info:
        scenario.load(PAPER_SCENARIOS["VS"], [override])
    text = str(info.value)
    assert message in text, text
    assert all(str(PAPER_SCENARIOS["VS"]) in p for p in info.value.problems)


def test_an_event_with_a_value_of_the_wrong_type(tmp_path):
    f = tmp_path / "e.toml"
    f.write_text('name = "e"\n[[events]]\nt_s = 1.0\nset = "environment.dO2_dx_per_m"\nvalue = "steep"\n')
    with pytest.raises(ScenarioError, match=r"events\[0\]\.value: 'steep' is not a valid environment.dO2_dx_per_m"):
        scenario.load(f)


def test_a_file_that_is_not_utf8_and_an_empty_file(tmp_path):
    latin = tmp_path / "latin.toml"
    latin.write_bytes('description = "d\xe9bit"\n'.encode("latin-1"))
    with pytest.raises(ScenarioError, match="not a UTF-8 text file"):
        scenario.load(latin)
    empty = tmp_path / "empty.toml"
    empty.write_text("")
    with pytest.raises(ScenarioError, match="the scenario file is empty"):
        scenario.load(empty)


def test_relative_fmu_paths_are_taken_from_the_file_that_sets_them(land_fmus, tmp_path):
    # a base in one folder names its FMU relative to itself; a scenario in another folder extends it
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "Land.fmu").write_bytes(land_fmus[2].read_bytes())
    (tmp_path / "bases").mkdir()
    base = tmp_path / "bases" / "base.toml"
    base.write_text(f'extends = "{PAPER_SCENARIOS["VS"].as_posix()}"\n[cell]\nfmu = "../models/Land.fmu"\n')
    (tmp_path / "runs").mkdir()
    run = tmp_path / "runs" / "run.toml"
    run.write_text('extends = "../bases/base.toml"\nname = "relative"\n')
    sc = load_checked(run)
    assert sc.fmu_path_for("L") == (tmp_path / "models" / "Land.fmu").resolve()


def test_a_missing_project_fmu_says_how_to_build_it(tmp_path, monkeypatch):
    from biobot_cosim.fmi import build

    monkeypatch.setattr(build, "BUILD_DIR", tmp_path / "nothing-built")
    monkeypatch.setattr(build.builtin_fmu, "__defaults__", (tmp_path / "nothing-built",))
    with pytest.raises(ScenarioError) as info:
        load_checked(PAPER_SCENARIOS["VS"])
    assert "run `biobot-cosim fmu build` (or `make fmus`)" in str(info.value)
