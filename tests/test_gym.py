"""The Gymnasium environment biobot_cosim/Navigate-v0 (biobot_cosim.gym, docs/controller-interface.md):
Gymnasium's own checker, seeding, the reward as progress, the end at the target, and that importing the
package does not import Gymnasium."""

import subprocess
import sys
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

import biobot_cosim.gym  # noqa: E402,F401 - registers the environment


def test_the_environment_passes_gymnasiums_checker(land_fmus):
    env = gym.make("biobot_cosim/Navigate-v0", duration_s=6.0)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_a_seed_gives_the_same_episode_and_the_reward_is_the_progress(land_fmus):
    env = gym.make("biobot_cosim/Navigate-v0", duration_s=6.0).unwrapped
    first = env.reset(seed=7)
    again = env.reset(seed=7)
    assert np.array_equal(first[0], again[0]) and first[1]["heading_rad"] == again[1]["heading_rad"]
    rewards, d0 = [], first[1]["distance_mm"]
    for _ in range(4):  # 4 beats of 1.5 s: the episode's 6 s, then truncated
        obs, r, terminated, truncated, info = env.step(np.array([1.0, 0.3], dtype=np.float32))
        rewards.append(r)
    assert info["t_s"] == pytest.approx(6.0) and truncated and not terminated
    assert sum(rewards) == pytest.approx(d0 - info["distance_mm"], abs=1e-9)  # reward: mm gained on the target
    assert obs.dtype == np.float32 and obs.shape == (2,) and np.all(obs > 0.6) and np.all(obs < 1.0)
    env.close()


def test_an_action_holds_from_the_start_of_its_step(land_fmus):
    env = gym.make("biobot_cosim/Navigate-v0", duration_s=6.0).unwrapped
    env.reset(seed=0, options={"start_heading_deg": 90.0})
    seen = []
    cs = env._cs
    step = cs.step

    def watched():  # the gains the cells get at every communication step
        seen.append(tuple(cs.arm_gains))
        step()

    cs.step = watched
    env.step([1.0, 0.0])
    first = list(seen)
    seen.clear()
    env.step([0.0, 1.0])
    assert set(first) == {(1.0, 0.0)} and set(seen) == {(0.0, 1.0)}  # each action at once, the whole beat
    env.close()


def test_with_pacing_the_action_sets_each_arms_beat_period(land_fmus):
    # Navigate-v0 with pacing=True: the action is (gain_L, gain_R, period_L_s, period_R_s); the master's pacer
    # takes the periods (clipped to controller.period_min_s .. period_max_s) and the gains go to the cells
    env = gym.make("biobot_cosim/Navigate-v0", duration_s=6.0, pacing=True).unwrapped
    check_env(env, skip_render_check=True)
    env.reset(seed=0, options={"start_heading_deg": 90.0})
    assert env.action_space.shape == (4,) and env.action_space.low[2] == pytest.approx(0.33)
    with pytest.warns(UserWarning, match="outside the action space"):  # 9 s: clipped to period_max_s, said
        env.step(np.array([1.0, 0.5, 0.75, 9.0], dtype=np.float32))
    pacer = env._cs.pacer
    assert pacer.period_s == pytest.approx([0.75, 6.0]) and tuple(env._cs.arm_gains) == (1.0, 0.5)
    # the left arm's beats at 0, 0.75 and 1.5 s: the step ends sampling t = 1.5 s, which fires the beat due then
    assert pacer.count[0] == 3 and pacer.history[0][-3:] == pytest.approx([0.0, 0.75, 1.5])
    env.close()


