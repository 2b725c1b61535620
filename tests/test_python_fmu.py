"""An FMU built outside this repository's C toolchain (Python, packaged by pythonfmu3 during the
test) drives the robot through the same interface."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from biobot_cosim import scenario
from biobot_cosim.cell_interface import check_fmu
from biobot_cosim.main_paths import SCENARIOS_DIR
from biobot_cosim.orchestrator import CoSimulation

SOURCE = Path(__file__).parent / "fmu_sources" / "PyTwitch.py"


@pytest.fixture(scope="module")
def python_fmu(tmp_path_factory):
    out = tmp_path_factory.mktemp("pyfmu")
    subprocess.run([sys.executable, "-m", "pythonfmu3", "build", "-f", str(SOURCE), "-d", str(out)], check=True,
                   capture_output=True)
    return out / "PyTwitch.fmu"


def test_python_fmu_meets_the_interface(python_fmu):
    assert check_fmu(python_fmu) == []


def test_the_robot_crawls_with_a_python_fmu(python_fmu):
    sc = scenario.load(SCENARIOS_DIR / "hill_twitch.toml",
                       ["simulation.duration_s=1.5", f'cell.fmu="{python_fmu}"', "cell.parameters={T_max = 8.0}"])
    with CoSimulation(sc) as cs:
        result = cs.run()
    col = {c: result.data[:, i] for i, c in enumerate(result.columns)}
    assert result.complete
    # its twitch peaks at u = 1: T_max * A_film * d = 0.4 uN.m, through FMI 3.0 from Python
    assert np.max(np.abs(col["L_J1_tau_Nm"])) == pytest.approx(0.4e-6, rel=0.01)
    assert col["rod_x_m"][-1] - col["rod_x_m"][0] > 5e-6  # one beat moves it forward
