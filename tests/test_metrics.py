"""Each metric on a synthetic signal with a known answer."""

import numpy as np
import pytest

from biobot_cosim.cosim.controller import arm_gains
from biobot_cosim.environment.oxygen import LinearField
from biobot_cosim.results.metrics import cov_percent, heading_rate, mean_speed, phase_lags, strides

T = np.arange(0, 60.0001, 0.01)


def test_speed_and_strides_of_a_staircase():
    # 60 um per 1.5 s cycle, moving only during the first 0.3 s of each cycle
    phase = np.mod(T, 1.5)
    x = 60e-6 * (np.floor(T / 1.5) + np.clip(phase / 0.3, 0, 1))
    y = np.zeros_like(T)
    assert mean_speed(T, x, y, 6.0) == pytest.approx(40e-6, rel=1e-9)  # 6 s: a cycle boundary
    s = strides(T, x, y, 1.5, 6.0)
    assert s == pytest.approx(60e-6, rel=1e-6)
    assert cov_percent(s) == pytest.approx(0.0, abs=1e-6)


def test_cov():
    assert cov_percent([1.0, 3.0]) == pytest.approx(50.0)


def test_phase_lags_of_shifted_pulses():
    sig = [np.exp(-((np.mod(T - d, 1.5) - 0.2) ** 2) / 0.001) for d in (0.0, 0.25, 0.5, 0.75)]
    assert phase_lags(T, sig, 1.5, 5.0) == pytest.approx([0.25, 0.25, 0.25], abs=0.011)


def test_heading_rate():
    assert heading_rate(T, 0.002 * T + 0.1, 5.0) == pytest.approx(0.002, rel=1e-9)


def test_steering_gains_at_the_start_of_a_gradient_run():
    # the paper's gradient runs: Dx = -50 /m, legs 3 mm apart, k_p = 3 -> g_L = 1 (saturated), g_R = 0.55
    legs = np.array([[4e-3, 1.5e-3, 0.0], [4e-3, -1.5e-3, 0.0]])  # left, right anterior legs
    o2 = LinearField(1.0, -50.0, 0.0).value(legs[:, :2])
    g_l, g_r = arm_gains(o2[0], o2[1], 3.0, 0.005, 0.3, 1.0)
    assert g_l == 1.0
    assert g_r == pytest.approx(0.55, abs=1e-12)
    assert arm_gains(1.0, 1.004, 3.0, 0.005, 0.3, 1.0) == (1.0, 1.0)  # deadband
