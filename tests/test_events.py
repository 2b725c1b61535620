"""Time-triggered events (``[[events]]``): a key of the environment or the controller changes at t_s."""

import numpy as np
import pytest

from biobot_cosim.cosim import scenario
from biobot_cosim.cosim.orchestrator import CoSimulation
from biobot_cosim.errors import ScenarioError
from biobot_cosim.paths import PAPER_SCENARIOS

EVENTS = """
extends = "{base}"
name = "gradient_on_then_steering_off"

[simulation]
duration_s = 3.0

[[events]]
t_s = 1.5
set = "environment.dO2_dx_per_m"
value = -50.0

[[events]]
t_s = 2.5
set = "controller.enabled"
value = false
"""


def test_events_switch_the_gradient_on_and_the_steering_off(land_fmus, tmp_path):
    f = tmp_path / "events.toml"
    f.write_text(EVENTS.format(base=PAPER_SCENARIOS["VS"].as_posix()))
    sc = scenario.load(f)
    with CoSimulation(sc) as cs:
        r = cs.run()
    col = {c: r.data[:, i] for i, c in enumerate(r.columns)}
    t, g_l, g_r = col["t_s"], col["gain_L"], col["gain_R"]
    # straight until 1.5 s (steering is on from 1 s, but there is no gradient); then the paper's
    # gradient gives g_L = 1 and g_R = 1 - k_p * 3 mm * 50 /m = 0.55; from 2.5 s the controller is off
    assert np.all(g_l[t < 1.5] == 1.0) and np.all(g_r[t < 1.5] == 1.0)
    on = (t >= 1.5) & (t < 2.5)
    assert np.all(g_l[on] == 1.0) and g_r[on] == pytest.approx(0.55, abs=0.01)
    assert np.all(g_r[t >= 2.5] == 1.0)


@pytest.mark.parametrize(
    "event, message",
    [
        ({"t_s": 1.0, "set": "robot.leg_radius_m", "value": 1e-4}, "is not an environment.* or controller.* key"),
        ({"t_s": 1.0, "set": "controller.k_p", "value": "high"}, "is not a valid controller.k_p"),
        ({"t_s": -1.0, "set": "controller.k_p", "value": 2.0}, "events[0].t_s"),
        ({"t_s": 1.0, "set": "controller.gain_max", "value": -1.0}, "is not a valid controller.gain_max"),
    ],
)
def test_an_event_must_name_a_real_key_and_a_value_of_its_type(tmp_path, event, message):
    f = tmp_path / "bad.toml"
    value = f'"{event["value"]}"' if isinstance(event["value"], str) else event["value"]
    f.write_text(f'name = "x"\n[[events]]\nt_s = {event["t_s"]}\nset = "{event["set"]}"\nvalue = {value}\n')
    with pytest.raises(ScenarioError) as info:
        scenario.load(f)
    assert message in str(info.value)


def test_the_keys_an_unknown_event_key_is_offered_are_those_an_event_may_set(tmp_path):
    # a third probe: the list offered controller.pacing and environment.target_*, which events are refused for
    f = tmp_path / "bad.toml"
    f.write_text('name = "x"\n[[events]]\nt_s = 1.0\nset = "controller.nope"\nvalue = 1.0\n')
    with pytest.raises(ScenarioError) as info:
        scenario.load(f)
    known = str(info.value).split("(known: ")[1]
    assert "controller.k_p" in known and "environment.centre_x_m" in known
    for fixed in ("controller.pacing", "environment.target_x_m", "environment.target_radius_m", "gain_source"):
        assert fixed not in known
