"""The implicit scheme against the fine-step explicit-friction reference, under the prescribed
travelling-wave torques of biobot_cosim/mechanics/prescribed.py (sampled at every step, so that
only the mechanics' own step differs)."""

import pytest

from biobot_cosim.cosim.schema import Simulation
from biobot_cosim.errors import SimulationError
from biobot_cosim.mechanics.prescribed import crawl_distance

DEFAULT = Simulation()  # the scenarios' default physics step and Jacobian refresh
DEFAULT_KINEMATICS_S = DEFAULT.dt_physics_s * DEFAULT.kinematics_every


def _cycle(dt_s, scheme="implicit", kinematics_every_s=DEFAULT_KINEMATICS_S):
    # one whole actuation cycle (1.5 s): the stick-slip events of the first strokes shift in time with
    # the step (2 % on the first stroke alone at 2 ms) and even out over the cycle
    return crawl_distance(
        dt_s, actuate_s=1.5, settle_s=0.05, friction_scheme=scheme, kinematics_every_s=max(kinematics_every_s, dt_s)
    )


@pytest.mark.slow  # a convergence check (about 10 s): the slow tier, which CI runs too
def test_the_default_step_matches_the_explicit_reference_over_a_cycle():
    # friction as an explicit force at 1e-5 s is the fine-step reference (docs/mechanics.md); the
    # default step (2 ms, Jacobians every 10 ms) is within 0.5 % of it (measured: -0.03 %)
    ref = _cycle(1e-5, "explicit", kinematics_every_s=2e-3)
    assert _cycle(DEFAULT.dt_physics_s) == pytest.approx(ref, rel=0.005)


def test_explicit_friction_fails_at_the_default_step():
    # why the scheme is implicit: the friction law is a damper with a 3e-5 s time constant; as an
    # explicit force at 2 ms the robot flips within 10 ms (or, with other refresh intervals, even the
    # split steps cannot converge)
    with pytest.raises(SimulationError, match="diverged|did not converge"):
        crawl_distance(DEFAULT.dt_physics_s, actuate_s=0.3, settle_s=0.05, friction_scheme="explicit")


@pytest.mark.slow
def test_six_seconds_against_the_explicit_reference_and_halving():
    # docs/mechanics.md: distance after 6 s within 0.5 % of the explicit reference; halving the step
    # changes it by less than 0.5 %
    ref = crawl_distance(1e-5, 6.0, friction_scheme="explicit")
    d = crawl_distance(DEFAULT.dt_physics_s, 6.0, kinematics_every_s=DEFAULT_KINEMATICS_S)
    d_half = crawl_distance(DEFAULT.dt_physics_s / 2, 6.0, kinematics_every_s=DEFAULT_KINEMATICS_S)
    assert d == pytest.approx(ref, rel=0.005)
    assert d_half == pytest.approx(d, rel=0.005)
