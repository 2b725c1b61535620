"""Scenario files: extends, overrides, presets and validation that lists every problem."""

import pytest

from biobot_cosim.cosim import scenario
from biobot_cosim.cosim.checks import load_checked
from biobot_cosim.errors import ScenarioError
from biobot_cosim.paths import PAPER_SCENARIOS


def test_paper_scenarios_are_valid(land_fmus):
    for path in PAPER_SCENARIOS.values():
        sc = scenario.load(path)
        assert sc.simulation.duration_s == 60.0
    vg = scenario.load(PAPER_SCENARIOS["VG"])
    assert vg.environment.dO2_dx_per_m == -50.0
    assert scenario.load(PAPER_SCENARIOS["AS"]).cell_parameters("L")["T_ref"] == 4.7


def test_every_problem_is_listed_with_file_and_key(tmp_path, land_fmus):
    f = tmp_path / "bad.toml"
    f.write_text(
        '[simulation]\ndt_comm_s = 3e-4\ndt_physics_s = 1e-3\nmaster = "newton"\n'
        '[robot]\nbogus = 1\n[cell]\nfmu = "missing.fmu"\n'
    )
    with pytest.raises(ScenarioError) as info:
        scenario.load(f)
    text = str(info.value)
    assert "simulation.master" in text
    assert "robot.bogus: unknown key" in text
    assert "not a whole multiple" in text
    assert all(str(f) in p for p in info.value.problems)


def test_missing_fmu_is_reported(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('[cell]\nfmu = "nowhere/missing.fmu"\n')
    with pytest.raises(ScenarioError, match="FMU not found"):
        load_checked(f)


def test_extends_cycle_is_caught(tmp_path):
    (tmp_path / "a.toml").write_text('extends = "b.toml"\n')
    (tmp_path / "b.toml").write_text('extends = "a.toml"\n')
    with pytest.raises(ScenarioError, match="cycle"):
        scenario.load(tmp_path / "a.toml")


def test_toml_syntax_error_names_the_file(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text("[simulation\n")
    with pytest.raises(ScenarioError, match="TOML syntax error"):
        scenario.load(f)


def test_set_overrides_and_types(land_fmus):
    sc = scenario.load(PAPER_SCENARIOS["VS"], ["simulation.duration_s=3", "cell.parameters.gamma_exp=2"])
    assert sc.simulation.duration_s == 3
    assert sc.cell_parameters("R")["gamma_exp"] == 2
    with pytest.raises(ScenarioError, match="expected a number"):
        scenario.load(PAPER_SCENARIOS["VS"], ["simulation.duration_s=abc"])
