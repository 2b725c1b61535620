"""Each metric on a synthetic signal with a known answer."""

import numpy as np
import pytest

from biobot_cosim.controllers.laws import difference_gains as arm_gains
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


def _synthetic_run(v_m_s=20e-6, turn_rad_s=-2e-3, p_abs_W=1e-7, p_pos_W=6e-8, p_net_W=2e-8):
    """Every recorded column of the default robot, zero except a straight crawl that turns right
    and work signals growing at the given powers."""
    from biobot_cosim.cosim.recorder import signal_names
    from biobot_cosim.mechanics.robot import RobotParameters, build_layout

    columns = signal_names(build_layout(RobotParameters()))
    data = np.zeros((len(T), len(columns)))
    col = {c: i for i, c in enumerate(columns)}
    heading = turn_rad_s * T
    # the path of a robot turning at a constant rate: x, y from the integrated heading
    data[:, col["t_s"]] = T
    data[:, col["heading_rad"]] = heading
    data[:, col["rod_x_m"]] = np.concatenate([[0], np.cumsum(v_m_s * np.cos(heading[:-1]) * np.diff(T))])
    data[:, col["rod_y_m"]] = np.concatenate([[0], np.cumsum(v_m_s * np.sin(heading[:-1]) * np.diff(T))])
    data[:, col["absolute_work_J"]] = p_abs_W * T
    data[:, col["positive_work_J"]] = p_pos_W * T
    data[:, col["work_J"]] = p_net_W * T
    data[:, [i for c, i in col.items() if c.endswith("_alpha")]] = 1.0
    return columns, data


def test_the_papers_definitions_of_speed_power_heading_rate_and_lateral_displacement():
    from biobot_cosim.results.metrics import MetricsContext, compute_metrics

    columns, data = _synthetic_run()
    ctx = MetricsContext(t_start_s=5.0, period_s=1.5, A_film_m2=1e-7, moment_arm_m=5e-4, weight_N=1.06e-4)
    m = compute_metrics(columns, data, ctx)
    x, y = data[-1, columns.index("rod_x_m")], data[-1, columns.index("rod_y_m")]
    distance = np.hypot(x, y)
    assert m["speed_um_s"] == pytest.approx(distance / 60.0 * 1e6, rel=1e-12)  # distance / time
    assert m["power_uW"] == pytest.approx(0.1, rel=1e-9)  # the absolute work's rate, t >= 5 s
    assert m["positive_power_uW"] == pytest.approx(0.06, rel=1e-9)
    assert m["net_power_uW"] == pytest.approx(0.02, rel=1e-9)
    final = np.degrees(2e-3 * 60.0)  # turned right: positive
    assert m["final_heading_deg"] == pytest.approx(final, rel=1e-9)
    assert m["heading_rate_deg_s"] == pytest.approx(final / 60.0, rel=1e-9)  # final / time, not the fit
    assert m["lateral_displacement_mm"] == pytest.approx(np.sin(np.radians(final)) * distance * 1e3, rel=1e-9)
    assert m["lateral_deviation_mm"] == pytest.approx(-y * 1e3, rel=1e-9)  # measured, to the right
    assert m["cost_of_transport"] == pytest.approx(1e-7 / (1.06e-4 * distance / 60.0), rel=1e-9)


def test_absolute_work_is_integrated_per_joint_inside_the_steps(land_fmus):
    # sum_j |tau_j omega_j| >= |sum_j tau_j omega_j|, so absolute >= 2 positive - net, with equality
    # only if all joints always work with one sign; the travelling wave makes them differ
    from biobot_cosim.cosim.checks import load_checked
    from biobot_cosim.cosim.orchestrator import CoSimulation
    from biobot_cosim.paths import PAPER_SCENARIOS

    with CoSimulation(load_checked(PAPER_SCENARIOS["VS"], ["simulation.duration_s=3"])) as cs:
        r = cs.run()
    end = dict(zip(r.columns, r.data[-1], strict=True))
    absolute, positive, net = end["absolute_work_J"], end["positive_work_J"], end["work_J"]
    assert absolute > 1.01 * (2 * positive - net) > 0  # measured: 1.05x
    assert positive >= net


