"""Design studies on Dask: the designs, the table that survives, resuming, failures, the report, and a
study through a separately started scheduler and worker."""

import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import grid_study_text, start_for_ctrl_c

from biobot_cosim.errors import OutputError, ScenarioError
from biobot_cosim.studies.designs import design_points
from biobot_cosim.studies.report import sobol_indices, write_study_report
from biobot_cosim.studies.study import run_study
from biobot_cosim.studies.study_file import load_study


def _study(tmp_path, name="smoke", values="[4.0, 9.2, 14.0]", text=None) -> Path:
    f = tmp_path / f"{name}.toml"
    f.write_text(text or grid_study_text(name, values))
    return f


def test_a_grid_study_records_a_row_per_point_and_a_rerun_runs_nothing(land_fmus, tmp_path, client):
    f = _study(tmp_path)
    out = tmp_path / "out"
    summary = run_study(f, out, client=client)
    assert (summary.runs, summary.complete, summary.failed, summary.reused) == (3, 3, 0, 0)
    table = pd.read_parquet(out / "results.parquet").sort_values("point")
    assert list(table["var.T_ref_kPa"]) == [4.0, 9.2, 14.0]
    assert set(table.status) == {"complete"} and table.worker.notna().all()
    # the parameter reached the cell model: more tension, a faster crawl (0.6 s: the first stroke)
    speeds = table["metric.speed_um_s"].to_numpy()
    assert np.all(np.diff(speeds) > 0)
    journal = (out / "points.jsonl").read_text().splitlines()
    again = run_study(f, out, client=client)
    assert again.reused == 3 and again.complete == 3
    assert (out / "points.jsonl").read_text().splitlines() == journal  # nothing ran


def test_a_failing_point_is_recorded_and_the_others_finish(land_fmus, tmp_path, client):
    # T_ref = 3000 kPa is a valid parameter, but 300 times the paper's tension flips the robot at once
    f = _study(tmp_path, "failing", "[3000.0, 9.2]")
    summary = run_study(f, tmp_path / "out", client=client)
    table = pd.read_parquet(tmp_path / "out" / "results.parquet").set_index("var.T_ref_kPa")
    assert summary.failed == 1 and summary.complete == 1
    assert table.loc[3000.0, "status"] == "failed" and "mechanics" in table.loc[3000.0, "message"]
    assert table.loc[9.2, "status"] == "complete"


