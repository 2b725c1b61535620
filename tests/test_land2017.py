"""The NumPy Land 2017 reference against the check values of docs/land2017.md."""

import numpy as np
import pytest

from biobot_cosim.cells.land2017 import LandParameters, active_tension, h_lambda, rhs, steady_state

P = LandParameters()  # whole-organ set, T_ref = 120 kPa


@pytest.mark.parametrize(
    "lam, h", [(0.7176, 0.0), (0.87, 0.701), (0.9, 0.77), (1.0, 1.0), (1.1, 1.23), (1.2, 1.46), (1.3, 1.46)]
)
def test_h_lambda_check_values(lam, h):
    # docs/land2017.md lists these to 3 digits
    assert h_lambda(lam, P) == pytest.approx(h, abs=1e-3)


def test_steady_state_check_values():
    x = steady_state(1.0, 1.0, P)
    assert x[:4] == pytest.approx([0.6068, 0.0600, 0.3525, 0.2350], abs=1e-4)
    assert active_tension(x, 1.0, P) == pytest.approx(112.80, abs=0.01)
    assert active_tension(steady_state(0.5, 1.0, P), 1.0, P) == pytest.approx(28.98, abs=0.01)


def test_rhs_check_values():
    d = rhs([0.2609, 0.89, 0.0444, 0.0052, 0.0, 0.0], 0.504, 1.0, 100.0, P) / 1000.0  # per ms
    # the check values are given to 3 significant digits
    assert d == pytest.approx([0.00288, -0.00661, 0.00291, 0.00044, 1.0, 1.0], rel=5e-3, abs=5e-6)


def test_steady_state_is_a_fixed_point():
    x = steady_state(0.7, 1.05, P)
    assert np.max(np.abs(rhs(x, 0.7, 1.05, 0.0, P))) < 1e-9
