"""Studies whose tables and messages can be trusted, the second round (issue 27): a journal line of
another study is never taken as this study's, a calibration says why no candidate scored and still
reports, a report of a running study says so, Sobol indices of too small a sample are flagged, the
study.toml kept in a study folder reruns from there, and the API's errors name the API's arguments."""

import functools
import json
import os
import platform
import subprocess
from pathlib import Path

import pandas as pd
import pytest
from helpers import grid_study_text

import biobot_cosim as bc
from biobot_cosim.cli import main
from biobot_cosim.errors import OutputError, ScenarioError
from biobot_cosim.paths import PAPER_SCENARIOS
from biobot_cosim.results.store import FolderLock
from biobot_cosim.studies import study as study_module
from biobot_cosim.studies.report import _rows, sobol_caveat, sobol_indices, write_study_report
from biobot_cosim.studies.study import run_study
from biobot_cosim.studies.study_file import load_study


def _study(folder: Path, name="t2", values="[4.0, 9.2]", duration_s=0.05, text=None, scenarios='["paper:VS"]'):
    folder.mkdir(parents=True, exist_ok=True)
    f = folder / f"{name}.toml"
    f.write_text(text or grid_study_text(name, values, scenarios, duration_s))
    return f


def _lines(out: Path) -> list[dict]:
    return [json.loads(x) for x in (out / "points.jsonl").read_text().splitlines()]


