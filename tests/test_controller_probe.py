"""Controllers as a second probe of issue 36's classes found them (each test names its case): exceptions of
every kind named in one line, a user's class left as it is, events capped and checked, a changed file
refused, close() said, a KeyboardInterrupt of the class's own at check, a batch whose worker dies."""

import warnings

import pytest
from helpers import assert_a_bad_controller_ends_the_run, controller_scenario

import biobot_cosim as bc
from biobot_cosim.errors import ScenarioError
from biobot_cosim.paths import PAPER_SCENARIOS, SCENARIOS_DIR

V_45 = SCENARIOS_DIR / "navigate" / "V_45.toml"


def class_scenario(tmp_path, class_code: str, base, duration_s: float, more: str = ""):
    """c.py holding ``class_code`` (class C) and c.toml extending ``base`` with it as the controller."""
    return controller_scenario(tmp_path, class_code, base, more, head=f"[simulation]\nduration_s = {duration_s!r}\n")


@pytest.mark.parametrize(
    ("raising", "message"),
    [
        ('raise GeneratorExit("gx")', "raised in step: GeneratorExit: gx"),
        ("raise Odd()", "raised in step: Odd: (its message cannot be shown)"),
        ('raise ValueError("two\\nlines")', "raised in step: ValueError: two lines"),
    ],
)
def test_a_controller_raising_anything_in_step_ends_the_run_in_one_line_naming_it(tmp_path, raising, message):
    # a second probe: GeneratorExit and an exception whose message raises escaped the wrapper (a traceback, no
    # controller named); a message of several lines was printed as several
    code = (
        "class Odd(Exception):\n    def __str__(self):\n        raise TypeError('no str')\n\n\n"
        f"class Bad:\n    def step(self, obs):\n        {raising}\n"
    )
    assert_a_bad_controller_ends_the_run(tmp_path, code, message, "", duration_s=2.0)


def test_a_users_class_is_never_written_into_nor_taken_for_stateless(tmp_path):
    # a second probe: an environment event overwrote a user class's own O2_ref, and a class attribute
    # stateless = True cut its calls at rate "step" (both are the built-in laws' attributes, undocumented here)
    path = class_scenario(
        tmp_path,
        "class C:\n    stateless = True\n    def __init__(self):\n        self.O2_ref = 0.5\n        self.calls = 0\n"
        "    def step(self, obs):\n        self.calls += 1\n        return (self.O2_ref, 1.0)\n",
        V_45,
        1.0,
        't_enable_s = 0.0\nrate = "step"\n[[events]]\nt_s = 0.5\nset = "environment.centre_x_m"\nvalue = 4e-3\n',
    )
    from biobot_cosim.cosim.checks import load_checked
    from biobot_cosim.cosim.orchestrator import CoSimulation

    with CoSimulation(load_checked(path)) as cs:
        cs.run(keep_rows=False)
        law = cs.steering.law
        assert law.O2_ref == 0.5 and law.calls == 501  # every 2 ms step from t = 0 to 1 s: its rate, not fewer
        assert cs.steering._value == (0.5, 1.0)  # its own 0.5 after the event too


def test_an_event_lowering_gain_max_caps_the_held_command_at_once(tmp_path):
    # a second probe: at rate "beat" the command held until the next beat stayed above the new gain_max
    (tmp_path / "g.toml").write_text(
        f'extends = "{V_45.as_posix()}"\n[simulation]\nduration_s = 3.0\n'
        '[controller]\nrate = "beat"\nt_enable_s = 0.0\n'
        '[[events]]\nt_s = 2.0\nset = "controller.gain_max"\nvalue = 0.5\n'
    )
    r = bc.run(tmp_path / "g.toml")
    after = r.timeseries.loc[r.timeseries.index >= 2.0 - 1e-9, ["gain_L", "gain_R"]]
    assert float(after.to_numpy().max()) <= 0.5


