"""The robot as a portable system (issue 19): the mechanics FMU, the SSP package run by libcosim
against the native orchestrator, the whole robot as one FMU, and third-party checks of every FMU
the project builds. Everything that loads a pythonfmu binary through fmpy or libcosimpy runs in a
child process (``system.isolation``): such a binary can abort a process as it unloads."""

from __future__ import annotations

import atexit
import csv
import os
import re
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from biobot_cosim.cli import main
from biobot_cosim.cosim.checks import load_checked
from biobot_cosim.cosim.orchestrator import CoSimulation
from biobot_cosim.errors import FmuError, ScenarioError
from biobot_cosim.fmi import build as fmu_build
from biobot_cosim.fmi.validation import fmpy_problems, fmutool_check, fmutool_check_all, fmutool_command
from biobot_cosim.paths import PAPER_SCENARIOS
from biobot_cosim.system.isolation import in_child_process
from biobot_cosim.system.ssp import export_ssp
from biobot_cosim.system.ssp_check import check_ssp

VS = PAPER_SCENARIOS["VS"]
VG = PAPER_SCENARIOS["VG"]


@pytest.fixture(scope="module")
def mechanics_fmu(land_fmus):
    from biobot_cosim.system.build import build_mechanics_fmus

    return build_mechanics_fmus()[0][2]  # and the FMI 3.0 one where pythonfmu3 is installed


@pytest.fixture(scope="module")
def vs_ssp(mechanics_fmu, tmp_path_factory):
    sc = load_checked(VS, ["simulation.duration_s=0.2"])
    return export_ssp(sc, tmp_path_factory.mktemp("ssp") / "robot.ssp")


def _ssd_text(ssp: Path) -> str:
    with zipfile.ZipFile(ssp) as z:
        return z.read("SystemStructure.ssd").decode()


def _rewrite(ssp: Path, out: Path, drop: str | None = None, edit=None) -> Path:
    """A copy of the package without the file ``drop`` and with the SSD through ``edit``."""
    with zipfile.ZipFile(ssp) as src, zipfile.ZipFile(out, "w") as dst:
        for item in src.infolist():
            if item.filename == drop:
                continue
            data = src.read(item)
            if item.filename == "SystemStructure.ssd" and edit:
                data = edit(data.decode()).encode()
            dst.writestr(item, data)
    return out


# -- the mechanics FMU -----------------------------------------------------------------------------
def _fmpy_mechanics(fmu: str, torques: dict, stop: float) -> dict:
    from fmpy import simulate_fmu

    r = simulate_fmu(fmu, stop_time=stop, step_size=2e-3, output_interval=2e-3, start_values=torques)
    return {n: np.asarray(r[n]) for n in ("rod_x_m", "L_J1_lambda", "gain_L", "heading_rad")}


