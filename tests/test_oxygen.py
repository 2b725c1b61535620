"""The O2 field kinds against their closed forms, the grid's interpolation and its errors, and the
controller's two gain sources."""

import math

import numpy as np
import pytest

from biobot_cosim.controllers.laws import difference_gains as arm_gains
from biobot_cosim.controllers.laws import local_gains
from biobot_cosim.cosim.controller import Steering
from biobot_cosim.cosim.schema import Controller
from biobot_cosim.environment.oxygen import (
    GridField,
    LinearField,
    OutsideFieldError,
    OxygenSettings,
    RadialField,
    field_from,
    heading_error_rad,
    load_grid,
)
from biobot_cosim.errors import SimulationError


def test_linear_field_is_the_papers_lateral_gradient():
    f = field_from(OxygenSettings(dO2_dx_per_m=-50.0, dO2_dy_per_m=10.0))
    # 1 mm to the right (world y = -1 mm) and 2 mm ahead: 1 - 50 * 0.001 + 10 * 0.002
    assert f.value([[2e-3, -1e-3]])[0] == pytest.approx(0.97, abs=1e-12)
    # the gradient in world axes: d/dx = dO2_dy, d/dy = -dO2_dx
    assert f.gradient([[0.0, 0.0]])[0] == pytest.approx([10.0, 50.0])


def test_radial_field_rises_linearly_from_the_core_and_is_flat_beyond_its_radius():
    f = field_from(OxygenSettings(kind="radial", O2_min=0.6, centre_x_m=5e-3, centre_y_m=1e-3, radius_m=8e-3))
    assert isinstance(f, RadialField)
    assert f.value([[5e-3, 1e-3]])[0] == pytest.approx(0.6)  # at the centre
    # 3-4-5 triangle: 5 mm from the centre, 5/8 of the way up: 0.6 + 0.4 * 5 / 8 = 0.85
    assert f.value([[8e-3, 5e-3]])[0] == pytest.approx(0.85)
    assert f.value([[5e-3 + 9e-3, 1e-3]])[0] == pytest.approx(1.0)  # beyond the radius
    g = f.gradient([[8e-3, 5e-3], [20e-3, 1e-3]])
    assert g[0] == pytest.approx(np.array([0.6, 0.8]) * 0.4 / 8e-3)  # 50 /m, pointing away from the centre
    assert g[1] == pytest.approx([0.0, 0.0])
    # the gradient matches the field's finite difference
    p, h = np.array([7e-3, -2e-3]), 1e-7
    fd = [(f.value([p + e])[0] - f.value([p - e])[0]) / (2 * h) for e in (np.array([h, 0]), np.array([0, h]))]
    assert f.gradient([p])[0] == pytest.approx(fd, rel=1e-6)


def _known(x, y):  # bilinear functions are reproduced exactly by bilinear interpolation
    return 0.5 + 20.0 * x - 30.0 * y + 4000.0 * x * y


def test_grid_interpolation_reproduces_a_bilinear_function_and_approximates_a_smooth_one(tmp_path):
    xs, ys = np.linspace(-2e-3, 6e-3, 9), np.linspace(-3e-3, 3e-3, 7)
    X, Y = np.meshgrid(xs, ys)  # rows along y, columns along x: the file's layout
    np.savetxt(tmp_path / "bilinear.csv", _known(X, Y), delimiter=",")
    env = OxygenSettings(
        kind="grid", grid_file=str(tmp_path / "bilinear.csv"), grid_x_m=(-2e-3, 6e-3), grid_y_m=(-3e-3, 3e-3)
    )
    f = field_from(env)
    rng = np.random.default_rng(3)
    pts = np.column_stack([rng.uniform(-2e-3, 6e-3, 50), rng.uniform(-3e-3, 3e-3, 50)])
    assert f.value(pts) == pytest.approx(_known(pts[:, 0], pts[:, 1]), abs=1e-12)
    gx = 20.0 + 4000.0 * pts[:, 1]
    gy = -30.0 + 4000.0 * pts[:, 0]
    assert f.gradient(pts) == pytest.approx(np.column_stack([gx, gy]), rel=1e-9, abs=1e-9)
    # a smooth field on a 1 mm grid: the bilinear error is at most (h^2 / 8) (max|f_xx| + max|f_yy|)
    # = 1e-6 / 8 * 2 / (2e-3)^2 = 0.0625 (and not zero: the points lie between the nodes)
    smooth = 1 + np.cos(X / 2e-3) * np.cos(Y / 2e-3)
    np.save(tmp_path / "smooth.npy", smooth)
    g = GridField(load_grid(tmp_path / "smooth.npy"), (-2e-3, 6e-3), (-3e-3, 3e-3))
    exact = 1 + np.cos(pts[:, 0] / 2e-3) * np.cos(pts[:, 1] / 2e-3)
    assert 0.01 < np.max(np.abs(g.value(pts) - exact)) <= 0.0625


