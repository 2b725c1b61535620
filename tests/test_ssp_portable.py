"""An SSP package any SSP 1.0 master runs right without help (issue 28): nothing the run depends on in a
String parameter (the scenario travels in the package's copy of the mechanics FMU), and ``check-ssp``
refusing what a master would choke on or run wrong without a word: a step of 0 or less, a packed
scenario the validator refuses, zip entries outside the package, an input left unconnected, parameter
values outside their FMU's range or refused by it, String parameters, FMI 3.0 components for a master
that takes FMI 2.0 only. Each case passed check-ssp before."""

from __future__ import annotations

import json
import re
import zipfile
from pathlib import Path

import pytest
from helpers import start_for_ctrl_c

from biobot_cosim.cli import main
from biobot_cosim.cosim.checks import load_checked
from biobot_cosim.errors import FmuError
from biobot_cosim.paths import PAPER_SCENARIOS
from biobot_cosim.system.ssp import export_ssp
from biobot_cosim.system.ssp_check import check_ssp

VS = PAPER_SCENARIOS["VS"]


@pytest.fixture(scope="module")
def package(land_fmus, tmp_path_factory):
    from biobot_cosim.system.build import build_mechanics_fmus

    build_mechanics_fmus()
    sc = load_checked(VS, ["simulation.duration_s=0.2", 'controller.gain_source="local"'])
    return sc, export_ssp(sc, tmp_path_factory.mktemp("ssp") / "robot.ssp").path


