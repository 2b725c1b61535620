"""The controllers layer (docs/controller-interface.md): the built-in laws with memory, a user's Python
class named in a scenario, the check of every command, the cells' own hypoxia and per-arm pacing."""

import hashlib
import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import assert_a_bad_controller_ends_the_run, controller_scenario

import biobot_cosim as bc
from biobot_cosim.controllers import Observation, checked_commands
from biobot_cosim.controllers.laws import Bilateral, Temporal
from biobot_cosim.controllers.settings import ControllerSettings
from biobot_cosim.cosim import scenario
from biobot_cosim.cosim.controller import Steering, hypoxia_factor
from biobot_cosim.environment.oxygen import OxygenSettings
from biobot_cosim.errors import ScenarioError, SimulationError
from biobot_cosim.paths import CHECKOUT_DIR as REPO_ROOT
from biobot_cosim.paths import PAPER_SCENARIOS

EXAMPLE = REPO_ROOT / "examples" / "controllers" / "silence_weak_arm.py"


def obs(o2, t=0.0, dt=1.5):
    return Observation(t_s=t, o2=np.asarray(o2, dtype=float), dt_s=dt)


def test_the_temporal_law_runs_while_the_o2_falls_fast_and_turns_otherwise():
    law = Temporal(ControllerSettings(law="temporal", gain_min=0.3, run_fraction=0.5, turn_side="right"))
    assert law.step(obs([1.0])) == (1.0, 1.0)  # the first beat: nothing to compare with
    assert law.step(obs([0.99])) == (1.0, 1.0)  # falling 0.01 a beat: the fastest so far, run
    assert law.step(obs([0.986])) == (1.0, 0.3)  # falling 0.004 < 0.5 x 0.01: turn right (the right arm weak)
    assert law.step(obs([0.99])) == (1.0, 0.3)  # rising: turn
    # the remembered fastest fall decays over memory_beats (20): after 60 slow beats 0.004 is fast enough
    for _ in range(60):
        law.step(obs([0.99]))
    law.step(obs([0.994]))
    assert law.step(obs([0.99])) == (1.0, 1.0)
    law.reset(None)
    assert law.previous is None and law.fastest_fall == 0.0


def test_the_bilateral_law_latches_a_full_turn_until_delta_changes_sign():
    c = ControllerSettings(law="bilateral", hysteresis=0.01, gain_min=0.2, deadband=0.0)
    law = Bilateral(c)
    assert law.step(obs([1.0, 1.005])) == (1.0, 1.0)  # within the hysteresis: straight
    assert law.step(obs([1.0, 1.02])) == (0.2, 1.0)  # beyond it: the left arm at its floor
    assert law.step(obs([1.0, 1.001])) == (0.2, 1.0)  # still latched while delta > 0
    assert law.step(obs([1.0, 0.999])) == (1.0, 1.0)  # delta changed sign: released
    # integral action: a steady delta of 0.01 for 10 s at k_i 0.5 /s adds 0.05
    law = Bilateral(ControllerSettings(law="bilateral", k_p=0.0, k_i_per_s=0.5, deadband=0.0))
    for _ in range(10):
        g = law.step(obs([1.0, 1.01], dt=1.0))
    assert g == pytest.approx((0.95, 1.0)) and law.integral == pytest.approx(0.05)


def test_the_bilateral_tie_break_turns_when_the_o2_rises_with_the_sides_alike():
    c = ControllerSettings(law="bilateral", hysteresis=0.01, turn_when_rising=True, gain_min=0.0, deadband=0.0)
    law = Bilateral(c)

    def at(beat, o2):
        return law.step(Observation(t_s=1.5 * beat, o2=np.asarray(o2), beat=(beat, beat), dt_s=0.002))

    assert at(1, [0.80, 0.80]) == (1.0, 1.0)  # the first beat: nothing to compare with
    assert at(1, [0.81, 0.81]) == (1.0, 1.0)  # within a beat the comparison waits for the next beat
    assert at(2, [0.79, 0.79]) == (1.0, 1.0)  # falling from beat to beat: straight on
    assert at(3, [0.80, 0.80]) == (1.0, 0.0)  # rising: a full turn to the right (turn_side)
    assert at(3, [0.80, 0.795]) == (1.0, 0.0)  # the core now on the right: latched while delta < 0
    assert at(4, [0.79, 0.791]) == (1.0, 1.0)  # delta changed sign and the O2 falls: released


def test_the_bilateral_law_on_front_and_rear_pairs_reads_the_core_under_the_body_as_no_turn():
    # issue 36: the designed robot turned 22.3 deg off the core from heading 0, because its front legs passed
    # over the core while the rod still approached it. With the rear pair too, the tie-break reads all four:
    # front rising by less than the rear falls is no rise (the core between them), both rising is one
    corners = [[1.5e-3, 1.5e-3], [1.5e-3, -1.5e-3], [-1.5e-3, 1.5e-3], [-1.5e-3, -1.5e-3]]
    c = ControllerSettings(
        law="bilateral", hysteresis=0.01, turn_when_rising=True, gain_min=0.0, deadband=0.0, sensors_m=corners
    )
    law = Bilateral(c)

    def at(beat, o2):
        return law.step(Observation(t_s=0.75 * beat, o2=np.asarray(o2), beat=(beat, beat), dt_s=0.002))

    assert at(1, [0.62, 0.62, 0.70, 0.70]) == (1.0, 1.0)
    assert at(2, [0.63, 0.63, 0.68, 0.68]) == (1.0, 1.0)  # front +0.01, rear -0.02: the core under it, straight
    assert at(3, [0.65, 0.65, 0.67, 0.67]) == (1.0, 0.0)  # front +0.02, rear -0.01: the mean rose, a turn
    # delta is the right pair's mean minus the left's: right sensors 0.02 higher on average (front 0.0, rear
    # 0.04), so delta = +0.02 > the hysteresis: a left turn (the left arm off), although the front pair is equal
    law = Bilateral(c)
    assert at(1, [0.70, 0.70, 0.70, 0.74]) == (0.0, 1.0)


