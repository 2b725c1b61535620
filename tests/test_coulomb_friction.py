"""The coulomb friction law (friction.law = "coulomb", docs/mechanics.md): its slopes, the friction set
and maximum dissipation, creep that falls with eps below the static limit and sliding above it, for a
leg and for the whole robot."""

import numpy as np
import pytest

from biobot_cosim.mechanics.force_laws import FrictionParameters, coulomb_friction_with_slope
from biobot_cosim.mechanics.world import Mechanics

P = FrictionParameters(law="coulomb")
FN = 26.9e-6  # N, the paper's static corner-leg load


def test_slopes_match_finite_differences_on_both_halves_of_the_set():
    rng = np.random.default_rng(1)
    vf = rng.uniform(-2e-5, 2e-5, 40)
    vl = rng.uniform(-2e-5, 2e-5, 40)
    h = 1e-12
    _, _, dff, dfl, dll = coulomb_friction_with_slope(vf, vl, FN, P, speed0=0.0)
    f = lambda a, b: coulomb_friction_with_slope(a, b, FN, P, speed0=0.0)  # noqa: E731
    fd_ff = (f(vf + h, vl)[0] - f(vf - h, vl)[0]) / (2 * h)
    fd_fl = (f(vf, vl + h)[0] - f(vf, vl - h)[0]) / (2 * h)
    fd_lf = (f(vf + h, vl)[1] - f(vf - h, vl)[1]) / (2 * h)
    fd_ll = (f(vf, vl + h)[1] - f(vf, vl - h)[1]) / (2 * h)
    scale = np.max(np.abs(dff))
    # the slope is the Hessian of a potential: symmetric (dF_f/dv_l = dF_l/dv_f), and as finite differences
    for got, fd in ((dff, fd_ff), (dfl, fd_fl), (dfl, fd_lf), (dll, fd_ll)):
        assert got == pytest.approx(fd, abs=1e-5 * scale)


def test_a_sliding_leg_pushes_back_from_the_boundary_of_the_friction_set_in_the_direction_of_maximum_dissipation():
    law = FrictionParameters(law="coulomb", sigma_visc_N_s_m=0.0)
    angles = np.linspace(0, 2 * np.pi, 37)[:-1] + 0.01
    speed = 1e-3  # 1600 eps: the regularisation moves the force by (eps/v)^2 / 2
    vf, vl = speed * np.cos(angles), speed * np.sin(angles)
    f_f, f_l, *_ = coulomb_friction_with_slope(vf, vl, FN, law)
    a = np.where(vf > 0, law.mu_k_fwd, law.mu_k_bwd)  # 1 mm/s: the Stribeck factor is exp(-100)
    on_set = (f_f / a) ** 2 + (f_l / law.mu_lat) ** 2
    assert on_set == pytest.approx(FN**2, rel=1e-6)
    # maximum dissipation: of all forces in the set, the law's does the most negative work on the slip
    t = np.linspace(0, 2 * np.pi, 20001)
    boundary_f = FN * np.cos(t) * np.where(np.cos(t) < 0, law.mu_k_fwd, law.mu_k_bwd)
    boundary_l = FN * law.mu_lat * np.sin(t)
    best = np.min(np.outer(vf, boundary_f) + np.outer(vl, boundary_l), axis=1)
    assert f_f * vf + f_l * vl == pytest.approx(best, rel=1e-6)


def _steady_speed(load_N, law, speed0=None, low_m_s=0.0):
    """The forward slip speed above ``low_m_s`` at which the law balances a constant forward load on one
    leg (lateral 0)."""
    from scipy.optimize import brentq  # here: SciPy's optimize is 0.3 s of every worker's collection

    def balance(v):
        return coulomb_friction_with_slope(v, 0.0, FN, law, speed0=abs(v) if speed0 is None else speed0)[0] + load_N

    return brentq(balance, low_m_s, 1.0, xtol=1e-16, rtol=1e-14)


def test_a_leg_under_a_load_below_the_static_limit_creeps_in_proportion_to_eps():
    load = 0.5 * P.mu_s_fwd * FN  # half the forward static limit
    speeds = [_steady_speed(load, P.model_copy(update={"eps_m_s": e}), speed0=0.0) for e in (4e-6, 1e-6, 2.5e-7)]
    assert speeds[1] / speeds[0] == pytest.approx(0.25, rel=0.01)
    assert speeds[2] / speeds[1] == pytest.approx(0.25, rel=0.01)
    assert speeds[0] < 4e-6  # never faster than eps: stiction in the limit


def test_a_leg_under_a_load_above_the_static_limit_slides_against_the_kinetic_coefficient():
    law = P.model_copy(update={"sigma_visc_N_s_m": 0.0})
    load = 1.01 * law.mu_k_fwd * FN  # above mu_k: it accelerates until the Stribeck excess is 1 % of mu_k
    v = _steady_speed(load, law, low_m_s=law.v_s_m_s)
    # at steady sliding the force is mu(v) F_n: mu_k plus the Stribeck excess at v, here 1 % of mu_k; the
    # regularisation takes (eps / v)^2 / 2 of it, 5e-6 at v = 0.2 mm/s
    excess = (law.mu_s_fwd - law.mu_k_fwd) * np.exp(-((v / law.v_s_m_s) ** 2))
    assert (law.mu_k_fwd + excess) * FN == pytest.approx(load, rel=2e-5)
    assert v > law.v_s_m_s  # sliding, far beyond eps


