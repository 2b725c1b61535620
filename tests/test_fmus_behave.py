"""The project's Python FMUs behave like any FMU in a user's own fmpy script (issue 28): several instances
and repeated load/free in one process with the same result each time, a plain script that exits 0 (no
status 134), tStart refused with a clear message (never shifted silently), a step within rounding of
zero or of the grid taken, and every output declared without direct feedthrough, so that a master sees
no algebraic loop through the mechanics."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
import zipfile

import pytest

from biobot_cosim.cli import main
from biobot_cosim.paths import PAPER_SCENARIOS

VS = PAPER_SCENARIOS["VS"]


@pytest.fixture(scope="module")
def fmus(land_fmus, tmp_path_factory):
    """{name: path} of the mechanics FMUs (FMI 2.0 and 3.0) and a robot FMU of VS."""
    from biobot_cosim.system.build import build_mechanics_fmus

    built, _ = build_mechanics_fmus()
    robot = tmp_path_factory.mktemp("robot") / "robot.fmu"
    assert main(["export-fmu", str(VS), "-o", str(robot), "--set", "simulation.duration_s=1"]) == 0
    return {"mechanics2": built[2], "mechanics3": built[3], "robot": robot}


def _script(tmp_path, body: str) -> subprocess.CompletedProcess:
    """``body`` as a user's own script, run in a fresh Python process (no child-process isolation)."""
    path = tmp_path / "user_script.py"
    path.write_text(textwrap.dedent(body))
    return subprocess.run([sys.executable, str(path)], capture_output=True, text=True, timeout=300)


def test_three_runs_in_a_loop_give_one_result_and_the_script_exits_0(fmus, tmp_path):
    done = _script(
        tmp_path,
        f"""
        from fmpy import simulate_fmu
        for name, fmu in {dict((k, str(v)) for k, v in fmus.items())!r}.items():
            ends = [simulate_fmu(fmu, stop_time=0.02, step_size=0.002, output_interval=0.002)["rod_x_m"][-1]
                    for _ in range(3)]
            print(name, *(repr(float(e)) for e in ends))
        """,
    )
    # pythonfmu 0.7 released the script module's namespace once per instance: the second instance failed
    # ("module has no attribute 'BiobotRobot'") and a process could abort at exit (134)
    assert done.returncode == 0, done.stderr[-2000:]
    lines = dict(line.split(" ", 1) for line in done.stdout.strip().splitlines())
    assert set(lines) == set(fmus)
    for name, ends in lines.items():
        values = [float(v) for v in ends.split()]
        assert len(values) == 3 and values[0] == values[1] == values[2], name  # the same run, to the bit
        assert abs(values[0]) > 1e-8, name  # it moved: the comparison is of something