def test_the_bilateral_law_takes_its_sensors_in_left_right_pairs():
    for sensors, message in (
        (
            [[1e-3, 1e-3], [1e-3, -1e-3], [0.0, 0.0]],
            "the bilateral law needs its sensors in (left, right) pairs, got 3",
        ),
        (
            [[1e-3, 1e-3], [1e-3, -1e-3], [-1e-3, -1e-3], [-1e-3, 1e-3]],
            "sensors_m[2], sensors_m[3]: a (left, right) pair, but the left sensor's y_m -0.001 is not greater",
        ),
    ):
        with pytest.raises(ValueError, match=re.escape(message)):
            ControllerSettings(law="bilateral", sensors_m=sensors)
    # a fourth probe: the difference and local laws took a swapped pair, and would steer the wrong way
    for law in ("difference", "local", "bilateral"):
        with pytest.raises(ValueError, match=re.escape("sensors_m[0], sensors_m[1]: a (left, right) pair, but the")):
            ControllerSettings(law=law, sensors_m=[[1e-3, -1e-3], [1e-3, 1e-3]])
        assert ControllerSettings(law=law, sensors_m=[[1e-3, 1e-3], [1e-3, -1e-3]]).sensors_m[0] == (1e-3, 1e-3)


@pytest.mark.slow  # two 33 s runs of the designed robot (about 1.5 s)
def test_the_designed_robot_aimed_at_the_core_arrives_as_it_does_with_its_controller_off():
    # issue 36: from heading 0 it took 39.0 s under its controller (a false turn of 22.3 deg) against 32.5 s
    # with the controller off. Now the same to within a beat (0.75 s): the controller holds straight
    designed = REPO_ROOT / "scenarios" / "navigate" / "designed.toml"
    steered = bc.run(designed, set={"simulation.start_heading_deg": 0.0}).metrics
    straight = bc.run(designed, set={"simulation.start_heading_deg": 0.0, "controller.enabled": False}).metrics
    assert steered["time_to_target_s"] == pytest.approx(straight["time_to_target_s"], abs=0.75)
    assert abs(steered["final_heading_deg"]) < 1.0  # it was 22.3 deg


@pytest.mark.parametrize(
    "value, message",
    [
        ((float("nan"), 1.0), "gain_L = nan"),
        ((1.0, 1.5), "gain_R = 1.5, outside [0, gain_max = 1]"),
        ((-0.1, 1.0), "gain_L = -0.1, outside"),
        ((1.0,), "expected (gain_L, gain_R)"),
        ("fast", "expected (gain_L, gain_R)"),
        # issue 36: a string is iterated, a set has no order, a bool or a string is no number
        ("10", "returned '10'; expected (gain_L, gain_R), two real numbers"),
        ({1.0, 0.25}, "expected (gain_L, gain_R), two real numbers"),
        ((True, False), "returned (True, False); expected"),
        (("1", "0.5"), "returned ('1', '0.5'); expected"),
        ((1 + 0j, 1.0), "expected (gain_L, gain_R), two real numbers"),
        # the value as it is: 1.0000000000000002 is not "1, outside [0, gain_max = 1]"
        ((1.0000000000000002, 1.0), "gain_L = 1.0000000000000002, outside [0, gain_max = 1]"),
        # a second probe: numbers beyond any float, a duration, a masked value were taken or crashed the check
        ((10**400, 1.0), "expected (gain_L, gain_R), two real numbers"),
        ((__import__("fractions").Fraction(10**400, 3), 1.0), "expected (gain_L, gain_R), two real numbers"),
        ((np.timedelta64(1, "s"), 1.0), "expected (gain_L, gain_R), two real numbers"),
        (np.ma.masked_array([0.5, 1.0], mask=[True, False]), "expected (gain_L, gain_R), two real numbers"),
    ],
)
def test_every_command_is_checked(value, message):
    with pytest.raises(SimulationError, match=r"controller mine") as err:
        checked_commands("mine", 12.5, value, 1.0)
    assert message in str(err.value) and "t = 12.5 s" in str(err.value)


def test_commands_of_real_numbers_are_taken_in_any_of_the_documented_forms():
    from biobot_cosim.controllers.interface import checked_command_set

    for value in ((1, 0), [1.0, 0.0], np.array([1.0, 0.0]), (np.float32(1.0), np.int64(0))):
        assert checked_commands("mine", 1.0, value, 1.0) == (1.0, 0.0)
    assert checked_command_set("mine", 1.0, {"gain_L": 1.0, "gain_R": 0.5}, 1.0) == ((1.0, 0.5), None)
    with pytest.raises(SimulationError, match=r"returned gain_L = '1'; expected a real number"):
        checked_command_set("mine", 1.0, {"gain_L": "1", "gain_R": "0.5"}, 1.0)
    for period, shown in ((True, "True"), ("0.75", "'0.75'"), (0.75 + 0j, "(0.75+0j)")):
        with pytest.raises(SimulationError, match=rf"returned period_L_s = {re.escape(shown)}; expected a number"):
            checked_command_set("mine", 1.0, {"gain_L": 1.0, "gain_R": 1.0, "period_L_s": period}, 1.0, (0.33, 6.0))
    taken = checked_command_set("mine", 1.0, {"gain_L": 1.0, "gain_R": 1.0, "period_L_s": 1}, 1.0, (0.33, 6.0))
    assert taken == ((1.0, 1.0), (1.0, None))  # an int is a number of seconds


