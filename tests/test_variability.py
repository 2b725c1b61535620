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
        (
            ["variability.seed=1", "variability.cells.sigma={Nope = 0.1}"],
            r"variability\.cells\.sigma\.Nope: 'Nope' is no variable of the cell FMU LandCardiomyocyte\.fmu",
        ),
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
    # a study's worker runs the robot bc.run draws from the same seed, to the bit
    first = table.iloc[0]
    alone = bc.run("paper:VS", set={"variability.seed": int(first["var.robot_seed"]), "simulation.duration_s": 0.5})
    assert alone.metrics["speed_um_s"] == float(first["metric.speed_um_s"])


# -- beats, device, the sensor's rate (issue 39's remaining sources) ----------------------------------------
def test_the_beat_jitter_has_the_documented_white_and_slow_parts():
    from biobot_cosim.cosim.variability import BeatJitter, BeatVariability

    j = BeatJitter(BeatVariability(jitter_sd=0.02, drift_sd=0.03, drift_beats=20.0), seed=7)
    logs = np.log([j.factor(0) for _ in range(20000)])
    # log interval = white (sd 0.02) + AR(1) (sd 0.03, phi = exp(-1/20)): total sd sqrt(0.02^2 + 0.03^2) =
    # 0.0361, lag-10 autocorrelation 0.03^2 phi^10 / 0.0361^2 = 0.417; with 20000 beats of a process whose
    # correlation time is 20 beats, about 1000 independent ones: standard errors about 3 % and 0.05
    assert np.std(logs) == pytest.approx(math.hypot(0.02, 0.03), rel=0.08)
    r10 = np.corrcoef(logs[:-10], logs[10:])[0, 1]
    assert r10 == pytest.approx(0.03**2 * math.exp(-10 / 20) / (0.02**2 + 0.03**2), abs=0.08)
    other = BeatJitter(BeatVariability(jitter_sd=0.02, drift_sd=0.03, drift_beats=20.0), seed=7)
    assert [other.factor(1) for _ in range(5)] != [other.factor(0) for _ in range(5)]  # one stream per arm


def test_a_jittered_run_fires_each_arms_beats_at_its_drawn_intervals():
    from biobot_cosim.cosim.variability import BeatJitter

    base = ["simulation.duration_s=12.0", "variability.seed=4"]
    with CoSimulation(load_checked(PAPER_SCENARIOS["VS"], base)) as cs:
        cs.run(keep_rows=False)
        d, pacer = cs.scenario.variability_draw, cs.pacer
        T = 1.5 * d.period_multiplier
        replay = BeatJitter(cs.scenario.settings.variability.beats, d.jitter_seed)
        factors = [[replay.factor(a) for _ in range(len(pacer.history[a]) + 20)] for a in (0, 1)]
        for a in (0, 1):
            intervals = np.diff(pacer.history[a])
            # the last stimuli kept: the intervals of beats n-k .. n; each is T times its factor, to the rounding
            # of a stimulus onto the communication step (it fires at the first step end it falls in): 2 ms
            n = pacer.count[a]
            expected = np.array(factors[a][: n - 1])[-len(intervals) :] * T
            assert np.allclose(intervals, expected, atol=2.1e-3)
        assert not np.allclose(np.diff(pacer.history[0]), np.diff(pacer.history[1]))  # the arms jitter apart


def test_the_period_and_conduction_spread_set_the_cells_clocks():
    with CoSimulation(load_checked(PAPER_SCENARIOS["VS"], ["simulation.duration_s=0.1", "variability.seed=4"])) as cs:
        d, sc = cs.scenario.variability_draw, cs.scenario
        clocks = cs.cells.clocks_s
        assert np.allclose(clocks[:, 0], 1.5 * d.period_multiplier, rtol=1e-12)  # the FMU's own 1.5 s, times m
        assert cs.metrics_context().period_s == pytest.approx(1.5 * d.period_multiplier, rel=1e-12)  # strides too
        for a, side in enumerate("LR"):
            x = np.asarray(sc.cell.joint_x_m)
            offsets = clocks[4 * a : 4 * a + 4, 1]
            assert np.allclose(offsets, x / (sc.cell.wave_speed_m_s * d.velocity_multipliers[side]), rtol=1e-12)