def test_a_point_outside_the_grid_is_an_error_naming_it_and_the_extent(tmp_path):
    np.save(tmp_path / "g.npy", np.ones((3, 4)))
    f = GridField(load_grid(tmp_path / "g.npy"), (0.0, 3e-3), (0.0, 2e-3), source="g.npy")
    with pytest.raises(OutsideFieldError, match=r"g.npy: the point \(3.5, 1\) mm lies outside .*x 0..3 mm, y 0..2 mm"):
        f.value([[1e-3, 1e-3], [3.5e-3, 1e-3]])
    assert f.value([[3e-3, 2e-3]])[0] == 1.0  # the corner itself is inside


@pytest.mark.parametrize(
    ("content", "suffix", "message"),
    [
        ("1,2\n3,x\n", ".csv", "not a table of numbers"),
        ("1,2,3\n", ".csv", "at least 2 x 2"),
        ("1,2\n-3,4\n", ".csv", "finite and >= 0"),
        ("", ".png", "must be .csv or .npy"),
        ("\x93NUMPY junk", ".npy", "not a table of numbers"),
    ],
)
def test_bad_grid_files_are_refused_naming_the_file(tmp_path, content, suffix, message):
    path = tmp_path / f"field{suffix}"
    path.write_text(content)
    with pytest.raises(ValueError, match=message) as info:
        load_grid(path)
    assert str(path) in str(info.value)
    with pytest.raises(ValueError, match="no such grid file"):
        load_grid(tmp_path / "missing.csv")
    (tmp_path / "grid.csv").mkdir()
    with pytest.raises(ValueError, match=r"grid\.csv: is a folder, not a grid file"):
        load_grid(tmp_path / "grid.csv")


def test_grid_settings_need_their_file_and_extent():
    with pytest.raises(ValueError, match="grid_file: required"):
        OxygenSettings(kind="grid", grid_x_m=(0.0, 1.0), grid_y_m=(0.0, 1.0))
    with pytest.raises(ValueError, match=r"grid_x_m: \[1.0, 0.0\] must be \[min, max\]"):
        OxygenSettings(kind="grid", grid_file="a.csv", grid_x_m=(1.0, 0.0), grid_y_m=(0.0, 1.0))
    with pytest.raises(ValueError, match="O2_min"):
        OxygenSettings(kind="radial", O2_min=1.5)


def test_the_two_gain_sources():
    # the paper's law: delta = O2_R - O2_L = -0.15 -> g_R = 1 - 3 * 0.15 = 0.55, g_L saturated at 1
    assert arm_gains(1.0, 0.85, 3.0, 0.005, 0.3, 1.0) == pytest.approx((1.0, 0.55))
    # local: each arm's gain is its own O2 / O2_ref, clipped
    assert local_gains(0.9, 0.2, 1.0, 0.3, 1.0) == pytest.approx((0.9, 0.3))
    legs = np.array([[1e-3, 1.5e-3, 0.0], [1e-3, -1.5e-3, 0.0]])  # left, right anterior legs
    env = OxygenSettings(kind="radial", O2_min=0.6, centre_x_m=1e-3, centre_y_m=-4e-3, radius_m=8e-3)
    local = Steering(Controller(gain_source="local", t_enable_s=0.0), env).gains(0.0, lambda: legs, 1)
    o2 = field_from(env).value(legs[:, :2])
    assert local == pytest.approx(tuple(o2))  # (0.6 + 0.4 * 5.5 / 8, 0.6 + 0.4 * 2.5 / 8)


def test_a_grid_the_legs_leave_ends_the_run_with_the_time(tmp_path):
    np.save(tmp_path / "g.npy", np.ones((2, 2)))
    env = OxygenSettings(kind="grid", grid_file=str(tmp_path / "g.npy"), grid_x_m=(0.0, 1e-3), grid_y_m=(0.0, 1e-3))
    steering = Steering(Controller(t_enable_s=0.0), env)
    with pytest.raises(SimulationError, match=r"O2 field: .* lies outside .*\(t = 2.5 s, environment\)"):
        steering.gains(2.5, lambda: np.array([[2e-3, 0.0, 0.0], [0.0, 0.0, 0.0]]), 1)