def test_a_point_its_fmu_refuses_is_reported_before_anything_runs(land_fmus, tmp_path):
    # T_ref = -1 passes the scenario schema (a number); the FMU's own check refuses it, at planning
    # (the first value of the variable is checked once, before the points: named as the study's key)
    with pytest.raises(
        ScenarioError, match=r"refused.toml: design.variables\[0\] \(T_ref_kPa\) = -1.0 on paper:VS: .*T_ref = -1"
    ):
        run_study(_study(tmp_path, "refused", "[-1.0, 9.2]"), tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_an_invalid_point_is_reported_before_anything_runs(tmp_path):
    text = grid_study_text("invalid", "[1]").replace(
        'name = "T_ref_kPa"\nkey = "cell.parameters.T_ref"\nvalues = [1]',
        'name = "dt_s"\nkey = "simulation.dt_comm_s"\nvalues = [2e-3, 3e-3]',
    )
    with pytest.raises(ScenarioError) as info:
        run_study(_study(tmp_path, "invalid", text=text), tmp_path / "out")
    assert "point 1 {'dt_s': 0.003}" in str(info.value) and "is not a whole multiple" in str(info.value)
    assert "point 0" not in str(info.value)
    assert not (tmp_path / "out").exists()  # nothing was started


def test_a_study_file_lists_every_problem(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text(
        'name = "bad"\nscenarios = ["paper:XS"]\ncolour = 1\n[design]\nkind = "lhs"\n'
        '[[design.variables]]\nname = "a"\nkey = "controller.k_p"\n'
    )
    with pytest.raises(ScenarioError) as info:
        load_study(f)
    text = str(info.value)
    assert "colour: unknown key" in text and "a lhs design needs a range" in text


def test_another_studys_folder_is_refused(land_fmus, tmp_path, client):
    run_study(_study(tmp_path, "first", "[9.2]"), tmp_path / "out", client=client)
    with pytest.raises(OutputError, match="holds the results of study 'first'"):
        run_study(_study(tmp_path, "second", "[9.2]"), tmp_path / "out", client=client)


def test_lhs_points_fill_their_strata(tmp_path):
    text = (
        'name = "l"\nscenarios = ["paper:VS"]\n[design]\nkind = "lhs"\nsamples = 10\nseed = 3\n'
        '[[design.variables]]\nname = "k"\nkey = "controller.k_p"\nrange = [1.0, 3.0]\n'
        '[[design.variables]]\nname = "v"\nkey = "friction.v_reg_m_s"\nrange = [1e-5, 1e-3]\nlog = true\n'
    )
    points = design_points(load_study(_study(tmp_path, "l", text=text)).design)
    # a Latin hypercube: one point in each tenth of each range (in log for v)
    assert sorted(np.floor((points.k - 1.0) / 0.2).astype(int)) == list(range(10))
    assert sorted(np.floor((np.log10(points.v) + 5) / 0.2).astype(int)) == list(range(10))


def test_sobol_indices_of_a_known_function(tmp_path):
    # y = 4 a + b: the variance is 16 var(a) + var(b) with a, b uniform on [0, 1]: S1(a) = 16/17
    text = (
        'name = "s"\nscenarios = ["paper:VS"]\n[design]\nkind = "sobol"\nbase_samples = 512\n'
        '[[design.variables]]\nname = "a"\nkey = "controller.k_p"\nrange = [0.0, 1.0]\n'
        '[[design.variables]]\nname = "b"\nkey = "controller.deadband"\nrange = [0.0, 1.0]\n'
    )
    study = load_study(_study(tmp_path, "s", text=text))
    points = design_points(study.design)
    assert len(points) == 512 * (2 + 2)
    frame = points.assign(scenario="VS", **{"metric.y": 4 * points.a + points.b})
    idx = sobol_indices(frame, study, "y").set_index("variable")
    assert idx.loc["a", "S1"] == pytest.approx(16 / 17, abs=0.05)
    assert idx.loc["b", "ST"] == pytest.approx(1 / 17, abs=0.05)


def test_the_report_draws_the_response_curve(land_fmus, tmp_path, client):
    out = tmp_path / "out"
    run_study(_study(tmp_path), out, client=client)
    written = write_study_report(out)
    assert (out / "report" / "speed_um_s_vs_T_ref_kPa.png").stat().st_size > 10_000
    assert "| 2 | VS | 14 |" in (out / "report" / "summary.md").read_text()
    assert written[0].name == "summary.md"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow  # long (a process, a cluster or a build of its own): the slow tier, which CI runs too
def test_a_study_runs_on_a_separately_started_scheduler_and_worker(land_fmus, tmp_path):
    dask = str(Path(sys.executable).parent / "dask")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [
        subprocess.Popen(
            [dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    ]
    try:
        time.sleep(1.0)
        procs.append(
            subprocess.Popen(
                [
                    dask,
                    "worker",
                    address,
                    "--name",
                    "study-test-worker",
                    "--nworkers",
                    "1",
                    "--nthreads",
                    "1",
                    "--no-dashboard",
                    "--host",
                    "127.0.0.1",
                ],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        )
        from distributed import Client

        with Client(address, timeout="30s") as c:
            c.wait_for_workers(1, timeout=60)
        from biobot_cosim.cli import main

        code = main(
            ["study", str(_study(tmp_path, "remote", "[9.2]")), "-o", str(tmp_path / "out"), "--scheduler", address]
        )
        assert code == 0
        table = pd.read_parquet(tmp_path / "out" / "results.parquet")
        assert list(table.worker) == ["study-test-worker"] and list(table.status) == ["complete"]
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            p.wait(timeout=30)


def test_the_journal_keeps_what_finished_when_the_table_was_not_written(land_fmus, tmp_path, client):
    # a crash between two rewrites of results.parquet: the journal has every finished run, and the
    # next start rebuilds the table from it without running them again
    out = tmp_path / "out"
    run_study(_study(tmp_path), out, client=client)
    (out / "results.parquet").unlink()
    lines = [json.loads(x) for x in (out / "points.jsonl").read_text().splitlines()]
    assert len(lines) == 3
    again = run_study(_study(tmp_path), out, client=client)
    assert again.reused == 3 and len(pd.read_parquet(out / "results.parquet")) == 3


@pytest.mark.slow  # long (a process, a cluster or a build of its own): the slow tier, which CI runs too
def test_ctrl_c_keeps_what_finished_and_a_rerun_resumes(land_fmus, tmp_path, client):
    # SIGINT to the whole process group, as Ctrl-C in a terminal: the finished runs stay in the table,
    # the command says how to resume and exits 130; the rerun runs only the rest
    import os
    import signal

    f = _study(tmp_path, "interrupted", "[4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0, 12.0, 13.0]")
    f.write_text(f.read_text().replace("duration_s = 0.6", "duration_s = 5.0"))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "biobot_cosim", "study", str(f), "-o", str(out), "--workers", "1"]
    proc = start_for_ctrl_c(cmd)
    journal = out / "points.jsonl"
    deadline = time.time() + 90
    while time.time() < deadline and not (journal.exists() and len(journal.read_text().splitlines()) >= 2):
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr[-2000:]
    assert "run the same command again to run the rest" in stderr
    # the workers, their nannies and the point processes ignore the group's SIGINT (the study stops them)
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr, stderr[-3000:]
    finished = [json.loads(x) for x in journal.read_text().splitlines()]
    complete = [r for r in finished if r["status"] == "complete"]
    assert 2 <= len(complete) < 10
    summary = run_study(f, out, client=client)
    assert summary.complete == 10 and summary.reused >= len(complete)
