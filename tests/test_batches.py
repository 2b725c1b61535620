"""Batches and result folders: interrupts, locks, duplicate and unsafe names, killed and crashed runs,
a full disk, and what the commands print."""

import errno
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import start_for_ctrl_c

from biobot_cosim.cli import main
from biobot_cosim.cosim import scenario
from biobot_cosim.cosim.orchestrator import CoSimulation
from biobot_cosim.paths import PAPER_SCENARIOS
from biobot_cosim.results import store
from biobot_cosim.results.report import write_report

CLI = [sys.executable, "-m", "biobot_cosim"]


def _start_batch(out: Path, names=("VS", "AS", "AG"), duration_s: float = 600.0) -> subprocess.Popen:
    cmd = [
        *CLI,
        "run",
        *(str(PAPER_SCENARIOS[n]) for n in names),
        "--jobs",
        "2",
        "-o",
        str(out),
        "--set",
        f"simulation.duration_s={duration_s}",
    ]
    return start_for_ctrl_c(cmd)


def _wait_running(out: Path, names, timeout_s=60.0) -> None:
    """Until each named run has started writing (its metadata says running, its CSV has rows)."""
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        if all(
            (out / n / "timeseries.csv").exists() and (out / n / "timeseries.csv").stat().st_size > 30_000
            for n in names
        ):
            return
        time.sleep(0.1)
    raise AssertionError(f"{names} did not start within {timeout_s} s")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupted_batch_saves_the_running_scenarios_and_starts_no_more(land_fmus, tmp_path, sig):
    # the signal to the whole process group, as Ctrl-C in a terminal (or a job scheduler's SIGTERM)
    out = tmp_path / "batch"
    proc = _start_batch(out)
    _wait_running(out, ("VS", "AS"))
    t0 = time.time()
    os.killpg(proc.pid, sig)
    stdout, stderr = proc.communicate(timeout=60)
    assert time.time() - t0 < 10  # within seconds
    assert proc.returncode == 130
    assert "Traceback" not in stderr and "BrokenProcessPool" not in stderr, stderr[-3000:]
    assert stderr.count("interrupted:") == 1
    for name in ("VS", "AS"):
        meta = json.loads((out / name / "metadata.json").read_text())
        assert meta["complete"] is False and "stopped by signal" in meta["message"]
        assert 0 < meta["t_end_s"] < 600
    assert "AG: not started" in stdout and not (out / "AG").exists()


@pytest.mark.slow  # long (a study, a cluster, a film or a process of its own): the slow tier, which CI runs
def test_a_second_writer_of_a_folder_is_refused_with_the_holder(land_fmus, tmp_path):
    out = tmp_path / "shared"
    proc = _start_batch(out, names=("VS",))
    try:
        _wait_running(out, ("VS",))
        result = subprocess.run(
            [
                *CLI,
                "run",
                str(PAPER_SCENARIOS["VS"]),
                "-o",
                str(out),
                "--overwrite",
                "--set",
                "simulation.duration_s=1",
            ],
            capture_output=True,
            text=True,
        )
        assert result.returncode == 2
        assert "output folder is in use by a running run (pid" in result.stderr
        assert "biobot-cosim run" in result.stderr  # the holder says what it is
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.communicate(timeout=60)
    meta = json.loads((out / "VS" / "metadata.json").read_text())
    assert "stopped by signal" in meta["message"]  # the first writer's results are its own


def test_two_scenarios_of_one_name_in_a_batch_start_nothing(land_fmus, tmp_path, capsys):
    other = tmp_path / "copy.toml"
    other.write_text(f'extends = "{PAPER_SCENARIOS["AS"].as_posix()}"\nname = "VS"\n')
    code = main(["run", str(PAPER_SCENARIOS["VS"]), str(other), "-o", str(tmp_path / "o")])
    assert code == 2
    assert "the same name 'VS'" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "name, why",
    [
        ('"../escaped"', "is not a usable folder name"),
        ('""', "is not a usable folder name"),
        ("2024", "expected a string"),
    ],
)
def test_a_name_that_is_no_folder_name_is_refused(tmp_path, name, why):
    f = tmp_path / "s.toml"
    f.write_text(f"name = {name}\n")
    with pytest.raises(scenario.ScenarioError) as info:
        scenario.load(f)
    assert f"{f}: name" in str(info.value) and why in str(info.value)


