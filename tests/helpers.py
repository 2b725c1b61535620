"""Helpers the tests share (not fixtures): code run in a child process."""

from __future__ import annotations

from biobot_cosim.system.isolation import in_child_process  # noqa: F401 - the tests' import of it

# in_child_process: for code that loads FMUs made by pythonfmu or pythonfmu3 together with libcosim, or
# that may crash for other reasons: the child leaves with os._exit and a crash stays out of the test
# session (the runtime's own exit fault is fixed: biobot_cosim/fmi/runtime_exit.py)


def _terminal_signals() -> None:
    """SIGINT and SIGQUIT at their defaults, as in a terminal's foreground. A shell's background job (CI may
    run as one) ignores both, and a child inherits an ignored signal: the command would never see the
    Ctrl-C (SigIgn 0x...1007 in /proc/<pid>/status)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGQUIT, signal.SIG_DFL)


def start_for_ctrl_c(cmd: list[str]):
    """``cmd`` started as a test that stops it with Ctrl-C needs: a process group of its own (``os.killpg``
    reaches it and its children), the signals a terminal's foreground has, its output piped as text."""
    import subprocess

    return subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=_terminal_signals,
    )


GRID_STUDY = """
name = "{name}"
scenarios = {scenarios}
duration_s = {duration_s!r}
plots = ["speed_um_s"]
{extra}
[design]
kind = "grid"

[[design.variables]]
name = "T_ref_kPa"
key = "cell.parameters.T_ref"
values = {values}
"""


def grid_study_text(name: str, values: str, scenarios: str = '["paper:VS"]', duration_s: float = 0.6, extra: str = ""):
    """A one-variable grid study over T_ref (the study tests' shared file; ``values`` and ``scenarios`` in TOML)."""
    return GRID_STUDY.format(name=name, values=values, scenarios=scenarios, duration_s=duration_s, extra=extra)


def assert_a_bad_controller_ends_the_run(tmp_path, class_code: str, message: str, controller: str, duration_s: float):
    """Run paper VS with the class in ``class_code`` (bad.py:Bad, from t_enable 1 s, ``controller``: more
    [controller] lines) into tmp_path/out and check what a bad controller must give: the run ends in one
    line that names the controller, the time and ``message``; the rows to t = 0.99 s are kept; metadata.json
    says incomplete with that line."""
    import json

    import pytest

    import biobot_cosim as bc
    from biobot_cosim.paths import PAPER_SCENARIOS

    (tmp_path / "bad.py").write_text(class_code)
    (tmp_path / "bad.toml").write_text(
        f'extends = "{PAPER_SCENARIOS["VS"].as_posix()}"\nname = "bad"\n[simulation]\nduration_s = {duration_s!r}\n'
        f'[controller]\nlaw = "python"\npython = "bad.py:Bad"\nt_enable_s = 1.0\n{controller}'
    )
    with pytest.warns(UserWarning, match="the result is partial: its metrics cover the 0.998 s"):  # said, as well
        r = bc.run(tmp_path / "bad.toml", output=tmp_path / "out")
    assert (
        not r.complete
        and message in r.message
        and "controller bad.py:Bad" in r.message.replace(str(tmp_path) + "/", "")
    )
    assert "t = 1 s" in r.message and "\n" not in r.message
    # the rows up to the failure (at the communication point t = 1 s, before its row) are kept
    assert len(r.timeseries) == 100 and r.timeseries.index[-1] == pytest.approx(0.99)
    meta = json.loads((tmp_path / "out" / "metadata.json").read_text())
    assert meta["status"] == "incomplete" and message in meta["message"]


def controller_scenario(tmp_path, code: str, base, lines: str = "", stem: str = "c", cls: str = "C", head: str = ""):
    """``stem``.py holding ``code`` and ``stem``.toml extending ``base`` (a scenario file) with its class ``cls``
    as the controller; ``head``: top-level lines (name, [simulation] ...) before it, ``lines``: more
    [controller] lines (and tables after them). Returns the scenario's path."""
    (tmp_path / f"{stem}.py").write_text(code)
    path = tmp_path / f"{stem}.toml"
    path.write_text(
        f'extends = "{base.as_posix()}"\n{head}[controller]\nlaw = "python"\npython = "{stem}.py:{cls}"\n{lines}'
    )
    return path