def test_an_episode_ends_at_the_target(land_fmus):
    # the core 5 mm ahead with a target radius of 4.95 mm: reached after about 50 um, in 2 beats at 43 um/s
    env = gym.make("biobot_cosim/Navigate-v0", set={"environment.target_radius_m": 4.95e-3}).unwrapped
    env.reset(seed=0, options={"start_heading_deg": 0.0})
    beats, terminated = 0, False
    while not terminated and beats < 5:
        obs, r, terminated, truncated, info = env.step([1.0, 1.0])
        beats += 1
    assert terminated and not truncated and info["distance_mm"] <= 4.95 and beats <= 3
    env.close()


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"step_s": 0}, "step_s = 0: a number of seconds above 0"),
        ({"step_s": -1}, "step_s = -1: a number of seconds above 0"),
        ({"step_s": float("nan")}, "step_s = nan: a number of seconds above 0"),
        ({"step_s": float("inf")}, "step_s = inf: a number of seconds above 0"),
        ({"step_s": True}, "step_s = True: a number of seconds above 0"),
        ({"step_s": 1e-9}, "step_s = 1e-09: a whole number of communication steps"),
        ({"step_s": 0.003}, "step_s = 0.003: a whole number of communication steps (simulation.dt_comm_s = 0.002 s)"),
        ({"duration_s": True}, "duration_s = True: a number of seconds above 0"),
        ({"duration_s": "6"}, "duration_s = '6': a number of seconds above 0"),
        ({"pacing": "no"}, "pacing = 'no': True or False"),
        ({"render_mode": "human"}, "render_mode = 'human': this environment renders nothing"),
        # a leftover of issue 36: the problem named set['simulation.duration_s'], which the user never typed
        ({"duration_s": 0.0031}, "V_0.toml: duration_s = 0.0031: simulation.duration_s: 0.0031 is not a whole number"),
        # a third probe: an argument and a set key that give one key were resolved silently; the old name of
        # controller.law was blamed on controller.rate
        ({"pacing": True, "set": {"controller.pacing": False}}, "set['controller.pacing']: the environment's pacing"),
        ({"set": {"controller": {"pacing": True}}}, "set['controller.pacing']: the environment's pacing argument"),
        ({"duration_s": 5, "set": {"simulation.duration_s": 8}}, "duration_s = 5 and set['simulation.duration_s']"),
        ({"set": {"controller.gain_source": "local"}}, "set['controller.gain_source']: the environment sets it"),
        ({"set": {"controller.fmu": "mine.fmu"}}, "set['controller.fmu']: the environment sets it"),
        # a fourth probe: a start heading given by set was silently replaced by each reset's
        ({"set": {"simulation.start_heading_deg": 45.0}}, "set['simulation.start_heading_deg']: each reset() sets"),
        ({"set": {"controller.parameters": {"x": 1}}}, "set['controller.parameters.x']: the environment sets it"),
    ],
)
def test_bad_arguments_are_refused_in_one_line_before_any_work(kwargs, message):
    # issue 36: step_s=0 meant one beat, -1 and 1e-9 one 2 ms step, 0.003 4 ms, True a 1 s episode, "no" pacing on
    from biobot_cosim.errors import ScenarioError

    with pytest.raises((ValueError, ScenarioError)) as err, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gym.make's own note of a render mode the env does not list
        gym.make("biobot_cosim/Navigate-v0", **kwargs)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_the_environment_takes_a_loaded_scenario_and_a_whole_number_of_steps(land_fmus):
    import biobot_cosim as bc

    sc = bc.load_scenario("packaged:navigate/V_0.toml", {"simulation.duration_s": 0.02})
    env = gym.make("biobot_cosim/Navigate-v0", scenario=sc, step_s=np.float32(0.004), render_mode=None).unwrapped
    env.reset(seed=0, options={"start_heading_deg": 720.0})
    assert env.steps_per_action == 2 and env.render_mode is None
    _, _, _, _, info = env.step([1.0, 1.0])
    assert info["t_s"] == pytest.approx(0.004) and info["start_heading_deg"] == 0.0  # 720 deg: said as 0
    env.close()


@pytest.mark.parametrize(
    "options, message",
    [
        ({"start_heading_deg": float("nan")}, "start_heading_deg = nan: a finite number of degrees"),
        ({"start_heading_deg": float("inf")}, "start_heading_deg = inf: a finite number of degrees"),
        ({"start_heading_deg": "abc"}, "start_heading_deg = 'abc': a finite number of degrees"),
        ({"start_heading_deg": True}, "start_heading_deg = True: a finite number of degrees"),
        ({"start_heading": 90.0}, "reset option 'start_heading' is not one of start_heading_deg"),
        ([("start_heading_deg", 90.0)], "reset options = [('start_heading_deg', 90.0)]: a dict"),
    ],
)
def test_bad_reset_options_are_refused_naming_the_option(land_fmus, options, message):
    env = gym.make("biobot_cosim/Navigate-v0", duration_s=0.02).unwrapped
    with pytest.raises(ValueError) as err:
        env.reset(seed=0, options=options)
    assert message in str(err.value) and "--set" not in str(err.value)
    env.close()


@pytest.mark.parametrize(
    "action, message",
    [
        ([True, False], "action [True, False]: 2 real numbers (gain_L, gain_R)"),
        (["1", "0.5"], "action ['1', '0.5']: 2 real numbers"),
        ({"gain_L": 1.0, "gain_R": 1.0}, "action {'gain_L': 1.0, 'gain_R': 1.0}: 2 real numbers"),
        ([1 + 0j, 1.0], "action [(1+0j), 1.0]: 2 real numbers"),
        ([1.0, 1.0, 1.0], "action of shape (3,): 2 real numbers (gain_L, gain_R)"),
        ([float("nan"), 1.0], "action [nan, 1.0] is not finite"),
    ],
)
def test_actions_that_are_not_the_spaces_real_numbers_are_refused(land_fmus, action, message):
    env = gym.make("biobot_cosim/Navigate-v0", duration_s=0.02, step_s=0.002).unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError) as err:
        env.step(action)
    assert message in str(err.value)
    env.step([1.0, 1.0])  # a refused action changes nothing: the episode goes on
    env.close()


