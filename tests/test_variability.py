"""Robots that differ ([variability], docs/variability.md): off by default, seeded draws with the documented
spread and correlations, the O2 sensor model, replay from the recorded draw, bad input refused, and the
population design with its statistics."""

import math

import numpy as np
import pytest

from biobot_cosim.cosim.checks import load_checked
from biobot_cosim.cosim.orchestrator import CoSimulation
from biobot_cosim.cosim.variability import SensorModel, SensorVariability, VariabilitySettings, draw
from biobot_cosim.errors import ScenarioError
from biobot_cosim.paths import PAPER_SCENARIOS
from biobot_cosim.studies.population import median_interval, wilson_interval
from biobot_cosim.studies.study_file import POPULATION_VARIABLE, Design


def test_off_by_default_the_paper_scenarios_draw_nothing():
    for path in PAPER_SCENARIOS.values():
        sc = load_checked(path)
        assert not sc.settings.variability.active
        assert sc.variability_draw.cells == {} and sc.variability_draw.sensor_noise_seed is None


def test_a_seed_draws_lognormal_multipliers_with_the_documented_spread_and_correlations():
    logs = np.array(
        [
            [math.log(draw(VariabilitySettings(seed=s)).cells[j]["T_ref"]) for j in ("L_J1", "L_J2", "R_J1")]
            for s in range(2000)
        ]
    )
    # median 1, log sigma 0.1 (the default); joints of one film correlated 0.8, the two films 0.5: with 2000
    # robots the estimates' standard errors are about 0.002 (sd) and 0.02 (correlations)
    assert np.median(logs[:, 0]) == pytest.approx(0.0, abs=0.01)
    assert np.std(logs[:, 0]) == pytest.approx(0.1, rel=0.05)
    assert np.corrcoef(logs[:, 0], logs[:, 1])[0, 1] == pytest.approx(0.8, abs=0.05)
    assert np.corrcoef(logs[:, 0], logs[:, 2])[0, 1] == pytest.approx(0.5, abs=0.06)


def test_the_same_seed_draws_the_same_robot_and_one_source_off_leaves_the_others():
    a, b = draw(VariabilitySettings(seed=5)), draw(VariabilitySettings(seed=5))
    assert a == b and a != draw(VariabilitySettings(seed=6))
    no_sensor = draw(VariabilitySettings.model_validate({"seed": 5, "sensors": {"enabled": False}}))
    assert no_sensor.cells == a.cells and no_sensor.sensor_noise_seed is None


def test_the_sensor_lags_adds_noise_and_rounds_what_the_controller_reads():
    lag = SensorModel(SensorVariability(noise_sd=0.0, lag_s=0.1, resolution=0.0), noise_seed=1)
    lag.read(0.0, np.array([0.0, 0.0]))
    got = [lag.read(k * 0.01, np.array([1.0, 1.0]))[0] for k in range(1, 11)]
    assert got[-1] == pytest.approx(1 - math.exp(-1.0), rel=1e-12)  # a step, one time constant later
    noisy = SensorModel(SensorVariability(noise_sd=0.02, lag_s=0.0, resolution=0.0), noise_seed=2)
    reads = np.array([noisy.read(k * 0.01, np.array([0.7]))[0] for k in range(4000)])
    assert np.mean(reads) == pytest.approx(0.7, abs=0.002) and np.std(reads) == pytest.approx(0.02, rel=0.05)
    steps = SensorModel(SensorVariability(noise_sd=0.01, lag_s=0.0, resolution=0.005), noise_seed=3)
    r = np.array([steps.read(k * 0.01, np.array([0.5]))[0] for k in range(100)])
    assert np.allclose(r / 0.005, np.round(r / 0.005), atol=1e-9)


def _run(overrides):
    with CoSimulation(load_checked(PAPER_SCENARIOS["VG"], ["simulation.duration_s=3.0", *overrides])) as cs:
        result = cs.run(keep_rows=False)
        return result, cs.metadata(result)