def _write(out: Path, rows: list[dict]) -> None:
    (out / "points.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    (out / "results.parquet").unlink(missing_ok=True)


def _errors(err: str) -> list[str]:
    return [line for line in err.splitlines() if line.startswith("error:")]


@pytest.fixture
def cli_client(client, monkeypatch):
    """The command line's `study` on the tests' cluster (no LocalCluster of its own to start)."""
    monkeypatch.setattr(study_module, "run_study", functools.partial(run_study, client=client))


# -- 1. a journal line must prove it is this study's and this point's ---------------------------------
@pytest.mark.slow  # long (a process, a cluster or a build of its own): the slow tier, which CI runs too
def test_a_journal_line_of_another_study_or_point_is_never_taken(land_fmus, tmp_path, client):
    out, other = tmp_path / "out", tmp_path / "other"
    f = _study(tmp_path)
    g = _study(tmp_path, "t2b", "[12.0, 14.0]", duration_s=0.1)  # another T_ref and another duration
    run_study(f, out, client=client)
    run_study(g, other, client=client)
    mine, foreign = (sorted(_lines(d), key=lambda r: r["point"]) for d in (out, other))  # finish order: by point
    assert foreign[0]["point"] == 0 and foreign[0]["scenario"] == "VS" and foreign[0]["hash"] != mine[0]["hash"]

    # appended after the genuine line (so the latest of point 0): not taken, and this study's row kept
    _write(out, [*mine, foreign[0]])
    notes = []
    again = run_study(f, out, client=client, say=notes.append)
    assert (again.runs, again.complete, again.reused) == (2, 2, 2)  # nothing ran: the genuine rows stand
    assert len(_lines(out)) == 3  # the foreign line is left in the file, untaken
    said = [n for n in notes if "not this study's" in n]
    assert len(said) == 1 and "written by another study" in said[0]
    assert "own rows of 1 of those runs are kept" in said[0]
    table = pd.read_parquet(out / "results.parquet").set_index("point")
    assert table.loc[0, "var.T_ref_kPa"] == 4.0 and table.loc[0, "hash"] == mine[0]["hash"]  # not 12 kPa, 0.1 s
    report = write_study_report(out)[0].read_text()
    assert "Runs: 2 of 2 planned" in report and "1 line(s) of points.jsonl are not this study's" in report
    assert "| 0 | VS | 4 |" in report and "| 0 | VS | 12 |" not in report

    # in place of the genuine line: point 0 runs again (said so), and the summary counts one reused run
    _write(out, [foreign[0], mine[1]])
    notes = []
    again = run_study(f, out, client=client, say=notes.append)
    assert (again.runs, again.complete, again.reused) == (2, 2, 1)
    assert any("1 run(s) of this study's that they stood for run again" in n for n in notes), notes
    rerun = _lines(out)[-1]
    assert (rerun["point"], rerun["var.T_ref_kPa"], rerun["hash"]) == (0, 4.0, mine[0]["hash"])
    assert rerun["study_id"] == mine[0]["study_id"]  # stamped, as every row this study writes

    # this study's own line of point 1 relabelled as point 0 (its values are not point 0's), and an
    # unstamped line after stamped ones (copied in): neither taken; the API's table holds the genuine rows
    moved = {**mine[1], "point": 0}
    unstamped = {k: v for k, v in foreign[0].items() if k != "study_id"}
    _write(out, [*mine, moved, unstamped])
    notes = []
    assert run_study(f, out, client=client, say=notes.append).reused == 2
    assert any("2 line(s) of points.jsonl are not this study's" in n and "are not point 0's" in n for n in notes)
    table = bc.study(f, output=out, quiet=True)  # nothing left to run: no cluster
    assert list(table["var.T_ref_kPa"]) == [4.0, 9.2] and "2 line(s) of points.jsonl" in table.attrs["note"]


# -- 2. a calibration whose target metric is undefined --------------------------------------------------
CALIBRATE = """
name = "cal_undefined"
scenarios = ["paper:VS"]
duration_s = 0.05
[design]
kind = "calibrate"
population = 4
generations = 1
[[design.variables]]
name = "T_ref_kPa"
key = "cell.parameters.T_ref"
range = [4.0, 14.0]
[[design.targets]]
metric = "stride_um"
scenario = "VS"
value = 10.0
"""


@pytest.mark.slow  # long (a study, a cluster, a film or a process of its own): the slow tier, which CI runs
def test_a_calibration_whose_target_is_undefined_says_so_and_still_reports(
    land_fmus, tmp_path, client, cli_client, capsys
):
    # 0.05 s is less than one beat: no stride, so stride_um is null in every run, though none fails
    f, out = _study(tmp_path, text=CALIBRATE), tmp_path / "out"
    code = main(["study", str(f), "-o", str(out), "--report"])
    captured = capsys.readouterr()
    assert code == 1, captured  # no candidate scored: not a success
    assert "Traceback" not in captured.err and not _errors(captured.err)
    said = [line for line in captured.out.splitlines() if "no candidate scored" in line]
    assert len(said) == 1 and said[0].startswith("no candidate scored: the target metric VS stride_um was undefined")
    assert "no run failed" in said[0] and "had a failed run" not in said[0]
    frame = pd.read_parquet(out / "results.parquet")
    n_runs = len(frame)
    assert n_runs >= 4 and set(frame.status) == {"complete"}  # none failed, as the message says
    assert f"{n_runs} runs: {n_runs} complete, 0 failed" in captured.out
    summary = out / "report" / "summary.md"
    assert f"wrote {summary}" in captured.out  # --report wrote what it could
    text = summary.read_text()
    assert "the target metric VS stride_um was undefined (null)" in text and "## Candidates (" in text
    candidates = pd.read_parquet(out / "calibration.parquet")
    assert (candidates.failed_runs == 0).all() and set(candidates.undefined) == {"VS stride_um"}
    # resumed: the rows read back from the journal hold the undefined metric as null (no TypeError)
    again = run_study(f, out, client=client)
    assert again.reused >= 4 and "the target metric VS stride_um was undefined" in again.calibration.message


# -- 3. the report of a study that is still running ---------------------------------------------------
@pytest.mark.slow  # a study left running on a cluster (about 2 s): the slow tier, which CI runs too
def test_the_report_of_a_study_still_running_says_so_and_is_partial(land_fmus, tmp_path, client, capsys):
    out = tmp_path / "out"
    f = _study(tmp_path)
    run_study(f, out, client=client)
    rows = _lines(out)
    # as the study is writing its second line: one whole line, half of the next, no table yet
    (out / "points.jsonl").write_text(json.dumps(rows[0]) + "\n" + json.dumps(rows[1])[:30])
    (out / "results.parquet").unlink()
    with FolderLock(out, "biobot-cosim study t2.toml", what="study folder", user="a running study"):
        assert main(["study-report", str(out)]) == 0
        captured = capsys.readouterr()
        text = (out / "report" / "summary.md").read_text()
        assert not (out / "results.parquet").exists()  # the running study's table is its own to write
    assert "Traceback" not in captured.err
    note = f"note: {out}: the study is still running (pid {os.getpid()} on {platform.node()}: biobot-cosim study"
    assert note in captured.out and "this report is partial, of the 1 of 2 runs done so far" in captured.out
    assert "Runs so far: 1 of 2 planned" in text and "Partial: the study is still running" in text
    assert "interrupted" not in text and "damaged" not in text  # the line being written is not damage
    # the lock released (the study ended before its second run): interrupted, and the table rebuilt
    text = write_study_report(out)[0].read_text()
    assert "Runs: 1 of 2 planned" in text and "1 not run yet (the study was interrupted" in text
    assert "Partial" not in text and len(pd.read_parquet(out / "results.parquet")) == 1
    # a lock file left by a process that is gone (killed outright): not running
    gone = subprocess.Popen(["true"])
    gone.wait()
    (out / ".lock").write_text(f"pid {gone.pid} on {platform.node()}: biobot-cosim study t2.toml\n")
    assert "the study was interrupted" in write_study_report(out)[0].read_text()


# -- 4. Sobol indices from too small a sample ---------------------------------------------------------
SOBOL = (
    'name = "sobol_small"\nscenarios = ["paper:VS"]\nduration_s = 0.05\nplots = ["speed_um_s"]\n'
    '[design]\nkind = "sobol"\nbase_samples = {n}\n'
    '[[design.variables]]\nname = "T_ref_kPa"\nkey = "cell.parameters.T_ref"\nrange = [4.0, 14.0]\n'
)


def test_the_sobol_caveat_rule():
    # the rule of docs/studies.md, on the numbers of its cases
    assert sobol_caveat(1.49, 0.2, 64) == "outside [0, 1] beyond its interval"  # 1.29 > 1: no true index
    assert sobol_caveat(1.49, 0.6, 64) == "outside [0, 1] (its interval reaches back in)"  # no true index is 1.49
    assert sobol_caveat(1.03, 0.6, 64) == "interval wider than the index"  # within 0.05 of [0, 1]: the wide interval
    assert sobol_caveat(-0.3, 0.1, 64) == "outside [0, 1] beyond its interval"
    assert sobol_caveat(0.82, 0.34, 32) == ""  # the shipped study's gamma_exp: 0.68 wide, < 0.82
    assert sobol_caveat(0.20, 0.16, 32) == "interval wider than the index"  # 0.32 wide > 0.20
    assert sobol_caveat(0.003, 0.004, 32) == ""  # a clear zero: within +- 0.05
    assert sobol_caveat(0.9, 0.1, 4) == "N = 4 < 32"
    assert sobol_caveat(float("nan"), 0.1, 64) == "no interval"


def test_sobol_indices_of_a_small_sample_are_flagged_in_the_report_and_the_cli(land_fmus, tmp_path, client, capsys):
    out = tmp_path / "out"
    f = _study(tmp_path, text=SOBOL.format(n=4))
    summary = run_study(f, out, client=client)
    assert summary.runs == summary.complete == 12  # N (D + 2) = 4 x 3 points
    assert main(["study-report", str(out)]) == 0
    printed = capsys.readouterr().out
    indices = pd.read_csv(out / "report" / "sobol_indices.csv")
    assert len(indices) == 1 and indices.S1_caveat.str.startswith("N = 4 < 32").all()
    assert indices.ST_caveat.str.startswith("N = 4 < 32").all()
    text = (out / "report" / "summary.md").read_text()
    assert "Caveat: 2 of 2 Sobol indices (S1, ST) are from too small a sample" in text
    assert "| S1: N = 4 < 32" in text
    assert "note: 2 of 2 Sobol indices (S1, ST) are from too small a sample" in printed
    from biobot_cosim.cli.study import _sobol_note

    assert "N = 4 base samples (fewer than 32)" in _sobol_note(out)


def test_sobol_indices_use_only_complete_runs(tmp_path):
    # a failed run's metrics are of its cut-short part: they must not enter the indices
    study = load_study(_study(tmp_path, text=SOBOL.format(n=2)))
    frame = pd.DataFrame(
        {
            "point": range(6),
            "scenario": "VS",
            "status": ["complete"] * 5 + ["failed"],
            "metric.speed_um_s": [1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
        }
    )
    indices = sobol_indices(frame, study, "speed_um_s")
    assert indices.variable.isna().all() and indices.note[0].startswith("5 of 6 points complete with a value")
    frame["status"] = "complete"
    assert sobol_indices(frame, study, "speed_um_s").variable.notna().all()


# -- 5. the study.toml kept in the folder reruns from there ------------------------------------------
def test_the_kept_study_toml_reruns_from_its_folder(land_fmus, tmp_path, client, monkeypatch, capsys):
    deep = tmp_path / "a" / "b" / "c"  # deeper than the study folder: its relative path resolves elsewhere
    rel = os.path.relpath(PAPER_SCENARIOS["VS"], deep)
    f = _study(deep, scenarios=json.dumps([rel]))
    out = tmp_path / "out"
    assert run_study(f, out, client=client, overrides=["robot.E_Pa=6e4"]).complete == 2
    journal = (out / "points.jsonl").read_text()
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    # from anywhere, without -o or --set: into its own folder, its paths and --set as when it ran
    assert main(["study", str(out / "study.toml")]) == 0
    captured = capsys.readouterr()
    assert f"2 runs: 2 complete, 0 failed, 2 from an earlier run -> {out}" in captured.out, captured
    assert "Dask:" not in captured.out and "Traceback" not in captured.err  # nothing ran, no cluster
    monkeypatch.chdir(out)
    assert main(["study", "study.toml"]) == 0
    assert "2 from an earlier run" in capsys.readouterr().out
    assert (out / "points.jsonl").read_text() == journal and not (elsewhere / "results").exists()
    meta = json.loads((out / "study.json").read_text())
    assert meta["source"] == str(f) and meta["base_dir"] == str(deep) and meta["cli_set"] == ["robot.E_Pa=6e4"]
    # another --set replaces the recorded one: refused as another set of overrides, one error line
    assert main(["study", "study.toml", "--set", "robot.E_Pa=7e4"]) == 2
    err = capsys.readouterr().err
    assert _errors(err) == [err.strip().splitlines()[-1]] and "Traceback" not in err  # after the plan's size
    assert "a different set of overrides" in err and "use another -o" in err


# -- 6. each layer's words in its messages -----------------------------------------------------------
def test_the_apis_errors_name_its_arguments_and_the_clis_its_options(land_fmus, tmp_path, client, capsys):
    f = _study(tmp_path)
    other = tmp_path / "other"
    run_study(_study(tmp_path, "t2b", "[12.0]"), other, client=client)
    cases = [
        (dict(output=other), OutputError, "holds the results of study 't2b', not 't2'; pass another output="),
        (
            dict(set={"cell.parameters.T_ref": 5}, output=tmp_path / "o1"),
            ScenarioError,
            "set['cell.parameters.T_ref']: sets cell.parameters.T_ref, which design.variables[0] (T_ref_kPa) varies",
        ),
        (dict(workers=0, output=tmp_path / "o2"), bc.BiobotError, "workers=0: give 1 or more"),
        (dict(scheduler="not a url"), bc.BiobotError, "scheduler='not a url': not a scheduler address"),
    ]
    for kwargs, kind, message in cases:
        with pytest.raises(kind) as caught:
            bc.study(f, quiet=True, **kwargs)
        text = str(caught.value)
        assert message in text, text
        assert not any(word in text for word in (" -o", "--set", "--workers", "--scheduler")), text
    with FolderLock(tmp_path / "held", "biobot-cosim study x.toml", what="study folder", user="a running study"):
        held = r"in use by a running study \(pid \d+ .*\); wait for it or pass another output="
        with pytest.raises(OutputError, match=held):
            bc.study(f, output=tmp_path / "held", quiet=True)
    # the command line says the same in its own words, one error line each, exit 2
    for argv, message in [
        (["-o", str(other)], f"error: {other}: holds the results of study 't2b', not 't2'; use another -o"),
        (["-o", str(tmp_path / "o3"), "--set", "cell.parameters.T_ref=5"], "error: --set cell.parameters.T_ref=5:"),
        (["-o", str(tmp_path / "o4"), "--workers", "0"], "error: --workers 0: give 1 or more"),
    ]:
        assert main(["study", str(f), *argv]) == 2
        err = capsys.readouterr().err
        assert _errors(err) == [err.strip().splitlines()[-1]] and "Traceback" not in err, err
        assert _errors(err)[0].startswith(message), err
    assert not any((tmp_path / o).exists() for o in ("o1", "o2", "o3", "o4"))  # refused before any work


# -- 7. tables that drop nothing without a word --------------------------------------------------------
def test_a_long_table_in_the_summary_says_how_many_rows_it_leaves_out():
    table = pd.DataFrame({"point": range(205), "speed": [float(i) for i in range(205)]})
    lines = _rows(table, 200)
    assert len(lines) == 201 and lines[-1].startswith("| ... 5 more rows: every one is in results.parquet |")
    assert lines[-1].count("|") == 3  # a row of the table's two columns
    assert len(_rows(table.head(3), 200)) == 3  # nothing left out: no such row


def test_a_studys_relative_set_path_gives_the_same_run_hashes_wherever_the_study_lies(tmp_path):
    # issue 36: a study's set naming a file beside it (a controller class) is made absolute from the study's
    # folder, and the absolute path entered the runs' hashes: the same study moved elsewhere (another checkout)
    # re-ran everything instead of resuming. The file's bytes decide, not where it lies
    import shutil

    from biobot_cosim.cosim.overrides import override_with_paths_from
    from biobot_cosim.cosim.scenario import load
    from biobot_cosim.paths import PAPER_SCENARIOS

    a = tmp_path / "a"
    a.mkdir()
    (a / "ctl.py").write_text("class C:\n    def step(self, obs):\n        return (1.0, 1.0)\n")
    b = tmp_path / "b"
    shutil.copytree(a, b)

    def hashed(folder):
        item = override_with_paths_from('controller.python="ctl.py:C"', folder)
        assert str(folder) in item  # made absolute from the study's folder
        return load(PAPER_SCENARIOS["VG"], ['controller.law="python"', item]).hash

    assert hashed(a) == hashed(b)
    (b / "ctl.py").write_text("class C:\n    def step(self, obs):\n        return (1.0, 0.5)\n")
    assert hashed(a) != hashed(b)  # another file's bytes: another run