def test_a_scenario_whose_controller_file_changed_since_it_was_loaded_is_refused(tmp_path):
    # a second probe: a Scenario loaded, its controller file edited, then bc.run(sc) ran the new code under the
    # old hash and source digest: two inputs under one identity
    path = class_scenario(
        tmp_path,
        "class C:\n    def step(self, obs):\n        return (1.0, 1.0)\n",
        PAPER_SCENARIOS["VS"],
        0.2,
        "t_enable_s = 0.0\n",
    )
    sc = bc.load_scenario(path)
    assert bc.run(sc).complete
    (tmp_path / "c.py").write_text("class C:\n    def step(self, obs):\n        return (1.0, 0.5)\n")
    with pytest.raises(ScenarioError, match="its files changed since this scenario was read"):
        bc.run(sc)


def test_a_controllers_close_that_raises_is_said_and_the_run_kept(tmp_path):
    # a second probe: close() raising gave a traceback at check, and a sys.exit(4) in it made run exit 4 silently
    path = class_scenario(
        tmp_path,
        "class C:\n    def step(self, obs):\n        return (1.0, 1.0)\n"
        "    def close(self):\n        raise SystemExit(4)\n",
        PAPER_SCENARIOS["VS"],
        0.2,
    )
    with pytest.warns(UserWarning, match=r"c\.py:C raised in close: SystemExit: 4"):
        r = bc.run(path)
    assert r.complete and r.metrics["t_end_s"] == pytest.approx(0.2)


def test_an_events_controller_parameters_are_checked_at_check_as_the_starts_are(tmp_path):
    # a second probe: an event's controller.parameters (an unknown keyword, an FMU parameter of the wrong type)
    # passed check and failed the run at the event's time
    from biobot_cosim.cosim.checks import load_checked

    (tmp_path / "ctl.py").write_text(
        "class P:\n    def __init__(self, a=1.0):\n        self.a = a\n"
        "    def step(self, obs):\n        return (1.0, 1.0)\n"
    )
    base = f'extends = "{V_45.as_posix()}"\n[simulation]\nduration_s = 2.0\n'
    event = '[[events]]\nt_s = 0.5\nset = "controller.parameters"\nvalue = {value}\n'
    cases = {
        "p": ('[controller]\nlaw = "python"\npython = "ctl.py:P"\n', "{ nosuchkw = 1 }", "unexpected keyword argument"),
        "f": (
            '[controller]\nlaw = "fmu"\nfmu = "builtin:DifferenceController"\n',
            '{ k_p = "abc" }',  # a key the scenario's controller.k_p gives the FMU
            "parameters.k_p: the scenario's controller.k_p is the FMU's k_p",
        ),
    }
    for name, (controller, value, message) in cases.items():
        (tmp_path / f"{name}.toml").write_text(base + controller + event.format(value=value))
        with pytest.raises(ScenarioError, match=r"events\[0\]: at t = 0\.5 s, controller\.parameters") as err:
            load_checked(tmp_path / f"{name}.toml")
        assert len(err.value.problems) == 1 and message in err.value.problems[0], name
    (tmp_path / "ok.toml").write_text(base + cases["p"][0] + event.format(value="{ a = 0.5 }"))
    load_checked(tmp_path / "ok.toml")  # a good one passes


@pytest.mark.parametrize(
    ("where", "message"),
    [
        ("reset", "raised in reset: KeyboardInterrupt (a controller cannot stop the process)"),
        ("init", "failed: KeyboardInterrupt (raised by the class itself)"),
        ("module", "the module does not import: KeyboardInterrupt (raised by the module itself)"),
    ],
)
def test_a_keyboardinterrupt_a_class_raises_at_check_is_its_error_not_a_ctrl_c(tmp_path, capsys, where, message):
    # a second probe: raised in reset or __init__ at check, it was taken for Ctrl-C (exit 130, "interrupted")
    from biobot_cosim.cli import main

    top = "raise KeyboardInterrupt\n" if where == "module" else ""
    (tmp_path / "k.py").write_text(
        f"{top}class K:\n    def __init__(self):\n        if {where == 'init'}:\n            raise KeyboardInterrupt\n"
        f"    def reset(self, info):\n        if {where == 'reset'}:\n            raise KeyboardInterrupt\n"
        "    def step(self, obs):\n        return (1.0, 1.0)\n"
    )
    (tmp_path / "k.toml").write_text(
        f'extends = "{PAPER_SCENARIOS["VS"].as_posix()}"\n[controller]\nlaw = "python"\npython = "k.py:K"\n'
    )
    assert main(["check", str(tmp_path / "k.toml")]) == 2
    out = capsys.readouterr()
    assert message in out.out + out.err and "interrupted" not in out.out + out.err