def test_a_cell_parameter_no_preset_sets_is_varied_on_the_fmus_own_default():
    over = ["simulation.duration_s=0.1", "variability.seed=2", "variability.cells.sigma={Ca50_ref = 0.2}"]
    with CoSimulation(load_checked(PAPER_SCENARIOS["VS"], over)) as cs:
        m = cs.scenario.variability_draw.cells["R_J3"]["Ca50_ref"]
        inst = cs.cells.joints[6].fmu
        assert cs.cells.joints[6].name == "R_J3" and m != 1.0
        assert inst.get(["Ca50_ref"])["Ca50_ref"] == pytest.approx(0.805 * m, rel=1e-12)  # the FMU's start, times m


def _short(name, overrides):
    with CoSimulation(load_checked(PAPER_SCENARIOS[name], ["simulation.duration_s=3.0", *overrides])) as cs:
        return cs.run(keep_rows=False).metrics


def test_a_leg_friction_multiplier_on_every_leg_is_the_coefficients_times_it():
    from biobot_cosim.mechanics.robot import RobotParameters, build_layout

    legs = [leg.name for leg in build_layout(RobotParameters()).legs]
    table = "{ " + ", ".join(f"{n} = 1.3" for n in legs) + " }"
    keys = ("mu_s_fwd", "mu_k_fwd", "mu_s_bwd", "mu_k_bwd", "mu_lat")
    for law in ("paper", "coulomb"):
        sc = load_checked(PAPER_SCENARIOS["VS"], [f'friction.law="{law}"'])
        scaled = [f"friction.{k}={getattr(sc.settings.friction, k) * 1.3!r}" for k in keys]
        a = _short("VS", [f'friction.law="{law}"', f"variability.device.leg_friction={table}"])
        b = _short("VS", [f'friction.law="{law}"', *scaled])
        plain = _short("VS", [f'friction.law="{law}"'])
        # the same forces up to rounding (m F_n mu against F_n (m mu)); the multiplier itself moves the speed
        # by far more than that
        assert a["distance_mm"] == pytest.approx(b["distance_mm"], rel=1e-6), law
        assert abs(a["distance_mm"] / plain["distance_mm"] - 1) > 1e-3, law


def test_an_arm_stiffness_multiplier_on_both_arms_is_the_joint_stiffness_times_it():
    from biobot_cosim.mechanics.robot import RobotParameters

    k = RobotParameters().k_joint_N_m_rad
    a = _short("VS", ["variability.device.arm_stiffness={ L = 0.8, R = 0.8 }"])
    b = _short("VS", [f"robot.joint_stiffness_N_m_rad={k * 0.8!r}"])
    one = _short("VS", ["variability.device.arm_stiffness={ L = 0.8, R = 1.0 }"])
    assert a["distance_mm"] == pytest.approx(b["distance_mm"], rel=1e-9)  # the stop scales with it
    assert abs(one["final_heading_deg"]) > 1e-3  # one softer arm: the robot turns