def test_a_start_time_other_than_0_is_refused_with_its_reason(fmus, tmp_path):
    done = _script(
        tmp_path,
        f"""
        from fmpy import simulate_fmu
        for name, fmu in {dict((k, str(v)) for k, v in fmus.items())!r}.items():
            try:
                simulate_fmu(fmu, start_time=10.0, stop_time=10.02, step_size=0.002, output_interval=0.002)
                print(name, "ran")
            except Exception as exc:
                print(name, "refused", type(exc).__name__)
        """,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    said = dict(line.split(" ", 1) for line in done.stdout.splitlines() if line.split(" ", 1)[0] in fmus)
    assert said == {n: "refused FMICallException" for n in fmus}  # an FMI status, not a run from t = 0
    for model in ("BiobotMechanics", "BiobotRobot"):  # each says why, on stderr and in its FMI log
        assert f"tStart = 10.0 s: {model} starts at t = 0 s" in done.stderr


def test_a_step_within_rounding_of_zero_or_of_the_grid_is_taken(fmus, tmp_path):
    done = _script(
        tmp_path,
        f"""
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        path = {str(fmus["robot"])!r}
        md = read_model_description(path)
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier="BiobotRobot", instanceName="r")
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        t = 0.0
        for _ in range(10):  # a master's clock that sums its steps, as OMSimulator's does
            fmu.doStep(t, 0.002); t += 0.002
        fmu.doStep(t, 3.3e-13)  # its last step to the stop time: within rounding of zero
        fmu.doStep(t, 0.002 + 4e-16)  # within rounding of the grid
        print(repr(t))
        fmu.terminate(); fmu.freeInstance()
        """,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert float(done.stdout.strip()) != 0.02  # the running sum is off the grid: the case of the test
    from biobot_cosim.cosim.checks import load_checked
    from biobot_cosim.system.mechanics_model import MechanicsModel

    model = MechanicsModel(load_checked(VS).settings, [5e-4] * 8, [1.0] * 8)
    try:
        t = 0.0
        for _ in range(5):
            model.step(t, 0.002, [0.0] * 8)
            t += 0.002
        before = model.mech.rod_position_m.copy()
        model.step(t, 3.3e-13, [0.0] * 8)  # nothing happens
        assert (model.mech.rod_position_m == before).all()
        model.step(t + 6.6e-13, 0.002, [0.0] * 8)  # a clock off k dt by rounding: the same step
        with pytest.raises(ValueError, match="it steps forward only"):
            model.step(t, 0.002, [0.0] * 8)  # a repeated step is still refused
    finally:
        model.close()


@pytest.mark.parametrize("name", ["mechanics2", "mechanics3", "robot"])
def test_every_output_is_declared_without_direct_feedthrough(fmus, name):
    with zipfile.ZipFile(fmus[name]) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    structure = root.find("ModelStructure")
    unknowns = structure.findall("Outputs/Unknown") + structure.findall("Output")
    outputs = [v for v in root.iter() if v.get("causality") == "output"]
    assert len(unknowns) == len(outputs) >= 6
    assert all(u.get("dependencies") == "" for u in unknowns)  # no input acts within the step
    # nor at initialisation (without this list OMSimulator saw a loop of size 32 there)
    refs = {u.get("index") or u.get("valueReference") for u in unknowns}
    initial = structure.findall("InitialUnknowns/Unknown") + structure.findall("InitialUnknown")
    initial_outputs = [u for u in initial if (u.get("index") or u.get("valueReference")) in refs]
    assert len(initial_outputs) == len(outputs) and all(u.get("dependencies") == "" for u in initial_outputs)


def test_an_exception_leaving_a_callback_takes_the_reference_the_runtime_releases_twice():
    """pythonfmu's runtime releases the class, the instance and its log queue once when a callback raises
    and once more when the instance is freed: the guard takes one reference to each as the exception leaves
    (and none when the callback returns, or when an inner callback's exception is caught inside)."""
    from pythonfmu import Fmi2Slave

    from biobot_cosim.system.wrapper_safety import WrapperSafe

    class Refusing(WrapperSafe, Fmi2Slave):
        def setup_experiment(self, start_time, stop_time=None, tolerance=None):
            if start_time:
                raise ValueError("tStart")

        def do_step(self, current_time, step_size):
            try:
                self.setup_experiment(1.0)  # an inner callback's exception, caught inside: no reference
            except ValueError:
                pass
            return True

    slave = Refusing(instance_name="r", resources=None)
    held = (Refusing, slave, slave.log_queue)
    counts = [sys.getrefcount(o) for o in held]
    slave.setup_experiment(0.0)
    assert slave.do_step(0.0, 0.002) is True
    assert [sys.getrefcount(o) for o in held] == counts  # calls that return take nothing
    try:
        slave.setup_experiment(10.0)
        raise AssertionError("tStart = 10 s was taken")
    except ValueError:
        pass  # the traceback (which holds the instance) is gone after this block
    after = [sys.getrefcount(o) for o in held]  # counted as `counts` was (a zip's tuples would add one)
    assert [a - c for a, c in zip(after, counts, strict=True)] == [1, 1, 1]
    for cls in (Refusing,):  # every callback the runtime calls is wrapped, once
        assert cls.get_real._wrapper_safe and cls.setup_experiment.__wrapped__.__name__ == "setup_experiment"


@pytest.mark.parametrize("name", ["mechanics2", "mechanics3", "robot"])
def test_the_projects_fmu_classes_guard_every_callback(name):
    from biobot_cosim.system.wrapper_safety import CALLBACKS

    if name == "mechanics2":
        from biobot_cosim.system.mechanics_fmu import BiobotMechanics as cls
    elif name == "mechanics3":
        from biobot_cosim.system.mechanics_fmu3 import BiobotMechanics as cls
    else:
        from biobot_cosim.system.robot_fmu import BiobotRobot as cls
    present = [n for n in CALLBACKS if hasattr(cls, n)]
    assert len(present) >= 10 and all(getattr(getattr(cls, n), "_wrapper_safe", False) for n in present)
    inner = getattr(cls.do_step, "__wrapped__", None)
    assert inner is not None and not getattr(inner, "_wrapper_safe", False)  # wrapped once, not twice


def _user_script_loading_every_python_fmu(fmus, python_fmu, with_reset: bool) -> str:
    """A user's script: each of the project's Python FMUs refused (tStart = 10 s) and run through fmpy, and a
    pythonfmu3 cell FMU of the user's run by the project's own master; it prints the runtime binaries the
    process has loaded and those whose exit reset is registered. ``with_reset=False``: the registration
    switched off first (the state before the fix, for the control)."""
    off = (
        ""
        if with_reset
        else """
        import biobot_cosim.fmi.instance, biobot_cosim.system.wrapper_safety
        biobot_cosim.fmi.instance.release_runtime_at_exit = lambda d: []
        biobot_cosim.system.wrapper_safety.release_runtime_at_exit = lambda d: []
        """
    )
    return (
        off
        + f"""
        from fmpy import simulate_fmu
        from biobot_cosim.fmi.instance import FmuInstance
        from biobot_cosim.fmi.runtime_exit import RELEASED_AT_EXIT
        for fmu in {[str(fmus[n]) for n in ("mechanics2", "mechanics3", "robot")]!r}:
            try:
                simulate_fmu(fmu, start_time=10.0, stop_time=10.02, step_size=0.002, output_interval=0.002)
            except Exception as exc:
                print("@ refused", type(exc).__name__)
            end = simulate_fmu(fmu, stop_time=0.004, step_size=0.002, output_interval=0.002)["rod_x_m"][-1]
            print("@ ran", end != 0.0)
        with FmuInstance({str(python_fmu)!r}, "cell", outputs=["tau"]) as cell:
            pass
        loaded = set()  # every FMU binary mapped (all of them pythonfmu's here), its folder deleted or not
        for line in open("/proc/self/maps"):
            path = line.split(maxsplit=5)[-1].strip().removesuffix(" (deleted)")
            if "/binaries/" in path and path.endswith(".so"):
                loaded.add(path)
        print("@ runtimes", len(loaded), len(set(RELEASED_AT_EXIT) & loaded))
        """
    )


@pytest.fixture(scope="module")
def python_cell_fmu(python_fmu_builder):
    return python_fmu_builder("PyTwitch")


@pytest.mark.skipif(sys.platform != "linux", reason="the exit handler is registered where dlopen has RTLD_NOLOAD")
def test_every_loaded_pythonfmu_runtime_resets_its_state_before_the_static_destructors(fmus, python_cell_fmu, tmp_path):
    """pythonfmu's runtime resets a static pointer in a destructor function that runs after the pointer's own
    destructor freed it (heap corruption at exit, status 134): every runtime binary the process loaded, from
    our FMUs in a user's fmpy script and from a user's pythonfmu3 FMU in our master, has its reset registered
    to run first, and the script exits 0."""
    done = _script(tmp_path, _user_script_loading_every_python_fmu(fmus, python_cell_fmu, with_reset=True))
    assert done.returncode == 0, done.stderr[-2000:]
    said = [line.split()[1:] for line in done.stdout.splitlines() if line.startswith("@ ")]
    assert said[:6] == [["refused", "FMICallException"], ["ran", "True"]] * 3, said
    # 3 FMUs extracted twice each (simulate_fmu unpacks per call) and the cell FMU: 7 binaries, all registered
    assert said[6] == ["runtimes", "7", "7"], said


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed (apt-get install valgrind)")
def test_under_valgrind_no_pythonfmu_runtime_touches_freed_memory_at_exit(fmus, python_cell_fmu, tmp_path):
    """The memory error itself, seen by valgrind: with the registration switched off (the control), the
    runtime's exit reset reads a freed block ("Invalid read ... finalizePythonInterpreter", the abort that
    failed `make test` at random); with it, no access to freed memory from any pythonfmu binary."""
    reports = {}
    for with_reset in (False, True):
        script = tmp_path / f"user_{with_reset}.py"
        script.write_text(textwrap.dedent(_user_script_loading_every_python_fmu(fmus, python_cell_fmu, with_reset)))
        done = subprocess.run(
            ["valgrind", "--error-limit=no", "--num-callers=12", sys.executable, str(script)],
            capture_output=True,
            text=True,
            timeout=600,
            env={**os.environ, "PYTHONMALLOC": "malloc"},
        )
        reports[with_reset] = [
            b
            for b in re.split(r"==\d+== \n", done.stderr)
            if re.search(r"Invalid (read|write|free)", b) and ("finalizePythonInterpreter" in b or "/binaries/" in b)
        ]
        counts = re.search(r"@ runtimes (\d+) (\d+)", done.stdout)  # valgrind's maps leave deleted files out
        assert counts and int(counts[1]) >= 3, (done.stdout, done.stderr[-2000:])
        assert int(counts[2]) == (int(counts[1]) if with_reset else 0), done.stdout
    assert any("finalizePythonInterpreter" in b for b in reports[False]), "the control found no fault"
    assert reports[True] == [], reports[True][:2]


def test_a_refused_start_leaves_the_instance_alive_until_the_master_frees_it(fmus, tmp_path):
    """The deterministic face of the heap corruption: without the guard, pythonfmu's runtime freed the FMI 2.0
    mechanics instance when it refused tStart = 10 s (0 alive after the refusal), and freed it again at
    fmi2FreeInstance. With it, the instance lives until the master frees it, and is freed then (no leak)."""
    done = _script(
        tmp_path,
        f"""
        import gc, os
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        from fmpy.fmi3 import FMU3Slave

        def alive():
            gc.collect()
            return sum(type(o).__name__ == "BiobotMechanics" for o in gc.get_objects())

        for path in ({str(fmus["mechanics2"])!r}, {str(fmus["mechanics3"])!r}):
            md = read_model_description(path)
            cls = FMU2Slave if md.fmiVersion.startswith("2") else FMU3Slave
            fmu = cls(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="m")
            fmu.instantiate()
            counts = [alive()]
            try:
                if cls is FMU2Slave:
                    fmu.setupExperiment(startTime=10.0)
                else:
                    fmu.enterInitializationMode(startTime=10.0)
                fmu.exitInitializationMode()
                fmu.doStep(10.0, 0.002)
                print("@ ran")
            except Exception as exc:
                counts.append(alive())
                fmu.freeInstance()
                counts.append(alive())
                print("@", md.fmiVersion[0], type(exc).__name__, *counts)
        """,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    said = [line.split()[1:] for line in done.stdout.splitlines() if line.startswith("@ ")]
    assert said == [["2", "FMICallException", "1", "1", "0"], ["3", "FMICallException", "1", "1", "0"]], (
        done.returncode,
        done.stderr[-800:],
    )