def test_the_schema_refuses_what_a_law_cannot_use():
    with pytest.raises(ValueError, match="law = 'python' needs controller.python"):
        ControllerSettings(law="python")
    with pytest.raises(ValueError, match="the difference law needs two sensors"):
        ControllerSettings(sensors_m=[[1e-3, 0.0]])
    with pytest.raises(ValueError, match="disagree"):
        ControllerSettings(gain_source="local", law="temporal")
    assert ControllerSettings(gain_source="local").law == "local"  # the old name still works
    assert ControllerSettings(law="temporal").effective_rate() == "beat"
    assert ControllerSettings().effective_rate() == "step"


def test_custom_sensors_sit_in_the_robot_frame():
    c = ControllerSettings(law="temporal", sensors_m=[[2e-3, 1e-3]], t_enable_s=0.0)
    env = OxygenSettings(kind="radial", O2_min=0.6, centre_x_m=5e-3, centre_y_m=0.0, radius_m=8e-3)
    st = Steering(c, env)
    # heading 90 deg: the robot's x is the world's y; the sensor at (2, 1) mm sits at world (-1, 2) mm from the rod
    p = st.sensor_positions_m(np.array([1e-3, 0.0, 0.0]), math.pi / 2)
    assert p == pytest.approx(np.array([[0.0, 2e-3]]), abs=1e-12)
    o2 = st.o2(0.0, None, 1, pose=lambda: (np.array([1e-3, 0.0, 0.0]), math.pi / 2))
    # the field at the sensor: 0.6 + 0.4 * |(0, 2) - (5, 0)| / 8 mm
    assert o2 == pytest.approx([0.6 + 0.4 * math.hypot(5.0, 2.0) / 8.0])


def test_the_cells_own_hypoxia_multiplies_every_command():
    assert hypoxia_factor(1.0, 0.3, 1.0, 0.2) == 1.0
    assert hypoxia_factor(0.6, 0.3, 1.0, 0.2) == pytest.approx(0.85)  # half way: half the drop
    assert hypoxia_factor(0.1, 0.3, 1.0, 0.2) == pytest.approx(0.7)
    assert hypoxia_factor(0.1, 0.0, 1.0, 0.2) == 1.0  # off
    # a run in the radial core field with the steering off: each arm's gain is its own factor, the arm
    # nearer the core (on the right, the core 45 deg to the right) the weaker, and both below 1
    r = bc.run(
        "scenarios/navigate/V_45.toml",
        duration_s=2.0,
        set={"controller.enabled": False, "cell.hypoxia_force_drop": 0.3, "cell.hypoxia_O2_hypoxic": 0.6},
    )
    g = r.timeseries[["gain_L", "gain_R"]].to_numpy()[-1]
    # the arms sit about 5 mm from the core, where O2 = 0.6 + 0.4 * 5/8 = 0.85: factor 1 - 0.3 * 0.375 ~ 0.89
    assert 0.85 < g[1] < g[0] < 0.93


@pytest.fixture
def python_scenario(tmp_path):
    code = tmp_path / "ctl.py"
    code.write_text(EXAMPLE.read_text())
    f = tmp_path / "python.toml"
    f.write_text(
        f'extends = "{(REPO_ROOT / "scenarios/navigate/V_45.toml").as_posix()}"\nname = "py"\n'
        '[simulation]\nduration_s = 4.0\n[controller]\nlaw = "python"\npython = "ctl.py:SilenceWeakArm"\n'
        'rate = "beat"\nt_enable_s = 0.0\nparameters = { threshold = 0.0 }\n'
    )
    return f, code


def test_a_python_class_beside_the_scenario_drives_the_run_and_its_code_is_in_the_hash(python_scenario, tmp_path):
    f, code = python_scenario
    r = bc.run(f, output=tmp_path / "out")
    assert r.complete
    g = r.timeseries[["gain_L", "gain_R"]].to_numpy()
    assert (g == 0.0).any()  # an arm silenced: the class's command, not the paper law's (floor 0.3)
    meta = json.loads((tmp_path / "out" / "metadata.json").read_text())
    digest = hashlib.sha256(code.read_bytes()).hexdigest()
    assert meta["controller"]["source_sha256"] == digest and meta["input_files"][str(code.resolve())] == digest
    assert meta["timings_s"]["controller_calls"] == 3  # once per beat of 1.5 s over 4 s: t = 0, 1.5, 3
    before = scenario.load(f).hash
    code.write_text(code.read_text() + "\n# edited\n")
    assert scenario.load(f).hash != before  # an edit to the class is another scenario


STATEFUL = """
import helper

CALLS = []  # module state: it must not carry from one run to the next


class Counting:
    def reset(self, info):
        info.sensors_m[:] = 0.0  # the controller's own copy: the run's sensors stay where they are

    def step(self, obs):
        CALLS.append(obs.t_s)
        helper.SEEN.append(obs.t_s)
        seen = float(obs.o2[0])
        obs.o2[0] = -123.0  # its own copy: the next call sees the field again
        assert seen > 0, seen
        turn = len(CALLS) > 2 or len(helper.SEEN) > 2
        return (1.0, 0.0) if turn else (1.0, 1.0)
"""