def test_a_noisy_sensor_is_read_at_its_rate_and_the_stateless_law_called_only_then():
    def calls(over):
        with CoSimulation(load_checked(PAPER_SCENARIOS["VG"], ["simulation.duration_s=6.0", *over])) as cs:
            cs.run(keep_rows=False)
            return cs.steering.timings["controller_calls"]

    plain = calls([])
    noisy = calls(["variability.seed=3", "variability.sensors.rate_hz=5.0"])
    # the law is called when the legs' O2 changes (a kinematics refresh) or the sensor takes a reading (5 a
    # second for 6 s, and one at t = 0): at most 31 calls more than without the sensor, not one a 2 ms step
    assert plain < 2000 and plain <= noisy <= plain + 31


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (
            ["variability.device.leg_friction={ L_corner = 1.1 }"],
            r"variability\.device\.leg_friction: 'L_corner' is not a leg",
        ),
        (["variability.beats.velocity_multipliers={ M = 1.1 }"], r"velocity_multipliers: 'M' is not one of L, R"),
        (["variability.device.arm_stiffness={ L = 0 }"], r"arm_stiffness\.L: 0\.0 must be a finite number > 0"),
        (
            ["variability.seed=1", "variability.sensors.rate_hz=1000"],
            r"rate_hz: 1000 Hz is above the communication rate",
        ),
        (["variability.seed=1", "variability.beats.period_sigma=-0.1"], r"variability\.beats\.period_sigma"),
    ],
)
def test_bad_beat_device_and_sensor_input_is_one_clear_line(overrides, message):
    with pytest.raises(ScenarioError, match=message) as err:
        load_checked(PAPER_SCENARIOS["VS"], overrides)
    assert len(err.value.problems) == 1


def test_a_sigma_set_by_name_merges_over_the_defaults_and_zero_leaves_one_out():
    # a probe: --set variability.cells.sigma.T_ref=0.2 replaced the whole default table, so the robot varied
    # T_ref alone; now it widens T_ref and keeps the other three
    one = load_checked(PAPER_SCENARIOS["VS"], ["variability.seed=3", "variability.cells.sigma.T_ref=0.2"])
    assert set(one.variability_draw.cells["L_J1"]) == {"T_ref", "Ca_systolic", "tau_ttp", "tau_decay"}
    off = load_checked(PAPER_SCENARIOS["VS"], ["variability.seed=3", "variability.cells.sigma.T_ref=0"])
    assert set(off.variability_draw.cells["L_J1"]) == {"Ca_systolic", "tau_ttp", "tau_decay"}


def test_what_a_multiplier_cannot_scale_is_refused_and_a_default_the_fmu_lacks_is_not_varied(tmp_path):
    for name in ("tau", "CaTRPN", "lambda"):  # an output, a state, an input of LandCardiomyocyte
        with pytest.raises(ScenarioError, match=rf"'{name}' is not a real parameter of the cell FMU") as err:
            load_checked(PAPER_SCENARIOS["VS"], ["variability.seed=3", f"variability.cells.sigma.{name}=0.1"])
        assert len(err.value.problems) == 1
    from biobot_cosim.paths import SCENARIOS_DIR

    # HillTwitch has none of the default names (T_ref, ...): a seeded robot varies its beats and device
    hill = load_checked(SCENARIOS_DIR / "hill_twitch.toml", ["variability.seed=2", "simulation.duration_s=0.1"])
    with CoSimulation(hill) as cs:
        assert "T_ref" not in cs.cells.joints[0].fmu.variables
        assert cs.cells.clocks_s[0, 0] == pytest.approx(1.5 * hill.variability_draw.period_multiplier, rel=1e-12)
    with pytest.raises(ScenarioError, match=r"multipliers: no 'L_J2': a replay gives every joint's"):
        load_checked(PAPER_SCENARIOS["VS"], ["variability.cells.multipliers={ L_J1 = { T_ref = 1.2 } }"])


@pytest.mark.slow  # an SSP export
def test_a_replayed_jitter_seed_with_no_jitter_is_no_jitter_and_exports(tmp_path):
    from biobot_cosim.system.ssp import export_ssp

    over = ["variability.beats.jitter_seed=7", "variability.beats.jitter_sd=0", "variability.beats.drift_sd=0"]
    sc = load_checked(PAPER_SCENARIOS["VS"], over)
    assert sc.variability_draw.jitter_seed is None
    export_ssp(sc, tmp_path / "j.ssp")  # the jitter's refusal is for a jitter, not for its seed alone
    assert (tmp_path / "j.ssp").is_file()
