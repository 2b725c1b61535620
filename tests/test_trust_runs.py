"""Runs, result folders and the API under odd use (issue 27): results that must not lie, mix or
vanish, one process shared by threads, inputs of the wrong kind, and each layer's words in its
messages. Runs are 0.3-0.5 s of VS (about 0.1 s each)."""

from __future__ import annotations

import json
import os
import shutil
import threading
import time

import numpy as np
import pytest

import biobot_cosim as bc
from biobot_cosim.cli import main
from biobot_cosim.cosim import scenario as scenario_mod
from biobot_cosim.errors import OutputError, ScenarioError, SimulationError
from biobot_cosim.fmi import build as fmu_build
from biobot_cosim.paths import PAPER_SCENARIOS
from biobot_cosim.results import store

VS = PAPER_SCENARIOS["VS"]


def _one_error_line(err: str) -> str:
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    return lines[0]


# -- rows reach the disk ------------------------------------------------------------------------------
def test_the_header_is_on_disk_at_once_and_rows_within_the_wall_time_bound(tmp_path):
    path = tmp_path / "timeseries.csv"
    writer = store.TimeSeriesWriter(path, ["t_s", "x_m"], chunk_rows=500, flush_every_s=0.05)
    assert path.read_text() == "t_s,x_m\n"  # a run killed now leaves a readable, empty series
    writer.append(np.array([0.0, 1.0]))
    assert path.read_text() == "t_s,x_m\n"  # one row, younger than the bound: still pending
    time.sleep(0.1)
    writer.append(np.array([1.0, 2.0]))  # the first pending row is older than 0.05 s: both go out
    assert path.read_text().splitlines() == ["t_s,x_m", "0,1", "1,2"]
    writer.close()


def test_an_empty_or_header_only_series_loads_as_no_rows_and_garbage_is_refused(tmp_path):
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    df, dropped = store.read_timeseries(empty)
    assert len(df) == 0 and list(df.columns) == ["t_s"] and dropped == 0
    garbage = tmp_path / "garbage.csv"
    garbage.write_text("hello world\nnot,a,series\n")
    with pytest.raises(ValueError, match=r"not a run's time series \(its first column is 'hello world', not 't_s'\)"):
        store.read_timeseries(garbage)


# -- a run that raises -----------------------------------------------------------------------------------
def test_an_exception_in_a_progress_callback_finishes_the_folder_as_failed(land_fmus, tmp_path):
    out = tmp_path / "run"

    def progress(t_s, duration_s):
        if t_s > 0.1:
            raise ValueError("my callback broke")

    with pytest.raises(ValueError, match="my callback broke"):  # the user's own error, as it was raised
        bc.run("paper:VS", duration_s=0.5, output=out, progress=progress)
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["status"] == "incomplete" and meta["complete"] is False
    assert "ValueError: my callback broke" in meta["message"] and meta["message"].startswith("failed at t = 0.2 s")
    assert not (out / ".lock").exists() and store.lock_holder(out) is None  # the lock released
    assert store.folder_state(out) == "incomplete"
    back = bc.load(out)
    assert not back.complete and "my callback broke" in back.message
    assert 0.1 <= back.timeseries.index[-1] <= 0.2  # the rows up to the failure are kept
    assert bc.run("paper:VS", duration_s=0.3, output=out, overwrite=True).complete  # nothing holds it


# -- unreadable metadata ------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("content", "why"),
    [("[1, 2]", "not a JSON object (it holds a list)"), ('"text"', "it holds a str"), ("{", "not JSON")],
)
def test_a_metadata_json_that_is_no_object_is_said_so_and_overwrite_clears_it(
    land_fmus, tmp_path, capsys, content, why
):
    out = tmp_path / "VS"
    assert bc.run("paper:VS", duration_s=0.3, output=out).complete
    (out / "metadata.json").write_text(content)
    assert store.folder_state(out) == "unreadable metadata"
    loaded = bc.load(out)  # no AttributeError: a result whose ending is unknown
    assert not loaded.complete and why in loaded.message and "how the run ended is unknown" in loaded.message
    assert main(["report", str(out), "-o", str(tmp_path / "rep")]) == 0
    capsys.readouterr()
    assert main(["run", str(VS), "-o", str(tmp_path), "--set", "simulation.duration_s=0.3", "-q"]) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert f"{out}: output folder already holds results whose metadata.json" in line and why in line
    assert "--overwrite" in line
    assert main(["run", str(VS), "-o", str(tmp_path), "--set", "simulation.duration_s=0.3", "-q", "--overwrite"]) == 0
    assert json.loads((out / "metadata.json").read_text())["complete"] is True


