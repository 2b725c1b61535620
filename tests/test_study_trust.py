"""Studies whose tables can be trusted (issue 18): no mixed designs, no lost or miscounted rows, bad
input refused before anything runs with the study file and key named, clear errors for the cluster,
and a report that reads what the journal holds."""

import json
import os
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pandas as pd
import pytest
from helpers import grid_study_text

from biobot_cosim.cli import main
from biobot_cosim.errors import OutputError, ScenarioError
from biobot_cosim.paths import PAPER_SCENARIOS, SCENARIOS_DIR
from biobot_cosim.results.store import FolderLock
from biobot_cosim.studies.cluster import ClusterError, dask_client, worker_count
from biobot_cosim.studies.report import write_study_report
from biobot_cosim.studies.runner import Progress
from biobot_cosim.studies.study import run_study


def _study(folder: Path, name="trust", values="[4.0, 9.2]", scenarios='["paper:VS"]', extra="", text=None) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    f = folder / f"{name}.toml"
    f.write_text(text or grid_study_text(name, values, scenarios, 0.05, extra))
    return f


def _journal(out: Path) -> list[dict]:
    return [json.loads(x) for x in (out / "points.jsonl").read_text().splitlines()]


# -- results that can be trusted ------------------------------------------------------------------
@pytest.mark.slow  # long (a process, a cluster or a build of its own): the slow tier, which CI runs too
def test_relative_base_paths_resolve_from_the_study_file_in_the_report_and_a_rerun(land_fmus, tmp_path, client):
    studies = tmp_path / "studies"
    rel = os.path.relpath(PAPER_SCENARIOS["VS"], studies)
    f = _study(studies, scenarios=json.dumps([rel]))
    out = tmp_path / "results" / "trust"
    assert run_study(f, out, client=client).complete == 2
    # the report and a rerun read the folder's copy of the study: its paths still resolve as they did
    assert (write_study_report(out)[0]).read_text().count("| VS |") == 2
    again = run_study(f, out, client=client)
    assert (again.reused, again.started_cluster) == (2, False)


def test_a_study_folder_in_use_is_refused_naming_its_holder(land_fmus, tmp_path):
    out = tmp_path / "out"
    with FolderLock(out, "biobot-cosim study other.toml", what="study folder", user="a running study"):
        with pytest.raises(OutputError, match=r"study folder is in use by a running study \(pid \d+ .*other.toml\)"):
            run_study(_study(tmp_path), out)
    assert not (out / "points.jsonl").exists()


@pytest.mark.slow  # long (a study, a cluster, a film or a process of its own): the slow tier, which CI runs
def test_a_rerun_with_another_design_or_set_is_refused_and_says_how_to_go_on(land_fmus, tmp_path, client):
    out = tmp_path / "out"
    f = _study(tmp_path)
    run_study(f, out, client=client)
    journal = (out / "points.jsonl").read_text()
    f.write_text(f.read_text().replace("[4.0, 9.2]", "[4.0, 14.0]"))
    with pytest.raises(OutputError, match="run with a different design .*use another -o"):
        run_study(f, out, client=client)
    f.write_text(f.read_text().replace("[4.0, 14.0]", "[4.0, 9.2]"))
    with pytest.raises(OutputError, match=r"a different set of overrides \(set in the file, or --set\)"):
        run_study(f, out, client=client, overrides=["friction.mu_k_bwd=0.5"])
    assert (out / "points.jsonl").read_text() == journal  # nothing ran, nothing mixed
    assert run_study(f, out, client=client).reused == 2  # the same design still resumes


