"""The implicit scheme against the fine-step explicit-friction reference, and its step convergence,
under the prescribed travelling-wave torques of biobot_cosim/mechanics/prescribed.py."""

import pytest

from biobot_cosim.cosim.schema import Simulation
from biobot_cosim.mechanics.prescribed import crawl_distance

DEFAULT_DT_S = Simulation().dt_physics_s  # the scenarios' default physics step


def _short(dt_s, scheme="implicit"):
    return crawl_distance(dt_s, actuate_s=0.3, settle_s=0.05, friction_scheme=scheme)


def test_default_step_matches_the_explicit_reference_over_one_stroke():
    # 0.3 s covers the first two joints' strokes; the default step (0.2 ms) is within 2 % of friction
    # as an explicit force at 1e-5 s (measured: -0.54 %; 0.1 ms: -0.22 %); 1 ms is not (-2.7 %)
    ref = _short(1e-5, "explicit")
    fine = _short(DEFAULT_DT_S)
    coarse = _short(1e-3)
    assert fine == pytest.approx(ref, rel=0.02)
    assert abs(coarse - ref) / ref > 0.02


@pytest.mark.slow
def test_six_seconds_against_the_explicit_reference_and_halving():
    # the limits of docs/mechanics.md: distance after 6 s within 2 % of the explicit reference;
    # halving the step changes it < 1 %
    ref = crawl_distance(1e-5, 6.0, friction_scheme="explicit")
    d = crawl_distance(DEFAULT_DT_S, 6.0)
    d_half = crawl_distance(DEFAULT_DT_S / 2, 6.0)
    assert d == pytest.approx(ref, rel=0.02)
    assert d_half == pytest.approx(d, rel=0.01)