@pytest.mark.slow  # a process killed (about 1.5 s): the slow tier, which CI runs too
def test_a_killed_run_is_known_as_such_by_report_and_rerun(land_fmus, tmp_path, capsys):
    out = tmp_path / "k"
    proc = _start_batch(out, names=("VS",))
    _wait_running(out, ("VS",))
    os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=30)
    assert store.folder_state(out / "VS") == "killed"
    code = main(["run", str(PAPER_SCENARIOS["VS"]), "-o", str(out), "--set", "simulation.duration_s=0.5"])
    assert code == 2 and "a run that was killed before it finished; use --overwrite" in capsys.readouterr().err
    written = write_report([out / "VS"], tmp_path / "report")
    assert "VS: killed before it finished" in written[0].read_text()
    assert (
        main(["run", str(PAPER_SCENARIOS["VS"]), "-o", str(out), "--overwrite", "--set", "simulation.duration_s=0.5"])
        == 0
    )
    assert store.folder_state(out / "VS") == "complete"


def test_a_full_disk_ends_the_run_with_a_message_and_keeps_what_it_can(land_fmus, tmp_path, monkeypatch):
    real_flush = store.TimeSeriesWriter.flush
    calls = {"n": 0}

    def flush(self):
        calls["n"] += 1
        if calls["n"] > 1:  # the first chunk goes to disk, then the disk is full
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real_flush(self)

    monkeypatch.setattr(store.TimeSeriesWriter, "flush", flush)
    sc = scenario.load(PAPER_SCENARIOS["VS"], ["simulation.duration_s=12"])
    with CoSimulation(sc, tmp_path / "VS") as cs:
        result = cs.run()
    assert not result.complete and "No space left on device" in result.message
    meta = json.loads((tmp_path / "VS" / "metadata.json").read_text())
    assert meta["complete"] is False and "No space left on device" in meta["message"]
    assert len((tmp_path / "VS" / "timeseries.csv").read_text().splitlines()) == 501  # the first chunk


@pytest.mark.slow  # long (a study, a cluster, a film or a process of its own): the slow tier, which CI runs
def test_report_keeps_runs_of_one_name_marks_incomplete_and_metadata_less_runs(land_fmus, tmp_path):
    for folder, sets in (("a", ["simulation.duration_s=3"]), ("b", ["simulation.duration_s=2"])):
        sc = scenario.load(PAPER_SCENARIOS["VS"], sets)
        with CoSimulation(sc, tmp_path / folder / "VS") as cs:
            if folder == "b":
                cs.progress = lambda k, n: setattr(cs, "stop_requested", k * cs.dt_comm >= 1.0)
            cs.run()
    bare = tmp_path / "c" / "VS"
    bare.mkdir(parents=True)
    (bare / "timeseries.csv").write_text((tmp_path / "a" / "VS" / "timeseries.csv").read_text())
    written = write_report([tmp_path / "a" / "VS", tmp_path / "b" / "VS", bare], tmp_path / "report")
    text = written[0].read_text()
    assert "| VS (a/VS) | VS (b/VS) | VS (c/VS) |" in text  # both VS kept, and the bare one
    assert "VS (b/VS): incomplete: stopped by signal" in text
    assert "VS (c/VS): no metadata" in text
    assert "3 s run (the paper's are 60 s)" in text and "t = 0-3 s" in text  # the compared window


def test_metrics_json_is_strict_and_says_why_a_value_is_missing(land_fmus, tmp_path):
    # a 1 s run has no whole cycle after 5 s: its stride statistics are null, with the reason
    sc = scenario.load(PAPER_SCENARIOS["VS"], ["simulation.duration_s=1"])
    with CoSimulation(sc, tmp_path / "VS") as cs:
        cs.run()
    text = (tmp_path / "VS" / "metrics.json").read_text()
    metrics = json.loads(text, parse_constant=lambda c: pytest.fail(f"{c} in metrics.json"))
    assert metrics["stride_cov_percent"] is None
    assert metrics["null_because"]["stride_cov_percent"] == "fewer than two strides after metrics_t_start_s"