def _push(force_N, eps_m_s):
    """Rod speed (m/s) of the robot with the coulomb law under a constant forward push, after 1 s."""
    friction = FrictionParameters(law="coulomb", eps_m_s=eps_m_s)
    with Mechanics(friction=friction, dt_s=1e-3, kinematics_every=5) as m:
        m.advance(500)
        m.set_external_force([force_N, 0.0, 0.0])
        m.advance(1000)
        x0 = m.rod_position_m[0]
        m.advance(500)
        fn = m.state().leg_normal_forces_N
        return (m.rod_position_m[0] - x0) / 0.5, fn, m.halvings


def test_the_robot_pushed_below_its_static_limit_creeps_in_proportion_to_eps():
    weight = 10.8e-6 * 9.81
    push = 0.5 * 0.15 * weight  # half of mu_s,fwd times the weight
    v1, _, h1 = _push(push, 4e-6)
    v2, _, h2 = _push(push, 1e-6)
    assert 0 < v1 < 4e-6
    # measured 1.504 and 0.393 um/s: 0.261. Not exactly 1/4: the arms' elastic deformation under the push
    # relaxes through the creep, the slower the smaller eps, and adds to what 0.5 s measures
    assert v2 / v1 == pytest.approx(0.25, rel=0.1)
    assert h1 == h2 == 0


def test_the_robot_pushed_above_its_static_limit_slides_against_kinetic_friction_and_viscosity():
    push = 30e-6  # N, above mu_s,fwd times the weight (15.9 uN)
    v, fn, _ = _push(push, P.eps_m_s)
    mu = P.mu_k_fwd + (P.mu_s_fwd - P.mu_k_fwd) * np.exp(-((v / P.v_s_m_s) ** 2))
    touching = fn > 0
    # every loaded leg slides at the rod's speed (measured 193 um/s): the push balances mu(v) sum(F_n) +
    # sigma v per leg
    assert mu * np.sum(fn) + P.sigma_visc_N_s_m * v * np.sum(touching) == pytest.approx(push, rel=0.02)
    assert v > P.v_s_m_s  # sliding: the Stribeck excess is below exp(-1)


def test_the_explicit_friction_reference_is_refused_with_the_coulomb_law():
    with pytest.raises(ValueError, match="explicit.*paper law"):
        Mechanics(friction=P, dt_s=1e-5, kinematics_every=5, friction_scheme="explicit")


def test_a_film_colours_a_leg_as_sticking_inside_its_own_laws_band():
    from biobot_cosim.results.film import slip_band_m_s

    assert slip_band_m_s({}) == 2e-4  # the paper's law: v_reg_m_s
    assert slip_band_m_s({"law": "coulomb", "eps_m_s": 1e-6}) == 1e-6
    assert slip_band_m_s({"law": "coulomb"}) == P.eps_m_s


def test_a_leg_at_the_edge_of_contact_does_not_stall_the_solve():
    # a point of studies/calibrate_physical.toml (VG, supports 0.86 um up) stalled at t = 2.364 s: the held
    # normal forces cycled from refresh to refresh and never agreed to 1e-4. The solve now relaxes them and
    # stops refreshing after MAX_REFRESHES; the run completes
    from biobot_cosim.cosim.checks import load_checked
    from biobot_cosim.cosim.orchestrator import CoSimulation
    from biobot_cosim.paths import PAPER_SCENARIOS

    point = [
        'cell.stretch_sign="common"',
        'robot.corner_leg_attachment="outer"',
        'friction.law="coulomb"',
        "cell.parameters.gamma_exp=1.0261711661008854",
        "robot.support_clearance_m=8.635142763766124e-07",
        "robot.stop_angle_rad=0.2037620847733236",
        "robot.joint_damping_N_m_s_rad=7.219677082108807e-08",
        "robot.contact_transition_width_m=3.96649182341518e-06",
        "simulation.duration_s=2.5",
    ]
    with CoSimulation(load_checked(PAPER_SCENARIOS["VG"], point)) as cs:
        result = cs.run(keep_rows=False)
    assert result.complete, result.message


def test_the_papers_scenarios_stay_on_its_law_and_the_physical_and_designed_ones_are_on_the_coulomb_law():
    from biobot_cosim.cosim.checks import load_checked
    from biobot_cosim.paths import CHECKOUT_DIR, PAPER_SCENARIOS

    for c, path in PAPER_SCENARIOS.items():
        assert load_checked(path).friction.law == "paper", c
        physical = load_checked(CHECKOUT_DIR / "scenarios" / "physical" / f"{c}.toml")
        assert physical.friction.law == "coulomb" and physical.name == c
    navigate = CHECKOUT_DIR / "scenarios" / "navigate"
    assert load_checked(navigate / "designed.toml").friction.law == "coulomb"
    assert load_checked(navigate / "designed_paper_law.toml").friction.law == "paper"