def test_an_event_moves_the_field_and_a_bad_one_names_its_key_and_time():
    steering = Steering(Controller(t_enable_s=0.0), OxygenSettings(kind="radial", O2_min=0.5, radius_m=4e-3))
    legs = lambda: np.array([[2e-3, 0.0, 0.0], [2e-3, -1e-3, 0.0]])  # noqa: E731
    before = steering.field.value([[2e-3, 0.0]])[0]
    steering.set("environment", "centre_x_m", 2e-3, t_s=10.0)
    assert before == pytest.approx(0.75) and steering.field.value([[2e-3, 0.0]])[0] == pytest.approx(0.5)
    steering.gains(10.0, legs, 1)
    with pytest.raises(SimulationError, match=r"event environment.kind = 'grid': .*grid_file.*\(t = 20 s, events\)"):
        steering.set("environment", "kind", "grid", t_s=20.0)


def test_heading_error_is_the_signed_angle_to_the_target():
    # at the origin heading +x, a target at 45 deg to the left: +45 deg; behind: pi (wrapped)
    err = heading_error_rad([0.0, 0.0, math.pi / 2], [[0, 0], [0, 0], [0, 0]], (1e-3, 1e-3))
    assert np.degrees(err) == pytest.approx([45.0, 45.0, -45.0])
    assert LinearField(1.0, 0.0, 0.0).value([[0, 0]])[0] == 1.0


def test_a_grid_scenario_reads_its_file_relative_to_itself_and_names_the_key_when_it_cannot(tmp_path):
    from biobot_cosim.cosim import scenario
    from biobot_cosim.errors import ScenarioError
    from biobot_cosim.paths import PAPER_SCENARIOS

    (tmp_path / "fields").mkdir()
    np.savetxt(tmp_path / "fields" / "o2.csv", np.full((3, 3), 0.8), delimiter=",")
    f = tmp_path / "grid.toml"
    f.write_text(
        f'extends = "{PAPER_SCENARIOS["VG"]}"\n[environment]\nkind = "grid"\ngrid_file = "fields/o2.csv"\n'
        "grid_x_m = [-0.01, 0.01]\ngrid_y_m = [-0.01, 0.01]\n"
    )
    sc = scenario.load(f)
    assert sc.settings.environment.grid_file == str(tmp_path / "fields" / "o2.csv")
    assert field_from(sc.settings.environment).value([[0.0, 0.0]])[0] == pytest.approx(0.8)
    f.write_text(f.read_text().replace("fields/o2.csv", "fields/none.csv"))
    with pytest.raises(ScenarioError) as info:
        scenario.load(f)
    assert info.value.problems == [f"{f}: environment.grid_file: {tmp_path / 'fields' / 'none.csv'}: no such grid file"]


def test_events_are_checked_against_the_scenarios_own_sections(tmp_path):
    from biobot_cosim.cosim import scenario
    from biobot_cosim.errors import ScenarioError
    from biobot_cosim.paths import PAPER_SCENARIOS

    np.savetxt(tmp_path / "o2.csv", np.full((3, 3), 0.8), delimiter=",")
    base = (
        f'extends = "{PAPER_SCENARIOS["VG"]}"\n[environment]\ngrid_file = "o2.csv"\n'
        "grid_x_m = [-0.02, 0.02]\ngrid_y_m = [-0.02, 0.02]\ntarget_x_m = 0.004\ntarget_y_m = 0.0\n"
    )

    def load(events: str):
        f = tmp_path / "ev.toml"
        f.write_text(base + events)
        return scenario.load(f)

    # a switch to the grid the scenario describes is accepted
    sc = load('[[events]]\nt_s = 2.0\nset = "environment.kind"\nvalue = "grid"\n')
    assert [e.set for e in sc.events] == ["environment.kind"]
    # a target moved is not (issue 36: the run stopped at the old target and every navigation metric measured
    # from it, while the scenario said the new one)
    with pytest.raises(ScenarioError, match=r"events\[0\].set: 'environment.target_x_m': the target is the run's"):
        load('[[events]]\nt_s = 3.0\nset = "environment.target_x_m"\nvalue = 0.006\n')
    with pytest.raises(
        ScenarioError,
        match=r"events\[0\]: at t = 2.0 s, controller.gain_min = 1.5: gain_min: 1.5 is "
        r"greater than gain_max",
    ):
        load('[[events]]\nt_s = 2.0\nset = "controller.gain_min"\nvalue = 1.5\n')
    with pytest.raises(ScenarioError, match=r"events\[0\].t_s: 100.0 is after the end of the run"):
        load('[[events]]\nt_s = 100.0\nset = "controller.k_p"\nvalue = 1.0\n')
    with pytest.raises(ScenarioError, match=r"events\[0\].value: 'x' is not a valid controller.k_p: Input should be"):
        load('[[events]]\nt_s = 1.0\nset = "controller.k_p"\nvalue = "x"\n')
