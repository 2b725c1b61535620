"""The contact laws as functions."""

import numpy as np
import pytest

from biobot_cosim.mechanics.force_laws import (
    FrictionParameters,
    forward_friction,
    forward_friction_with_slope,
    lateral_friction,
    lateral_friction_with_slope,
    normal_force,
    normal_force_with_slope,
)

P = FrictionParameters()
FWD = P.forward_law_si()
FN = 26.9e-6  # N, the paper's static corner-leg load


def test_continuous_through_zero():
    v = np.array([-1e-9, 0.0, 1e-9])
    f = forward_friction(v, FN, **FWD)
    assert f[1] == 0.0
    assert abs(f[0]) < 1e-9 and abs(f[2]) < 1e-9  # 1 nm/s moves the force by far less than 1 nN


def test_resistance_at_1_mm_per_s_matches_the_formula():
    # |v| = 1 mm/s = 5 v_reg: tanh(5) = 0.99991, exp(-(10)^2) = 0
    s = np.tanh(5.0)
    mu_fwd = 0.5 * (1 + s) * P.mu_k_fwd + 0.5 * (1 - s) * P.mu_k_bwd
    mu_bwd = 0.5 * (1 - s) * P.mu_k_fwd + 0.5 * (1 + s) * P.mu_k_bwd
    assert forward_friction(1e-3, FN, **FWD) == pytest.approx(-s * (mu_fwd * FN + 0.01 * 1e-3), rel=1e-12)
    assert forward_friction(-1e-3, FN, **FWD) == pytest.approx(s * (mu_bwd * FN + 0.01 * 1e-3), rel=1e-12)
    # the ratchet: the Coulomb part backward is about 10x the forward one (mu_k 1.0 vs 0.1); the
    # viscous part (sigma |v| = 10 uN at 1 mm/s) is the same both ways
    visc = np.tanh(5.0) * 0.01 * 1e-3
    back = abs(forward_friction(-1e-3, FN, **FWD)) - visc
    fwd = abs(forward_friction(1e-3, FN, **FWD)) - visc
    assert back / fwd > 8


def test_slopes_match_finite_differences():
    v = np.linspace(-1e-3, 1e-3, 41) + 1.234e-6
    h = 1e-10
    _, d, _ = forward_friction_with_slope(v, FN, **FWD)
    fd = (forward_friction(v + h, FN, **FWD) - forward_friction(v - h, FN, **FWD)) / (2 * h)
    assert d == pytest.approx(fd, rel=1e-5, abs=1e-9)
    _, dl, _ = lateral_friction_with_slope(v, FN, P.mu_lat, P.v_reg_m_s, P.sigma_visc_N_s_m)
    fdl = (
        lateral_friction(v + h, FN, P.mu_lat, P.v_reg_m_s, P.sigma_visc_N_s_m)
        - lateral_friction(v - h, FN, P.mu_lat, P.v_reg_m_s, P.sigma_visc_N_s_m)
    ) / (2 * h)
    assert dl == pytest.approx(fdl, rel=1e-5, abs=1e-9)


def test_stiff_damper_slope_at_zero():
    # dF/dv at v = 0 is about 0.09 N.s/m per corner leg: (mu_s,fwd + mu_s,bwd)/2 F_n / v_reg
    # (docs/mechanics.md: the stiff damper that makes explicit friction unstable)
    _, d, _ = forward_friction_with_slope(0.0, FN, **FWD)
    assert -d == pytest.approx(0.09, rel=0.05)


def test_normal_force_penalty():
    assert normal_force(13e-6, 0.0, 2.0, 0.5) == pytest.approx(26e-6)
    assert normal_force(-1e-6, 0.0, 2.0, 0.5) == 0.0
    assert normal_force(1e-6, -1.0, 2.0, 0.5) == 0.0  # separating fast: no pull


def test_normal_force_is_continuous_at_touch_down_with_a_transition_width():
    # without s(d, w) the damping term jumps by b d_dot = 0.5 N.s/m * 1 mm/s = 0.5 mN at d = 0
    d = np.array([-1e-12, 1e-12])
    assert np.ptp(normal_force(d, 1e-3, 2.0, 0.5, w=1e-6)) < 1e-9
    assert np.ptp(normal_force(d, 1e-3, 2.0, 0.5, w=0.0)) == pytest.approx(0.5e-3, rel=1e-6)
    assert normal_force(2e-6, 0.0, 2.0, 0.5, w=1e-6) == pytest.approx(4e-6)  # full force beyond w


def test_normal_force_slope_in_the_implicit_step():
    dt, d0, w = 1e-3, 0.4e-6, 1e-6
    v = np.linspace(-1e-3, 1e-3, 9)
    _, slope = normal_force_with_slope(d0 + dt * v, v, 2.0, 0.5, w, dt)
    h = 1e-9
    fd = (normal_force(d0 + dt * (v + h), v + h, 2.0, 0.5, w) - normal_force(d0 + dt * (v - h), v - h, 2.0, 0.5, w)) / (
        2 * h
    )
    assert slope == pytest.approx(fd, rel=1e-5, abs=1e-9)


def test_friction_slopes_with_respect_to_the_normal_force():
    v = np.array([-3e-4, -1e-5, 2e-5, 4e-4])
    h = 1e-9
    _, _, dfn = forward_friction_with_slope(v, FN, **FWD)
    fd = (forward_friction(v, FN + h, **FWD) - forward_friction(v, FN - h, **FWD)) / (2 * h)
    assert dfn == pytest.approx(fd, rel=1e-6)
    _, _, dln = lateral_friction_with_slope(v, FN, P.mu_lat, P.v_reg_m_s, P.sigma_visc_N_s_m)
    assert dln == pytest.approx(-np.tanh(v / P.v_reg_m_s) * P.mu_lat, rel=1e-12)