@pytest.fixture
def stateful_scenario(tmp_path):
    (tmp_path / "helper.py").write_text("SEEN = []\n")
    (tmp_path / "ctl.py").write_text(STATEFUL)
    f = tmp_path / "stateful.toml"
    f.write_text(
        f'extends = "{(REPO_ROOT / "scenarios/navigate/V_45.toml").as_posix()}"\nname = "stateful"\n'
        '[simulation]\nduration_s = 6.0\n[controller]\nlaw = "python"\npython = "ctl.py:Counting"\n'
        'rate = "beat"\nt_enable_s = 0.0\nsensors_m = [[1e-3, 1e-3], [1e-3, -1e-3]]\n'
    )
    return f


def test_every_run_starts_from_the_controllers_code_as_written(stateful_scenario):
    # issue 36: a module-level list persisted across runs (final headings 0.1038, then 0.1836 for the same
    # scenario); a helper beside the file too. Four beats of 1.5 s: calls at 0, 1.5, 3, 4.5 s, the third turns
    ends = [bc.run(stateful_scenario).metrics["final_heading_deg"] for _ in range(3)]
    assert ends[0] == ends[1] == ends[2]  # the same run, to the bit, each time
    assert abs(ends[0]) > 0.01  # and it did turn after its second call: the comparison is of something


def test_a_helper_beside_the_controller_is_in_the_scenarios_hash(stateful_scenario, tmp_path):
    # issue 36: a helper edited between an interrupted study and its resume mixed both versions in the table
    from biobot_cosim.controllers.python_class import helper_files

    assert helper_files(tmp_path / "ctl.py") == [str((tmp_path / "helper.py").resolve())]  # not numpy, not itself
    sc = scenario.load(stateful_scenario)
    assert str((tmp_path / "helper.py").resolve()) in dict(sc.inputs)
    (tmp_path / "helper.py").write_text("SEEN = []  # edited\n")
    assert scenario.load(stateful_scenario).hash != sc.hash


def test_the_helpers_a_helper_imports_and_a_named_import_module_are_fresh_and_hashed(tmp_path):
    # a third probe: ha.py imported hb.py, and importlib.import_module("hc") loaded hc.py: three runs in one
    # process counted 1, 2, 3 in hb and hc, and neither file was in the hash
    from biobot_cosim.controllers.python_class import helper_files

    for name in ("ha", "hb", "hc"):
        (tmp_path / f"{name}.py").write_text(("import hb\n" if name == "ha" else "") + "calls = []\n")
    (tmp_path / "ctl.py").write_text(  # gain_R 0 once either helper has counted more than one run's calls
        'import importlib\nimport ha\nhc = importlib.import_module("hc")\n\n\nclass C:\n'
        "    def step(self, obs):\n        ha.hb.calls.append(1)\n        hc.calls.append(1)\n"
        "        return (1.0, 0.0 if max(len(ha.hb.calls), len(hc.calls)) > 10 else 1.0)\n"
    )
    (tmp_path / "s.toml").write_text(  # 6 calls a run: at 0, 2, ..., 10 ms
        f'extends = "{PAPER_SCENARIOS["VS"].as_posix()}"\n[simulation]\nduration_s = 0.01\n'
        '[controller]\nlaw = "python"\npython = "ctl.py:C"\nt_enable_s = 0.0\n'
    )
    assert helper_files(tmp_path / "ctl.py") == [str((tmp_path / f"{n}.py").resolve()) for n in ("ha", "hb", "hc")]
    for _ in range(3):  # each run counts from 0 again
        assert bc.run(tmp_path / "s.toml").timeseries["gain_R"].min() == 1.0
    (tmp_path / "pkg").mkdir()  # a package beside it, whose __init__ imports its module relatively
    (tmp_path / "pkg" / "__init__.py").write_text("from . import sub\n")
    (tmp_path / "pkg" / "sub.py").write_text("x = 1\n")
    (tmp_path / "p.py").write_text("import pkg\n")
    assert helper_files(tmp_path / "p.py") == [str((tmp_path / "pkg" / n).resolve()) for n in ("__init__.py", "sub.py")]
    sc = scenario.load(tmp_path / "s.toml")
    (tmp_path / "hb.py").write_text("calls = []  # edited\n")
    assert scenario.load(tmp_path / "s.toml").hash != sc.hash
    # a module whose name the code computes cannot be hashed beforehand: the run says so
    (tmp_path / "ctl.py").write_text(
        (tmp_path / "ctl.py").read_text().replace('import_module("hc")', 'import_module("h" + "c")')
    )
    with pytest.warns(UserWarning, match=r"its code imported .*hc\.py, which the run's hash does not cover"):
        bc.run(tmp_path / "s.toml")


def test_what_a_controller_is_handed_is_its_own(stateful_scenario, tmp_path):
    # the same gains from a controller that writes into nothing it is handed: the same run, to the bit
    clean = STATEFUL.replace("        info.sensors_m[:] = 0.0", "        pass").replace(
        "        obs.o2[0] = -123.0", "        pass"
    )
    (tmp_path / "clean.py").write_text(clean)
    text = stateful_scenario.read_text().replace("ctl.py:Counting", "clean.py:Counting")
    (tmp_path / "clean.toml").write_text(text)
    a, b = bc.run(stateful_scenario), bc.run(tmp_path / "clean.toml")
    assert a.complete and b.complete
    assert a.timeseries["rod_x_m"].iloc[-1] == b.timeseries["rod_x_m"].iloc[-1]
    assert a.metrics["final_heading_deg"] == b.metrics["final_heading_deg"]


