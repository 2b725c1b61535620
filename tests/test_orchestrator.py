"""Short co-simulation runs: the robot crawls, results are written, stops keep data."""

import json

import numpy as np
import pytest

from biobot_cosim.cosim import scenario
from biobot_cosim.cosim.orchestrator import CoSimulation
from biobot_cosim.paths import PAPER_SCENARIOS


@pytest.fixture(scope="module")
def short_vs(land_fmus, tmp_path_factory):
    out = tmp_path_factory.mktemp("vs")
    sc = scenario.load(PAPER_SCENARIOS["VS"], ["simulation.duration_s=4.5"])
    with CoSimulation(sc, out / "VS") as cs:
        result = cs.run()
    return result, out / "VS"


def test_robot_crawls_forward(short_vs):
    result, _ = short_vs
    assert result.complete
    col = {c: result.data[:, i] for i, c in enumerate(result.columns)}
    # three beats: the ratchet must give net forward motion of at least a few um per cycle
    assert col["rod_x_m"][-1] - col["rod_x_m"][0] > 5e-6
    assert abs(col["rod_y_m"][-1]) < 1e-7  # symmetric arms: no lateral drift


def test_torques_follow_the_travelling_wave(short_vs):
    result, _ = short_vs
    col = {c: result.data[:, i] for i, c in enumerate(result.columns)}
    t = col["t_s"]
    peaks = [t[np.argmax(np.abs(col[f"L_{j}_tau_Nm"]) * (t >= 3.0))] for j in ("J1", "J2", "J3", "J4")]
    # phase offsets x_i / v_C = 0.25 s apart; the torque peaks follow them within 20 ms
    assert np.diff(peaks) == pytest.approx([0.25, 0.25, 0.25], abs=0.02)


def test_results_are_written_with_metadata(short_vs):
    _, out = short_vs
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["complete"] is True
    assert len(meta["fmu_guids"]) == 1
    assert (out / "timeseries.csv").read_text().startswith("t_s,rod_x_m")
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["t_end_s"] == pytest.approx(4.5)


def test_existing_results_are_not_overwritten(short_vs):
    from biobot_cosim.errors import OutputError

    _, out = short_vs
    sc = scenario.load(PAPER_SCENARIOS["VS"], ["simulation.duration_s=0.1"])
    with CoSimulation(sc, out) as cs, pytest.raises(OutputError, match="--overwrite"):
        cs.run()


def test_a_stop_request_keeps_what_was_computed(land_fmus, tmp_path):
    sc = scenario.load(PAPER_SCENARIOS["VS"], ["simulation.duration_s=2"])
    with CoSimulation(sc, tmp_path / "stop") as cs:

        def progress(k, n):
            if k * cs.dt_comm >= 0.5:
                cs.stop_requested = True  # what the SIGINT/SIGTERM handler does

        cs.progress = progress
        result = cs.run()
    assert not result.complete and "stopped" in result.message
    meta = json.loads((tmp_path / "stop" / "metadata.json").read_text())
    assert meta["complete"] is False
    assert 0.4 < meta["t_end_s"] < 1.0


def test_the_native_batch_exchange_gives_the_same_run_as_instance_by_instance(land_fmus):
    # the batch makes the same FMI calls in the same order from C: the runs must agree bit for bit
    data = {}
    for use_batch in (True, False):
        sc = scenario.load(PAPER_SCENARIOS["VG"], ["simulation.duration_s=1.5"])
        with CoSimulation(sc) as cs:
            assert cs.cells.batch is not None  # the default scenario takes the fast path
            if not use_batch:
                cs.cells.batch = None
            data[use_batch] = cs.run().data
    assert np.array_equal(data[True], data[False])
    assert np.max(np.abs(data[True][:, 1])) > 1e-6  # and the robot did move


def test_output_signals_limit_the_file_but_not_the_metrics(land_fmus, tmp_path):
    sets = ["simulation.duration_s=6", "output.signals=['rod_*', 'L_J1_*']"]
    sc = scenario.load(PAPER_SCENARIOS["VS"], sets)
    with CoSimulation(sc, tmp_path / "VS") as cs:
        result = cs.run()
    header = (tmp_path / "VS" / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert header == [
        "t_s",
        "rod_x_m",
        "rod_y_m",
        "rod_z_m",
        "L_J1_angle_rad",
        "L_J1_tau_Nm",
        "L_J1_lambda",
        "L_J1_alpha",
        "L_J1_Ca_uM",
        "L_J1_T_active_kPa",
        "L_J1_x_m",  # the joint's position, for films
        "L_J1_y_m",
        "L_J1_z_m",
    ]
    metrics = json.loads((tmp_path / "VS" / "metrics.json").read_text())
    # the corner loads are not in the file, but the metrics are computed from every signal: between
    # weight / 8 and weight / 4 (26.5 uN), as the supports carry part of the weight
    assert "L_corner_rear_Fn_N" in result.columns and "L_corner_rear_Fn_N" not in header
    assert 13.3 < metrics["mean_corner_Fn_uN"] < 26.5
    assert result.complete


def test_a_signal_pattern_that_matches_nothing_is_refused(land_fmus):
    with pytest.raises(scenario.ScenarioError) as info:
        scenario.load(PAPER_SCENARIOS["VS"], ["output.signals=['rod_x_m', 'torque*']"])
    assert "output.signals[1]: 'torque*' matches no signal" in str(info.value)