@pytest.mark.slow  # a killed study on a cluster (about 4 s): the slow tier, which CI runs too
def test_a_journal_line_cut_off_by_a_kill_is_healed(land_fmus, tmp_path, client):
    out = tmp_path / "out"
    f = _study(tmp_path)
    run_study(f, out, client=client)
    rows = _journal(out)
    # a kill during the write of the second row: half a line, no newline
    text = json.dumps(rows[0]) + "\n" + json.dumps(rows[1])[:40]
    (out / "points.jsonl").write_text(text)
    (out / "results.parquet").unlink()
    summary = run_study(f, out, client=client)
    assert (summary.complete, summary.reused) == (2, 1)  # the cut-off run ran again, once
    healed = _journal(out)  # every line whole: the new row did not join the cut-off one
    assert len(healed) == 2 and {r["point"] for r in healed} == {0, 1}
    assert run_study(f, out, client=client).reused == 2  # and a later rerun runs nothing


def test_a_base_listed_twice_or_two_bases_of_one_name_are_refused(tmp_path):
    f = _study(tmp_path, scenarios='["paper:VS", "paper:VS", "paper:VS"]')
    with pytest.raises(ScenarioError, match="'paper:VS' is the same file as 'paper:VS': list each base scenario once"):
        run_study(f, tmp_path / "out")
    physical = str(SCENARIOS_DIR / "paper-physical" / "VS.toml")
    f = _study(tmp_path, scenarios=json.dumps(["paper:VS", physical]))
    with pytest.raises(ScenarioError, match="are both named 'VS'.*give one of them another name"):
        run_study(f, tmp_path / "out")
    assert not (tmp_path / "out").exists()


@pytest.mark.slow  # long (a study, a cluster, a film or a process of its own): the slow tier, which CI runs
def test_points_that_share_a_scenario_each_get_their_row(land_fmus, tmp_path, client):
    # a one-variable Sobol design repeats points (Saltelli's AB matrix is B for D = 1): every point must
    # be in the table, or no indices can be computed; the repeated scenarios run once
    text = (
        'name = "sobol1"\nscenarios = ["paper:VS"]\nduration_s = 0.05\nplots = ["speed_um_s"]\n'
        '[design]\nkind = "sobol"\nbase_samples = 2\n'
        '[[design.variables]]\nname = "T_ref_kPa"\nkey = "cell.parameters.T_ref"\nrange = [4.0, 14.0]\n'
    )
    out = tmp_path / "out"
    summary = run_study(_study(tmp_path, text=text), out, client=client)
    table = pd.read_parquet(out / "results.parquet")
    assert summary.runs == summary.complete == 6 == len(table)
    assert sorted(table.point) == list(range(6))
    assert table.hash.nunique() == 4  # B's two points are AB's: two scenarios ran once for two rows each
    indices = pd.read_csv(write_study_report(out)[1])
    assert indices.variable.notna().all() and "note" not in indices  # computed, not "3 of 6 points"


def test_retry_failed_runs_them_again_and_progress_reaches_the_total(land_fmus, tmp_path, client, capsys):
    f = _study(tmp_path, values="[3000.0, 9.2]")  # 3000 kPa flips the robot within 0.6 s: a failed run
    f.write_text(f.read_text().replace("duration_s = 0.05", "duration_s = 0.6"))
    out = tmp_path / "out"
    first = run_study(f, out, client=client)
    assert (first.complete, first.failed) == (1, 1)
    summary_md = write_study_report(out)[0].read_text()
    assert "## Failed or lost runs (1)" in summary_md and "mechanics" in summary_md  # the message, not just "failed"
    again = run_study(f, out, client=client)
    assert (again.failed, again.reused) == (1, 2) and len(_journal(out)) == 2  # skipped: nothing ran
    capsys.readouterr()
    retried = run_study(f, out, client=client, retry_failed=True)
    assert (retried.failed, retried.reused) == (1, 1) and len(_journal(out)) == 3
    assert "2/2 runs done" in capsys.readouterr().err  # the reused run counts: progress reaches N/N