def test_the_stretch_signs():
    from biobot_cosim.cosim.coupling import FilmStretch

    theta = np.array([0.08, 0.08, 0.08, 0.08])  # all joints flexed the same way
    per_joint = FilmStretch((1.0, 1.0, -1.0, -1.0), np.full(4, 5e-4), 1e-3)
    common = FilmStretch((1.0,) * 4, np.full(4, 5e-4), 1e-3)
    # strain theta d / L = 0.08 x 0.5 = 4 %: per joint, the anterior films (tau_sign -1) lengthen
    # under a positive angle; with the common sign every film shortens by the same angle
    assert per_joint(theta, theta)[0] == pytest.approx([0.96, 0.96, 1.04, 1.04])
    assert common(theta, theta)[0] == pytest.approx([0.96] * 4)
    assert common(theta, theta)[1] == pytest.approx([-0.04] * 4)


@pytest.fixture(scope="module")
def every_step_vs(land_fmus):
    """VS for 7 s (the window t >= 5 s holds one whole beat), a row written at every communication point."""
    from biobot_cosim.cosim.checks import load_checked
    from biobot_cosim.cosim.orchestrator import CoSimulation
    from biobot_cosim.paths import PAPER_SCENARIOS

    sc = load_checked(PAPER_SCENARIOS["VS"], ["simulation.duration_s=7", "output.interval_s=0.002"])
    with CoSimulation(sc) as cs:
        r = cs.run()
        ctx = cs.metrics_context()
        last_full = cs.recorder.row(cs)
        last_compact = cs._metric_row().copy()
        compact_columns = cs.metric_columns
    return r, ctx, last_full, last_compact, compact_columns


def test_the_metrics_do_not_depend_on_how_often_rows_are_written(every_step_vs):
    # issue 18: output.interval_s = 0.5 s made the peak torque 100x smaller; every metric must be the
    # same whatever the interval, since the metrics see every communication point
    from biobot_cosim.cosim.checks import load_checked
    from biobot_cosim.cosim.orchestrator import CoSimulation
    from biobot_cosim.paths import PAPER_SCENARIOS
    from biobot_cosim.results.metrics import flatten

    r, *_ = every_step_vs
    sc = load_checked(PAPER_SCENARIOS["VS"], ["simulation.duration_s=7", "output.interval_s=0.5"])
    with CoSimulation(sc) as cs:
        sparse = cs.run()
    assert len(sparse.data) == 15 and len(r.data) == 3501  # 0, 0.5, ..., 7 s against every 2 ms
    a, b = flatten(r.metrics), flatten(sparse.metrics)
    assert a.keys() == b.keys() and len(a) > 50
    assert a == pytest.approx(b, rel=1e-12, nan_ok=True)
    assert a["L_J3.peak_torque_uNm"] > 0.1  # the peak of the beat, not of a sample 0.5 s apart


def test_a_run_that_keeps_no_rows_builds_none_and_has_the_same_metrics(every_step_vs, monkeypatch):
    # a study's point without signals keeps no rows: none is built (the recorder is about a quarter of
    # a run), and its metrics are those of the run that kept a row at every communication point
    from biobot_cosim.cosim.checks import load_checked
    from biobot_cosim.cosim.orchestrator import CoSimulation
    from biobot_cosim.cosim.recorder import Recorder
    from biobot_cosim.paths import PAPER_SCENARIOS
    from biobot_cosim.results.metrics import flatten

    r, *_ = every_step_vs
    built = []
    real_row = Recorder.row
    monkeypatch.setattr(Recorder, "row", lambda self, state: built.append(1) or real_row(self, state))
    with CoSimulation(load_checked(PAPER_SCENARIOS["VS"], ["simulation.duration_s=7"])) as cs:
        bare = cs.run(keep_rows=False)
    assert built == [] and len(bare.data) == 0
    assert flatten(bare.metrics) == pytest.approx(flatten(r.metrics), rel=1e-12, nan_ok=True)