def test_a_drawn_robot_is_recorded_and_repeated_from_its_record_without_the_seed_to_the_bit():
    seeded, meta = _run(["variability.seed=11"])
    plain, _ = _run([])
    assert seeded.metrics["speed_um_s"] != plain.metrics["speed_um_s"]  # the drawn robot is another robot
    record = meta["variability"]
    assert record["seed"] == 11 and set(record["cells"]) == {f"{s}_J{k}" for s in "LR" for k in range(1, 5)}
    replayed, _ = _run(record["replay"])  # no seed: the drawn values themselves
    assert replayed.metrics == seeded.metrics


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["variability.seed=1", "variability.cells.sigma={T_ref = -0.1}"], r"variability\.cells\.sigma\.T_ref: -0\.1"),
        (["variability.seed=1", "variability.cells.rho_film=1.5"], r"variability\.cells\.rho_film"),
        (["variability.seed=1", "variability.cells.rho_robot=0.9"], r"rho_robot \(0\.9\) and rho_film \(0\.8\)"),
        (["variability.seed=1", "variability.cells.sigma={Nope = 0.1}"], r"variability\.cells\.sigma\.Nope: no joint"),
        (["variability.seed=1", "variability.sensors.lag_s=0.001"], r"variability\.sensors\.lag_s: 0\.001 s is below"),
    ],
)
def test_bad_variability_input_is_one_clear_line_before_any_work(overrides, message):
    with pytest.raises(ScenarioError) as err:
        load_checked(PAPER_SCENARIOS["VG"], overrides)
    assert len(err.value.problems) == 1
    assert __import__("re").search(message, err.value.problems[0])


def test_a_population_design_draws_n_distinct_seeds_from_its_seed_crossed_with_its_other_variables():
    d = Design.model_validate(
        {
            "kind": "population",
            "n": 16,
            "seed": 3,
            "variables": [{"name": "h", "key": "simulation.start_heading_deg", "values": [0.0, 90.0]}],
        }
    )
    seeds = next(v for v in d.variables if v.name == POPULATION_VARIABLE)
    assert seeds.key == "variability.seed" and len(set(seeds.values)) == 16
    assert (
        seeds.values
        == next(v for v in Design.model_validate({"kind": "population", "n": 16, "seed": 3}).variables).values
    )  # the same robots whatever else is crossed with them
    from biobot_cosim.studies.designs import design_points, design_size

    assert design_size(d) == 32 and len(design_points(d)) == 32
    with pytest.raises(ValueError, match="population sets variability.seed itself"):
        Design.model_validate(
            {"kind": "population", "variables": [{"name": "s", "key": "variability.seed", "values": [1]}]}
        )


def test_the_population_statistics():
    # Wilson's interval for 7 of 50 against its closed form; the median's bootstrap interval holds the median
    k, n, z = 7, 50, 1.959963984540054
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    assert wilson_interval(k, n) == pytest.approx((centre - half, centre + half), rel=1e-9)  # 0.0695-0.2619
    values = np.random.default_rng(0).normal(10.0, 1.0, 64)
    lo, hi = median_interval(values)
    assert lo < np.median(values) < hi and hi - lo < 1.0


def test_the_gymnasium_env_draws_a_new_robot_at_each_reset_and_says_which():
    import gymnasium as gym

    import biobot_cosim.gym  # noqa: F401  (registers the environment)

    env = gym.make("biobot_cosim/Navigate-v0", duration_s=3.0, set={"variability.seed": 1}).unwrapped
    try:
        _, first = env.reset(seed=4, options={"start_heading_deg": 0.0})
        _, again = env.reset(seed=4, options={"start_heading_deg": 0.0})
        _, other = env.reset(options={"start_heading_deg": 0.0})
        assert first["robot_seed"] == again["robot_seed"] != other["robot_seed"]
        a = env._cs.scenario.variability_draw.cells["L_J1"]["T_ref"]
        assert a == draw(VariabilitySettings(seed=other["robot_seed"])).cells["L_J1"]["T_ref"]
    finally:
        env.close()
    plain = gym.make("biobot_cosim/Navigate-v0", duration_s=3.0).unwrapped
    try:
        assert "robot_seed" not in plain.reset(seed=4)[1]  # no variability: the one robot
    finally:
        plain.close()


@pytest.mark.slow  # a study of its own (an embedded cluster)
def test_a_population_study_reports_each_metric_over_its_robots(tmp_path):
    import pandas as pd

    import biobot_cosim as bc

    study = tmp_path / "pop.toml"
    study.write_text(
        'name = "pop"\ndescription = "three robots"\nscenarios = ["paper:VS"]\nduration_s = 0.5\n'
        'plots = ["speed_um_s"]\n[design]\nkind = "population"\nn = 3\nseed = 5\n'
    )
    table = bc.study(study, output=tmp_path / "out", workers=1, quiet=True)
    assert len(table) == 3 and table["var.robot_seed"].nunique() == 3
    from biobot_cosim.studies.report import write_study_report

    write_study_report(tmp_path / "out")
    summary = pd.read_csv(tmp_path / "out" / "report" / "population.csv")
    row = summary[summary.metric == "speed_um_s"].iloc[0]
    speeds = table["metric.speed_um_s"].to_numpy(dtype=float)
    assert row["robots"] == 3 and row["median"] == pytest.approx(float(np.median(speeds)), rel=1e-12)
    assert row["ci_low"] <= row["median"] <= row["ci_high"]
    assert len(set(speeds)) == 3  # three robots, three speeds