def test_progress_counts_reused_runs_from_the_start():
    import io

    stream = io.StringIO()
    p = Progress(6, "x", stream=stream, reused=3)
    for _ in range(3):
        p.update("complete", 0)
    assert stream.getvalue().strip().splitlines()[-1] == "6/6 runs done (0 failed, 0 queued or running)"


# -- refused before anything runs ---------------------------------------------------------------
CALIBRATE = """
name = "cal"
scenarios = ["paper:VS", "paper:AS"]
duration_s = 0.6
[design]
kind = "calibrate"
population = 4
generations = 1
[[design.variables]]
name = "T_ref_kPa"
key = "cell.parameters.T_ref"
range = [3000.0, 4000.0]
[[design.targets]]
{target}
"""


@pytest.mark.parametrize(
    "target, message",
    [
        ('metric = "ratio:nonsense"', r"design.targets\[0\].metric: 'ratio:nonsense': the paper's ratios are"),
        ('metric = "sped_um_s"\nscenario = "VS"', r"design.targets\[0\].metric: 'sped_um_s' is not a metric"),
        ('metric = "speed_um_s"\nscenario = "XS"', r"design.targets\[0\].scenario: 'XS' is not a base scenario"),
        ('metric = "ratio:VG/AG speed"', r"needs the base scenarios VG and AG; VG, AG is not among AS, VS"),
    ],
)
def test_calibration_targets_are_checked_before_the_cluster_starts(tmp_path, target, message):
    f = _study(tmp_path, text=CALIBRATE.format(target=target))
    t0 = time.perf_counter()
    with pytest.raises(ScenarioError, match=message):
        run_study(f, tmp_path / "out")
    assert time.perf_counter() - t0 < 10 and not (tmp_path / "out").exists()


@pytest.mark.slow  # a calibration on a cluster (about 2 s): the slow tier, which CI runs too
def test_a_calibration_where_no_candidate_scores_says_so(land_fmus, tmp_path, client, capsys):
    f = _study(tmp_path, text=CALIBRATE.format(target='metric = "speed_um_s"\nscenario = "VS"\nvalue = 10.0'))
    out = tmp_path / "out"
    summary = run_study(f, out, client=client)
    assert summary.calibration.best_objective == float("inf") and "no candidate scored" in summary.calibration.message
    assert "No candidate scored" in write_study_report(out)[0].read_text()
    # the report's -o under a plain file: one error, nothing written
    with pytest.raises(OutputError, match="report folder cannot be written"):
        write_study_report(out, f / "report")
    again = run_study(f, out, client=client)  # resumed: every run of the first try is reused
    assert again.reused >= summary.runs // 2 > 0


