"""Swapping the cell model: the robot runs any FMU that meets the interface, from a scenario file."""

import numpy as np
import pytest

from biobot_cosim.cosim import scenario
from biobot_cosim.cosim.checks import load_checked
from biobot_cosim.cosim.orchestrator import CoSimulation
from biobot_cosim.errors import ScenarioError
from biobot_cosim.fmi import build as fmu_build
from biobot_cosim.paths import PAPER_SCENARIOS, SCENARIOS_DIR


@pytest.fixture(scope="module")
def hill_fmu(land_fmus):
    path = fmu_build.fmu_path("HillTwitch", 2)
    if not path.exists():
        fmu_build.build()
    return path


def test_the_robot_crawls_with_the_hill_twitch_model(hill_fmu):
    sc = scenario.load(SCENARIOS_DIR / "hill_twitch.toml", ["simulation.duration_s=3"])
    with CoSimulation(sc) as cs:
        result = cs.run()
    col = {c: result.data[:, i] for i, c in enumerate(result.columns)}
    assert result.complete
    # two twitches of 0.39 uN.m peak: tens of um forward (146 um in 6 s, see its README), straight
    assert col["rod_x_m"][-1] - col["rod_x_m"][0] > 20e-6
    assert abs(col["heading_rad"][-1]) < 1e-9
    # the torque never exceeds T_max A_film d = 8 kPa * 1e-7 m2 * 0.5 mm = 0.4 uN.m (a <= 1, f_l <= 1,
    # f_v <= 1 while shortening), and the lagging activation reaches most of it
    assert 0.3e-6 < np.max(np.abs(col["L_J1_tau_Nm"])) <= 0.4e-6


def test_a_scenario_that_sets_parameters_the_fmu_lacks_is_refused(hill_fmu):
    # the paper's base sets gamma_exp and the ventricular preset, which HillTwitch does not have
    with pytest.raises(ScenarioError) as info:
        load_checked(PAPER_SCENARIOS["VS"], [f'cell.fmu="{hill_fmu}"'])
    text = str(info.value)
    assert "cell.parameters.gamma_exp: the FMU HillTwitch.fmu has no variable 'gamma_exp'" in text
    assert "cell.preset: 'ventricular' sets 'T_ref'" in text


def test_an_fmu_file_replaced_since_the_last_check_is_checked_again(hill_fmu, land_fmus, tmp_path):
    # the checks are found once a process per scenario and FMU file version: the same file name with
    # other contents (a rebuild, another model copied over it) is checked anew, not taken from before
    import os
    import shutil

    from biobot_cosim.cosim.checks import check_cell_models

    fmu = tmp_path / "cell.fmu"
    shutil.copyfile(land_fmus[2], fmu)
    sc = scenario.load(PAPER_SCENARIOS["VS"], [f'cell.fmu="{fmu}"'])
    assert check_cell_models(sc) == []
    shutil.copyfile(hill_fmu, fmu)
    os.utime(fmu, ns=(fmu.stat().st_atime_ns, fmu.stat().st_mtime_ns + 1_000_000))  # a later version
    assert any("has no variable 'gamma_exp'" in p for p in check_cell_models(sc))
    # and a scenario of the same file and text whose settings differ (made in code) is checked anew
    import dataclasses

    plain = scenario.load(PAPER_SCENARIOS["VS"])
    assert check_cell_models(plain) == []
    other = scenario.load(PAPER_SCENARIOS["VS"], ["cell.parameters.no_such_param=1.0"])
    mixed = dataclasses.replace(plain, settings=other.settings)
    assert any("no_such_param" in p for p in check_cell_models(mixed))


def test_different_cell_models_per_arm(hill_fmu, land_fmus):
    # ventricular Land model on the left, HillTwitch on the right: the arms push differently, so the
    # robot turns; the metadata records both FMUs
    sets = [
        "simulation.duration_s=3",
        f'cell.right_fmu="{hill_fmu}"',
        'cell.right_preset="none"',
        "cell.parameters={}",
        "cell.left_parameters={gamma_exp = 1.0}",
    ]
    sc = scenario.load(PAPER_SCENARIOS["VS"], sets)
    assert sc.fmu_path_for("L").name == "LandCardiomyocyte.fmu" and sc.fmu_path_for("R") == hill_fmu
    with CoSimulation(sc) as cs:
        result = cs.run()
        guids = {c.guid for c in cs.instances}
    col = {c: result.data[:, i] for i, c in enumerate(result.columns)}
    assert result.complete and len(guids) == 2
    assert abs(col["heading_rad"][-1]) > 1e-4  # an asymmetric robot does not go straight