def _rewrite(ssp: Path, out: Path, edits: dict | None = None, extra: dict | None = None) -> Path:
    """A copy of the package with ``edits`` ({entry: function(bytes) -> bytes}) and ``extra`` entries."""
    with zipfile.ZipFile(ssp) as src, zipfile.ZipFile(out, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if edits and item.filename in edits:
                data = edits[item.filename](data)
            dst.writestr(item, data)
        for name, data in (extra or {}).items():
            dst.writestr(zipfile.ZipInfo(name), data)
    return out


def _inner_fmu_with(scenario_json: str):
    """An edit of the package's mechanics FMU: its packed scenario replaced."""

    def edit(fmu_bytes: bytes) -> bytes:
        import io

        out = io.BytesIO()
        with zipfile.ZipFile(io.BytesIO(fmu_bytes)) as src, zipfile.ZipFile(out, "w") as dst:
            for item in src.infolist():
                data = src.read(item)
                dst.writestr(item, scenario_json.encode() if item.filename == "resources/scenario.json" else data)
        return out.getvalue()

    return edit


def test_the_package_carries_no_string_and_its_mechanics_fmu_the_scenario(package):
    sc, ssp = package
    with zipfile.ZipFile(ssp) as z:
        ssvs = {n: z.read(n).decode() for n in z.namelist() if n.endswith(".ssv")}
        inner = z.read("resources/BiobotMechanics.fmu")
    assert len(ssvs) == 9
    assert not any("<ssv:String" in text for text in ssvs.values())  # OMSimulator would drop each
    import io

    with zipfile.ZipFile(io.BytesIO(inner)) as fmu:
        packed = json.loads(fmu.read("resources/scenario.json"))
    assert packed == sc.settings.model_dump(mode="json")  # every key, the Strings among them
    assert packed["controller"]["law"] == "local"  # a String key that was a String parameter before


@pytest.mark.parametrize(
    ("edits", "extra", "message"),
    [
        (
            {"SystemStructure.ssd": lambda b: re.sub(rb'([sS]tepSize)="0.002"', rb'\1="0.0"', b)},
            None,
            r"the communication step is 0.0 s: it must be > 0",
        ),
        (
            {"SystemStructure.ssd": lambda b: re.sub(rb'([sS]tepSize)="0.002"', rb'\1="-1.0"', b)},
            None,
            r"the communication step is -1.0 s: it must be > 0",
        ),
        (
            {"SystemStructure.ssd": lambda b: b.replace(b'baseStepSize="0.002"', b'baseStepSize="0.001"')},
            None,
            r"the step for libcosim \(FixedStepAlgorithm baseStepSize 0.001\) and for OMSimulator \(FixedStepMaster "
            r"stepSize 0.002\) differ: one package, one step",
        ),
        (
            {"SystemStructure.ssd": lambda b: re.sub(rb'stopTime="[^"]*"', b'stopTime="-60.0"', b)},
            None,
            r"the default experiment stops at -60.0 s, not after its start",
        ),
        (
            {"resources/BiobotMechanics.fmu": _inner_fmu_with("{not json")},
            None,
            r"component mechanics: its scenario is not JSON",
        ),
        (
            {"resources/BiobotMechanics.fmu": _inner_fmu_with('{"simulation": {"duration_s": -60}}')},
            None,
            r"component mechanics: its scenario: simulation.duration_s: value -60 is out of range \(must be > 0\)",
        ),
        (None, {"../evil.txt": b"x"}, r"the entry '../evil.txt' lies outside the package"),
        (None, {"/abs.txt": b"x"}, r"the entry '/abs.txt' lies outside the package"),
        (
            {
                "SystemStructure.ssd": lambda b: re.sub(
                    rb'\s*<ssd:Connection startElement="R_J4" startConnector="tau"[^>]*/>', b"", b
                )
            },
            None,
            r"input mechanics.R_J4_tau_Nm is connected to nothing: the run would hold its start value",
        ),
        (
            {"resources/L_J1.ssv": lambda b: b.replace(b'<ssv:Real value="9.2"/>', b'<ssv:Real value="NaN"/>')},
            None,
            r"resources/L_J1.ssv: T_ref = nan: not a finite number",
        ),
        (
            {"resources/L_J1.ssv": lambda b: b.replace(b'<ssv:Real value="9.2"/>', b'<ssv:Real value="-5"/>')},
            None,
            r"component L_J1: its parameter set is refused by LandCardiomyocyte.fmu: "
            r"invalid parameter T_ref = -5: must be >= 0$",
        ),
        (
            {
                "resources/mechanics.ssv": lambda b: b.replace(
                    b"</ssv:Parameters>",
                    b'<ssv:Parameter name="controller.law"><ssv:String value="difference"/></ssv:Parameter>'
                    b"</ssv:Parameters>",
                )
            },
            None,
            r"mechanics.ssv: controller.law = 'difference': a String parameter: a master may never hand it",
        ),
    ],
)
def test_check_ssp_refuses_what_a_master_would_choke_on(package, tmp_path, edits, extra, message):
    broken = _rewrite(package[1], tmp_path / "broken.ssp", edits, extra)
    with pytest.raises(FmuError, match=message):
        check_ssp(broken, tmp_path / "x")
    assert not (tmp_path / "evil.txt").exists() and not Path("/abs.txt").exists()  # nothing written outside


def test_check_ssp_for_a_master_refuses_fmi_versions_it_cannot_import(land_fmus, package, tmp_path, capsys):
    scenario = tmp_path / "fmi3.toml"
    scenario.write_text(f'extends = "{VS}"\nname = "fmi3"\n[cell]\nfmu = "builtin:fmi3/LandCardiomyocyte"\n')
    ssp = tmp_path / "fmi3.ssp"
    assert main(["export-ssp", str(scenario), "-o", str(ssp)]) == 0
    capsys.readouterr()
    assert main(["check-ssp", str(ssp)]) == 0  # OMSimulator takes FMI 3.0
    assert main(["check-ssp", str(ssp), "--master", "omsimulator"]) == 0
    capsys.readouterr()
    assert main(["check-ssp", str(ssp), "--master", "libcosim"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "LandCardiomyocyte.fmu is FMI 3.0, which libcosim does not import" in err[0]
    assert main(["check-ssp", str(package[1]), "--master", "libcosim"]) == 0  # the FMI 2.0 package is fine
    assert "export it with FMI 2.0 cell FMUs" in err[0]  # the cells' key: the fix it names


def test_an_fmi3_controller_refused_for_libcosim_names_the_controllers_key(land_fmus, tmp_path, capsys):
    # issue 36: the FMI 3.0 controller's refusal advised about cell FMUs
    scenario = tmp_path / "ctl3.toml"
    scenario.write_text(
        f'extends = "{VS}"\nname = "ctl3"\n[controller]\nlaw = "fmu"\nfmu = "builtin:fmi3/DifferenceController"\n'
    )
    ssp = tmp_path / "ctl3.ssp"
    assert main(["export-ssp", str(scenario), "-o", str(ssp)]) == 0
    capsys.readouterr()
    assert main(["check-ssp", str(ssp), "--master", "libcosim"]) == 2
    err = capsys.readouterr().err
    assert "component controller" in err and "set controller.fmu to an FMI 2.0 controller FMU" in err
    assert "cell FMUs" not in err


# -- the package in OMSimulator (skipped where its Python package is not importable) ------------------
def _oms_missing() -> str | None:
    from biobot_cosim.system.interop import omsimulator_missing

    return omsimulator_missing()


def test_interop_names_a_missing_master_before_anything_is_written(land_fmus, tmp_path, capsys, monkeypatch):
    from biobot_cosim.system import interop

    monkeypatch.setattr(interop, "omsimulator_missing", lambda: "OMSimulator's Python package is not importable")
    out = tmp_path / "io"
    assert main(["interop", "--system", str(VS), "--master", "omsimulator", "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: omsimulator: OMSimulator's Python package is not importable"] and not out.exists()
    assert main(["interop", "--master", "libcosim"]) == 2  # --master without --system: refused, not ignored
    assert "--master goes with --system" in capsys.readouterr().err
    assert main(["interop", "--system", str(VS), "--model", "HillTwitch"]) == 2
    assert "--model: goes with the cell-model comparison" in capsys.readouterr().err


def test_the_running_sum_clock_is_omsimulators(land_fmus):
    from biobot_cosim.system.interop import libcosim_clock, running_sum_clock

    clock = running_sum_clock(2e-3, 5000)
    t, h = clock(4999)
    assert t != 4999 * 2e-3 and abs(t - 4999 * 2e-3) < 1e-12  # a sum of doubles: off k dt by rounding
    assert t + h == 5000 * 2e-3  # its last step ends at the stop time exactly (the master cuts it there)
    t, h = libcosim_clock(2e-3)(4999)
    assert t == 4999 * 2_000_000 / 1e9 and h == 5000 * 2_000_000 / 1e9 - t


@pytest.mark.skipif(_oms_missing() is not None, reason="OMSimulator's Python package is not importable")
def test_omsimulator_runs_the_package_as_the_native_master_on_its_clock(land_fmus, tmp_path):
    from biobot_cosim.system.interop import compare_system

    result = compare_system(VS, tmp_path / "io", duration_s=0.2, master="omsimulator")
    rows = {(r["master"], r["quantity"]): r for r in result.table}
    for label in ("FMI 2.0", "FMI 3.0"):  # both packages run, the step read from the package alone
        name = f"OMSimulator (SSP, {label})"
        for q in ("rod_end", "rod_max", "heading_rad", "lambda", "tau"):
            same = rows[(f"{name} vs native on its clock", q)]
            assert same["difference"] == 0.0 and same["within"]  # the whole difference is the clock
            assert rows[(name, q)]["difference"] < 1e-5  # on k dt: the clock's rounding, grown by the contact
    assert result.ok and (tmp_path / "io" / "VS_fmi3.ssp").is_file()


@pytest.mark.slow
def test_ctrl_c_while_libcosim_runs_stops_interop_with_130_and_writes_nothing(land_fmus, tmp_path):
    import os
    import signal
    import sys
    import time

    out = tmp_path / "io"
    cmd = [sys.executable, "-m", "biobot_cosim", "interop", "--system", str(VS), "--duration", "30", "-o", str(out)]
    proc = start_for_ctrl_c(cmd)
    children = Path(f"/proc/{proc.pid}/task/{proc.pid}/children")
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:  # the libcosim run's child process
        if children.exists() and children.read_text().strip():
            break
        time.sleep(0.05)
    assert proc.poll() is None, "interop ended before libcosim ran"
    time.sleep(1.0)
    # the signals the command ignores or blocks (inherited from this process): a Ctrl-C it cannot see
    status = Path(f"/proc/{proc.pid}/status").read_text()
    masks = [line for line in status.splitlines() if line.startswith(("SigBlk", "SigIgn"))]
    os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does: the whole process group
    out_text, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "interrupted" in err and "Traceback" not in err, (
        proc.returncode,
        masks,
        out_text[-1500:],
        err[-1500:],
    )
    assert not (out / "system_VS.md").exists()  # no table of a run that did not finish


def test_ctrl_c_during_interops_own_native_run_is_an_interrupt_not_a_failure(land_fmus):
    # the slow Ctrl-C test above failed at random: when the signal landed in one of interop's native runs (not
    # in libcosim's child), the run stopped "by signal" and interop reported a failed run (exit 1, not 130)
    import os
    import signal
    import threading

    from biobot_cosim.system.interop import run_native

    sc = load_checked(VS, ["simulation.duration_s=30"])
    timer = threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            run_native(sc)
    finally:
        timer.cancel()


def test_an_export_of_a_run_that_stops_at_its_target_says_a_master_runs_on(land_fmus, tmp_path):
    # issue 36: export-ssp with simulation.stop_at_target exported silently, and a master ran to its stop time
    from biobot_cosim.cosim.checks import load_checked
    from biobot_cosim.paths import SCENARIOS_DIR

    sc = load_checked(SCENARIOS_DIR / "navigate" / "designed.toml", ["simulation.duration_s=1"])
    notes = export_ssp(sc, tmp_path / "d.ssp").notes
    assert any(n.startswith("simulation.stop_at_target: an SSP has no way to end a run early") for n in notes)
    plain = load_checked(SCENARIOS_DIR / "navigate" / "designed.toml", ["simulation.stop_at_target=false"])
    assert not any("stop_at_target" in n for n in export_ssp(plain, tmp_path / "p.ssp").notes)


@pytest.mark.slow  # three exports and six runs (about 6 s of the quick tier's 90 s)
def test_a_controller_enabled_at_t_0_runs_in_libcosim_as_natively(land_fmus, tmp_path):
    # issue 36: controller.t_enable_s = 0 broke the SSP agreement (film stretch 3.9e-6 apart even on libcosim's
    # own clock): libcosim hands the cells the gains at t = 0 in their initialisation, so their torque at t = 0
    # is under them, where the native run took it ungained. Now both take it gained: on libcosim's clock the
    # two runs agree to the bit, the latch at rate "beat" (the designed robot's law) too
    from biobot_cosim.paths import SCENARIOS_DIR
    from biobot_cosim.system.interop import compare_system, libcosim_missing

    if libcosim_missing():
        pytest.skip(libcosim_missing())
    for name, body in {
        "t0": "[controller]\nt_enable_s = 0.0\n",
        "latch": '[controller]\nt_enable_s = 0.0\nlaw = "bilateral"\nrate = "beat"\nhysteresis = 0.01\n'
        "deadband = 0.0\ngain_min = 0.0\nturn_when_rising = true\n",
        # the designed robot's four corner sensors: the law runs inside the mechanics FMU on them
        "corners": '[controller]\nt_enable_s = 0.0\nlaw = "bilateral"\nrate = "beat"\nhysteresis = 0.01\n'
        "deadband = 0.0\ngain_min = 0.0\nturn_when_rising = true\n"
        "sensors_m = [[1.5e-3, 1.5e-3], [1.5e-3, -1.5e-3], [-1.5e-3, 1.5e-3], [-1.5e-3, -1.5e-3]]\n",
    }.items():
        path = tmp_path / f"{name}.toml"
        path.write_text(f'extends = "{SCENARIOS_DIR / "navigate" / "V_45.toml"}"\n{body}')
        result = compare_system(path, tmp_path / name, duration_s=1.0)
        rows = {(r["master"], r["quantity"]): r["difference"] for r in result.table}
        for q in ("rod_end", "rod_max", "heading_rad", "lambda", "tau"):
            assert rows[("libcosim (SSP) vs native on its clock", q)] == 0.0, (name, q)
        assert result.ok, name