@pytest.mark.parametrize(
    "extra, message",
    [
        ('metrics = ["sped*"]', r"trust.toml: metrics\[0\]: 'sped\*' matches no metric"),
        ('timeseries = ["rod_q_m"]', r"trust.toml: timeseries\[0\]: 'rod_q_m' matches no signal"),
        ('plots = ["speed_um_s", "nope"]', r"trust.toml: plots\[1\]: 'nope' matches no metric"),
        ('set = ["cell.parameters.T_ref=5.0"]', r"trust.toml: set\[0\]: sets cell.parameters.T_ref, which design"),
    ],
)
def test_patterns_that_match_nothing_and_a_set_on_a_design_key_are_refused(tmp_path, extra, message):
    text = grid_study_text("trust", "[4.0]", '["paper:VS"]', 0.05, extra)
    if extra.startswith("plots"):
        text = text.replace('plots = ["speed_um_s"]\n', "")
    with pytest.raises(ScenarioError, match=message):
        run_study(_study(tmp_path, text=text), tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_set_on_a_design_key_from_the_command_line_is_refused(tmp_path):
    with pytest.raises(ScenarioError, match=r"--set cell.parameters.T_ref=5: sets cell.parameters.T_ref, which design"):
        run_study(_study(tmp_path), tmp_path / "out", overrides=["cell.parameters.T_ref=5"])


def test_two_variables_on_one_key_are_refused(tmp_path):
    text = grid_study_text("trust", "[4.0]", '["paper:VS"]', 0.05, "") + (
        '[[design.variables]]\nname = "again"\nkeys = {"cell.parameters.T_ref" = 1.0}\nvalues = [5.0]\n'
    )
    with pytest.raises(ScenarioError, match=r"variables\[1\] \(again\): sets cell.parameters.T_ref, which variable"):
        run_study(_study(tmp_path, text=text), tmp_path / "out")


def test_an_unknown_design_key_is_named_once_as_the_studys(land_fmus, tmp_path):
    values = json.dumps([float(v) for v in range(1, 201)])
    f = _study(tmp_path, values=values, scenarios='["paper:VS", "paper:AS"]')
    f.write_text(f.read_text().replace("cell.parameters.T_ref", "cell.parameters.T_reff"))
    with pytest.raises(ScenarioError) as info:
        run_study(f, tmp_path / "out")
    problems = info.value.problems
    assert len(problems) == 1, problems  # not 200 points x 2 arms x 2 bases
    assert "trust.toml: design.variables[0] (T_ref_kPa) = 1.0 on paper:VS:" in problems[0]
    assert "T_reff" in problems[0]


def test_a_huge_design_is_refused_at_once_with_its_size(tmp_path):
    text = grid_study_text("huge", json.dumps(list(range(1000))), '["paper:VS"]', 0.05, "")
    text += '[[design.variables]]\nname = "k"\nkey = "controller.k_p"\nvalues = ' + json.dumps(
        [float(v) for v in range(1000)]
    )
    t0 = time.perf_counter()
    with pytest.raises(ScenarioError, match=r"design: 1000000 points x 1 base scenario\(s\) = 1000000 runs, more than"):
        run_study(_study(tmp_path, text=text), tmp_path / "out")
    assert time.perf_counter() - t0 < 5  # counted, not planned


# -- the cluster --------------------------------------------------------------------------------
class _Http(BaseHTTPRequestHandler):
    def do_GET(self):  # noqa: N802 - the http.server API
        self.send_response(200)
        self.end_headers()

    def log_message(self, *args):
        pass


@pytest.mark.parametrize("address", ["tcp://127.0.0.1:1", "not a url", "tcp://127.0.0.1", "http://127.0.0.1:80"])
def test_a_scheduler_that_cannot_be_used_is_a_clear_error(address):
    t0 = time.perf_counter()
    with pytest.raises(ClusterError, match=r"--scheduler "):
        with dask_client(address, timeout_s=2):
            pass
    assert time.perf_counter() - t0 < 10


@pytest.mark.slow  # long (a process, a cluster or a build of its own): the slow tier, which CI runs too
def test_a_server_that_is_no_scheduler_is_an_error_within_the_timeout():
    server = ThreadingHTTPServer(("127.0.0.1", 0), _Http)
    server.daemon_threads = True  # shutdown does not wait for the connection the client leaves open
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        t0 = time.perf_counter()
        with pytest.raises(ClusterError, match="no Dask scheduler answered within 2 s"):
            with dask_client(f"tcp://127.0.0.1:{server.server_port}", timeout_s=2):
                pass
        assert time.perf_counter() - t0 < 15
    finally:
        server.shutdown()
        server.server_close()


def test_workers_are_checked_and_capped():
    notes = []
    with pytest.raises(ClusterError, match=r"--workers -1: give 1 or more"):
        worker_count(-1, 10)
    with pytest.raises(ClusterError, match=r"--workers 0: give 1 or more"):
        worker_count(0, 10)
    assert worker_count(1000, 10_000, notes.append) == (os.cpu_count() or 1)
    assert "--workers 1000: more than the" in notes[0]
    assert worker_count(None, 1) == 1  # one run to do: one worker


def test_the_study_command_prints_one_error_line(tmp_path, capsys):
    f = _study(tmp_path)
    for argv, needle in [
        (["study", str(f), "--workers", "0", "-o", str(tmp_path / "o1")], "--workers 0: give 1 or more"),
        (["study", str(f), "--scheduler", "not a url", "-o", str(tmp_path / "o2")], "--scheduler 'not a url'"),
        (["study-report", str(tmp_path / "missing")], "no such study folder"),
        (["study", str(f), "-o", str(f / "sub")], "study folder cannot be written: "),
        (["study-report", str(tmp_path)], "not a study folder (no study.toml)"),
    ]:
        code = main(argv)
        err = capsys.readouterr().err
        assert code == 2, (argv, err)
        assert needle in err and "Traceback" not in err
        assert [line for line in err.splitlines() if line.startswith("error:")] == [err.splitlines()[-1]]
    assert not (tmp_path / "missing").exists()  # study-report created nothing
    assert not (tmp_path / "o1").exists()  # a bad --workers leaves no study folder to block the next try


# -- study-report reads what the journal holds ---------------------------------------------------
def test_the_report_of_an_interrupted_or_killed_study(land_fmus, tmp_path, client):
    out = tmp_path / "out"
    f = _study(tmp_path, values="[4.0, 9.2, 14.0]")
    run_study(f, out, client=client)
    lines = (out / "points.jsonl").read_text().splitlines()
    stale = pd.read_parquet(out / "results.parquet").head(1)
    stale.to_parquet(out / "results.parquet")  # killed between two rewrites: the table lags the journal
    (out / "points.jsonl").write_text("\n".join(lines[:2]) + "\n")  # and it was interrupted after two runs
    text = write_study_report(out)[0].read_text()
    assert "Runs: 2 of 3 planned" in text and "1 not run yet" in text
    (out / "results.parquet").write_bytes(b"not parquet")  # a damaged table: the journal still has the rows
    assert "Runs: 2 of 3 planned" in write_study_report(out)[0].read_text()
    (out / "results.parquet").unlink()  # no table at all: rebuilt from the journal
    write_study_report(out)
    assert len(pd.read_parquet(out / "results.parquet")) == 2


# -- a second probe of the same classes ------------------------------------------------------------
def test_any_variable_name_plans(tmp_path):
    from biobot_cosim.studies.designs import design_points
    from biobot_cosim.studies.plan import check_study, plan_runs
    from biobot_cosim.studies.study_file import load_study

    f = _study(tmp_path)
    f.write_text(f.read_text().replace('name = "T_ref_kPa"', 'name = "T ref (kPa)"'))
    study = load_study(f)
    runs = plan_runs(study, design_points(study.design), check_study(study))
    assert [r.values for r in runs] == [{"T ref (kPa)": 4.0}, {"T ref (kPa)": 9.2}]


@pytest.mark.parametrize("name", ["", "/abs", "../../esc", "a/b"])
def test_a_study_name_must_be_a_folder_name(tmp_path, name):
    f = _study(tmp_path)
    f.write_text(f.read_text().replace('name = "trust"', f"name = {json.dumps(name)}"))
    with pytest.raises(ScenarioError, match=r"trust.toml: name: .* is not a usable folder name"):
        run_study(f)
    assert not Path("/abs").exists()


@pytest.mark.parametrize(
    "line, message",
    [
        ('keys = {}\nvalues = [1.0]\nname = "k"', r"k.keys: empty"),
        ('name = "k"\nkey = "controller.k_p"\nrange = [1.0, 2.0]', r"a grid design takes values, not range or log"),
    ],
)
def test_design_keys_that_do_not_apply_are_refused(tmp_path, line, message):
    text = grid_study_text("trust", "[4.0]", '["paper:VS"]', 0.05, "")
    text += "[[design.variables]]\n" + line + "\n"
    with pytest.raises(ScenarioError, match=message):
        run_study(_study(tmp_path, text=text), tmp_path / "out")


def test_overrides_conflicts_and_the_command_line_winning(tmp_path):
    from biobot_cosim.studies.plan import check_study
    from biobot_cosim.studies.study_file import load_study

    f = _study(tmp_path)  # duration_s = 0.05 in the file; --set wins
    bases = check_study(load_study(f, ["simulation.duration_s=0.02"]))
    assert bases.scenarios["paper:VS"].simulation.duration_s == 0.02
    twice = _study(tmp_path, extra='set = ["robot.E_Pa=6e4", "robot.E_Pa=7e4"]')
    with pytest.raises(ScenarioError, match=r"set\[1\]: sets robot.E_Pa again .*set\[0\] did"):
        load_study(twice)
    # a fourth probe: a --set over a key of the file's own set was refused as "again", though --set wins
    table = tmp_path / "table.toml"  # a fourth probe: a table said "expected an array", with no hint of the form
    table.write_text(_study(tmp_path).read_text() + '\n[set]\n"robot.E_Pa" = 6e4\n')
    with pytest.raises(ScenarioError, match=r"set: a list of 'section.key=value' strings, not a table: e.g. set = "):
        load_study(table)
    own = _study(tmp_path, extra='set = ["robot.E_Pa=6e4"]')
    bases = check_study(load_study(own, ["robot.E_Pa=7e4"]))
    assert bases.scenarios["paper:VS"].robot.E_Pa == 7e4
    both = _study(tmp_path, extra='set = ["simulation.duration_s=1.0"]')
    with pytest.raises(ScenarioError, match=r"set\[0\]: sets simulation.duration_s, and duration_s sets it too"):
        load_study(both)
    # a bad value of a design variable names the study's key, not a --set the user never typed
    bad = _study(tmp_path, values='[4.0, "a"]')
    with pytest.raises(ScenarioError) as info:
        run_study(bad, tmp_path / "out")
    assert "design.variables[0] 'cell.parameters.T_ref=\"a\"'" in str(info.value) and "--set" not in str(info.value)


def test_hand_edited_or_foreign_folders_are_refused(land_fmus, tmp_path, client):
    f = _study(tmp_path)
    for setup, message in [
        (lambda d: (d / "study.json").write_text("[]"), "study.json: not a study's record"),
        (lambda d: (d / "metadata.json").write_text("{}"), r"holds other files \(metadata.json\)"),
        (lambda d: (d / "study.toml").write_text(f.read_text()), "a study written by an earlier version"),
    ]:
        d = tmp_path / f"d{len(message)}"
        d.mkdir()
        setup(d)
        with pytest.raises(OutputError, match=message):
            run_study(f, d, client=client)
    out = tmp_path / "out"
    run_study(f, out, client=client)
    (out / "points.jsonl").unlink()
    (out / "points.jsonl").mkdir()
    with pytest.raises(OutputError, match=r"points.jsonl: the study's journal cannot be (used|read)"):
        run_study(f, out, client=client)
    with pytest.raises(OutputError, match=r"points.jsonl: the study's journal cannot be read"):
        write_study_report(out)


def test_the_report_draws_each_metric_a_plots_pattern_matches(land_fmus, tmp_path, client):
    f = _study(tmp_path)
    f.write_text(
        f.read_text().replace('plots = ["speed_um_s"]', 'plots = ["speed_um_s", "L_J1.peak_t*", "speed_um_s"]')
    )
    out = tmp_path / "out"
    run_study(f, out, client=client)
    names = sorted(p.name for p in write_study_report(out)[1:])
    assert names == ["L_J1.peak_torque_uNm_vs_T_ref_kPa.png", "speed_um_s_vs_T_ref_kPa.png"]


@pytest.mark.slow  # long (a study, a cluster, a film or a process of its own): the slow tier, which CI runs
def test_a_scheduler_without_workers_is_an_error_after_the_wait(tmp_path):
    import socket
    import subprocess
    import sys

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    dask = str(Path(sys.executable).parent / "dask")
    proc = subprocess.Popen(
        [dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.time() + 30
        while time.time() < deadline:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                time.sleep(0.2)
        notes = []
        with pytest.raises(ClusterError, match="no worker joined the scheduler within 1 s; start some"):
            with dask_client(f"tcp://127.0.0.1:{port}", workers_timeout_s=1, say=notes.append):
                pass
        assert "has no workers yet" in notes[0]
    finally:
        proc.terminate()
        proc.wait(timeout=30)


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--scheduler", ""], "--scheduler '': not a scheduler address"),
        (["--scheduler", "tcp://127.0.0.1:99999"], "the port must be a number from 1 to 65535"),
        (["--max-runs", "0"], "--max-runs 0: give 1 or more"),
    ],
)
def test_study_options_are_checked_first(tmp_path, capsys, argv, needle):
    assert main(["study", str(_study(tmp_path)), "-o", str(tmp_path / "o"), *argv]) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err


def test_commands_refuse_what_cannot_be_written_or_read(tmp_path, capsys):
    from biobot_cosim.paths import writable_dir_problem

    vs = str(PAPER_SCENARIOS["VS"])
    if Path("/proc/self").exists():  # root passes access checks: /proc takes no new files
        assert writable_dir_problem("/proc/x") is not None
        assert main(["run", vs, "-o", "/proc/x", "--set", "simulation.duration_s=0.01"]) == 2
        assert "output folder cannot be written" in capsys.readouterr().err
    a, b = tmp_path / "loopa.toml", tmp_path / "loopb.toml"
    a.symlink_to(b)
    b.symlink_to(a)
    assert main(["check", str(a)]) == 2
    out = capsys.readouterr().out
    assert "loopa.toml: cannot be read" in out and "Traceback" not in out
    assert main(["check", vs, "--set", "cell.parameters.NoSuchParam=1"]) == 2
    lines = [x for x in capsys.readouterr().out.splitlines() if "NoSuchParam" in x]
    assert len(lines) == 1 and "--set 'cell.parameters.NoSuchParam=1'" in lines[0] and "(arms L, R)" in lines[0]
    study = _study(tmp_path)
    assert main(["run", str(study)]) == 2
    assert "this is a study file" in capsys.readouterr().err
    child = tmp_path / "child.toml"  # a scenario that extends a study: the study named, as what it extends
    child.write_text(f'extends = "{study.name}"\n')
    assert main(["check", str(child)]) == 2
    out = capsys.readouterr().out
    assert f"{child}: extends {study}, a study file" in out and "run it with" not in out


def test_a_film_of_too_many_frames_is_refused_before_they_are_made(land_fmus, tmp_path):
    from biobot_cosim.cosim import scenario
    from biobot_cosim.cosim.orchestrator import CoSimulation
    from biobot_cosim.results.film import render

    with CoSimulation(scenario.load(PAPER_SCENARIOS["VS"], ["simulation.duration_s=0.05"]), tmp_path / "VS") as cs:
        cs.run()
    t0 = time.perf_counter()
    with pytest.raises(OutputError, match="ask for 50000001 frames of this 0.05 s run"):
        render(tmp_path / "VS", speed=1e-9, fps=1.0)
    assert time.perf_counter() - t0 < 5


def test_a_rerun_loads_and_validates_only_the_points_left(land_fmus, tmp_path, client, monkeypatch):
    # a rerun of a study of thousands of points must not validate again what its journal holds as
    # done (27 ms a point): of four points, two cut from the journal are the only ones loaded again
    from biobot_cosim.studies import plan

    f = _study(tmp_path, values="[4.0, 6.0, 9.2, 12.0]")
    out = tmp_path / "out"
    assert run_study(f, out, client=client).complete == 4
    journal = out / "points.jsonl"
    lines = journal.read_text().splitlines()
    kept = [x for x in lines if json.loads(x)["point"] in (0, 2)]
    journal.write_text("\n".join(kept) + "\n")
    (out / "results.parquet").unlink()
    loaded = []
    real_load = plan.load
    monkeypatch.setattr(plan, "load", lambda path, o=None, lab=None: loaded.append(o) or real_load(path, o, lab))
    again = run_study(f, out, client=client)
    assert (again.runs, again.complete, again.reused) == (4, 4, 2)
    # check_study loads the base once per variable; plan_runs then only the points 1 and 3
    point_loads = [o for o in loaded if any(x.startswith("cell.parameters.T_ref=") for x in o)]
    assert sorted(
        float(next(x for x in o if x.startswith("cell.parameters.T_ref=")).split("=")[1]) for o in point_loads[1:]
    ) == [6.0, 12.0]
    assert sorted(pd.read_parquet(out / "results.parquet").point) == [0, 1, 2, 3]


@pytest.mark.parametrize(("value", "message"), [("nan", "nan is not finite"), ("[1]", "expected a number, got [1]")])
def test_a_bad_value_in_a_list_design_is_one_error_naming_its_key(tmp_path, value, message):
    # a point's value may be a number, bool or string: one line for a bad one, not one per type it is not
    text = (
        'name = "listbad"\nscenarios = ["paper:VS"]\nduration_s = 0.05\n[design]\nkind = "list"\n'
        f"points = [{{T_ref_kPa = {value}}}, {{T_ref_kPa = 9.2}}]\n"
        '[[design.variables]]\nname = "T_ref_kPa"\nkey = "cell.parameters.T_ref"\n'
    )
    f = _study(tmp_path, text=text)
    with pytest.raises(ScenarioError) as info:
        run_study(f, tmp_path / "out")
    assert info.value.problems == [f"{f}: design.points[0].T_ref_kPa: {message}"]
    assert not (tmp_path / "out").exists()


def test_a_path_in_a_study_files_set_is_the_files_whatever_the_working_folder(tmp_path, monkeypatch, land_fmus):
    # issue 36: studies/turning_runtime_pacing.toml ran only from the checkout root (its set's class path was
    # taken from the working folder) and the error blamed design.variables[0]
    from biobot_cosim.paths import CHECKOUT_DIR
    from biobot_cosim.studies.plan import check_study
    from biobot_cosim.studies.study_file import load_study

    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "ctl.py").write_text((CHECKOUT_DIR / "examples/controllers/silence_weak_arm.py").read_text())
    (folder / "s.toml").write_text(
        'name = "relpath"\nscenarios = ["paper:VG"]\nduration_s = 0.1\n'
        "set = ['controller.law=\"python\"', 'controller.python=\"ctl.py:SilenceWeakArm\"']\n"
        '[design]\nkind = "grid"\n[[design.variables]]\nname = "T"\nkey = "cell.parameters.T_ref"\n'
        "values = [20.0]\n"
    )
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    bases = check_study(load_study(folder / "s.toml"))
    (sc,) = bases.scenarios.values()
    assert sc.settings.controller.python == f"{(folder / 'ctl.py').resolve()}:SilenceWeakArm"


def test_a_study_sets_paths_are_resolved_by_the_scenario_files_rule_in_a_table_too(tmp_path):
    from biobot_cosim.cosim.overrides import override_with_paths_from

    folder = tmp_path.resolve()
    assert override_with_paths_from('controller={python="c.py:C"}', folder) == (
        f'controller={{python = "{folder / "c.py"}:C"}}'
    )
    assert override_with_paths_from('cell.fmu="builtin:HillTwitch"', folder) == 'cell.fmu="builtin:HillTwitch"'
    assert override_with_paths_from("robot.E_Pa=5e4", folder) == "robot.E_Pa=5e4"  # no path: as it is
