"""The Python API (``import biobot_cosim as bc``): run in memory and into a folder, load, the checks
and messages of ``--set`` before anything runs, ``with_``, an interrupted run, a study, the figures,
the film, and that the package's import stays light. Runs are 0.5 s of VS (about 0.1 s each)."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import tomllib
import warnings

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

import biobot_cosim as bc
from biobot_cosim.cli import main
from biobot_cosim.cosim import scenario as scenario_mod
from biobot_cosim.errors import OutputError, ScenarioError
from biobot_cosim.paths import PAPER_SCENARIOS
from biobot_cosim.toml_text import toml_literal

VS = PAPER_SCENARIOS["VS"]


@pytest.fixture(scope="module")
def vs(land_fmus):
    """0.5 s of VS in memory (module scope: most tests only read it)."""
    return bc.run("paper:VS", duration_s=0.5)


def test_run_in_memory_keeps_a_result_with_units_and_no_folder(vs, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert vs.complete and vs.message == "complete" and vs.folder is None and not vs.interrupted
    assert list(tmp_path.iterdir()) == []  # nothing written in the working folder
    ts = vs.timeseries
    assert ts.index.name == "t_s" and ts.index[0] == 0.0 and ts.index[-1] == pytest.approx(0.5)
    # VS records every 10 ms: 0 .. 0.5 s is 51 rows
    assert len(ts) == 51
    units = ts.attrs["units"]
    assert units["t_s"] == "s" and units["rod_x_m"] == "m" and units["L_J1_tau_Nm"] == "N.m"
    v_fwd = [c for c in units if c.endswith("_v_fwd_m_s")]
    assert v_fwd and all(units[c] == "m/s" for c in v_fwd)  # the legs' forward speeds, recorded for films
    assert all(units[c] for c in ts.columns), [c for c in ts.columns if not units[c]]
    # the columns are in SI as named: speed_um_s is |rod(end) - rod(0)| / t_end, in um/s
    dist_m = math.hypot(ts.rod_x_m.iloc[-1] - ts.rod_x_m.iloc[0], ts.rod_y_m.iloc[-1] - ts.rod_y_m.iloc[0])
    assert vs.metrics["speed_um_s"] == pytest.approx(dist_m / 0.5 * 1e6, rel=1e-9)
    assert vs.metadata["complete"] is True and vs.metadata["scenario"] == "VS"
    assert vs.scenario.simulation.duration_s == 0.5
    assert repr(vs).startswith("<Result VS: complete; 0.5 of 0.5 s, speed ") and "in memory" in repr(vs)


def test_run_to_a_folder_and_load_give_the_same_result(vs, tmp_path):
    out = tmp_path / "runs" / "vs"
    r = bc.run("paper:VS", duration_s=0.5, output=out)
    assert r.folder == out and sorted(p.name for p in out.iterdir()) == [
        "metadata.json",
        "metrics.json",
        "timeseries.csv",
    ]
    back = bc.load(out)
    # the same scenario runs the same way in memory and into a folder (deterministic); the folder's
    # metrics.json holds them exactly (JSON floats round-trip)
    assert back.metrics == r.metrics == vs.metrics
    assert back.complete and back.message == "complete" and back.scenario.hash == vs.scenario.hash
    # the CSV keeps 9 significant digits
    assert list(back.timeseries.columns) == list(vs.timeseries.columns)
    np.testing.assert_allclose(back.timeseries.to_numpy(), vs.timeseries.to_numpy(), rtol=2e-8, atol=1e-15)
    assert back.timeseries.attrs["units"] == vs.timeseries.attrs["units"]
    with pytest.raises(OutputError, match="already holds results; pass overwrite=True to replace them"):
        bc.run("paper:VS", duration_s=0.5, output=out)
    assert bc.run("paper:VS", duration_s=0.5, output=out, overwrite=True).complete


def test_a_wrong_key_in_set_is_the_clis_error_in_the_apis_words_before_anything_runs(land_fmus, tmp_path, capsys):
    out = tmp_path / "never"
    with pytest.raises(ScenarioError) as caught:
        bc.run("paper:VS", set={"robot.bogus": 1}, output=out)
    assert not out.exists()
    assert str(caught.value).startswith(f"{VS}: set['robot.bogus']: robot.bogus: unknown key (known: ")
    # the command line says the same of its own option
    assert main(["run", str(VS), "--set", "robot.bogus=1", "-o", str(tmp_path / "cli")]) == 2
    cli_words = str(caught.value).replace("set['robot.bogus']", "--set 'robot.bogus=1'")
    assert capsys.readouterr().err.strip() == f"error: {cli_words}"
    assert not (tmp_path / "cli").exists()


def test_a_value_out_of_range_and_a_missing_file_are_scenario_errors(land_fmus, tmp_path):
    with pytest.raises(ScenarioError, match=r"duration_s=-1.0: simulation.duration_s: value -1.0 is out of range"):
        bc.run("paper:VS", duration_s=-1.0, output=tmp_path / "x")
    with pytest.raises(ScenarioError, match=r"set\['robot.E_Pa'\]: robot.E_Pa: value -5 is out of range"):
        bc.run(VS, set={"robot.E_Pa": -5})
    with pytest.raises(ScenarioError, match="nothere.toml: cannot read the scenario file: No such file"):
        bc.run(tmp_path / "nothere.toml")
    with pytest.raises(ScenarioError, match="'paper:XX': the paper conditions are AS, VS, AG, VG"):
        bc.run("paper:XX")
    with pytest.raises(ScenarioError, match="set simulation.duration_s: NoneType None has no TOML form"):
        bc.run("paper:VS", set={"simulation.duration_s": None})
    with pytest.raises(TypeError, match="scenario must be a file path"):
        bc.run(3)
    assert not (tmp_path / "x").exists()


def test_set_takes_python_values_as_toml(land_fmus):
    sc = bc.load_scenario(
        "paper:VS",
        set={
            "cell.preset": "atrial",  # a string
            "robot": {"E_Pa": 6.0e4},  # a table: merged into the section
            "cell.tau_sign": [1.0, 1.0, -1.0, 1.0],  # an array
            "output.signals": ["rod_*", "L_J*_tau_Nm"],
            "simulation.duration_s": 2,  # an int where a float goes
        },
    )
    assert sc.cell.preset == "atrial" and sc.robot.E_Pa == 6.0e4 and sc.cell.tau_sign == (1.0, 1.0, -1.0, 1.0)
    assert sc.robot.arm_length_m == bc.load_scenario("paper:VS").robot.arm_length_m  # the rest kept
    assert sc.output.signals == ["rod_*", "L_J*_tau_Nm"] and sc.simulation.duration_s == 2


_values = st.recursive(
    st.booleans()
    | st.integers(min_value=-(2**63), max_value=2**63 - 1)
    | st.floats(allow_nan=False)
    | st.text(max_size=20),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=10,
)


@given(_values)
@settings(max_examples=200, deadline=None)
@example({"0\n": False})  # a key with a trailing newline passed the bare-key pattern's `$` (found by this test)
def test_toml_literal_reads_back_as_the_value(value):
    assert tomllib.loads(f"v = {toml_literal(value)}")["v"] == value


def test_with_edits_a_copy_validated_as_set_is(land_fmus):
    sc = bc.load_scenario("paper:VS")
    hot = sc.with_({"cell.parameters.T_ref": 12.0}, simulation__duration_s=0.5)
    assert hot.cell.parameters["T_ref"] == 12.0 and hot.simulation.duration_s == 0.5
    assert "T_ref" not in sc.cell.parameters and sc.simulation.duration_s == 60.0  # the original is unchanged
    # the hash of the command line's `--set`s: the same scenario for a study, a cache or a rerun
    cli = scenario_mod.load(VS, ["cell.parameters.T_ref=12.0", "simulation.duration_s=0.5"])
    assert hot.hash == cli.hash and hot.overrides == cli.overrides
    with pytest.raises(ScenarioError, match=r"--set 'cell.preset=\"nope\"': cell.preset: 'nope' is not one of"):
        sc.with_({"cell.preset": "nope"})
    # T_ref scales the active tension: 12 / 9.2 = 1.30 x the ventricular preset's; the film's stretch
    # feedback takes a little back, so the peak J1 torque over the first beat rises by 15-35 %
    r = bc.run(hot)
    base = bc.run(sc, duration_s=0.5)
    ratio = r.timeseries.L_J1_tau_Nm.abs().max() / base.timeseries.L_J1_tau_Nm.abs().max()
    assert 1.15 < ratio < 1.35, ratio
    assert r.scenario.hash == hot.hash


def _spy_instances(monkeypatch) -> list:
    from biobot_cosim.fmi.instance import FmuInstance

    made = []
    original = FmuInstance.__init__

    def init(self, *args, **kwargs):
        made.append(self)
        original(self, *args, **kwargs)

    monkeypatch.setattr(FmuInstance, "__init__", init)
    return made


@pytest.mark.parametrize("how", ["SIGINT", "KeyboardInterrupt"])
def test_an_interrupted_run_returns_a_labelled_partial_result_and_closes_its_fmus(land_fmus, monkeypatch, how):
    made = _spy_instances(monkeypatch)
    handler = signal.getsignal(signal.SIGINT)
    seen = []

    def progress(t_s, duration_s):  # the signal Jupyter's interrupt button sends, mid-run
        seen.append(t_s)
        if t_s >= 0.2:
            if how == "SIGINT":
                os.kill(os.getpid(), signal.SIGINT)
            else:
                raise KeyboardInterrupt

    with pytest.warns(UserWarning, match=r"VS: interrupted at t = 0\.\d+ s"):
        r = bc.run("paper:VS", duration_s=5.0, progress=progress)
    assert not r.complete and r.interrupted
    assert r.message.startswith("interrupted at t = ") and "partial result" in r.message
    # progress comes every 0.1 s: stopped at its next step after t = 0.2 s, long before 5 s
    assert 0.2 <= r.t_end_s <= 0.25 and seen[-1] == pytest.approx(0.2)
    assert r.timeseries.index[-1] == pytest.approx(r.t_end_s)
    assert r.metrics["t_end_s"] == pytest.approx(r.t_end_s)  # the metrics of what ran
    # the eight joints' instances (and those the checks opened before the run): all freed
    assert len(made) >= 8 and all(i._state == "closed" for i in made)
    assert not any(os.path.exists(i._unzip_dir) for i in made)
    assert signal.getsignal(signal.SIGINT) is handler  # the caller's (Jupyter's) handler is back


def test_an_interrupted_run_into_a_folder_loads_as_incomplete(land_fmus, tmp_path):
    def progress(t_s, duration_s):
        if t_s >= 0.1:
            os.kill(os.getpid(), signal.SIGINT)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = bc.run("paper:VS", duration_s=5.0, output=tmp_path / "vs", progress=progress)
    meta = json.loads((tmp_path / "vs" / "metadata.json").read_text())
    assert meta["status"] == "incomplete" and meta["message"].startswith("stopped by signal at t = 0.1")
    back = bc.load(tmp_path / "vs")
    assert not back.complete and back.interrupted and back.message == r.message
    assert back.timeseries.index[-1] == pytest.approx(r.t_end_s)


def test_load_refuses_what_is_not_a_result_folder(tmp_path):
    with pytest.raises(OutputError, match="no such folder"):
        bc.load(tmp_path / "none")
    with pytest.raises(OutputError, match="not a run's result folder"):
        bc.load(tmp_path)


def test_the_cli_runs_through_the_api(land_fmus, tmp_path, monkeypatch, capsys):
    from biobot_cosim.api import runs

    calls = []
    original = runs.execute

    def spy(*args, **kwargs):
        calls.append(args[0].name)
        return original(*args, **kwargs)

    monkeypatch.setattr(runs, "execute", spy)
    assert main(["run", "paper:VS", "--set", "simulation.duration_s=0.2", "-o", str(tmp_path), "-q"]) == 0
    assert calls == ["VS"]
    assert capsys.readouterr().out.startswith("VS: complete (wall ")
    assert bc.load(tmp_path / "VS").metrics["t_end_s"] == pytest.approx(0.2)


@pytest.mark.slow  # long (a study, a cluster, a film or a process of its own): the slow tier, which CI runs
def test_a_study_returns_its_table(land_fmus):
    grid = {
        "name": "tref",
        "scenarios": ["paper:VS"],
        "duration_s": 0.5,
        "design": {
            "kind": "grid",
            "variables": [{"name": "T_ref", "key": "cell.parameters.T_ref", "values": [9.2, 12.0]}],
        },
    }
    table = bc.study(grid, workers=1, quiet=True)
    assert len(table) == 2 and list(table["var.T_ref"]) == [9.2, 12.0]
    assert (table.status == "complete").all() and table.attrs["folder"] is None
    # a study's point is the same scenario as run(..., set=...): the same numbers (deterministic)
    alone = bc.run("paper:VS", duration_s=0.5, set={"cell.parameters.T_ref": 12.0})
    assert table["metric.speed_um_s"].iloc[1] == pytest.approx(alone.metrics["speed_um_s"], rel=1e-12)
    assert table["metric.speed_um_s"].iloc[1] > table["metric.speed_um_s"].iloc[0]  # more tension, faster


def test_a_bad_study_is_refused_before_any_cluster_starts(land_fmus):
    bad = {"name": "bad", "scenarios": ["paper:VS"], "design": {"kind": "grid", "variables": []}}
    with pytest.raises(ScenarioError, match="design.variables"):
        bc.study(bad, workers=1, quiet=True)


def test_plots_and_compare(vs):
    import matplotlib

    matplotlib.use("Agg")
    from biobot_cosim.api.figures import NEEDS

    for kind in NEEDS:
        ax = vs.plot(kind)
        assert ax.lines, kind
    ax = vs.plot("displacement")
    x, y = ax.lines[-1].get_data()
    assert y[-1] == pytest.approx(vs.metrics["distance_mm"], rel=1e-9)  # mm, as labelled
    with pytest.raises(ValueError, match="not one of"):
        vs.plot("nope")
    hot = bc.run("paper:VS", duration_s=0.5, set={"cell.parameters.T_ref": 12.0})
    table = bc.compare(vs, hot=hot)  # two different runs: each column must hold its own run's value
    assert table.loc["speed_um_s", ("VS", "ours")] == vs.metrics["speed_um_s"]
    assert table.loc["speed_um_s", ("hot", "ours")] == hot.metrics["speed_um_s"] != vs.metrics["speed_um_s"]
    from biobot_cosim.results.targets import load_targets

    assert table.loc["speed_um_s", ("VS", "paper")] == load_targets().metrics["speed_um_s"]["VS"]
    assert "0.5 s run" in table.attrs["notes"]["VS"]


def test_film_of_an_in_memory_result(vs, tmp_path):
    out = vs.film(tmp_path / "vs.gif", speed=1.0, fps=10.0)
    assert out == tmp_path / "vs.gif" and out.stat().st_size > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["vs.gif"]  # the temporary folder is gone
    with pytest.raises(OutputError, match="give the film's path"):
        vs.film()


def test_the_package_import_stays_light_and_lists_the_api():
    code = (
        "import sys, biobot_cosim as bc; "
        "print(sorted(m for m in ('numpy', 'numba', 'pybullet', 'pandas', 'fmpy', 'pydantic') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
    for name in bc.__all__:
        obj = getattr(bc, name)
        assert name in dir(bc)
        assert name == "__version__" or (obj.__doc__ or "").strip(), f"{name} has no docstring"
    with pytest.raises(AttributeError):
        bc.nothing_of_that_name  # noqa: B018


def test_the_api_reference_builds_with_every_public_name(tmp_path):
    import re

    from biobot_cosim.api.reference import write_reference

    written = write_reference(tmp_path / "api")
    assert {p.name for p in written} >= {"index.html", "biobot_cosim.html"}
    page = (tmp_path / "api" / "biobot_cosim.html").read_text()
    ids = set(re.findall(r'id="([^"]+)"', page))
    assert set(bc.__all__) <= ids, set(bc.__all__) - ids
    for method in ("Result.timeseries", "Result.plot", "Result.film", "Scenario.with_"):
        assert method in ids, method
    assert "interrupted at t = " in page  # run's docstring, rendered: what an interrupt leaves


def test_a_loaded_results_scenario_keeps_its_overrides(land_fmus, tmp_path):
    r = bc.run("paper:VS", set={"cell.parameters.T_ref": 12.0}, duration_s=0.2, output=tmp_path / "hot")
    sc = bc.load(tmp_path / "hot").scenario
    assert sc.hash == r.scenario.hash and sc.cell.parameters["T_ref"] == 12.0
    assert sc.overrides == ("cell.parameters.T_ref=12.0", "simulation.duration_s=0.2")
    again = sc.with_(simulation__duration_s=0.1)  # edits on top of the run's own overrides
    assert again.cell.parameters["T_ref"] == 12.0 and again.simulation.duration_s == 0.1


def test_figures_keep_the_backend_in_use_and_a_progress_bar_runs(vs, tmp_path, capsys):
    import matplotlib

    matplotlib.use("svg")  # a backend other than report's Agg, as a notebook's inline one is
    import matplotlib.pyplot as plt

    fig = plt.figure()  # the user's open figure
    written = vs.figures(tmp_path / "fig")
    assert {p.name for p in written} >= {"displacement.png", "strides.png"}
    assert matplotlib.get_backend() == "svg" and plt.fignum_exists(fig.number)
    plt.close(fig)
    r = bc.run("paper:VS", duration_s=0.3, progress=True)
    assert r.complete and "0.3/0.3 s" in capsys.readouterr().err


def test_an_edit_of_a_scenario_whose_file_changed_is_refused(land_fmus, tmp_path):
    # with_ and run(sc, set=...) read the file again: after an edit of the file (or of one it extends)
    # the result would mix the scenario as read (or as it ran) with the new file, without a word
    f = tmp_path / "mine.toml"
    f.write_text(f'extends = "{VS}"\n[simulation]\nduration_s = 0.1\n')
    sc = bc.load_scenario(f)
    assert sc.with_({"cell.parameters.T_ref": 12.0}).cell.parameters["T_ref"] == 12.0  # unchanged file: fine
    r = bc.run(sc, output=tmp_path / "out")
    f.write_text(f'extends = "{VS}"\n[simulation]\nduration_s = 0.1\n[robot]\nstop_angle_rad = 0.25\n')
    for edit in (lambda: sc.with_(simulation__duration_s=0.2), lambda: bc.run(sc, duration_s=0.2)):
        with pytest.raises(bc.ScenarioError, match=r"mine.toml: its files changed since this scenario was read"):
            edit()
    with pytest.raises(bc.ScenarioError, match=r"its files changed"):  # a loaded result's scenario too
        bc.load(r.folder).scenario.with_(simulation__duration_s=0.2)


def test_a_study_given_as_a_dict_reads_its_paths_from_here_and_is_named_as_a_dict(tmp_path, monkeypatch):
    # the dict becomes a temporary study file: its relative base paths must still be the working
    # folder's, and its errors must not name a file that is gone when they are read
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine.toml").write_text(f'extends = "{VS}"\n')
    grid = {
        "name": "d",
        "scenarios": ["mine.toml"],
        "duration_s": 0.05,
        "design": {"kind": "grid", "variables": [{"name": "T", "key": "robot.nope", "values": [1.0]}]},
    }
    with pytest.raises(ScenarioError) as info:
        bc.study(grid, workers=1, quiet=True)
    text = str(info.value)
    assert text.startswith("study (dict): design.variables[0] (T)") and "biobot-study-" not in text
    assert f"{tmp_path / 'mine.toml'}: " in text and "robot.nope: unknown key" in text


def test_a_failed_run_warns_that_its_metrics_are_partial(land_fmus):
    # issue 36: the paper's friction law at v_reg 1e-4 stalls within a second; bc.run returned a plausible speed
    # without a word (an interrupted run warned)
    with pytest.warns(
        UserWarning,
        match=r"VS: .*implicit step did not converge.*; the result is partial: its metrics "
        r"cover the 0\.\d+ s of 2 s it ran",
    ):
        r = bc.run("paper:VS", duration_s=2.0, set={"friction.v_reg_m_s": 1e-4})
    assert not r.complete and r.t_end_s < 1.0
    assert "implicit step did not converge" in repr(r)  # its repr says so too