def test_a_run_leaves_no_temporary_fmu_folders(land_fmus, tmp_path, monkeypatch):
    # the instances' folders go to a temporary folder of this test's own (tests run in parallel)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    before = set(Path(tempfile.gettempdir()).glob("biobot-fmu-*"))
    sc = scenario.load(PAPER_SCENARIOS["VS"], ["simulation.duration_s=0.2"])
    with CoSimulation(sc) as cs:
        cs.run()
    with pytest.raises(scenario.ScenarioError):  # one that fails while opening
        CoSimulation(scenario.load(PAPER_SCENARIOS["VS"], ['cell.fmu="/nowhere/x.fmu"']))
    assert set(Path(tempfile.gettempdir()).glob("biobot-fmu-*")) == before
    # the eight joints of a run share one extracted FMU folder while they are open
    with CoSimulation(sc) as cs:
        assert len({i._unzip_dir for i in cs.instances}) == 1 and len(cs.instances) == 8
        assert len(set(Path(tmp_path).glob("biobot-fmu-*"))) == 1
    assert set(Path(tempfile.gettempdir()).glob("biobot-fmu-*")) == before
    # a study's plan opens one instance after another: inside keep_extracted they share one folder
    from biobot_cosim.fmi.instance import FmuInstance, keep_extracted

    with keep_extracted():
        folders = []
        for _ in range(3):
            with FmuInstance(land_fmus[2], "plan") as inst:
                folders.append(inst._unzip_dir)
        assert len(set(folders)) == 1 and Path(folders[0]).is_dir()
    assert set(Path(tempfile.gettempdir()).glob("biobot-fmu-*")) == before  # gone when the block ends


def test_commands_print_no_banners_and_few_progress_lines_into_a_log(land_fmus, tmp_path):
    result = subprocess.run(
        [*CLI, "run", str(PAPER_SCENARIOS["VS"]), "-o", str(tmp_path), "--set", "simulation.duration_s=30"],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0
    for banner in ("argv[0]=", "pybullet build time"):
        assert banner not in result.stdout + result.stderr
    # not a terminal: a line every 10 simulated seconds at most (and one after the first second)
    assert len(result.stderr.splitlines()) <= 4, result.stderr
    assert result.stdout.startswith("VS: complete")


def test_check_and_run_exit_codes(land_fmus, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[simulation]\nduration_s = -1\n")
    assert main(["check", str(bad)]) == 2  # bad input
    assert main(["check", str(PAPER_SCENARIOS["VS"])]) == 0
    diverging = ["simulation.duration_s=1", "cell.parameters.T_ref=3000.0"]  # a run that stops early
    assert (
        main(
            ["run", str(PAPER_SCENARIOS["VS"]), "-o", str(tmp_path / "o"), *sum((["--set", s] for s in diverging), [])]
        )
        == 1
    )
    assert json.loads((tmp_path / "o" / "VS" / "metadata.json").read_text())["complete"] is False
    assert np.isfinite(1.0)


def test_run_gui_says_why_it_cannot_open_a_window(land_fmus, tmp_path, monkeypatch, capsys):
    from biobot_cosim.cli import main

    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.delenv("DISPLAY", raising=False)
    assert main(["run", str(PAPER_SCENARIOS["VS"]), "-o", str(tmp_path), "--gui"]) == 2
    assert "run --gui: no display here (DISPLAY is not set)" in capsys.readouterr().err
    monkeypatch.setenv("DISPLAY", ":97")  # set, but no X server behind it
    assert main(["run", str(PAPER_SCENARIOS["VS"]), "-o", str(tmp_path), "--gui"]) == 2
    assert "PyBullet cannot open its window on DISPLAY=:97" in capsys.readouterr().err
    assert not (tmp_path / "VS").exists()


def test_report_refuses_folders_that_are_not_runs(tmp_path, capsys):
    from biobot_cosim.cli import main

    (tmp_path / "scenarios").mkdir()
    (tmp_path / "scenarios" / "a.toml").write_text("name = 'a'\n")
    assert main(["report", str(tmp_path / "nothere"), str(tmp_path / "scenarios"), "-o", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path / 'nothere'}: no such folder" in err and "not a run's result folder" in err