def test_events_that_move_the_target_or_name_a_missing_controller_are_refused_at_check(tmp_path):
    # issue 36: a moved target passed check, and the run stopped at the old one; a missing class failed at 2 s
    (tmp_path / "ctl.py").write_text(EXAMPLE.read_text())
    f = tmp_path / "ev.toml"
    base = (
        f'extends = "{(REPO_ROOT / "scenarios/navigate/V_45.toml").as_posix()}"\nname = "ev"\n'
        '[controller]\nlaw = "python"\npython = "ctl.py:SilenceWeakArm"\nparameters = { threshold = 0.0 }\n'
    )
    f.write_text(base + '[[events]]\nt_s = 2.0\nset = "controller.python"\nvalue = "ctl.py:Missing"\n')
    res = _check(f)
    assert res.returncode == 2 and "events[0]: at t = 2 s, controller.python = " in res.stdout, res.stdout
    assert "has no class Missing" in res.stdout
    f.write_text(base + '[[events]]\nt_s = 50.0\nset = "environment.target_x_m"\nvalue = 0.01\n')
    res = _check(f)
    assert res.returncode == 2 and "events[0].set: 'environment.target_x_m': the target is the run's" in res.stdout


def test_two_controllers_with_helpers_of_one_name_each_get_their_own(tmp_path):
    # the review of issue 36's fix: c2/ctl.py's `import utils` got c1's utils from sys.modules
    from biobot_cosim.controllers.python_class import load_class

    classes = []
    for k in (1, 2):
        folder = tmp_path / f"c{k}"
        folder.mkdir()
        (folder / "utils.py").write_text(f"WHO = {k}\n")
        (folder / "ctl.py").write_text(
            "import utils\n\nclass C:\n    who = utils.WHO\n    def step(self, obs):\n"
            "        import utils as again  # the helper as the last load left it (import helpers at the top)\n"
            "        return (1.0, float(again.WHO == self.who))\n"
        )
        classes.append(load_class(f"{folder / 'ctl.py'}:C"))
    assert [c.who for c in classes] == [1, 2]
    assert classes[1]().step(None) == (1.0, 1.0)
    import biobot_cosim

    assert sys.modules["biobot_cosim"] is biobot_cosim  # the process's own modules are never replaced


def test_a_sys_exit_in_a_controllers_constructor_is_one_line_not_the_process_exit(tmp_path):
    code = (
        "import sys\n\nclass Bad:\n    def __init__(self):\n        sys.exit(0)\n"
        "    def step(self, obs):\n        return 1.0, 1.0\n"
    )
    res = _check(_bad_controller_scenario(tmp_path, code))
    assert res.returncode == 2 and "Bad() failed: SystemExit: 0" in res.stdout, res.stdout + res.stderr


def test_commands_from_other_array_libraries_are_taken():
    import fractions

    import pandas as pd

    assert checked_commands("mine", 1.0, pd.Series([1.0, 0.5]), 1.0) == (1.0, 0.5)
    assert checked_commands("mine", 1.0, (fractions.Fraction(1, 2), np.array(1.0)), 1.0) == (0.5, 1.0)


def _bad_controller_scenario(tmp_path, code: str, controller_lines: str = "") -> Path:
    """paper VS with the class ``Bad`` of ``code`` (tmp_path/bad.py) as its controller: tmp_path/bad.toml."""
    return controller_scenario(
        tmp_path, code, PAPER_SCENARIOS["VS"], controller_lines, stem="bad", cls="Bad", head='name = "bad"\n'
    )


def _check(path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "biobot_cosim", "check", str(path)], capture_output=True, text=True)


