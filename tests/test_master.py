"""The master algorithms: which torque the mechanics sees over a communication step."""

import numpy as np
import pytest

from biobot_cosim.cosim import scenario
from biobot_cosim.cosim.master import MASTERS, GaussSeidel, Jacobi
from biobot_cosim.cosim.orchestrator import CoSimulation
from biobot_cosim.paths import PAPER_SCENARIOS

TAU_PREV, TAU_K, TAU_K1 = np.array([1.0, -2.0]), np.array([2.0, -1.0]), np.array([4.0, 3.0])


def test_jacobi_uses_only_what_is_known_at_the_start_of_the_step():
    start, end = Jacobi().mechanics_torques(TAU_K, TAU_K1, TAU_PREV, linear=False)
    assert np.array_equal(start, TAU_K) and np.array_equal(end, TAU_K)
    # linear: extrapolated from the last two communication points, never from the new torque
    start, end = Jacobi().mechanics_torques(TAU_K, TAU_K1, TAU_PREV, linear=True)
    assert np.array_equal(start, TAU_K) and np.array_equal(end, 2 * TAU_K - TAU_PREV)


def test_gauss_seidel_uses_the_cells_new_torque():
    start, end = GaussSeidel().mechanics_torques(TAU_K, TAU_K1, TAU_PREV, linear=False)
    assert np.array_equal(start, TAU_K1) and np.array_equal(end, TAU_K1)
    start, end = GaussSeidel().mechanics_torques(TAU_K, TAU_K1, TAU_PREV, linear=True)
    assert np.array_equal(start, TAU_K) and np.array_equal(end, TAU_K1)


def test_every_master_of_the_schema_exists():
    assert set(MASTERS) == {"jacobi", "gauss-seidel"}


def _distance(master: str, duration_s: float = 1.5) -> float:
    sc = scenario.load(
        PAPER_SCENARIOS["VS"],
        [f"simulation.duration_s={duration_s}", f'simulation.master="{master}"', "controller.enabled=false"],
    )
    with CoSimulation(sc) as cs:
        r = cs.run()
    x = r.data[:, r.columns.index("rod_x_m")]
    return x[-1] - x[0]


def test_the_two_masters_agree_at_the_default_step(land_fmus):
    # docs/numerical-checks.md: the masters differ by one communication step of torque lag, which at
    # the default step moves the distance by well under 1 %; a master that used the wrong torque
    # (say tau(t_k-1), or none) would not
    jacobi, gauss_seidel = _distance("jacobi"), _distance("gauss-seidel")
    assert gauss_seidel > 5e-6  # the robot moved
    assert jacobi == pytest.approx(gauss_seidel, rel=0.01)