def test_a_garbage_time_series_is_an_error_not_an_invented_frame(land_fmus, tmp_path):
    out = bc.run("paper:VS", duration_s=0.3, output=tmp_path / "VS").folder
    (out / "timeseries.csv").write_text("garbage\n\x01\x02\n")
    with pytest.raises(OutputError, match=r"timeseries.csv: cannot read the time series: .*not a run's time series"):
        _ = bc.load(out).timeseries


# -- compare -------------------------------------------------------------------------------------------------
def test_compare_refuses_a_keyword_that_is_another_runs_name_and_no_argument(land_fmus):
    vs = bc.run("paper:VS", duration_s=0.3)
    as_ = bc.run("paper:AS", duration_s=0.3)
    with pytest.raises(ValueError, match=r"compare: VS=: a keyword that is also the name of a run given without one"):
        bc.compare(vs, VS=as_)
    with pytest.raises(TypeError, match=r"compare: give at least one Result"):
        bc.compare()
    table = bc.compare(vs, atrial=as_)  # distinct labels: each run once
    assert sorted(set(table.columns.get_level_values(0))) == ["VS", "atrial"]


# -- threads ---------------------------------------------------------------------------------------------------
def test_runs_in_threads_take_turns_and_leave_the_process_as_it_was(land_fmus, tmp_path, capfd):
    cwd = os.getcwd()
    serial = bc.run("paper:VS", duration_s=0.3).metrics
    results, errors = {}, []

    def one(i):
        try:
            results[i] = bc.run("paper:VS", duration_s=0.3, output=tmp_path / f"r{i}")
        except Exception as exc:  # noqa: BLE001 - the test reports any
            errors.append(exc)

    threads = [threading.Thread(target=one, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert not errors and len(results) == 4
    assert os.getcwd() == cwd  # no thread's working folder restored into another's
    print("still printing")  # descriptor 1 is not left at /dev/null
    assert "still printing" in capfd.readouterr().out
    for r in results.values():  # the same run as one alone, to the bit
        assert r.complete and r.metrics == serial


# -- inputs of the wrong kind ----------------------------------------------------------------------------
def test_a_boolean_is_not_a_number_for_a_real_parameter(land_fmus, capsys):
    assert main(["check", str(VS), "--set", "cell.parameters.T_ref=true"]) == 2
    out = capsys.readouterr().out
    assert "--set 'cell.parameters.T_ref=true': cell.parameters.T_ref: expected a finite real number, got true" in out
    assert "T_ref is a Real variable of LandCardiomyocyte.fmu" in out
    with pytest.raises(
        ScenarioError, match=r"set\['cell.parameters.T_ref'\]: cell.parameters.T_ref: expected a finite real number"
    ):
        bc.run("paper:VS", set={"cell.parameters.T_ref": True})


def test_run_refuses_arguments_of_the_wrong_type_in_the_apis_words(land_fmus, tmp_path):
    with pytest.raises(ScenarioError, match=r"run: duration_s must be a number of seconds, not '5'"):
        bc.run("paper:VS", duration_s="5")
    with pytest.raises(TypeError, match="run: output must be None or a folder path, not int"):
        bc.run("paper:VS", duration_s=0.3, output=5)
    with pytest.raises(TypeError, match="run: overwrite must be True or False"):
        bc.run("paper:VS", duration_s=0.3, output=tmp_path / "x", overwrite="yes")
    assert not (tmp_path / "x").exists()


def test_api_folder_messages_speak_the_apis_arguments(land_fmus, tmp_path):
    r = bc.run("paper:VS", duration_s=0.3, output=tmp_path / "a")
    with pytest.raises(OutputError, match="already holds results; pass overwrite=True to replace them$"):
        r.save(tmp_path / "a")
    assert r.save(tmp_path / "a", overwrite=True) == tmp_path / "a"


def test_output_with_a_tilde_is_the_home_folder(land_fmus, tmp_path, monkeypatch):
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.chdir(tmp_path)
    r = bc.run("paper:VS", duration_s=0.3, output="~/runs/VS")
    assert r.folder == tmp_path / "home" / "runs" / "VS" and (r.folder / "metadata.json").is_file()
    assert not (tmp_path / "~").exists()


# -- scenario files ------------------------------------------------------------------------------------------
def test_a_byte_order_mark_is_not_a_key(tmp_path):
    plain = tmp_path / "plain.toml"
    plain.write_text(f'extends = "{VS}"\nname = "bom"\n')
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + plain.read_bytes())
    assert scenario_mod.load(bom).settings == scenario_mod.load(plain).settings


def test_an_extending_file_clears_the_bases_free_table_with_an_empty_one(tmp_path):
    base = tmp_path / "base.toml"
    base.write_text(f'extends = "{VS}"\n[cell.parameters]\nT_ref = 12.0\nk_TRPN = 0.1\n')
    (tmp_path / "merge.toml").write_text('extends = "base.toml"\n[cell.parameters]\nT_ref = 10.0\n')
    (tmp_path / "clear.toml").write_text('extends = "base.toml"\n[cell]\nparameters = {}\n')
    vs_own = scenario_mod.load(VS).cell.parameters  # VS's own parameters, under the base's
    merged = {**vs_own, "T_ref": 10.0, "k_TRPN": 0.1}
    assert scenario_mod.load(tmp_path / "merge.toml").cell.parameters == merged  # merged key by key
    assert scenario_mod.load(tmp_path / "clear.toml").cell.parameters == {}  # cleared, as swapping the cell needs
    # a section's table in set= clears the free table inside it the same way
    sc = scenario_mod.load(base, scenario_mod.override_strings({"cell": {"parameters": {}}}))
    assert sc.cell.parameters == {} and sc.cell.preset == scenario_mod.load(base).cell.preset
    # an empty section is no change
    (tmp_path / "robot.toml").write_text('extends = "base.toml"\nrobot = {}\n')
    assert scenario_mod.load(tmp_path / "robot.toml").robot == scenario_mod.load(base).robot


def test_a_file_replaced_at_the_same_path_is_another_scenario(land_fmus, tmp_path):
    fmu = tmp_path / "cell.fmu"
    shutil.copy(fmu_build.fmu_path("LandCardiomyocyte", 2), fmu)
    sc_file = tmp_path / "sc.toml"
    sc_file.write_text(f'extends = "{VS}"\nname = "mine"\n[cell]\nfmu = "cell.fmu"\n')
    first = scenario_mod.load(sc_file)
    assert first.inputs == ((str(fmu), __import__("hashlib").sha256(fmu.read_bytes()).hexdigest()),)
    assert first.hash != scenario_mod.load(VS).hash
    shutil.copy(fmu_build.fmu_path("HillTwitch", 2), fmu)  # re-imported from another model, same path
    second = scenario_mod.load(sc_file)
    assert second.text == first.text and second.hash != first.hash
    with pytest.raises(ScenarioError, match="its files changed since this scenario was read"):
        first.with_({"simulation.duration_s": 1.0})
    r = bc.run(second, set={"cell.preset": "none", "cell.parameters": {}}, duration_s=0.2, output=tmp_path / "r")
    meta = json.loads((r.folder / "metadata.json").read_text())
    assert meta["input_files"] == {str(fmu): second.inputs[0][1]}  # what ran, with the file's digest
    assert bc.load(r.folder).scenario.hash == meta["scenario_hash"]


# -- exports and comparisons refuse to replace silently ------------------------------------------------------
def test_exports_and_interop_refuse_to_replace_what_is_there(land_fmus, tmp_path, capsys):
    ssp = tmp_path / "robot.ssp"
    ssp.write_text("earlier")
    assert main(["export-ssp", str(VS), "-o", str(ssp)]) == 2
    assert (
        _one_error_line(capsys.readouterr().err)
        == f"error: {ssp}: SSP package already exists; use --overwrite to replace it"
    )
    assert ssp.read_text() == "earlier"
    fmu = tmp_path / "robot.fmu"
    fmu.write_text("earlier")
    assert main(["export-fmu", str(VS), "-o", str(fmu)]) == 2
    assert "robot FMU already exists; use --overwrite" in _one_error_line(capsys.readouterr().err)
    folder = tmp_path / "interop"
    folder.mkdir()
    (folder / "table.csv").write_text("earlier")
    assert main(["interop", "-o", str(folder)]) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert line == (
        f"error: {folder}: interop folder already holds files (table.csv); use --overwrite to replace them, "
        "or give another folder"
    )
    assert main(["interop", "--system", str(VS), "-o", str(folder)]) == 2
    assert "interop folder already holds files (table.csv)" in _one_error_line(capsys.readouterr().err)
    assert (folder / "table.csv").read_text() == "earlier"


def test_a_failed_run_is_exit_1_not_bad_input(monkeypatch, capsys):
    from biobot_cosim.system import interop

    def fails(*args, **kwargs):
        raise SimulationError("the native run did not finish: failed at t = 0.2 s", t_s=0.2, participant="native")

    monkeypatch.setattr(interop, "compare_system", fails)
    assert main(["interop", "--system", str(VS)]) == 1
    assert "the native run did not finish" in _one_error_line(capsys.readouterr().err)


def test_api_arguments_of_the_wrong_type_are_named(land_fmus, tmp_path):
    r = bc.run("paper:VS", duration_s=0.2)
    cases = [
        (lambda: bc.load(123), TypeError, r"load: result_dir must be a folder path \(a str or pathlib.Path\), not int"),
        (lambda: bc.load_scenario(5), TypeError, r"load_scenario: path must be a scenario file"),
        (lambda: r.save(5), TypeError, r"Result.save: folder must be a folder path"),
        (lambda: r.figures(None), TypeError, r"Result.figures: out_dir must be a folder path"),
        (lambda: r.film(tmp_path / "f.gif", speed="fast"), OutputError, r"speed: 'fast' is not a number"),
        (lambda: r.scenario.with_(5), ScenarioError, r"with_: a dict of key paths to values"),
    ]
    for call, kind, message in cases:
        with pytest.raises(kind, match=message):
            call()
    assert not (tmp_path / "f.gif").exists()


def test_a_study_whose_cluster_was_lost_is_exit_1_not_bad_input(monkeypatch, tmp_path, capsys):
    from biobot_cosim.studies import study
    from biobot_cosim.studies.cluster import ClusterError

    def lost(*args, **kwargs):
        exc = ClusterError("--scheduler tcp://127.0.0.1:1: the scheduler was lost; 1 of 6 runs are done and kept")
        exc.exit_status = 1  # as runner.execute raises it once runs have started
        raise exc

    monkeypatch.setattr(study, "run_study", lost)
    (tmp_path / "s.toml").write_text("")
    assert main(["study", str(tmp_path / "s.toml"), "-o", str(tmp_path / "out")]) == 1
    assert "the scheduler was lost" in _one_error_line(capsys.readouterr().err)
    monkeypatch.setattr(study, "run_study", lambda *a, **k: (_ for _ in ()).throw(ClusterError("--workers 0: bad")))
    assert main(["study", str(tmp_path / "s.toml"), "-o", str(tmp_path / "out")]) == 2  # bad input stays 2


@pytest.mark.slow  # long (a process, a cluster or a build of its own): the slow tier, which CI runs too
def test_a_tilde_is_the_home_folder_for_a_scenario_and_a_study_too(land_fmus, tmp_path, monkeypatch):
    from helpers import grid_study_text

    from biobot_cosim.paths import CACHE_DIR

    home = tmp_path / "home"
    home.mkdir()
    monkeypatch.setenv("BIOBOT_COSIM_CACHE_DIR", str(CACHE_DIR))  # the workers keep the compiled kernels
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.chdir(tmp_path)
    (home / "mine.toml").write_text(f'extends = "{VS}"\nname = "mine"\n')
    assert bc.run("~/mine.toml", duration_s=0.2).name == "mine"
    (home / "s.toml").write_text(grid_study_text("tilde", "[9.2]", duration_s=0.2))
    table = bc.study("~/s.toml", output="~/study", workers=1, quiet=True)
    assert len(table) == 1 and (home / "study" / "results.parquet").is_file() and not (tmp_path / "~").exists()


# -- a second probe's cases -------------------------------------------------------------------------------
def test_saving_a_loaded_result_onto_its_own_folder_keeps_its_rows(land_fmus, tmp_path):
    out = bc.run("paper:VS", duration_s=0.2, output=tmp_path / "VS").folder
    before = bc.load(out).timeseries
    bc.load(out).save(out, overwrite=True)
    after = bc.load(out).timeseries
    assert len(after) == len(before) > 10 and list(after.columns) == list(before.columns)


def test_a_study_variable_may_not_vary_the_runs_name_nor_have_a_name_too_long(land_fmus, tmp_path, capsys):
    from helpers import grid_study_text

    named = tmp_path / "named.toml"
    named.write_text(grid_study_text("named", '["X1", "X2"]').replace('key = "cell.parameters.T_ref"', 'key = "name"'))
    assert main(["study", str(named), "-o", str(tmp_path / "o1")]) == 2
    assert "key 'name': a run's name is its identity" in capsys.readouterr().err
    long = tmp_path / "long.toml"
    long.write_text(grid_study_text("long", "[9.2]").replace('name = "T_ref_kPa"', f'name = "{"v" * 300}"'))
    assert main(["study", str(long), "-o", str(tmp_path / "o2")]) == 2
    assert "a variable's name is a column and a figure's file name" in capsys.readouterr().err
    bom = tmp_path / "bom.toml"  # a byte-order mark, as in a scenario file, is no key
    bom.write_bytes(b"\xef\xbb\xbf" + grid_study_text("bom", "[9.2]").encode())
    assert main(["check", str(bom)]) == 2  # a study file given to check: recognised as one
    assert "this is a study file" in capsys.readouterr().out


@pytest.mark.parametrize("where", ["output", "load"])
def test_a_name_no_file_system_takes_is_one_clear_error(land_fmus, tmp_path, where):
    long = str(tmp_path / ("a" * 300))
    with pytest.raises(OutputError, match=r"is 300 bytes long: file systems take at most 255"):
        if where == "output":
            bc.run("paper:VS", duration_s=0.2, output=long)
        else:
            bc.load(long)
    with pytest.raises((OutputError, ScenarioError), match="NUL byte"):
        bc.run("paper:VS", duration_s=0.2, output="a\0b") if where == "output" else bc.load("a\0b")


def test_the_cli_says_a_name_too_long_in_one_line(land_fmus, tmp_path, capsys):
    long = str(tmp_path / ("a" * 300))
    assert main(["run", str(VS), "-o", long, "--set", "simulation.duration_s=0.2"]) == 2
    assert "300 bytes long" in _one_error_line(capsys.readouterr().err)
    assert main(["report", long]) == 2
    assert _one_error_line(capsys.readouterr().err)


def test_a_report_folder_holds_one_report(land_fmus, tmp_path, capsys):
    a = bc.run("paper:VS", duration_s=0.3, output=tmp_path / "a" / "VS").folder
    b = bc.run("paper:VS", duration_s=0.3, set={"output.signals": ["rod_*"]}, output=tmp_path / "b" / "VS").folder
    rep = tmp_path / "rep"
    assert main(["report", str(a), "-o", str(rep)]) == 0
    first = {p.name for p in rep.glob("*.png")}
    assert "workloop_J1.png" in first
    assert main(["report", str(b), "-o", str(rep)]) == 0  # a run without the joints' signals: fewer figures
    second = {p.name for p in rep.glob("*.png")}
    assert "workloop_J1.png" not in second and second < first  # none of the earlier report's stays beside it


def test_a_film_does_not_replace_a_file_silently(land_fmus, tmp_path, capsys):
    r = bc.run("paper:VS", duration_s=0.2, output=tmp_path / "VS")
    keep = tmp_path / "keep.gif"
    keep.write_text("precious")
    with pytest.raises(OutputError, match="keep.gif: a file of that name exists; pass overwrite=True to replace it"):
        r.film(keep)
    assert main(["animate", str(r.folder), "-o", str(keep)]) == 2
    assert "use --overwrite" not in capsys.readouterr().err  # the CLI names its own option
    assert keep.read_text() == "precious"


def test_a_run_folder_is_new_empty_or_a_runs_own(land_fmus, tmp_path):
    with pytest.raises(OutputError, match=r"output='': names no folder"):
        bc.run("paper:VS", duration_s=0.2, output="")
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match=r"holds files that are not a run's \(notes.txt\)"):
        bc.run("paper:VS", duration_s=0.2, output=mine, overwrite=True)
    assert sorted(p.name for p in mine.iterdir()) == ["notes.txt"]
    with pytest.raises(ScenarioError, match="an empty scenario name"):
        bc.run("")