def test_one_joint_can_run_its_own_cell_model(hill_fmu, land_fmus):
    # HillTwitch at the left J3 only, Land elsewhere: that joint's torque is HillTwitch's, the others
    # keep the Land model's
    sets = [
        "simulation.duration_s=1.5",
        "controller.enabled=false",
        f'cell.joints.L_J3.fmu="{hill_fmu}"',
        'cell.joints.L_J3.preset="none"',
        "cell.parameters={}",
        "cell.left_parameters={}",
        "cell.joints.L_J3.parameters={T_max = 2.0}",
    ]
    sc = scenario.load(PAPER_SCENARIOS["VS"], sets)
    assert sc.fmu_path_for("L", "J3") == hill_fmu and sc.fmu_path_for("L", "J2").name == "LandCardiomyocyte.fmu"
    assert sc.cell_parameters("L", "J3") == {"T_max": 2.0}
    with CoSimulation(sc) as cs:
        result = cs.run()
        guids = {c.guid for c in cs.instances}
    col = {c: result.data[:, i] for i, c in enumerate(result.columns)}
    assert result.complete and len(guids) == 2
    # T_max = 2 kPa: at most 2e3 Pa * 1e-7 m2 * 5e-4 m = 0.1 uN.m at L_J3, where R_J3 (Land) gives more
    assert np.max(np.abs(col["L_J3_tau_Nm"])) <= 0.1e-6 < np.max(np.abs(col["R_J3_tau_Nm"]))
    assert np.max(np.abs(col["L_J2_tau_Nm"])) == pytest.approx(np.max(np.abs(col["R_J2_tau_Nm"])), rel=0.05)


def test_per_joint_settings_are_validated(land_fmus):
    with pytest.raises(ScenarioError) as info:
        scenario.load(
            PAPER_SCENARIOS["VS"],
            [
                'cell.joints.L_J5.preset="atrial"',
                'cell.joints.R_J1.colour="red"',
                'cell.joints.R_J2.preset="martian"',
                "cell.joints.L_J1.parameters={no_such = 1.0}",
            ],
        )
    text = str(info.value)
    assert "cell.joints.L_J5: unknown joint" in text
    assert "cell.joints.R_J1.colour: unknown key" in text
    assert "cell.joints.R_J2.preset: 'martian' is not one of" in text


def test_a_joint_parameter_the_fmu_lacks_is_refused(land_fmus):
    with pytest.raises(ScenarioError) as info:
        load_checked(PAPER_SCENARIOS["VS"], ["cell.joints.L_J1.parameters={no_such = 1.0}"])
    assert (
        "cell.joints.L_J1.parameters.no_such: the FMU LandCardiomyocyte.fmu has no variable 'no_such' (joint L_J1)"
    ) in str(info.value)


def _arm_ratio_and_heading(overrides):
    sc = scenario.load(PAPER_SCENARIOS["VG"], ["simulation.duration_s=3.0", *overrides])
    with CoSimulation(sc) as cs:
        r = cs.run()
    c = {n: r.data[:, i] for i, n in enumerate(r.columns)}
    late = c["t_s"] > 1.5  # the gradient's gain acts from t = 1 s
    ratio = np.abs(c["R_J1_tau_Nm"][late]).max() / np.abs(c["L_J1_tau_Nm"][late]).max()
    return ratio, c["gain_R"][late].min(), c["heading_rad"][-1]


def test_a_torque_made_from_t_active_takes_the_arm_gain(land_fmus):
    # with torque_from_tension the orchestrator makes tau from T_active, so it must apply the steering
    # gain too (the FMU's gain input scales only the FMU's own tau): the weakened arm's torque follows
    # its gain (0.55) and the robot turns as with the FMU's tau (the stretch differs a little: 0.02)
    ratio_fmu, gain_r, heading_fmu = _arm_ratio_and_heading([])
    ratio, _, heading = _arm_ratio_and_heading(["cell.torque_from_tension=true"])
    assert gain_r == pytest.approx(0.55, abs=1e-3)
    assert 0.5 < ratio < 0.7 and abs(ratio - ratio_fmu) < 0.02
    assert heading < -1e-3 and np.sign(heading) == np.sign(heading_fmu)