@pytest.mark.slow  # a process pool
def test_a_batch_whose_worker_a_run_ends_says_what_stopped_the_runs_in_flight(tmp_path, capsys):
    # a second probe: a controller calling os._exit in a --jobs 2 batch had both runs printed as "its worker
    # process was killed", the healthy one too, with no word that the dead worker stopped it
    from biobot_cosim.cli import main

    (tmp_path / "x.py").write_text("import os\n\n\nclass X:\n    def step(self, obs):\n        os._exit(7)\n")
    base = f'extends = "{PAPER_SCENARIOS["VS"].as_posix()}"\nname = "{{}}"\n[simulation]\nduration_s = 20.0\n'
    (tmp_path / "ox.toml").write_text(base.format("ox") + '[controller]\nlaw = "python"\npython = "x.py:X"\n')
    (tmp_path / "ok.toml").write_text(base.format("ok"))
    files = [str(tmp_path / "ox.toml"), str(tmp_path / "ok.toml")]
    code = main(["run", "--jobs", "2", "-q", *files, "-o", str(tmp_path / "o")])
    out = capsys.readouterr()
    assert code == 1
    assert "a worker process of the batch died" in out.out + out.err


def test_a_labelled_series_is_a_mapping_of_its_labels_not_a_pair_by_position():
    # a second probe: a pandas Series indexed ["R", "L"] was taken by position (gain_L = its "R" value)
    import pandas as pd

    from biobot_cosim.controllers.interface import checked_command_set
    from biobot_cosim.errors import SimulationError

    assert checked_command_set("m", 1.0, pd.Series([1.0, 0.5]), 1.0) == ((1.0, 0.5), None)  # 0, 1: a pair
    assert checked_command_set("m", 1.0, pd.Series({"gain_R": 0.5, "gain_L": 1.0}), 1.0) == ((1.0, 0.5), None)
    with pytest.raises(SimulationError, match="returned the key 'L'; a command holds gain_L, gain_R"):
        checked_command_set("m", 1.0, pd.Series([1.0, 0.5], index=["R", "L"]), 1.0)


def test_a_controller_enabled_after_the_run_ends_is_noted_at_check():
    # issue 36 (a leftover): controller.t_enable_s beyond the run's end passed check without a word
    from biobot_cosim.cosim.checks import load_checked

    with pytest.warns(UserWarning, match=r"controller.t_enable_s: 70 s is after the end of the run .*60 s.*never"):
        load_checked(PAPER_SCENARIOS["VG"], ["controller.t_enable_s=70"])
    # a fourth probe: at the end itself the controller is called once, for the last row: said so
    with pytest.warns(UserWarning, match=r"60 s is the end of the run: the controller is called once, for the last"):
        load_checked(PAPER_SCENARIOS["VG"], ["controller.t_enable_s=60"])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # before the end: nothing to say; nor of the default 1 s in a short run
        load_checked(PAPER_SCENARIOS["VG"], ["controller.t_enable_s=59"])
        load_checked(PAPER_SCENARIOS["VG"], ["simulation.duration_s=0.3"])


def test_a_controller_fmus_parameters_are_its_own_and_checked_as_a_run_initialises_them(land_fmus):
    # a third probe: controller.parameters.k_p overrode controller.k_p without a word (and t_enable_s in it did
    # nothing); a parameter named after an input was "no parameter"; a value the FMU refuses at initialisation
    # passed check and failed the run at 1 s as "raised in step"
    from biobot_cosim.controllers.fmu import FmuController
    from biobot_cosim.fmi.build import fmu_file

    fmu = {"controller.law": "fmu", "controller.fmu": "builtin:DifferenceController"}
    for key in ("k_p", "t_enable_s", "gain_max"):
        with pytest.raises(ScenarioError, match=rf"controller.parameters.{key}: the scenario's controller.{key} is"):
            bc.load_scenario(PAPER_SCENARIOS["VG"], {**fmu, "controller.parameters": {key: 1.0}})
    with pytest.raises(ScenarioError, match=r"controller.parameters.O2_L: the FMU has O2_L as an input, not a param"):
        bc.load_scenario(PAPER_SCENARIOS["VG"], {**fmu, "controller.parameters": {"O2_L": 0.5}})
    # what the FMU itself refuses (the schema keeps a scenario from giving it): said before any step
    refused = FmuController("builtin:DifferenceController", {"k_p": -5.0}).initialisation_problem()
    assert "invalid parameter k_p = -5: must be >= 0" in refused
    assert FmuController(fmu_file("builtin:DifferenceController"), {"k_p": 2.0}).initialisation_problem() is None