def test_the_api_speaks_its_words_in_a_race_for_a_folder_and_in_load_scenario(land_fmus, tmp_path, monkeypatch):
    import numpy as np

    from biobot_cosim.api import runs
    from biobot_cosim.results.store import FolderLock

    out = tmp_path / "raced"
    monkeypatch.setattr(runs, "_prepare", runs._prepare)  # unchanged: the check before the run passes
    with FolderLock(out, "another thread's run"):  # taken between the check and the run's own lock
        monkeypatch.setattr("biobot_cosim.results.store.output_dir_problem", lambda *a, **k: None)
        with pytest.raises(OutputError, match="wait for it or give another folder$"):
            bc.run("paper:VS", duration_s=0.2, output=out)
    with pytest.raises(ScenarioError, match=r"set\['robot.bogus'\]"):
        bc.load_scenario("paper:VS", set={"robot.bogus": 1})
    assert bc.run("paper:VS", duration_s=np.int64(1)).complete  # a NumPy number is a number


def test_odd_names_are_said_for_what_they_are(land_fmus, tmp_path, capsys):
    assert main(["study", str(VS)]) == 2  # a scenario given to study: said, as run says of a study file
    assert "this is a scenario file" in _one_error_line(capsys.readouterr().err)
    assert main(["run", "packaged:../../etc/passwd"]) == 2
    assert "names a file outside the packaged scenarios" in _one_error_line(capsys.readouterr().err)
    afile = tmp_path / "afile"
    afile.write_text("x")
    assert main(["animate", str(afile)]) == 2
    assert "is a file, not a run's result folder" in _one_error_line(capsys.readouterr().err)
    assert main(["check", str(VS), "--set", 'cell.fmu=""']) == 2
    assert "cell.fmu: empty: name an FMU file" in capsys.readouterr().out
    assert main(["fmu", "check", ""]) == 2
    assert capsys.readouterr().out.startswith("'': empty: name an .fmu file")


