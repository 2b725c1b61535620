"""An FMU built outside this repository's C toolchain (Python, packaged by pythonfmu3 during the
test) drives the robot through the same interface. Everything that loads such a binary runs in a
child process (helpers.in_child_process): pythonfmu3's library crashes now and then at exit."""

import numpy as np
import pytest
from helpers import in_child_process

from biobot_cosim.cells.interface import check_fmu
from biobot_cosim.cosim import scenario
from biobot_cosim.cosim.orchestrator import CoSimulation
from biobot_cosim.fmi.instance import FmuInstance
from biobot_cosim.paths import SCENARIOS_DIR


def _run_columns(scenario_path, overrides):
    """A run's signals by column name (in the child process)."""
    sc = scenario.load(scenario_path, overrides)
    with CoSimulation(sc) as cs:
        result = cs.run()
    return result.complete, {c: result.data[:, i] for i, c in enumerate(result.columns)}


@pytest.fixture(scope="module")
def python_fmu(python_fmu_builder):
    return python_fmu_builder("PyTwitch")


def test_python_fmu_meets_the_interface(python_fmu):
    assert check_fmu(python_fmu) == []


def test_the_robot_crawls_with_a_python_fmu(python_fmu):
    complete, col = in_child_process(
        _run_columns,
        SCENARIOS_DIR / "hill_twitch.toml",
        ["simulation.duration_s=1.5", f'cell.fmu="{python_fmu}"', "cell.parameters={T_max = 8.0}"],
    )
    assert complete
    # its twitch peaks at u = 1: T_max * A_film * d = 0.4 uN.m, through FMI 3.0 from Python
    assert np.max(np.abs(col["L_J1_tau_Nm"])) == pytest.approx(0.4e-6, rel=0.01)
    assert col["rod_x_m"][-1] - col["rod_x_m"][0] > 5e-6  # one beat moves it forward


MAPPING = (
    'cell.mapping={lambda = "stretch_pct", dlambda_dt = "stretch_rate", T_active = "stress", phase_offset = "delay"}'
)


@pytest.fixture(scope="module")
def tension_fmu(python_fmu_builder):
    return python_fmu_builder("PyTension")


def test_an_fmu_with_other_names_is_listed_then_mapped(tension_fmu):
    problems = check_fmu(tension_fmu)
    for role in ("lambda", "dlambda_dt", "gain", "tau", "phase_offset", "tau_sign"):
        assert any(p.startswith(f"{role}: missing") for p in problems), role
    mapping = {"lambda": "stretch_pct", "dlambda_dt": "stretch_rate", "T_active": "stress", "phase_offset": "delay"}
    assert check_fmu(tension_fmu, mapping=mapping, torque_from_tension=True) == []


def test_mapped_units_are_converted_in_the_robot(tension_fmu):
    complete, col = in_child_process(
        _run_columns,
        SCENARIOS_DIR / "hill_twitch.toml",
        [
            "simulation.duration_s=1.5",
            f'cell.fmu="{tension_fmu}"',
            "cell.parameters={}",
            "cell.torque_from_tension=true",
            MAPPING,
        ],
    )
    assert complete
    t = col["t_s"]
    # stress 8000 Pa * u * stretch/100 -> 8 kPa * A_film * d = 0.4 uN.m: the percent and Pa conversions
    # are right if the peak is 0.4 uN.m within the few-percent stretch of the joint
    assert np.max(np.abs(col["L_J1_tau_Nm"])) == pytest.approx(0.4e-6, rel=0.05)
    # the phase goes over in ms: J2 peaks 0.25 s after J1
    peaks = [t[np.argmax(np.abs(col[f"L_{j}_tau_Nm"]))] for j in ("J1", "J2")]
    assert peaks[1] - peaks[0] == pytest.approx(0.25, abs=0.005)
    # the orchestrator signs the torque: J3 and J4 pull the other way
    assert np.min(col["L_J3_tau_Nm"]) < 0 < np.max(col["L_J1_tau_Nm"])


@pytest.fixture(scope="module")
def me_fmu(python_fmu_builder):
    return python_fmu_builder("PyTwitchME")


def _alone(fmu):
    with FmuInstance(
        fmu, "alone", inputs=["lambda", "dlambda_dt", "gain"], outputs=["tau"], interface="model-exchange"
    ) as cell:
        cell.initialize(0.0)
        return cell.interface, max(cell.exchange(k * 2e-4, 2e-4, [1.0, 0.0, 1.0])[0] for k in range(1500))


@pytest.mark.slow  # a Python FMU built and integrated (about 2 s): the slow tier, which CI runs too
def test_a_model_exchange_fmu_is_integrated_by_the_orchestrator(me_fmu):
    # the activation a follows the twitch with a 20 ms lag: integrated here (RK4, 0.1 ms steps), its
    # peak is 0.975 of the twitch's, i.e. 0.39 of the 0.4 uN.m scale
    interface, alone = in_child_process(_alone, me_fmu)
    assert interface == "model-exchange"
    assert alone == pytest.approx(0.39e-6, rel=0.01)
    complete, col = in_child_process(
        _run_columns,
        SCENARIOS_DIR / "hill_twitch.toml",
        [
            "simulation.duration_s=0.3",
            f'cell.fmu="{me_fmu}"',
            "cell.parameters={}",
            'cell.fmi_interface="model-exchange"',
        ],
    )
    assert complete
    # in the robot the same FMU gives the same torque (it ignores the stretch)
    assert np.max(col["L_J1_tau_Nm"]) == pytest.approx(alone, rel=0.01)


def _fails():
    raise ValueError("raised in the child")


def test_a_failure_in_the_child_process_reaches_the_test():
    # the isolation must not hide failures: the child's exception is raised in the parent
    with pytest.raises(ValueError, match="raised in the child"):
        in_child_process(_fails)