def test_the_mechanics_fmus_are_the_packages_mechanics(mechanics_fmu):
    from biobot_cosim.cosim.schema import ScenarioSettings
    from biobot_cosim.system.build import mechanics_fmu_path, pythonfmu_missing
    from biobot_cosim.system.mechanics_model import MechanicsModel

    # one joint pushes, the others hold: 50 steps of 2 ms through FMI, and the same model stepped here
    torques = {"L_J1_tau_Nm": 2e-7, "R_J4_tau_Nm": -1e-7}
    fmi2 = in_child_process(_fmpy_mechanics, str(mechanics_fmu), torques, 0.1)
    model = MechanicsModel(ScenarioSettings(), np.full(8, 5e-4), np.ones(8))
    tau = np.zeros(8)
    tau[0], tau[7] = 2e-7, -1e-7
    for k in range(50):
        model.step(k * 2e-3, 2e-3, tau)
    x_end = model.mech.rod_position_m[0]
    # a master that repeats a step (or starts elsewhere) is refused: the mechanics only steps forward
    with pytest.raises(ValueError, match=r"a step from t = 0.098 s, but the mechanics is at t = 0.1 s"):
        model.step(49 * 2e-3, 2e-3, tau)
    model.close()
    assert abs(x_end) > 1e-9  # it moved
    assert fmi2["rod_x_m"][-1] == pytest.approx(x_end, rel=1e-12)
    assert fmi2["gain_L"][-1] == 1.0 and 0.9 < fmi2["L_J1_lambda"][-1] < 1.1
    # a scenario key set as a parameter of its own (as an SSP tool edits it) reaches the mechanics
    slippery = in_child_process(_fmpy_mechanics, str(mechanics_fmu), {**torques, "friction.mu_k_bwd": 0.05}, 0.1)
    settings = ScenarioSettings.model_validate({"friction": {"mu_k_bwd": 0.05}})
    model = MechanicsModel(settings, np.full(8, 5e-4), np.ones(8))
    for k in range(50):
        model.step(k * 2e-3, 2e-3, tau)
    x_slippery = model.mech.rod_position_m[0]
    model.close()
    assert abs(x_slippery - x_end) > 1e-3 * abs(x_end)  # the key matters here
    assert slippery["rod_x_m"][-1] == pytest.approx(x_slippery, rel=1e-12)
    if pythonfmu_missing(3) is None:  # the FMI 3.0 one (pythonfmu3) gives the same numbers
        fmi3 = in_child_process(_fmpy_mechanics, str(mechanics_fmu_path(version=3)), torques, 0.1)
        assert fmi3["rod_x_m"][-1] == pytest.approx(x_end, rel=1e-12)
    # both say what they are (pythonfmu3 once wrote its model description without these)
    from biobot_cosim.fmi.description import load_model_description

    for version in (2, 3):
        if version == 3 and pythonfmu_missing(3) is not None:
            continue
        md = load_model_description(mechanics_fmu_path(version=version))
        assert md.author == "biobot-cosim" and md.description.startswith("biobot-cosim H-robot mechanics")


# -- the SSP package -------------------------------------------------------------------------------
def test_the_package_passes_the_schemas_and_holds_the_whole_system(vs_ssp, tmp_path):
    package = check_ssp(vs_ssp.path, tmp_path)  # raises on a schema or consistency problem
    assert sorted(package.components) == sorted([f"{s}_J{k}" for s in "LR" for k in range(1, 5)] + ["mechanics"])
    # per joint: lambda, dlambda/dt and gain in, torque out
    assert len(package.connections) == 32 == vs_ssp.connections
    assert package.step_s == pytest.approx(2e-3) and package.stop_s == pytest.approx(0.2)
    # the per-joint parameter sets: the phase offset x_i / v_C and the torque sign of each joint
    sc = load_checked(VS)
    ssv = (tmp_path / "resources" / "L_J3.ssv").read_text()
    phase = float(re.search(r'name="phase_offset">\s*<ssv:Real value="([^"]+)"', ssv).group(1))
    assert phase == pytest.approx(sc.cell.joint_x_m[2] / sc.cell.wave_speed_m_s, rel=1e-15)
    assert re.search(r'name="tau_sign">\s*<ssv:Real value="-1.0"', ssv)
    assert 'name="T_ref">' in ssv  # the ventricular preset's parameters travel too