@pytest.mark.slow  # long (a process, a cluster or a build of its own): the slow tier, which CI runs too
def test_a_study_whose_design_names_a_file_replaced_at_its_path_is_refused_on_rerun(land_fmus, tmp_path, capsys):
    import zipfile

    from helpers import grid_study_text

    src = fmu_build.fmu_path("LandCardiomyocyte", 2)
    fmus = [tmp_path / "a.fmu", tmp_path / "b.fmu"]
    for f in fmus:
        shutil.copy(src, f)
    values = "[" + ", ".join(f'"{f}"' for f in fmus) + "]"
    study = tmp_path / "per_point.toml"
    study.write_text(
        grid_study_text("per_point", values, duration_s=0.1)
        .replace('name = "T_ref_kPa"', 'name = "cell_fmu"')
        .replace('key = "cell.parameters.T_ref"', 'key = "cell.fmu"')
    )
    out = tmp_path / "out"
    assert main(["study", str(study), "-o", str(out), "--workers", "1"]) == 0
    with zipfile.ZipFile(src) as z, zipfile.ZipFile(fmus[1], "w", zipfile.ZIP_STORED) as w:  # same model, new bytes
        for item in z.infolist():
            w.writestr(item.filename, z.read(item))
    capsys.readouterr()
    assert main(["study", str(study), "-o", str(out), "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert "a different set of files its design's values name (an FMU or grid file replaced at its path)" in err


# -- a review's cases ----------------------------------------------------------------------------------
def test_a_row_after_a_long_gap_reaches_the_disk_at_once(tmp_path):
    path = tmp_path / "timeseries.csv"
    writer = store.TimeSeriesWriter(path, ["t_s", "x_m"], chunk_rows=500, flush_every_s=0.05)
    time.sleep(0.1)  # a slow run: the first row comes after the bound
    writer.append(np.array([0.0, 1.0]))
    assert path.read_text().splitlines() == ["t_s,x_m", "0,1"]  # not held until a next row
    writer.close()


@pytest.mark.slow  # long (a study, a cluster, a film or a process of its own): the slow tier, which CI runs
def test_a_report_without_films_keeps_the_films_of_the_last_one(land_fmus, tmp_path, monkeypatch):
    from biobot_cosim.results import report

    run = bc.run("paper:VS", duration_s=0.3, output=tmp_path / "VS").folder

    def fake_films(runs, out, speed=None, fps=None):  # a film is seconds to render: its file stands for it
        out.mkdir(parents=True, exist_ok=True)
        (out / "VS.mp4").write_text("a film")
        return [out / "VS.mp4"]

    monkeypatch.setattr(report, "write_films", fake_films)
    rep = tmp_path / "rep"
    report.write_report([run], rep, films=True)  # make paper
    report.write_report([run], rep, films=False)  # make docs: the tables again, no films
    assert (rep / "films" / "VS.mp4").read_text() == "a film"
    assert "films/VS.mp4" in (rep / report.REPORT_MANIFEST).read_text().splitlines()  # still the report's


def test_the_same_files_elsewhere_give_the_same_hash(land_fmus, tmp_path):
    hashes = []
    for where in ("a", "b"):
        folder = tmp_path / where
        folder.mkdir()
        shutil.copy(fmu_build.fmu_path("LandCardiomyocyte", 2), folder / "cell.fmu")
        (folder / "sc.toml").write_text(f'extends = "{VS}"\nname = "moved"\n[cell]\nfmu = "cell.fmu"\n')
        hashes.append(scenario_mod.load(folder / "sc.toml").hash)
    assert hashes[0] == hashes[1]  # a checkout moved elsewhere keeps its hashes (and its studies resume)


def test_a_runs_own_folder_may_hold_its_figures_and_a_killed_films_part(land_fmus, tmp_path):
    r = bc.run("paper:VS", duration_s=0.2, output=tmp_path / "VS")
    r.figures(r.folder)
    (r.folder / "film.mp4.partial.mp4").write_text("a killed animate's")
    assert bc.run("paper:VS", duration_s=0.2, output=r.folder, overwrite=True).complete


def test_one_key_set_twice_on_a_command_line_is_refused(capsys):
    args = ["check", str(VS), "--set", "simulation.duration_s=1", "--set", "simulation.duration_s=2"]
    assert main(args) == 2
    assert _one_error_line(capsys.readouterr().err) == (
        "error: --set 'simulation.duration_s=2': sets what --set 'simulation.duration_s=1' sets on this command "
        "line: give each key once"
    )
    # a third probe: a key and a table holding it, in either order, on the command line and in bc's set
    for first, second in (
        ("controller.k_p=2", "controller={k_p=3.0}"),
        ("cell.parameters={T_ref=9.0}", "cell.parameters.T_ref=12"),
    ):
        assert main(["check", str(VS), "--set", first, "--set", second]) == 2
        assert f"--set {second!r}: sets what --set {first!r} sets" in capsys.readouterr().err
    assert main(["check", str(VS), "--set", "controller.k_p=2", "--set", "controller={deadband=0.01}"]) == 0
    assert main(["check", str(VS), "--set", "simulation.duration_s=1", "--set", "simulation={}"]) == 0  # sets nothing
    with pytest.raises(ScenarioError, match=r"set 'controller': sets what set 'controller.k_p' sets too"):
        bc.load_scenario("paper:VS", {"controller.k_p": 2.0, "controller": {"k_p": 3.0}})


@pytest.mark.slow  # long (a study, a cluster, a film or a process of its own): the slow tier, which CI runs
def test_a_study_report_without_rows_names_its_base_scenarios(land_fmus, tmp_path, capsys):
    from helpers import grid_study_text

    study = tmp_path / "s.toml"
    study.write_text(grid_study_text("norows", "[9.2]", duration_s=0.1))
    out = tmp_path / "out"
    assert main(["study", str(study), "-o", str(out), "--workers", "1"]) == 0
    (out / "points.jsonl").write_text("")  # as a study killed before its first run finished leaves it
    (out / "results.parquet").unlink()
    assert main(["study-report", str(out)]) == 0
    summary = (out / "report" / "summary.md").read_text()
    assert "base scenarios: paper:VS." in summary and "0 of 1 planned" in summary
