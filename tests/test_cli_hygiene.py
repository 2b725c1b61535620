"""Every command ends bad input with one ``error: ...`` line that names the file, key or option (exit
status 2, no traceback), checked before the work starts: output paths that cannot be written, a
folder given twice, scenario overrides and bases, events that switch to a broken grid, --jobs; and
the interrupts, notes and summaries of animate, check and fmu check."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest
from helpers import start_for_ctrl_c

from biobot_cosim.cli import main
from biobot_cosim.cli.run import MAX_JOBS_PER_CORE, batch_jobs
from biobot_cosim.cosim import scenario
from biobot_cosim.cosim.events import EventQueue
from biobot_cosim.cosim.schema import Event
from biobot_cosim.errors import BiobotError, ScenarioError
from biobot_cosim.paths import PAPER_SCENARIOS, ensure_writable_dir, writable_dir_problem, writable_file_problem

VS = str(PAPER_SCENARIOS["VS"])
SHORT = ["--set", "simulation.duration_s=0.02"]


def _one_error(capsys, *names: str) -> str:
    """The single ``error:`` line on stderr (no traceback), which names each of ``names``."""
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err, err
    lines = [line for line in err.splitlines() if line.startswith("error:")]
    assert len(lines) == 1, err
    for name in names:
        assert name in lines[0], lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def short_run(land_fmus, tmp_path_factory):
    """A 0.02 s run of VS (three recorded rows)."""
    out = tmp_path_factory.mktemp("hygiene")
    assert main(["run", VS, "-o", str(out), *SHORT]) == 0
    return out / "VS"


@pytest.fixture
def afile(tmp_path):
    f = tmp_path / "afile"
    f.write_text("a plain file\n")
    return f


def _must_not_run(*_args, **_kwargs):
    raise AssertionError("the work started before the output path was checked")


# -- 1. an output path under a plain file: refused before the work ---------------------------------
def test_the_writable_helpers_say_why(tmp_path, afile):
    assert writable_dir_problem(tmp_path / "new" / "deeper") is None
    assert writable_dir_problem(afile) == "a file of that name exists"
    assert writable_dir_problem(afile / "sub" / "x") == f"{afile} is a file, not a folder"
    assert writable_file_problem(tmp_path) == "a folder of that name exists"
    assert writable_file_problem(afile / "x.md") == f"{afile} is a file, not a folder"
    assert writable_file_problem(tmp_path / "missing" / "x.md") is None
    with pytest.raises(BiobotError, match=r"afile/sub: report folder cannot be written: .*afile is a file"):
        ensure_writable_dir(afile / "sub", "report folder")
    assert not (tmp_path / "new").exists()  # nothing created


def test_report_under_a_file_is_refused(short_run, afile, capsys):
    assert main(["report", str(short_run), "-o", str(afile / "sub")]) == 2
    _one_error(capsys, f"{afile / 'sub'}: report folder cannot be written", "is a file, not a folder")


def test_report_docs_under_a_file_is_refused_before_the_report(short_run, afile, tmp_path, capsys):
    assert main(["report", str(short_run), "-o", str(tmp_path / "rep"), "--docs", str(afile / "x.md")]) == 2
    _one_error(capsys, str(afile / "x.md"), "--docs file cannot be written")
    assert not (tmp_path / "rep").exists()


def test_demo_under_a_file_is_refused_before_it_simulates(afile, capsys, monkeypatch):
    from biobot_cosim.cells import demo

    monkeypatch.setattr(demo, "simulate_joint", _must_not_run)
    assert main(["demo", "-o", str(afile / "sub")]) == 2
    _one_error(capsys, f"{afile / 'sub'}: demo folder cannot be written")


def test_interop_under_a_file_is_refused_before_any_tool_runs(afile, capsys, monkeypatch):
    from biobot_cosim.cells import interop

    monkeypatch.setattr(interop, "run_all", _must_not_run)
    assert main(["interop", "-o", str(afile / "sub")]) == 2
    _one_error(capsys, f"{afile / 'sub'}: interop folder cannot be written")


def test_scenario_reference_creates_missing_folders_and_refuses_a_file_above(tmp_path, afile, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["scenario-reference", "-o", "missing/dir/f.md"]) == 0
    assert (tmp_path / "missing" / "dir" / "f.md").read_text().startswith("# Scenario key reference")
    capsys.readouterr()
    assert main(["scenario-reference", "-o", "afile/f.md"]) == 2
    _one_error(capsys, "afile/f.md: reference file cannot be written", "afile is a file, not a folder")
    assert main(["scenario-reference", "-o", "missing"]) == 2
    _one_error(capsys, "missing: a folder; give the file to write, e.g. missing/keys.md")


def test_fmu_build_into_an_unwritable_folder_is_refused_before_cmake(afile, capsys, monkeypatch):
    from biobot_cosim.fmi import build

    monkeypatch.setattr(build, "_run", _must_not_run)
    assert main(["fmu", "build", "--build-dir", str(afile / "sub")]) == 2
    _one_error(capsys, f"{afile / 'sub'}: build folder cannot be written")


def test_run_under_a_file_names_the_file(land_fmus, afile, capsys):
    assert main(["run", VS, "-o", str(afile / "sub"), *SHORT]) == 2
    _one_error(capsys, f"{afile / 'sub' / 'VS'}: output folder cannot be written", f"{afile} is a file")


# -- 2. the same result folder twice --------------------------------------------------------------
def test_report_of_one_folder_given_twice_is_refused(short_run, tmp_path, capsys):
    assert main(["report", str(short_run), str(short_run) + "/", "-o", str(tmp_path / "rep")]) == 2
    _one_error(capsys, f"{short_run}: given twice")
    assert not (tmp_path / "rep").exists()


# -- 3. animate: interrupts, incomplete runs, an output under a file ------------------------------
def test_animate_under_a_file_is_refused(short_run, afile, capsys):
    assert main(["animate", str(short_run), "-o", str(afile / "x.gif"), "-q"]) == 2
    _one_error(capsys, f"{afile / 'x.gif'}: film cannot be written", "is a file, not a folder")


@pytest.mark.parametrize(
    "meta, note",
    [
        ({"status": "incomplete", "complete": False, "message": "stopped by signal at t = 0.01 s"}, "stopped by"),
        ({"status": "running", "complete": False}, "killed before it finished"),
    ],
)
def test_animate_of_an_unfinished_run_says_so(short_run, tmp_path, capsys, meta, note):
    folder = tmp_path / "VS"
    shutil.copytree(short_run, folder)
    data = json.loads((folder / "metadata.json").read_text())
    (folder / "metadata.json").write_text(json.dumps({**data, **meta}))
    with pytest.warns(
        UserWarning, match=rf"{folder}: the film is of an incomplete run \(.*{note}.*\), up to t = 0.02 s"
    ):
        assert main(["animate", str(folder), "-o", str(tmp_path / "f.gif"), "--speed", "0.2", "-q"]) == 0
    assert "3 frames" in capsys.readouterr().out


@pytest.mark.slow  # long (a study, a cluster, a film or a process of its own): the slow tier, which CI runs
def test_ctrl_c_while_rendering_leaves_no_partial_film_and_exits_130(short_run, tmp_path):
    film = tmp_path / "f.mp4"
    partial = tmp_path / "f.mp4.partial.mp4"
    cmd = [sys.executable, "-m", "biobot_cosim", "animate", str(short_run), "-o", str(film), "--speed", "0.0005", "-q"]
    proc = start_for_ctrl_c(cmd)
    try:
        deadline = time.time() + 60
        while not partial.exists() and proc.poll() is None and time.time() < deadline:
            time.sleep(0.05)
        assert partial.exists(), "the rendering did not start"
        os.killpg(proc.pid, signal.SIGINT)  # as Ctrl-C in a terminal: ffmpeg gets it too
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err[-3000:]  # what it said, should it ever exit otherwise (seen once, exit 1)
    assert "Traceback" not in out + err, err
    assert [line for line in err.splitlines() if line.startswith("interrupted:")] == [
        "interrupted: no film written (the partial file was removed)"
    ]
    assert not partial.exists() and not film.exists()


# -- 4. scenario overrides, bases, events, presets -------------------------------------------------
def test_a_table_override_merges_into_the_base():
    base = scenario.load(VS)
    sc = scenario.load(VS, ["robot={E_Pa=60000.0}"])
    assert sc.robot.E_Pa == 60000.0
    assert sc.robot.stop_angle_rad == base.robot.stop_angle_rad == 0.17  # the base's other values stay
    assert sc.robot.support_clearance_m == base.robot.support_clearance_m
    # a free table (an FMU's parameters) is replaced: {} clears the base's, as a swap of cell model needs
    sc = scenario.load(VS, ["cell.parameters={T_ref=100.0}"])
    assert base.cell.parameters == {"gamma_exp": 0.388} and sc.cell.parameters == {"T_ref": 100.0}
    assert scenario.load(VS, ["cell.parameters={}"]).cell.parameters == {}


@pytest.mark.parametrize(
    "override, message",
    [
        ("=5", "--set '=5': no key before '='"),
        ("a..b=1", "--set 'a..b=1': the key 'a..b' has an empty part"),
        ("foo.bar.baz=1", "--set 'foo.bar.baz=1': foo: unknown section (known: cell,"),
        ("simulation.bogus=1", "--set 'simulation.bogus=1': simulation.bogus: unknown key"),
        ("robot={bogus=1}", "--set 'robot={bogus=1}': robot.bogus: unknown key"),
        ("simulation.duration_s.x=1", "--set 'simulation.duration_s.x=1': simulation.duration_s is not a section"),
        # a third probe: a rule between two keys, named by the one not overridden, did not name the override
        (
            "controller.gain_max=1e-300",
            "--set 'controller.gain_max=1e-300': controller.gain_min: 0.3 is greater than gain_max = 1e-300",
        ),
    ],
)
def test_a_bad_override_is_named_as_such(land_fmus, capsys, override, message):
    assert main(["check", VS, "--set", override]) == 2
    out, err = capsys.readouterr()
    problems = [line for line in out.splitlines() if line.startswith("  - ")]
    assert len(problems) == 1 and problems[0].startswith(f"  - {VS}: {message}"), out
    assert "Traceback" not in out + err


def test_run_names_the_override_on_one_error_line(land_fmus, tmp_path, capsys):
    assert main(["run", VS, "-o", str(tmp_path), "--set", "foo.bar.baz=1"]) == 2
    _one_error(capsys, "--set 'foo.bar.baz=1': foo: unknown section")
    assert not (tmp_path / "VS").exists()


@pytest.mark.parametrize(
    "extends, why",
    [("nothere.toml", "{dir}/nothere.toml: no such file"), ("sub", "{dir}/sub: a folder, not a scenario file")],
)
def test_a_broken_extends_names_the_file_that_extends(tmp_path, extends, why):
    (tmp_path / "sub").mkdir()
    f = tmp_path / "child.toml"
    f.write_text(f'extends = "{extends}"\nname = "child"\n')
    with pytest.raises(ScenarioError) as info:
        scenario.load(f)
    assert info.value.problems == [f"{f}: extends: " + why.format(dir=tmp_path)]


def test_an_empty_extends_names_the_file_that_extends(tmp_path):
    f = tmp_path / "child.toml"
    f.write_text('extends = ""\nname = "child"\n')
    with pytest.raises(ScenarioError) as info:
        scenario.load(f)
    assert info.value.problems == [f"{f}: extends: empty: name the base scenario file (relative to this one)"]


def test_an_event_that_switches_to_a_grid_with_nan_is_refused_before_the_run(land_fmus, tmp_path, capsys):
    np.savetxt(tmp_path / "good.csv", np.full((3, 3), 0.8), delimiter=",")
    bad = np.full((3, 3), 0.8)
    bad[1, 1] = np.nan
    np.savetxt(tmp_path / "nan.csv", bad, delimiter=",")
    f = tmp_path / "ev.toml"
    f.write_text(
        f'extends = "{PAPER_SCENARIOS["VG"]}"\nname = "ev"\n[simulation]\nduration_s = 0.02\n'
        '[environment]\nkind = "grid"\ngrid_file = "good.csv"\ngrid_x_m = [-0.02, 0.02]\ngrid_y_m = [-0.02, 0.02]\n'
        '[[events]]\nt_s = 0.01\nset = "environment.grid_file"\nvalue = "nan.csv"\n'
    )
    assert main(["check", str(f)]) == 2
    out = capsys.readouterr().out
    assert (
        f"{f}: events[0]: at t = 0.01 s, environment.grid_file = '{tmp_path / 'nan.csv'}': "
        f"{tmp_path / 'nan.csv'}: grid values must be finite and >= 0"
    ) in out, out
    assert main(["run", str(f), "-o", str(tmp_path / "out")]) == 2
    _one_error(capsys, "events[0]", "nan.csv: grid values must be finite")
    assert not (tmp_path / "out").exists()


def test_an_accuracy_preset_with_its_own_keys_is_one_problem():
    with pytest.raises(ScenarioError) as info:
        scenario.load(VS, ['simulation.accuracy="reference"', "simulation.dt_comm_s=0.001"])
    assert info.value.problems == [
        f"{VS}: --set 'simulation.accuracy=\"reference\"': simulation.accuracy: 'reference' sets dt_comm_s "
        "itself: leave dt_comm_s out, or drop the preset"
    ]


# -- 5. --jobs --------------------------------------------------------------------------------------
@pytest.mark.parametrize("jobs", ["0", "-1"])
def test_jobs_below_one_is_refused_before_anything(tmp_path, capsys, jobs):
    assert main(["run", VS, "-o", str(tmp_path), "--jobs", jobs, *SHORT]) == 2
    _one_error(
        capsys, f"--jobs {jobs}: must be a whole number of at least 1", f"({MAX_JOBS_PER_CORE} per CPU core here)"
    )
    assert not (tmp_path / "VS").exists()


def test_jobs_are_capped_at_the_scenarios_silently_and_at_the_cores_with_a_warning(monkeypatch):
    assert batch_jobs(1, 4) == 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert batch_jobs(64, 3) == 3  # more than there are scenarios: as many as there are, no warning
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)
    with pytest.warns(UserWarning, match=rf"--jobs 1000: more than {MAX_JOBS_PER_CORE} per CPU core \(2 here\)"):
        assert batch_jobs(1000, 5000) == 2 * MAX_JOBS_PER_CORE


def test_jobs_more_than_scenarios_runs(land_fmus, tmp_path, capsys):
    assert main(["run", VS, "-o", str(tmp_path), "--jobs", "8", *SHORT]) == 0
    assert "VS: complete" in capsys.readouterr().out


# -- 6. check: a summary of several files ----------------------------------------------------------
def test_check_of_several_files_ends_with_a_summary(land_fmus, tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "bad"\n[simulation]\nmaster = "newton"\n')
    assert main(["check", VS, str(bad), str(PAPER_SCENARIOS["AS"])]) == 2
    assert capsys.readouterr().out.splitlines()[-1] == "1 of 3 files failed"
    assert main(["check", VS, str(PAPER_SCENARIOS["AS"])]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == "all 2 files OK"
    assert main(["check", VS]) == 0
    assert capsys.readouterr().out.splitlines()[-1].endswith(")")  # one file: its own line only


# -- 7. fmu info / check take builtin: names --------------------------------------------------------
@pytest.mark.parametrize("name", ["builtin:LandCardiomyocyte", "builtin:fmi3/LandCardiomyocyte", "builtin:HillTwitch"])
def test_fmu_info_and_check_take_builtin_names(land_fmus, capsys, name):
    assert main(["fmu", "info", name]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first.startswith(f"{name} (") and ".fmu): " in first
    assert main(["fmu", "check", name]) == 0
    assert "conforms to the cell-model interface" in capsys.readouterr().out


def test_fmu_check_of_an_unknown_builtin_lists_it_and_sums_up(land_fmus, capsys):
    # a name of no project FMU is bad input (2), as a missing file is (issue 36: it exited 1, "does not conform")
    assert main(["fmu", "check", "builtin:LandCardiomyocyte", "builtin:Nope"]) == 2
    out, err = capsys.readouterr()
    assert "'builtin:Nope' names no project FMU (known: builtin:LandCardiomyocyte" in out
    assert out.splitlines()[-1] == "1 of 2 FMUs do not conform" and "Traceback" not in err
    assert main(["fmu", "info", "builtin:Nope"]) == 2
    _one_error(capsys, "'builtin:Nope' names no project FMU")


# -- 8. the events applied, for the metadata ----------------------------------------------------------
def test_the_event_queue_records_what_it_applied():
    queue = EventQueue(
        [
            Event(t_s=0.5, set="controller.enabled", value=False),
            Event(t_s=0.1, set="environment.dO2_dx_per_m", value=-50.0),
        ]
    )
    seen = []
    queue.apply_due(0.0, lambda *a: seen.append(a))
    assert queue.applied == [] and seen == []
    queue.apply_due(0.2, lambda *a: seen.append(a))
    queue.apply_due(0.6, lambda *a: seen.append(a))
    assert queue.applied == [
        {"t_s": 0.1, "applied_at_s": 0.2, "section": "environment", "key": "dO2_dx_per_m", "value": -50.0},
        {"t_s": 0.5, "applied_at_s": 0.6, "section": "controller", "key": "enabled", "value": False},
    ]
    assert json.loads(json.dumps(queue.applied)) == queue.applied


def test_fmu_check_of_a_missing_file_is_bad_input_and_the_reference_needs_a_file(tmp_path, capsys):
    assert main(["fmu", "check", str(tmp_path / "nothere.fmu")]) == 2
    assert "nothere.fmu: no such file" in capsys.readouterr().out
    assert main(["scenario-reference", "-o", str(tmp_path / "newdir") + "/"]) == 2
    assert "a folder; give the file to write" in capsys.readouterr().err
    assert not (tmp_path / "newdir").exists()


def test_the_version_has_one_source(capsys):
    from importlib.metadata import version

    import biobot_cosim

    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"biobot-cosim {biobot_cosim.__version__}"
    assert version("biobot-cosim") == biobot_cosim.__version__  # pyproject.toml reads it from the package


def test_every_option_of_every_command_has_a_help_text():
    import argparse

    from biobot_cosim.cli import build_parser

    missing = []

    def walk(parser, prefix):
        for a in parser._actions:
            if isinstance(a, argparse._SubParsersAction):
                for name, sub in a.choices.items():
                    walk(sub, [*prefix, name])
            elif not a.help and not isinstance(a, argparse._HelpAction):
                missing.append(" ".join([*prefix, *(a.option_strings or [a.dest])]))

    walk(build_parser(), ["biobot-cosim"])
    assert missing == []


def test_run_quiet_prints_no_progress(land_fmus, tmp_path):
    cmd = [sys.executable, "-m", "biobot_cosim", "run", str(VS), "-o", str(tmp_path), "-q"]
    proc = subprocess.run(
        [*cmd, "--set", "simulation.duration_s=10.5", "--set", "output.interval_s=0.5"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert "s simulated" not in proc.stderr  # without -q: "VS: 10/10.5 s simulated"
    assert proc.stdout.startswith("VS: complete")


def test_interop_names_the_option_of_an_fmu_it_cannot_find(tmp_path, capsys):
    # --fmu2 and --fmu3 both take a path: the error says which option it came from, before any work
    assert main(["interop", "--fmu2", str(tmp_path / "fake.fmu"), "-o", str(tmp_path / "out")]) == 2
    assert capsys.readouterr().err.strip() == f"error: --fmu2: {tmp_path / 'fake.fmu'}: no such FMU file"
    assert main(["interop", "--fmu3", "builtin:Nope", "-o", str(tmp_path / "out")]) == 2
    assert capsys.readouterr().err.startswith("error: --fmu3: 'builtin:Nope' names no project FMU")
    assert not (tmp_path / "out").exists()


def test_report_docs_replaces_its_block_and_keeps_the_rest(tmp_path):
    # report --docs writes the comparison between its markers (doc_blocks.splice, as the benchmarks' blocks):
    # the text around them stays, a second write replaces the first, a doc without them gets the block at its end
    from biobot_cosim.results.report import BEGIN, END, update_docs

    doc, table = tmp_path / "results.md", tmp_path / "comparison.md"
    doc.write_text(f"# Results\n\nbefore\n\n{BEGIN}\nold\n{END}\n\nafter\n")
    table.write_text("| a | b |\n|---|---|\n| 1 | 2 |\n")
    update_docs(doc, table, "biobot-cosim report x")
    table.write_text("| a | b |\n|---|---|\n| 3 | 4 |\n")
    update_docs(doc, table, "biobot-cosim report x")
    text = doc.read_text()
    assert text.startswith("# Results\n\nbefore\n\n") and text.endswith(f"{END}\n\nafter\n")
    assert "| 3 | 4 |" in text and "| 1 | 2 |" not in text and "old" not in text and text.count(BEGIN) == 1
    bare = tmp_path / "bare.md"
    bare.write_text("# Bare\n")
    update_docs(bare, table, "biobot-cosim report x")
    assert bare.read_text().startswith("# Bare\n\n" + BEGIN) and bare.read_text().rstrip().endswith(END)


@pytest.mark.parametrize("command", [["run", VS, *SHORT], ["report", "x"], ["study", "x.toml"]])
def test_an_empty_output_path_is_refused(tmp_path, capsys, monkeypatch, command):
    # a fourth probe: run -o '' wrote into the working folder (bc.run(output='') refused it)
    monkeypatch.chdir(tmp_path)
    assert main([*command, "-o", ""]) == 2
    _one_error(capsys, "-o '': names no folder or file")
    assert list(tmp_path.iterdir()) == []


def test_a_rule_of_a_whole_section_names_the_override_its_message_names(capsys):
    # a fourth probe: with law and sensors_m both given, a swapped pair named whichever override came last
    for order in ((0, 1), (1, 0)):
        sets = ["controller.sensors_m=[[0.001,-0.001],[0.001,0.001]]", 'controller.law="bilateral"']
        args = [a for k in order for a in ("--set", sets[k])]
        assert main(["check", VS, *args]) == 2
        out = capsys.readouterr().out
        assert f"--set {sets[0]!r}: controller: sensors_m[0], sensors_m[1]: a (left, right) pair" in out, out