def test_a_package_with_a_missing_resource_is_one_clear_error(vs_ssp, tmp_path, capsys):
    broken = _rewrite(vs_ssp.path, tmp_path / "broken.ssp", drop="resources/LandCardiomyocyte.fmu")
    with pytest.raises(FmuError, match=r"component L_J1: its FMU 'resources/LandCardiomyocyte.fmu' is not in"):
        check_ssp(broken, tmp_path / "x")
    assert main(["check-ssp", str(broken)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "LandCardiomyocyte.fmu" in err[0]


def test_a_key_an_ssp_cannot_express_is_refused_by_name(mechanics_fmu, tmp_path, capsys):
    grid = tmp_path / "o2.csv"
    grid.write_text("1,1\n1,1\n")
    out = tmp_path / "robot.ssp"
    args = ["export-ssp", str(VS), "-o", str(out), "--set", 'environment.kind="grid"', "--set"]
    args += [f'environment.grid_file="{grid}"', "--set", "environment.grid_x_m=[-1, 1]"]
    args += ["--set", "environment.grid_y_m=[-1, 1]"]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "environment.grid_file" in err[0] and err[0].startswith("error: ")
    assert not out.exists() and not list(tmp_path.glob("biobot_ssp_*"))  # nothing half-written
    sc = load_checked(VS, ['cell.fmi_interface="model-exchange"'])
    with pytest.raises(ScenarioError, match="cell.fmi_interface"):
        export_ssp(sc, out)
    # the orchestrator multiplies a torque it makes from T_active by the arm's gain: no SSP connection can
    sc = load_checked(VS, ["cell.torque_from_tension=true"])
    with pytest.raises(ScenarioError, match="cell.torque_from_tension: true cannot be exported"):
        export_ssp(sc, out)
    # the robot FMU would read the grid from this machine's disk: refused as well, before any build
    args[0], args[3] = "export-fmu", str(tmp_path / "robot.fmu")
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "environment.grid_file: a grid O2 field" in err[0]
    assert not (tmp_path / "robot.fmu").exists()


def test_without_the_mechanics_fmu_the_export_says_how_to_build_it(land_fmus, tmp_path):
    sc = load_checked(VS, ["simulation.duration_s=0.2"])
    with pytest.raises(FmuError, match=r"the mechanics FMU is not built .*run `biobot-cosim fmu build`"):
        export_ssp(sc, tmp_path / "robot.ssp", build_dir=tmp_path / "empty")
    assert not (tmp_path / "robot.ssp").exists()


# -- libcosim against the native orchestrator ------------------------------------------------------
def test_libcosim_runs_the_package_as_the_native_jacobi_master_does(mechanics_fmu, tmp_path, capsys):
    # a gradient, steering from 0.1 s and an event half-way: the gains change and the events act
    # inside the mechanics FMU, so the SSP must carry them to agree
    scenario = tmp_path / "steer.toml"
    scenario.write_text(
        f'extends = "{VG}"\nname = "steer"\n[controller]\nt_enable_s = 0.1\n'
        '[[events]]\nt_s = 0.2\nset = "controller.k_p"\nvalue = 30.0\n'
    )
    out = tmp_path / "out"
    assert main(["interop", "--system", str(scenario), "--duration", "0.4", "-o", str(out)]) == 0
    rows = {
        (r["master"], r["quantity"]): float(r["difference"]) for r in csv.DictReader(open(out / "system_steer.csv"))
    }
    lib = {q: v for (m, q), v in rows.items() if m.startswith("libcosim")}
    gs = {q: v for (m, q), v in rows.items() if m.startswith("native Gauss")}
    # the same arithmetic in the same order: rounding only, far inside the 1e-6 asked
    assert lib["rod_end"] < 1e-9 and lib["lambda"] < 1e-9 and lib["tau"] < 1e-9
    # the right arm's gain drops to 0.55, then (the event) to 0.3: the robot turns by 1.8e-4 rad by
    # 0.4 s, and libcosim's heading is the same to far below that
    assert lib["heading_rad"] < 1e-12
    # and the measure sees a real difference of master: Gauss-Seidel is 1e-3 .. 1e-2 away
    assert gs["rod_max"] > 1e-4 and gs["tau"] > 1e-4
    assert (out / "system_steer.png").stat().st_size > 10_000
    printed = capsys.readouterr().out
    assert "libcosim (SSP)" in printed and "BEYOND" not in printed


def test_with_libcosims_clock_the_native_run_is_identical_to_the_bit(mechanics_fmu, tmp_path, monkeypatch):
    # why libcosim and the orchestrator differ at all (1e-14 after 1 s, 2e-9 of the distance after
    # 10 s): libcosim keeps time in integer nanoseconds and hands a cell FMU t_k = ns_k / 1e9 and
    # h = t_k+1 - t_k, each a double that can differ from the orchestrator's k * dt and dt in the last
    # bit; the Ca transient and the cell's integration see that, and the stick-slip contact grows it.
    # The native run with libcosim's clock agrees exactly.
    from biobot_cosim.cosim import coupling
    from biobot_cosim.system.interop import matching_overrides, run_libcosim, run_native

    base = load_checked(VS)
    sc = load_checked(VS, matching_overrides(base, 0.1))
    export = export_ssp(sc, tmp_path / "robot.ssp")
    lib = run_libcosim(tmp_path / "robot.ssp", 2e-3, sc.simulation.n_comm, export)
    exchange = coupling.CellBank.exchange
    ns = 2_000_000

    def on_libcosims_clock(self, t_s, dt_s):
        k = round(t_s / 2e-3)
        return exchange(self, k * ns / 1e9, (k + 1) * ns / 1e9 - k * ns / 1e9)

    plain = run_native(sc)
    monkeypatch.setattr(coupling.CellBank, "exchange", on_libcosims_clock)
    same_clock = run_native(sc)
    assert np.array_equal(same_clock.tau, lib.tau) and np.array_equal(same_clock.rod, lib.rod)
    assert not np.array_equal(plain.tau, lib.tau)  # the plain clock: different in the last bits only
    assert np.abs(plain.tau - lib.tau).max() < 1e-12 * np.abs(lib.tau).max()


def test_a_package_with_fmi3_cells_is_refused_before_libcosim_sees_it(mechanics_fmu, tmp_path, capsys):
    # libcosimpy crashes the process (signal 11) on an FMI 3.0 FMU instead of raising
    scenario = tmp_path / "fmi3.toml"
    scenario.write_text(f'extends = "{VS}"\nname = "fmi3"\n[cell]\nfmu = "builtin:fmi3/LandCardiomyocyte"\n')
    assert main(["interop", "--system", str(scenario), "--duration", "0.1", "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "libcosim imports FMI 2.0 FMUs only" in err[0] and "L_J1 (FMI 3.0)" in err[0]


# -- the whole robot as one FMU --------------------------------------------------------------------
def _fmpy_run(fmu: str, stop: float, start_values: dict) -> dict:
    from fmpy import simulate_fmu

    r = simulate_fmu(fmu, stop_time=stop, step_size=0.01, output_interval=0.01, start_values=start_values)
    return {n: np.asarray(r[n]) for n in r.dtype.names}


def _libcosim_run(fmu: str, n_steps: int) -> list[float]:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_step_size(step_size=int(1e7))  # 10 ms
    i = ex.add_local_slave(CosimLocalSlave(fmu_path=fmu, instance_name="robot"))
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    ref = {v.name.decode(): v.reference for v in ex.slave_variables(i)}
    ex.step(n_steps)
    return obs.last_real_values(i, [ref["rod_x_m"], ref["rod_y_m"], ref["heading_rad"]])


def test_the_robot_fmu_runs_in_fmpy_and_libcosim_as_the_orchestrator_does(land_fmus, tmp_path):
    fmu = tmp_path / "robot.fmu"
    assert main(["export-fmu", str(VS), "-o", str(fmu), "--set", "simulation.duration_s=0.3"]) == 0
    with CoSimulation(load_checked(VS, ["simulation.duration_s=0.3"])) as cs:
        native = cs.run()
    col = {c: i for i, c in enumerate(native.columns)}
    x_end = native.data[-1, col["rod_x_m"]]
    assert x_end > 5e-6  # it moved: the comparison is of something
    r = in_child_process(_fmpy_run, str(fmu), 0.3, {})
    assert r["time"][-1] == pytest.approx(0.3)
    # the orchestrator inside the FMU, stepped 5 communication steps per FMU step: the same run
    assert r["rod_x_m"][-1] == pytest.approx(x_end, rel=1e-12)
    assert r["speed_m_s"][-1] > 0
    lib = in_child_process(_libcosim_run, str(fmu), 30)
    assert lib[0] == pytest.approx(x_end, rel=1e-12)
    # an outer model steers it: with the left arm's gain at 0.3 the arms push unequally and the robot
    # turns (the straight run keeps its heading to rounding)
    steered = in_child_process(_fmpy_run, str(fmu), 0.3, {"gain_L": 0.3})
    assert abs(steered["heading_rad"][-1]) > 1e-4 > abs(r["heading_rad"][-1])


@pytest.mark.slow  # about 50 s: an SSP package in libcosim, a robot FMU built and run in fmpy
def test_the_friction_law_travels_with_the_robot_into_the_ssp_package_and_the_robot_fmu(mechanics_fmu, tmp_path):
    # issue 37: friction.law and friction.eps_m_s are the robot's, so libcosim (the SSP's mechanics FMU)
    # and the robot FMU run the coulomb law, at the scenario's eps, as the native master does
    from biobot_cosim.system.interop import matching_overrides, run_libcosim, run_native

    law = ['friction.law="coulomb"', "friction.eps_m_s=2e-6"]
    sc = load_checked(VS, [*matching_overrides(load_checked(VS), 0.3), *law])
    export = export_ssp(sc, tmp_path / "robot.ssp")
    lib = run_libcosim(tmp_path / "robot.ssp", 2e-3, sc.simulation.n_comm, export)
    native = run_native(sc)
    paper = run_native(load_checked(VS, matching_overrides(load_checked(VS), 0.3)))
    moved = np.abs(native.rod[-1] - native.rod[0]).max()
    assert moved > 5e-6
    # the same law: libcosim's clock alone (1e-14 after 1 s, the test above); the paper's law: 2e-6 m apart
    assert np.abs(lib.rod - native.rod).max() < 1e-9 * moved
    assert np.abs(paper.rod - native.rod).max() > 1e-3 * moved
    fmu = tmp_path / "robot.fmu"
    sets = ["--set", "simulation.duration_s=0.3"] + [a for x in law for a in ("--set", x)]
    assert main(["export-fmu", str(VS), "-o", str(fmu), *sets]) == 0
    with CoSimulation(load_checked(VS, ["simulation.duration_s=0.3", *law])) as cs:
        run = cs.run()
    x_end = run.data[-1, list(run.columns).index("rod_x_m")]
    r = in_child_process(_fmpy_run, str(fmu), 0.3, {})
    assert r["rod_x_m"][-1] == pytest.approx(x_end, rel=1e-12)


def test_a_child_that_would_abort_at_exit_still_answers():
    # a pythonfmu binary unloaded at exit can abort the process (status 134): the child leaves with
    # os._exit, so an abort registered for its exit never runs and the answer arrives
    assert in_child_process(_answer_then_abort_at_exit) == 42


def _answer_then_abort_at_exit():
    atexit.register(os.abort)
    return 42


# -- third-party checks of every FMU the project builds --------------------------------------------
@pytest.fixture(scope="module")
def project_fmus(mechanics_fmu, tmp_path_factory):
    built = sorted(p for v in fmu_build.FMI_VERSIONS for p in (fmu_build.BUILD_DIR / f"fmi{v}").glob("*.fmu"))
    robot = tmp_path_factory.mktemp("robot") / "robot.fmu"
    assert main(["export-fmu", str(VS), "-o", str(robot), "--set", "simulation.duration_s=0.2"]) == 0
    return built + [robot]


@pytest.mark.slow  # long (a process, a cluster or a build of its own): the slow tier, which CI runs too
def test_every_project_fmu_passes_fmpy_validation_and_fmutool(project_fmus):
    names = {p.name for p in project_fmus}
    assert {"LandCardiomyocyte.fmu", "HillTwitch.fmu", "BiobotMechanics.fmu", "robot.fmu"} <= names
    for fmu in project_fmus:
        assert fmpy_problems(fmu) == [], fmu
    if fmutool_command() is None:
        pytest.skip("fmu-manipulation-toolbox is not installed")
    checked = fmutool_check_all(project_fmus)
    assert sorted(checked) == sorted(str(p) for p in project_fmus)
    for fmu, (rc, text) in checked.items():
        assert rc == 0, f"{fmu}: {text[-500:]}"


@pytest.mark.slow  # long (a study, a cluster, a film or a process of its own): the slow tier, which CI runs
def test_the_checks_catch_a_broken_fmu(land_fmus, tmp_path):
    broken = tmp_path / "Broken.fmu"
    shutil.copyfile(land_fmus[2], broken)
    with zipfile.ZipFile(land_fmus[2]) as src, zipfile.ZipFile(broken, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":  # an output that claims a start value
                data = data.replace(
                    b'causality="output" variability="continuous" initial="calculated"',
                    b'causality="output" variability="continuous" initial="exact"',
                    1,
                )
            dst.writestr(item, data)
    assert fmpy_problems(broken) != []
    if fmutool_command() is None:
        pytest.skip("fmu-manipulation-toolbox is not installed")
    assert fmutool_check(broken)[0] != 0
    # the one-process check of many FMUs says what the command says, FMU by FMU
    many = fmutool_check_all([broken, land_fmus[2]])
    assert many[str(broken)][0] == fmutool_check(broken)[0] and many[str(land_fmus[2])][0] == 0


def test_the_exports_take_a_packaged_name_as_run_does(mechanics_fmu, tmp_path, capsys):
    # `run paper:VS` works, so `export-ssp paper:VS` must too (not "cannot read the scenario file")
    out = tmp_path / "robot.ssp"
    assert main(["export-ssp", "paper:VS", "-o", str(out)]) == 0
    assert out.is_file() and main(["check-ssp", str(out)]) == 0
    assert main(["export-ssp", "paper:XX", "-o", str(tmp_path / "x.ssp")]) == 2
    assert "paper:XX" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (  # a connection to a variable its FMU does not have
            lambda t: t.replace('endElement="L_J2" endConnector="gain"', 'endElement="L_J2" endConnector="gainX"', 1),
            r"mechanics.gain_L -> L_J2.gainX: component L_J2 .* has no variable 'gainX'",
        ),
        (  # an element SSP 1.0's schema does not know (the schema is compiled once per process)
            lambda t: t.replace("<ssd:Connections>", "<ssd:Bogus/><ssd:Connections>", 1),
            r"broken.ssp: SystemStructure.ssd: not a valid SSP file: failed validating",
        ),
        (
            lambda t: t.replace(
                '<ssd:Connector name="lambda" kind="input">', '<ssd:Connector name="lambda" kind="output">', 1
            ),
            r"component L_J1: connector 'lambda' is declared output, but the FMU's variable is an input",
        ),
        (
            lambda t: t.replace(
                '<ssd:Connector name="gain" kind="input">', '<ssd:Connector name="gainX" kind="input">', 1
            ),
            r"component L_J1: connector 'gainX' is no variable of resources/LandCardiomyocyte.fmu",
        ),
        (
            lambda t: t.replace(
                '<ssd:Connector name="lambda" kind="input">\n            <ssc:Real/>',
                '<ssd:Connector name="lambda" kind="input">\n            <ssc:Integer/>',
                1,
            ),
            r"connector 'lambda' is declared Integer, but the FMU's variable is Real",
        ),
        (
            lambda t: t.replace(
                'endElement="L_J1" endConnector="lambda"/>',
                'endElement="L_J1" endConnector="lambda"/>\n      <ssd:Connection startElement="mechanics" '
                'startConnector="L_J2_lambda" endElement="L_J1" endConnector="lambda"/>',
                1,
            ),
            r"mechanics.L_J2_lambda -> L_J1.lambda both feed L_J1.lambda",
        ),
        (
            lambda t: t.replace('source="resources/LandCardiomyocyte.fmu"', 'source="../../etc/passwd"', 1),
            r"component L_J1: its FMU '../../etc/passwd' is outside the package",
        ),
        (
            lambda t: t.replace('<ssd:Component name="L_J2"', '<ssd:Component name="L_J1"', 1),
            r"two components are named 'L_J1'",
        ),
    ],
)
def test_a_broken_package_is_refused_naming_what_is_wrong(vs_ssp, tmp_path, edit, message):
    # a connection or element the schema or the FMUs contradict; and what the schemas allow but the FMUs
    # contradict: declared connectors, two feeds of one input, a resource outside the package, two
    # components of one name (a probe found each of these passed check-ssp)
    broken = _rewrite(vs_ssp.path, tmp_path / "broken.ssp", edit=edit)
    with pytest.raises(FmuError, match=message):
        check_ssp(broken, tmp_path / "x")
