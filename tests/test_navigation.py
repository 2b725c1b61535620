"""Navigation: the metrics of a run towards a target, and a start heading that turns the whole
run without changing it."""

import math

import numpy as np
import pytest

from biobot_cosim.cosim.checks import load_checked
from biobot_cosim.cosim.orchestrator import CoSimulation
from biobot_cosim.paths import PAPER_SCENARIOS, SCENARIOS_DIR
from biobot_cosim.results.metrics import navigation


def _run(path, sets):
    with CoSimulation(load_checked(path, sets)) as cs:
        return cs.run()


def test_a_target_straight_ahead_is_reached_in_the_time_the_speed_implies(land_fmus):
    # no gradient, so no steering: the robot crawls straight at the target 0.25 mm ahead; the rod
    # enters the 0.05 mm circle after 0.20 mm, at 0.20 mm / speed (give or take a beat: the robot steps)
    sets = [
        "simulation.duration_s=9",
        "environment.target_x_m=2.5e-4",
        "environment.target_y_m=0.0",
        "environment.target_radius_m=5e-5",
    ]
    r = _run(PAPER_SCENARIOS["VS"], sets)
    m = r.metrics
    assert r.complete
    speed_m_s = m["speed_um_s"] * 1e-6
    assert m["time_to_target_s"] == pytest.approx(2.0e-4 / speed_m_s, abs=1.5)
    assert m["start_distance_mm"] == pytest.approx(0.25, abs=1e-3)
    assert m["closest_approach_mm"] < 0.05 and m["path_ratio"] == pytest.approx(1.0, abs=0.02)
    assert m["mean_abs_heading_error_deg"] < 1.0  # it never turned: no gradient
    assert abs(m["final_heading_error_deg"]) == pytest.approx(180.0, abs=1.0)  # it went past


def test_an_unreached_target_says_why():
    t = np.linspace(0, 10, 101)
    m = navigation(t, 1e-5 * t, 0 * t, 0 * t, (1e-3, 1e-3), 1e-4, 1.5)
    assert math.isnan(m["time_to_target_s"])
    # it passes beneath the target: closest at x = 1e-4 m (the run's end), 0.9 mm along, 1 mm up
    assert m["closest_approach_mm"] == pytest.approx(math.hypot(0.9, 1.0), rel=1e-6)
    assert m["mean_abs_heading_error_deg"] == pytest.approx(
        np.degrees(np.mean(np.arctan2(1e-3, 1e-3 - 1e-5 * t))), rel=1e-9
    )


def test_a_run_that_starts_inside_the_target_says_so(land_fmus):
    # issue 36: time_to_target_s 0 with a null_because saying "the target was not reached"
    sets = ["simulation.duration_s=2", "environment.target_x_m=0.0", "environment.target_y_m=0.0"]
    m = _run(
        PAPER_SCENARIOS["VS"], sets + ["environment.target_radius_m=1e-3", "simulation.stop_at_target=true"]
    ).metrics
    assert m["time_to_target_s"] == 0.0 and math.isnan(m["time_ratio"])
    assert m["null_because"]["time_ratio"] == "the run started inside the target"
    assert "not reached" not in " ".join(m["null_because"].values())


def test_the_heading_turned_is_positive_clockwise(land_fmus):
    # the documented sign of final_heading_deg: the negative of the change of heading_rad (clockwise, to the right)
    r = _run(PAPER_SCENARIOS["VG"], ["simulation.duration_s=6"])
    h = r.data[:, r.columns.index("heading_rad")]
    assert r.metrics["final_heading_deg"] == pytest.approx(-math.degrees(h[-1] - h[0]), rel=1e-12)
    assert r.metrics["final_heading_deg"] != 0.0


def test_the_start_heading_turns_the_run_and_changes_nothing_else(land_fmus):
    a = _run(PAPER_SCENARIOS["VS"], ["simulation.duration_s=3"])
    b = _run(PAPER_SCENARIOS["VS"], ["simulation.duration_s=3", "simulation.start_heading_deg=90"])
    # turned by 90 deg: world x of the first is world y of the second
    ia, ib = a.columns.index("rod_x_m"), b.columns.index("rod_y_m")
    assert b.data[-1, ib] == pytest.approx(a.data[-1, ia], rel=1e-3, abs=1e-9)
    for key in ("distance_mm", "forward_distance_mm", "final_heading_deg", "power_uW"):
        assert b.metrics[key] == pytest.approx(a.metrics[key], rel=1e-3, abs=1e-6), key


def test_the_navigation_scenarios_load():
    for f in sorted((SCENARIOS_DIR / "navigate").glob("[AV]_*.toml")):
        sc = load_checked(f)
        assert sc.environment.kind == "radial" and sc.environment.target_m == (5e-3, 0.0)


def test_the_papers_gradient_turns_with_the_start_heading(land_fmus):
    # the linear field is defined against the start heading: a gradient run started at 90 deg
    # steers exactly as one started at 0 (the paper's g_R = 0.55 side included)
    a = _run(PAPER_SCENARIOS["VG"], ["simulation.duration_s=3"])
    b = _run(PAPER_SCENARIOS["VG"], ["simulation.duration_s=3", "simulation.start_heading_deg=90"])
    g = [a.columns.index("gain_L"), a.columns.index("gain_R")]
    assert a.data[-1, g] == pytest.approx([1.0, 0.55], abs=0.02)
    assert b.data[-1, g] == pytest.approx(a.data[-1, g], abs=1e-6)
    assert b.metrics["final_heading_deg"] == pytest.approx(a.metrics["final_heading_deg"], rel=1e-3)