def test_a_step_after_the_end_a_close_or_an_interrupt_says_call_reset(land_fmus):
    import pickle

    env = gym.make("biobot_cosim/Navigate-v0", duration_s=0.004, step_s=0.002).unwrapped
    with pytest.raises(RuntimeError, match=r"call reset\(\) before the first step\(\); call reset\(\)"):
        env.step([1.0, 1.0])
    env.reset(seed=0)
    env.step([1.0, 1.0])
    *_, truncated, _ = env.step([1.0, 1.0])
    assert truncated
    with pytest.raises(RuntimeError, match=r"the episode ended \(truncated at t = 0.004 s\); call reset"):
        env.step([1.0, 1.0])
    obs, _ = env.reset(seed=0)
    obs[:] = -123.0  # the observation is the agent's copy
    assert np.all(env.reset(seed=0)[0] > 0)
    cs = env._cs

    def interrupted():
        raise KeyboardInterrupt

    cs.step = interrupted
    with pytest.raises(KeyboardInterrupt):
        env.step([1.0, 1.0])
    with pytest.raises(RuntimeError, match=r"the last step was stopped at t = 0 s, inside a communication step; call"):
        env.step([1.0, 1.0])
    env.reset(seed=0)
    env.step([1.0, 1.0])  # usable again after reset
    env._cs.steering._o2 = np.array([12.0, 0.5])  # a field above the observation space: clipped, with a word
    with pytest.warns(UserWarning, match=r"the O2 at the sensors is \[12.0, 0.5\] at t = 0.002 s, outside"):
        assert env._observation().tolist() == [10.0, 0.5]
    with pytest.raises(TypeError, match="Navigate-v0 cannot be pickled"):
        pickle.dumps(env)
    env.close()
    with pytest.raises(RuntimeError, match=r"the environment is closed; call reset\(\)"):
        env.step([1.0, 1.0])


def test_importing_the_package_does_not_import_gymnasium():
    code = "import sys, biobot_cosim as bc; bc.run; print('gymnasium' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


@pytest.mark.slow
def test_the_cma_example_runs_and_does_not_do_worse_than_the_papers_parameters(land_fmus):
    # examples/tune_controller_cma.py with one generation (6 candidates, 12 episodes of 60 s; about 1 minute)
    example = __import__("pathlib").Path(__file__).parent.parent / "examples" / "tune_controller_cma.py"
    out = subprocess.run([sys.executable, str(example), "1"], capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-2000:]
    last = out.stdout.strip().splitlines()[-1]
    tuned, paper = (float(w) for w in __import__("re").findall(r"([0-9.]+) mm", last))
    assert tuned <= paper + 1e-9  # CMA-ES keeps the best it saw, the start (the paper's) among them or better


def test_the_extracted_folders_of_a_process_that_no_longer_runs_are_swept(tmp_path):
    # issue 36: SIGTERM left biobot-fmu-* folders in the temporary folder; the next process sweeps them
    import os

    from biobot_cosim.fmi.instance import _host, sweep_stale_folders

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    gone = tmp_path / f"biobot-fmu-{int(dead.stdout)}@{_host()}~abc"  # a process here that ran and ended
    mine = tmp_path / f"biobot-fmu-{os.getpid()}@{_host()}~def"  # this one's: in use
    other_host = tmp_path / f"biobot-fmu-{int(dead.stdout)}@another-node~ghi"  # a shared /tmp: not ours to judge
    old_style = tmp_path / "biobot-fmu-xyz"  # no process id: whose it is is not known
    for d in (gone, mine, other_host, old_style):
        (d / "binaries").mkdir(parents=True)
    assert sweep_stale_folders(str(tmp_path)) == [str(gone)]
    assert not gone.exists() and mine.exists() and other_host.exists() and old_style.exists()


@pytest.mark.slow  # long (a process of its own): the slow tier, which CI runs too
def test_an_environment_killed_by_sigterm_leaves_no_urdf_and_its_folders_are_swept(tmp_path, land_fmus):
    import os
    import signal

    from biobot_cosim.fmi.instance import sweep_stale_folders

    code = (
        "import time, gymnasium as gym, biobot_cosim.gym\n"
        "env = gym.make('biobot_cosim/Navigate-v0', duration_s=1.0).unwrapped\n"
        "env.reset(seed=0)\nprint('ready', flush=True)\ntime.sleep(120)\n"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, env={**os.environ, "TMPDIR": str(tmp_path)}
    )
    assert proc.stdout.readline().strip() == "ready"
    proc.send_signal(signal.SIGTERM)  # no time to clean up
    proc.wait(timeout=30)
    assert not list(tmp_path.glob("*.urdf"))  # PyBullet read it at once: deleted then
    left = sorted(tmp_path.glob(f"biobot-fmu-{proc.pid}@*"))
    assert left  # the killed process's FMU folders, which the next process's first extraction sweeps
    assert sorted(sweep_stale_folders(str(tmp_path))) == [str(p) for p in left]