def test_a_long_double_beyond_any_float_and_a_reset_that_is_no_method_are_refused(tmp_path):
    # a third probe: np.longdouble("1e4000") was "gain_L = inf", not the value returned; reset = 5 was skipped
    import numpy as np

    from biobot_cosim.controllers import checked_commands
    from biobot_cosim.errors import SimulationError

    if np.finfo(np.longdouble).max > 1e308:  # an 80- or 128-bit long double (x86, not every platform)
        with pytest.raises(SimulationError, match=r"expected \(gain_L, gain_R\), two real numbers"):
            checked_commands("mine", 1.0, (np.longdouble("1e4000"), 1.0), 1.0)
    (tmp_path / "c.py").write_text("class C:\n    reset = 5\n    def step(self, obs):\n        return (1.0, 1.0)\n")
    (tmp_path / "s.toml").write_text(
        f'extends = "{PAPER_SCENARIOS["VS"].as_posix()}"\n[controller]\nlaw = "python"\npython = "c.py:C"\n'
    )
    with pytest.raises(ScenarioError, match=r"C\.reset is 5, not a method \(reset\(\) is optional"):
        bc.load_scenario(tmp_path / "s.toml")


def test_a_command_whose_repr_or_lookup_raises_is_named_in_one_line():
    # a fourth probe: a value whose repr raises, or a mapping whose lookup raises, crashed with a raw traceback
    from collections.abc import Mapping

    from biobot_cosim.controllers.interface import checked_command_set
    from biobot_cosim.errors import SimulationError

    class BadRepr:
        def __repr__(self):
            raise RuntimeError("repr boom")

    class BadMap(Mapping):
        def __getitem__(self, k):
            raise KeyError(k)

        def __iter__(self):
            return iter(("gain_L", "gain_R"))

        def __len__(self):
            return 2

    with pytest.raises(SimulationError, match=r"controller mine returned a BadRepr \(its repr cannot be shown\)"):
        checked_command_set("mine", 1.0, BadRepr(), 1.0)
    with pytest.raises(SimulationError, match=r"controller mine returned a BadMap that raised KeyError when it was"):
        checked_command_set("mine", 1.0, BadMap(), 1.0)


def test_an_event_that_moves_a_controller_fmus_sensors_is_checked_at_check(tmp_path):
    # a fourth probe: an event giving a controller FMU three sensors passed check and failed the run at 1 s
    from biobot_cosim.cosim.checks import load_checked

    (tmp_path / "e.toml").write_text(
        f'extends = "{V_45.as_posix()}"\n[simulation]\nduration_s = 2.0\n[controller]\nlaw = "fmu"\n'
        'fmu = "builtin:DifferenceController"\n[[events]]\nt_s = 1.0\nset = "controller.sensors_m"\n'
        "value = [[1e-3, 1e-3], [1e-3, -1e-3], [0.0, 0.0]]\n"
    )
    with pytest.raises(ScenarioError, match=r"events\[0\]: at t = 1 s, controller.sensors_m = .*input O2_1 is missing"):
        load_checked(tmp_path / "e.toml")


def test_a_module_that_raises_an_exception_whose_message_raises_is_named_in_one_line(tmp_path):
    # review: the import's and the constructor's messages were formatted apart from the run's, and an
    # exception whose str() raises escaped them as a raw traceback
    (tmp_path / "c.py").write_text(
        "class Odd(Exception):\n    def __str__(self):\n        raise RuntimeError('no text')\n\nraise Odd()\n"
    )
    (tmp_path / "s.toml").write_text(
        f'extends = "{PAPER_SCENARIOS["VS"].as_posix()}"\n[controller]\nlaw = "python"\npython = "c.py:C"\n'
    )
    with pytest.raises(ScenarioError, match=r"the module does not import: Odd: \(its message cannot be shown\)"):
        bc.load_scenario(tmp_path / "s.toml")