BAD = {
    "raises": (
        "def step(self, obs):\n        raise RuntimeError('sensor lost')",
        "raised in step: RuntimeError: sensor lost",
    ),
    "nan": ("def step(self, obs):\n        return (float('nan'), 1.0)", "returned gain_L = nan"),
    "range": ("def step(self, obs):\n        return (1.0, 3.0)", "returned gain_R = 3, outside [0, gain_max = 1]"),
    # issue 36: sys.exit(3) made `run` exit 3 with no line; a KeyboardInterrupt of the class's own read as a
    # signal; a BiobotError of its own did not name the controller
    "exits": (
        "def step(self, obs):\n        import sys\n        sys.exit(3)",
        "raised in step: SystemExit: 3 (a controller cannot stop the process",
    ),
    "interrupts": (
        "def step(self, obs):\n        raise KeyboardInterrupt",
        "raised in step: KeyboardInterrupt (a controller cannot stop the process",
    ),
    "biobot_error": (
        "def step(self, obs):\n        from biobot_cosim.errors import ScenarioError\n"
        "        raise ScenarioError('mine')",
        "raised in step: ScenarioError: mine",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_bad_controller_ends_the_run_in_one_line_and_keeps_the_rows(case, tmp_path):
    body, message = BAD[case]
    assert_a_bad_controller_ends_the_run(tmp_path, "class Bad:\n    " + body + "\n", message, "", 3.0)


@pytest.mark.parametrize(
    "code, message",
    [
        ("import sys\nsys.exit(5)\n", "the module does not import: SystemExit: 5"),
        (
            "class Bad:\n    def reset(self, info):\n        raise RuntimeError('no calibration')\n"
            "    def step(self, obs):\n        return 1.0, 1.0\n",
            "raised in reset: RuntimeError: no calibration",
        ),
    ],
)
def test_a_controller_that_exits_or_fails_its_reset_is_refused_by_check_in_one_line(code, message, tmp_path):
    # issue 36: sys.exit(5) at a file's top made `check` exit 5 silently; a reset that raises passed `check`
    res = _check(_bad_controller_scenario(tmp_path, code))
    assert res.returncode == 2 and message in res.stdout, res.stdout + res.stderr


@pytest.mark.parametrize(
    "code, message",
    [
        ("import no_such_module_here\n", "the module does not import: ModuleNotFoundError"),
        ("class Other:\n    pass\n", "has no class Bad"),
        ("class Bad:\n    pass\n", "Bad has no step(obs) method"),
        (
            "class Bad:\n    def __init__(self):\n        pass\n    def step(self, obs):\n        return 1, 1\n",
            "Bad(k=1) failed",
        ),
    ],
)
def test_a_controller_that_does_not_load_is_refused_before_any_work(code, message, tmp_path):
    f = _bad_controller_scenario(tmp_path, code, "parameters = { k = 1 }\n")
    with pytest.raises(ScenarioError, match="controller.python") as err:
        bc.run(f, output=tmp_path / "out")
    assert message in str(err.value)
    assert not (tmp_path / "out").exists()


def test_the_cli_names_a_controller_that_does_not_load_in_one_line(tmp_path):
    (tmp_path / "bad.toml").write_text(
        f'extends = "{PAPER_SCENARIOS["VS"].as_posix()}"\nname = "bad"\n'
        '[controller]\nlaw = "python"\npython = "nowhere.py:Bad"\n'
    )
    res = subprocess.run(
        [sys.executable, "-m", "biobot_cosim", "run", str(tmp_path / "bad.toml"), "-o", str(tmp_path / "out")],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 2
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "controller.python" in lines[0] and "no such file" in lines[0]


def test_export_ssp_refuses_a_python_controller(python_scenario, tmp_path):
    from biobot_cosim.system.ssp_problems import export_problems

    f, _ = python_scenario
    problems = export_problems(scenario.load(f))
    assert any("controller.python" in p and "cannot be exported" in p for p in problems)


def test_an_arms_own_phase_offset_adds_to_the_wave(land_fmus):
    from biobot_cosim.cells.interface import bind
    from biobot_cosim.cosim.coupling import joint_start_values

    sc = scenario.load(PAPER_SCENARIOS["VS"], ["cell.right_parameters.phase_offset=0.75"])
    binding = bind(sc.fmu_path_for("R", "J2"))[0]
    right = joint_start_values(sc, "R", 1, binding)["phase_offset"]
    left = joint_start_values(sc, "L", 1, binding)["phase_offset"]
    # J2 at 1 mm: the wave's 1 mm / v_C, plus the arm's 0.75 s (it was overwritten by the wave before)
    assert right - left == pytest.approx(0.75, abs=1e-12) and left == pytest.approx(1e-3 / sc.cell.wave_speed_m_s)


def test_the_controllers_beat_is_the_arms_first_joints_own_clock(land_fmus):
    from biobot_cosim.cosim.orchestrator import CoSimulation

    # a phase set on L_J1 alone (cell.joints): the controller's left beat follows that joint's cells (it was
    # the arm's parameters, which left the joint's own out); the right arm keeps the wave's x_1 / v_C
    sc = scenario.load(PAPER_SCENARIOS["VS"], ["cell.joints.L_J1.parameters.phase_offset=0.5"])
    wave = sc.cell.joint_x_m[0] / sc.cell.wave_speed_m_s
    with CoSimulation(sc) as cs:
        (T_L, off_L), (T_R, off_R) = cs.steering.beat_clocks
        assert (T_L, T_R) == (1.5, 1.5) and off_L == pytest.approx(0.5 + wave) and off_R == wave
        assert cs.steering.beats(0.4 + wave)[0] == (0, 1)  # the left arm's first beat comes at 0.5 s + the wave


def test_a_worker_without_the_controllers_code_or_with_another_version_is_refused(python_scenario):
    from biobot_cosim.studies.point_process import input_files_differ, run_point
    from biobot_cosim.studies.runner import _refuse_workers_without_the_inputs

    f, code = python_scenario
    sc = scenario.load(f)
    assert input_files_differ(sc) == ""
    code.write_text(code.read_text() + "\n# edited after the study was planned\n")
    why = input_files_differ(sc)
    assert str(code.resolve()) in why and "another version" in why and "ships no files" in why
    row = run_point(sc, [])
    assert row["status"] == "lost" and row["message"] == why  # said, not run with other code; run again next time

    class Client:  # a scheduler whose one worker lacks the file
        def run(self, fn, paths):
            return {"tcp://10.0.0.2:4000": {p: "missing" for p in paths}}

    class Planned:
        scenario = sc

    with pytest.raises(ScenarioError, match=r"missing on worker tcp://10.0.0.2:4000: a study ships no files"):
        _refuse_workers_without_the_inputs(Client(), {"h": [Planned()]})


@pytest.mark.parametrize("fmu", ["builtin:DifferenceController", "builtin:fmi3/DifferenceController"])
def test_the_controller_fmu_steers_as_the_built_in_law_to_the_bit(fmu, land_fmus):
    a = bc.run("scenarios/navigate/V_45.toml", duration_s=3.0)
    b = bc.run("scenarios/navigate/V_45.toml", duration_s=3.0, set={"controller.law": "fmu", "controller.fmu": fmu})
    assert b.complete and np.array_equal(a.timeseries.to_numpy(), b.timeseries.to_numpy())
    assert b.timings_s["controller_calls"] > 900  # every step from t_enable_s = 1 s: not the built-in's cache


def test_a_cell_fmu_is_no_controller_fmu_and_is_refused_before_any_work(tmp_path, land_fmus):
    from biobot_cosim.controllers.fmu import controller_fmu_problems
    from biobot_cosim.fmi.build import fmu_file

    problems = controller_fmu_problems(fmu_file("builtin:LandCardiomyocyte"))
    assert (
        "input O2_L is missing (the O2 at a sensor)" in problems
        and "output gain_R is missing (an arm's gain)" in problems
    )
    with pytest.raises(ScenarioError, match=r"controller.fmu: builtin:LandCardiomyocyte: input O2_L is missing"):
        bc.run(PAPER_SCENARIOS["VS"], set={"controller.law": "fmu", "controller.fmu": "builtin:LandCardiomyocyte"})
    with pytest.raises(ScenarioError, match=r"controller.parameters.k_i: the FMU has no parameter k_i"):
        bc.run(
            PAPER_SCENARIOS["VS"],
            set={
                "controller.law": "fmu",
                "controller.fmu": "builtin:DifferenceController",
                "controller.parameters": {"k_i": 1.0},
            },
        )
    res = subprocess.run(
        [sys.executable, "-m", "biobot_cosim", "fmu", "check", "--controller", "builtin:HillTwitch"],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 1 and "output gain_L is missing" in res.stdout


def test_a_controller_fmus_parameters_are_checked_against_its_variables(land_fmus):
    # issue 36: k_p = "abc" passed `check` and failed at 1 s; k_p = true ran with k_p = 1. (A scenario now gives
    # the DifferenceController's k_p by controller.k_p alone, which the schema checks: the check of the FMU's
    # own parameters is what a user's FMU gets, tried here on the one FMU at hand)
    from biobot_cosim.controllers.fmu import controller_fmu_problems
    from biobot_cosim.fmi.build import fmu_file

    path = fmu_file("builtin:DifferenceController")
    for value, why in (
        ("abc", "controller.parameters.k_p = 'abc': expected a finite real number (k_p is a Real parameter)"),
        (True, "controller.parameters.k_p = True: expected a finite real number (k_p is a Real parameter)"),
    ):
        assert controller_fmu_problems(path, 0, {"k_p": value}) == [why]
    assert controller_fmu_problems(path, 0, {"k_p": 2.0}) == []


@pytest.mark.parametrize(
    "value, toml, why",
    [
        ("abc", '"abc"', "controller.parameters.k_p: the scenario's controller.k_p is the FMU's k_p"),
    ],
)
def test_a_controller_fmus_parameters_are_refused_at_check(tmp_path, land_fmus, value, toml, why):
    # issue 36: k_p = "abc" passed `check` and failed at 1 s; k_p = true ran with k_p = 1
    f = tmp_path / "ctl_fmu.toml"
    f.write_text(
        f'extends = "{PAPER_SCENARIOS["VS"].as_posix()}"\nname = "ctl_fmu"\n[controller]\nlaw = "fmu"\n'
        f'fmu = "builtin:DifferenceController"\nparameters = {{ k_p = {toml} }}\n'
    )
    res = _check(f)
    assert res.returncode == 2 and why in res.stdout + res.stderr, res.stdout + res.stderr
    ok = f.read_text().replace(f"parameters = {{ k_p = {toml} }}", "k_p = 2")
    f.write_text(ok)
    assert _check(f).returncode == 0


@pytest.mark.parametrize(
    "args, status, said",
    [
        (["--controller", "--sensors", "0"], 2, "--sensors 0: give 1 to 16 sensors"),
        (["--controller", "--sensors", "-1"], 2, "--sensors -1: give 1 to 16 sensors"),
        (["--controller", "--sensors", "1000000"], 2, "--sensors 1000000: give 1 to 16 sensors"),
        (["--sensors", "2"], 2, "--sensors 2: only with --controller"),
        (["--controller", "--sensors", "2"], 1, "input O2_1 is missing"),
        (["--controller"], 0, "conforms to the controller interface"),
    ],
)
def test_fmu_check_of_a_controller_takes_a_sensible_number_of_sensors(args, status, said, land_fmus):
    # issue 36: --sensors 0 and -1 were taken, 1000000 printed 52 MB, --sensors without --controller was ignored
    res = subprocess.run(
        [sys.executable, "-m", "biobot_cosim", "fmu", "check", *args, "builtin:DifferenceController"],
        capture_output=True,
        text=True,
    )
    out = res.stdout + res.stderr
    assert res.returncode == status and said in out and len(out) < 2000, out[:500]


def test_fmu_check_of_a_name_of_no_project_fmu_is_bad_input(land_fmus):
    res = subprocess.run(
        [sys.executable, "-m", "biobot_cosim", "fmu", "check", "--controller", "builtin:Nope"],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 2 and "'builtin:Nope' names no project FMU" in res.stdout  # bad input, as a missing file


def test_export_ssp_carries_a_controller_fmu_as_a_component_of_its_own(tmp_path, land_fmus):
    import zipfile

    from biobot_cosim.cosim.checks import load_checked
    from biobot_cosim.system.ssp import export_ssp

    sc = load_checked(
        REPO_ROOT / "scenarios/navigate/V_45.toml",
        ['controller.law="fmu"', 'controller.fmu="builtin:DifferenceController"'],
    )
    export = export_ssp(sc, tmp_path / "p.ssp")
    assert "controller" in export.fmus
    with zipfile.ZipFile(tmp_path / "p.ssp") as z:
        ssd = z.read("SystemStructure.ssd").decode()
        packed = json.loads(
            zipfile.ZipFile(
                __import__("io").BytesIO(z.read(next(n for n in z.namelist() if "BiobotMechanics" in n)))
            ).read("resources/scenario.json")
        )
    # the cells take the controller's gains; the mechanics hands it the anterior legs' O2 and steers no more itself
    assert 'startElement="controller" startConnector="gain_L" endElement="L_J1"' in ssd
    assert 'startElement="mechanics" startConnector="O2_R" endElement="controller" endConnector="O2_R"' in ssd
    assert packed["controller"]["enabled"] is False


def test_a_controller_fmu_in_libcosim_is_the_native_law_one_step_late(tmp_path, land_fmus):
    # docs/interop.md: a fixed-step master hands a component's outputs on at the next step; measured here,
    # to the bit, and the delay's own effect (benchmarks/controller_fmu_delay.py gives it over 10 s)
    from biobot_cosim.cosim.checks import load_checked
    from biobot_cosim.system.interop import (
        differences,
        libcosim_clock,
        libcosim_missing,
        matching_overrides,
        run_libcosim,
        run_native,
    )
    from biobot_cosim.system.ssp import export_ssp

    if libcosim_missing():
        pytest.skip(libcosim_missing())
    v45 = REPO_ROOT / "scenarios/navigate/V_45.toml"
    matching = matching_overrides(load_checked(v45, ["simulation.duration_s=2.0"]), 2.0)
    fmu = load_checked(v45, matching + ['controller.law="fmu"', 'controller.fmu="builtin:DifferenceController"'])
    sim = fmu.simulation
    export = export_ssp(fmu, tmp_path / "p.ssp")
    lib = run_libcosim(tmp_path / "p.ssp", sim.dt_comm_s, sim.n_comm, export)
    delayed = load_checked(
        v45,
        matching
        + [
            'controller.law="python"',
            f'controller.python="{(REPO_ROOT / "benchmarks/delayed_difference.py").as_posix()}:DelayedDifference"',
            'controller.rate="step"',
            "controller.t_enable_s=0.0",
        ],
    )
    clock = libcosim_clock(sim.dt_comm_s)
    late = differences(run_native(delayed, clock), lib)
    assert max(late.values()) == 0.0  # the package is the law one step late, to the bit
    on_time = differences(run_native(fmu, clock), lib)
    assert on_time["tau"] > 1e-4  # not the law on time (6e-4 here): its step at t_enable_s (1 s) comes one step late


@pytest.mark.slow  # long (a process, a cluster or a build of its own): the slow tier, which CI runs too
def test_interop_of_a_controller_fmu_says_why_the_masters_differ(tmp_path, land_fmus):
    # issue 36: interop --system with a controller FMU failed with no hint that the component lags one step
    from biobot_cosim.system.interop import libcosim_missing

    if libcosim_missing():
        pytest.skip(libcosim_missing())
    f = tmp_path / "ctl_fmu.toml"
    f.write_text(
        f'extends = "{(REPO_ROOT / "scenarios/navigate/V_45.toml").as_posix()}"\nname = "ctl_fmu"\n'
        '[controller]\nlaw = "fmu"\nfmu = "builtin:DifferenceController"\n'
    )
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "biobot_cosim",
            "interop",
            "--system",
            str(f),
            "--duration",
            "1.2",
            "-o",
            str(tmp_path / "io"),
        ],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 1 and "disagree beyond the limit" in res.stdout, res.stdout + res.stderr
    assert "note: the controller FMU is a component of its own in the package" in res.stdout


def test_the_rate_holds_for_every_law_and_an_event_reaches_an_fmu_controller(land_fmus, tmp_path):
    beat = bc.run("scenarios/navigate/V_45.toml", duration_s=10.0, set={"controller.rate": "beat"})
    # once a beat from t_enable_s = 1 s: at 1 s (in the first beat), then at each beat's start 1.5, 3, ..., 9 s:
    # seven calls, not the 1,500 refreshes of the default rate
    assert beat.timings_s["controller_calls"] == 7
    (tmp_path / "ev.toml").write_text(
        f'extends = "{(REPO_ROOT / "scenarios/navigate/V_45.toml").as_posix()}"\nname = "ev"\n'
        '[simulation]\nduration_s = 3.0\n[controller]\nlaw = "fmu"\nfmu = "builtin:DifferenceController"\n'
        '[[events]]\nt_s = 2.0\nset = "controller.k_p"\nvalue = 0.0\n'
    )
    g = bc.run(tmp_path / "ev.toml").timeseries[["gain_L", "gain_R"]]
    assert (g.loc[1.5].to_numpy() < 1.0).any() and (g.loc[2.5].to_numpy() == 1.0).all()  # k_p 0: no steering


def test_check_refuses_a_controller_fmu_before_any_work(tmp_path):
    (tmp_path / "bad.toml").write_text(
        f'extends = "{PAPER_SCENARIOS["VS"].as_posix()}"\nname = "bad"\n'
        '[controller]\nlaw = "fmu"\nfmu = "nowhere.fmu"\n'
    )
    res = subprocess.run(
        [sys.executable, "-m", "biobot_cosim", "check", str(tmp_path / "bad.toml")], capture_output=True, text=True
    )
    assert res.returncode == 2 and "controller.fmu" in res.stdout + res.stderr
    with pytest.raises(ScenarioError, match="stop_at_target: there is no target"):
        bc.load_scenario(PAPER_SCENARIOS["VS"], {"simulation.stop_at_target": True})
    with pytest.raises(ScenarioError, match="turn_when_rising: the tie-break latches a turn"):
        bc.load_scenario(PAPER_SCENARIOS["VS"], {"controller.law": "bilateral", "controller.turn_when_rising": True})