def test_the_keys_the_agent_owns_and_events_on_the_controller_are_refused_at_make():
    # a second probe: set={"controller.enabled": False} discarded every action without a word, and an event on
    # a controller key rebuilt the controller, so the agent's actions went nowhere from then on
    import gymnasium as gym

    for given in ({"controller.enabled": False}, {"controller": {"rate": "step"}}):
        with pytest.raises(ValueError, match=r"set\['controller\.(enabled|rate)'\]: the environment sets it"):
            gym.make("biobot_cosim/Navigate-v0", duration_s=2.0, set=given)
    events = {"events": [{"t_s": 1.0, "set": "controller.k_p", "value": 2.0}]}
    with pytest.raises(ValueError, match=r"events\[0\]: controller\.k_p at t = 1 s: in Navigate-v0 the agent is"):
        gym.make("biobot_cosim/Navigate-v0", duration_s=2.0, set=events)


def test_the_observation_is_what_a_controller_reads_through_the_sensor_and_render_returns_none():
    # a second probe: with [variability.sensors] the observation was the field itself, not the sensor's reading
    import gymnasium as gym

    env = gym.make(
        "biobot_cosim/Navigate-v0",
        duration_s=3.0,
        set={"variability.seed": 1, "variability.sensors.noise_sd": 0.05},
    ).unwrapped
    try:
        obs, _ = env.reset(seed=1, options={"start_heading_deg": 0.0})
        field = np.asarray(env._cs.steering._o2, dtype=np.float32)
        seen = np.asarray(env._law.last_observation.o2, dtype=np.float32)
        assert np.array_equal(obs, seen) and not np.allclose(obs, field, atol=1e-3)  # noise sd 0.05, not the field
        assert env.render() is None
    finally:
        env.close()


@pytest.mark.slow  # a fresh interpreter under -W error
def test_the_environment_is_made_under_warnings_as_errors():
    # a second probe: the controller named by module (the environment's own External) was executed with a
    # __package__ its spec disagreed with: an ImportWarning at every reset, a failed import under -W error
    code = (
        "import gymnasium as gym, biobot_cosim.gym\n"
        "env = gym.make('biobot_cosim/Navigate-v0', duration_s=1.0)\n"
        "env.reset(seed=1)\nenv.reset(seed=2)\nenv.close()\nprint('ok')\n"
    )
    out = subprocess.run([sys.executable, "-W", "error", "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-2000:]


def test_a_set_that_is_no_mapping_is_refused_and_a_heading_a_hair_below_0_is_0():
    # a second probe: set="abc" or [1] raised a raw ValueError or TypeError; -1e-20 deg was reported as 360
    import gymnasium as gym

    for given in ("abc", [1]):
        with pytest.raises(ValueError, match=r"Navigate-v0: set = .*: a dict of key paths to values"):
            gym.make("biobot_cosim/Navigate-v0", set=given)
    env = gym.make("biobot_cosim/Navigate-v0", duration_s=1.0).unwrapped
    try:
        assert env.reset(seed=1, options={"start_heading_deg": -1e-20})[1]["start_heading_deg"] == 0.0
    finally:
        env.close()


def test_an_action_outside_the_space_is_clipped_with_a_warning_once():
    # a second probe: gains of [-5, 99] were clipped without a word
    import gymnasium as gym

    env = gym.make("biobot_cosim/Navigate-v0", duration_s=3.0).unwrapped
    try:
        env.reset(seed=1, options={"start_heading_deg": 0.0})
        with pytest.warns(UserWarning, match=r"outside the action space .*: clipped to it \(said once\)"):
            env.step([-5.0, 99.0])
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            env.step([-5.0, 99.0])  # said once
        assert tuple(env._law.command) == (0.0, 1.0)
    finally:
        env.close()


def test_after_a_refused_first_reset_the_next_reset_and_steps_work(land_fmus):
    # a fourth probe: gymnasium's passive checker broke the two steps after a refused first reset (TypeError)
    env = gym.make("biobot_cosim/Navigate-v0", duration_s=3.0)
    with pytest.raises(ValueError, match="reset option start_heading_deg = True"):
        env.reset(options={"start_heading_deg": True})
    env.reset(seed=0)
    ts = [env.step((1.0, 0.5))[4]["t_s"] for _ in range(2)]
    assert ts == pytest.approx([1.5, 3.0])
    env.close()