def test_the_streamed_metrics_equal_the_definitions_on_every_sample(every_step_vs):
    # the stream folds chunks of rows; the small array functions are the definitions it must match
    r, ctx, *_ = every_step_vs
    col = {c: r.data[:, i] for i, c in enumerate(r.columns)}
    m, t0 = r.metrics, ctx.t_start_s
    t, x, y = col["t_s"], col["rod_x_m"], col["rod_y_m"]
    assert m["windowed_speed_um_s"] == pytest.approx(mean_speed(t, x, y, t0) * 1e6, rel=1e-12)
    st = strides(t, x, y, ctx.period_s, t0)
    assert m["stride_um"] == pytest.approx(np.mean(st) * 1e6, rel=1e-12)
    assert m["fitted_heading_rate_deg_s"] == pytest.approx(
        -np.degrees(heading_rate(t, col["heading_rad"], t0)), rel=1e-6
    )
    steady = t >= t0
    assert m["L_J3"]["peak_torque_uNm"] == pytest.approx(np.abs(col["L_J3_tau_Nm"][steady]).max() * 1e6, rel=1e-12)
    lags = phase_lags(t, [col[f"L_J{i}_alpha"] for i in range(1, 5)], ctx.period_s, t0)
    assert m["phase_lags_L_s"] == pytest.approx(lags, rel=1e-12, nan_ok=True)
    # chunk boundaries change nothing: the same rows pushed one at a time through 7-row chunks
    from biobot_cosim.results.metrics import MetricsStream, flatten, metric_columns

    cols = metric_columns(r.columns)
    idx = [r.columns.index(c) for c in cols]
    s = MetricsStream(cols, ctx, planned_end_s=7.0, chunk_rows=7)
    for row in r.data[:, idx]:
        s.push(row)
    assert flatten(s.result()) == pytest.approx(flatten(m), rel=1e-12, nan_ok=True)


def test_the_compact_metric_row_is_the_recorders_row(every_step_vs):
    _, _, full, compact, cols = every_step_vs
    from biobot_cosim.cosim.recorder import signal_names
    from biobot_cosim.mechanics.robot import RobotParameters, build_layout

    names = signal_names(build_layout(RobotParameters()))
    assert list(compact) == pytest.approx([full[names.index(c)] for c in cols], rel=0, abs=0, nan_ok=True)


def test_a_run_shorter_than_the_window_says_so(land_fmus):
    # issue 18: a 0.002 s run silently moved the metrics' start to 0 and reported a speed
    from biobot_cosim.cosim.checks import load_checked
    from biobot_cosim.cosim.orchestrator import CoSimulation
    from biobot_cosim.paths import PAPER_SCENARIOS

    with CoSimulation(load_checked(PAPER_SCENARIOS["VS"], ["simulation.duration_s=0.002"])) as cs:
        r = cs.run(keep_rows=False)
    assert len(r.data) == 0  # nothing kept that was not asked for
    assert r.metrics["metrics_t_start_s"] == 0.0
    assert "shorter than output.metrics_t_start_s + one beat (6.5 s)" in r.metrics["window_note"]
    assert "less than one beat" in r.metrics["window_note"]


def test_a_run_that_ends_before_the_steady_window_says_so_for_each_windowed_metric(tmp_path):
    # a second probe: a run arriving at 2 s (stop_at_target) got "the robot did not move" for its cost of
    # transport and "no torque at the posterior joints", and no window_note
    import biobot_cosim as bc
    from biobot_cosim.paths import SCENARIOS_DIR

    (tmp_path / "s.toml").write_text(
        f'extends = "{(SCENARIOS_DIR / "navigate" / "designed.toml").as_posix()}"\n[simulation]\nduration_s = 20.0\n'
        "start_heading_deg = 0.0\n[environment]\ntarget_x_m = 1e-4\ntarget_y_m = 0.0\ntarget_radius_m = 5e-5\n"
    )
    r = bc.run(tmp_path / "s.toml")
    end = r.metrics["t_end_s"]
    assert r.complete and end < 5.0 and r.metrics["distance_mm"] > 0.04  # it arrived, having moved
    why = r.metrics["null_because"]
    for key in ("cost_of_transport", "anterior_posterior_torque_ratio", "stride_um", "power_uW"):
        assert why[key].startswith(f"the run ended at t = {end:g} s, before the steady-state window"), key
    assert "before the steady-state window" in r.metrics["window_note"]


def test_a_run_that_starts_on_the_targets_centre_has_no_heading_error_there(tmp_path):
    # a second probe: a run starting exactly at the target's centre reported a heading error of -45 deg (the
    # bearing of a zero vector), mean 45 deg
    import biobot_cosim as bc
    from biobot_cosim.paths import SCENARIOS_DIR

    (tmp_path / "c.toml").write_text(
        f'extends = "{(SCENARIOS_DIR / "navigate" / "V_45.toml").as_posix()}"\n[simulation]\nduration_s = 1.0\n'
        "[environment]\ntarget_x_m = 0.0\ntarget_y_m = 0.0\n"
    )
    m = bc.run(tmp_path / "c.toml").metrics
    assert m["time_to_target_s"] == 0.0 and m["mean_abs_heading_error_deg"] is None
    assert "no bearing to the target" in m["null_because"]["mean_abs_heading_error_deg"]
    assert abs(m["final_heading_error_deg"]) == pytest.approx(180.0, abs=1e-6)  # it crawled on: the target behind
