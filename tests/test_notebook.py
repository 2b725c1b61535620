"""The example notebook runs (so it cannot rot) and says what it should; Jupyter's interrupt button
stops a run in a kernel and leaves the partial result. Kernels: ipykernel's own ``python3`` spec,
which runs this interpreter (the venv's)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

NOTEBOOK = Path(__file__).resolve().parents[1] / "examples" / "quickstart.ipynb"


@pytest.fixture(scope="module")
def executed(land_fmus, tmp_path_factory):
    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.read(NOTEBOOK, as_version=4)
    cwd = tmp_path_factory.mktemp("notebook")
    t0 = time.perf_counter()
    NotebookClient(nb, timeout=120, kernel_name="python3", resources={"metadata": {"path": str(cwd)}}).execute()
    return nb, time.perf_counter() - t0, cwd


def _outputs(nb, kind: str):
    return [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == kind]


@pytest.mark.slow  # long (a process, a cluster or a build of its own): the slow tier, which CI runs too
def test_the_notebook_runs_in_under_a_minute_and_writes_nothing(executed):
    nb, wall_s, cwd = executed
    assert wall_s < 60, f"the notebook took {wall_s:.0f} s"
    assert not _outputs(nb, "error")
    assert list(cwd.iterdir()) == []  # runs and the study in memory: no folders in the working folder
    figures = [o for o in _outputs(nb, "display_data") if "image/png" in o.data]
    assert len(figures) == 2  # the displacement / joints figure and the study's speed over T_ref


@pytest.mark.slow  # shares the module's expensive fixture with the slow tests above
def test_the_notebook_finds_what_the_paper_and_the_model_say(executed):
    nb = executed[0]
    last = [o for o in _outputs(nb, "stream") if o.name == "stdout"][-1].text
    found = json.loads(last.strip().splitlines()[-1])
    # the steady-state speed over the beat after t = 5 s: the model is calibrated to the paper's 43.73
    # um/s for VS (within 2 % at 60 s; one beat here, so 10 %)
    assert found["vs_speed_um_s"] == pytest.approx(43.73, rel=0.10)
    # ventricular cells drive the robot about four times as fast as atrial ones (the paper: 4.35)
    assert 3.0 < found["vs_speed_um_s"] / found["as_speed_um_s"] < 6.0
    # more active tension, faster: T_ref 12 kPa against the preset's 9.2
    assert found["vs_hot_speed_um_s"] > 1.1 * found["vs_speed_um_s"]
    assert found["study_T_ref"] == [6.0, 8.0, 10.0, 12.0] and found["study_complete"] == 4
    speeds = found["study_speed_um_s"]
    assert all(a < b for a, b in zip(speeds, speeds[1:], strict=False)), speeds


@pytest.mark.slow  # a kernel of its own (about 2 s): the slow tier, which CI runs too
def test_jupyters_interrupt_stops_a_run_and_keeps_the_partial_result(land_fmus, tmp_path):
    from jupyter_client.manager import start_new_kernel

    km, kc = start_new_kernel(kernel_name="python3", cwd=str(tmp_path))
    try:
        kc.execute_interactive("import biobot_cosim as bc; bc.load_scenario('paper:VS')", timeout=60)
        started = tmp_path / "started"  # the run touches it past t = 0.5 s: then it is surely running
        msg_id = kc.execute(
            "import pathlib; started = pathlib.Path('started')\n"
            "r = bc.run('paper:VS', duration_s=300.0, progress=lambda t, d: t > 0.5 and started.touch())"
        )
        deadline = time.monotonic() + 60
        while not started.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert started.exists(), "the run did not start within 60 s"
        km.interrupt_kernel()  # what the stop button does: SIGINT to the kernel
        reply = kc.get_shell_msg(timeout=60)
        while reply["parent_header"].get("msg_id") != msg_id:
            reply = kc.get_shell_msg(timeout=60)
        assert reply["content"]["status"] == "ok"  # run() returned: no KeyboardInterrupt traceback
        out = []
        kc.execute_interactive(
            "print(r.complete, r.interrupted, r.t_end_s, r.timeseries.index[-1], repr(r.message))",
            timeout=60,
            output_hook=lambda m: out.append(m["content"].get("text", "")) if m["msg_type"] == "stream" else None,
        )
        complete, interrupted, t_end, t_last, message = "".join(out).split(" ", 4)
        assert (complete, interrupted) == ("False", "True")
        assert 0.5 < float(t_end) < 300.0 and float(t_last) == pytest.approx(float(t_end))
        assert message.startswith("'interrupted at t = ")
    finally:
        kc.stop_channels()
        km.shutdown_kernel(now=True)
