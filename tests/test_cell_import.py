"""Published cell models in (biobot_cosim/cells/importer/, `biobot-cosim fmu import`): the project's
CellML 2.0 Land 2017 reproduces the built-in LandCardiomyocyte, an electrophysiology model joined to
Land 2017 drives the robot, and every bad input is one clear message with nothing half-built left."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest

from biobot_cosim.cells import importer
from biobot_cosim.cells.interface import check_fmu
from biobot_cosim.cosim import scenario
from biobot_cosim.cosim.checks import check_cell_models
from biobot_cosim.cosim.orchestrator import CoSimulation
from biobot_cosim.fmi import build as fmu_build
from biobot_cosim.fmi.description import load_model_description
from biobot_cosim.fmi.instance import FmuInstance
from biobot_cosim.paths import CHECKOUT_DIR, PAPER_SCENARIOS

LAND_CELLML = importer.CONTRACTIONS["builtin:Land2017"]
LAND_STATES = ["CaTRPN", "B", "W", "S", "zeta_w", "zeta_s"]
EP_MODEL = CHECKOUT_DIR / "scenarios" / "cells" / "models" / "beeler_reuter_1977.cellml"


@pytest.fixture(scope="module")
def land_import(tmp_path_factory):
    return importer.import_model(LAND_CELLML, output_dir=tmp_path_factory.mktemp("land"))


@pytest.fixture(scope="module")
def ep_import(tmp_path_factory):
    return importer.import_model(
        EP_MODEL,
        contraction="builtin:Land2017",
        prepace_beats=3,
        period_s=1.5,
        output_dir=tmp_path_factory.mktemp("ep"),
    )


def twitch(path, parameters=None, lam=1.0, dt=1e-3, duration=1.5):
    """(peak T_active [kPa], its time [s], the T_active series) of a beat at constant stretch."""
    with FmuInstance(path, "t", inputs=["lambda", "dlambda_dt"], outputs=["T_active"]) as f:
        f.set({"lambda": lam})
        f.initialize(0.0, parameters or {})
        n = round(duration / dt)
        series = np.array([f.exchange(k * dt, dt, np.array([lam, 0.0]))[0] for k in range(n)])
    k = int(np.argmax(series))
    return series[k], (k + 1) * dt, series


# -- 1. the project's Land 2017 CellML -------------------------------------------------------------


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("lam", [1.0, 1.1])
def test_the_land_cellml_reproduces_the_builtin_twitch(land_fmus, land_import, version, lam):
    # the same equations, the same RK4 and the same 1 ms steps: the peak and its time agree to far better
    # than 1e-6 (3e-8 at the imported default step of 0.1 ms against the built-in's 1 ms); lambda = 1.1
    # checks that lambda, which the CellML file sets to 1 by an equation, is the FMU's input
    peak_b, t_b, series_b = twitch(land_fmus[version], lam=lam)
    # the built-in starts at the diastolic steady state of its start lambda; the CellML file's initial
    # state is that of lambda = 1: start the imported FMU where the built-in starts
    with FmuInstance(land_fmus[version], "s") as f:
        f.set({"lambda": lam})
        f.initialize(0.0)
        start = f.get(LAND_STATES)
    peak_i, t_i, series_i = twitch(land_import.fmus[version], {f"land_{k}": v for k, v in start.items()}, lam=lam)
    assert abs(peak_i - peak_b) <= 1e-6 * peak_b
    assert abs(t_i - t_b) <= 1e-6 * t_b
    # the whole beat: the internal steps differ (built-in 1 ms, cut by its fastest rate; imported 0.1 ms),
    # so the series differ by RK4's truncation error, 4e-7 (lambda 1) and 1.2e-6 (lambda 1.1) of the peak
    assert np.max(np.abs(series_i - series_b)) <= 1e-5 * peak_b
    if lam == 1.1:  # h(1.1) = 1.23 and a lower Ca50: stretch raises the peak well above lambda = 1's 7.29 kPa
        assert peak_i > 1.3 * 7.287


def test_the_robot_with_the_land_cellml_crawls_as_the_paper_robot(land_fmus, land_import):
    # the ventricular preset and the paper's gamma_exp apply to the imported FMU as to the built-in: the
    # same robot (3 s: distance within 1.4e-6, power 2e-7; what is left is the internal steps' RK4 error)
    def run(fmu):
        sets = ["simulation.duration_s=1.5"] + ([f'cell.fmu="{fmu}"'] if fmu else [])
        with CoSimulation(scenario.load(PAPER_SCENARIOS["VS"], sets)) as cs:
            result = cs.run()
        return result.metrics

    a, b = run(land_import.fmus[2]), run(None)
    assert a["distance_mm"] > 0.01
    for key in ("distance_mm", "power_uW", "mean_corner_Fn_uN"):
        assert a[key] == pytest.approx(b[key], rel=1e-4), key


def test_the_land_cellml_units_are_converted_to_the_interface(land_import):
    md = load_model_description(land_import.fmus[2])
    var = {v.name: v for v in md.modelVariables}
    # the CellML file is in ms, uM, kPa, 1/ms: the FMU gives the interface's s and 1/s
    assert float(var["k_TRPN"].start) == pytest.approx(100.0, rel=1e-12)  # 0.1 /ms
    assert float(var["T_period"].start) == pytest.approx(1.5, rel=1e-12)  # 1500 ms
    assert float(var["tau_ttp"].start) == pytest.approx(0.080, rel=1e-12)
    assert var["dlambda_dt"].causality == "input" and var["lambda"].causality == "input"
    assert any("land.lambda" in n and "overridden as an input" in n for n in land_import.notes)
    assert check_fmu(land_import.fmus[3], load_binary=True) == []


def test_model_exchange_gives_the_co_simulation_twitch(land_import):
    # the importer's RK4 on the FMU's derivatives (0.1 ms steps) against its own co-simulation (RK4 at
    # 0.1 ms as well; the transient's kink at tau_ttp falls on a 1 ms communication point)
    series = {}
    for interface in ("co-simulation", "model-exchange"):
        io = (["lambda", "dlambda_dt"], ["T_active"])
        with FmuInstance(land_import.fmus[3], "me", *io, interface=interface, me_max_step_s=1e-4) as f:
            f.initialize(0.0)
            series[interface] = np.array([f.exchange(k * 1e-3, 1e-3, np.array([1.0, 0.0]))[0] for k in range(400)])
    cs, me = series["co-simulation"], series["model-exchange"]
    assert np.max(np.abs(me - cs)) <= 1e-6 * cs.max()


def test_the_fmi_validation_of_fmpy_passes(land_import, ep_import):
    from fmpy.validation import validate_fmu

    for res in (land_import, ep_import):
        for path in res.fmus.values():
            assert validate_fmu(str(path)) == [], path


# -- 2. an electrophysiology model with builtin:Land2017 ---------------------------------------------


def test_the_ep_model_with_land_meets_the_interface_and_beats(ep_import):
    fmu = ep_import.fmus[2]
    assert check_fmu(fmu, load_binary=True) == [] and check_fmu(ep_import.fmus[3], load_binary=True) == []
    names = {v.name for v in load_model_description(fmu).modelVariables}
    assert {"T_active", "Ca", "alpha", "V_m", "T_period", "phase_offset", "T_ref", "k_TRPN"} <= names
    with FmuInstance(fmu, "b", inputs=["lambda", "dlambda_dt"], outputs=["V_m", "Ca", "T_active"]) as f:
        f.initialize(0.0)
        rows = np.array([f.exchange(k * 1e-3, 1e-3, np.array([1.0, 0.0])).copy() for k in range(1500)])
    v, ca, t_active = rows.T
    # pre-paced: the stimulus at t = 0 fires an action potential (overshoot above 0 mV), Ca rises from
    # ~0.2 to a few uM, Land contracts and all is back at rest (Beeler-Reuter rests near -84 mV) by 1.5 s
    assert -90 < v[-1] < -80 and v.max() > 0
    assert ca[-1] < 0.3 and 2.0 < ca.max() < 10.0
    assert t_active.max() > 3.0 and t_active[-1] < 0.1 * t_active.max()
    # the pre-paced last beat's Ca range is the FMU's alpha normalisation
    assert ep_import.beat["Ca_max_uM"] == pytest.approx(ca.max(), rel=0.02)


def test_a_joint_with_a_phase_offset_starts_on_the_limit_cycle(ep_import):
    # phase_offset = 1.0 s: at t = 0 the joint is 0.5 s into its previous beat, so it runs as a joint of
    # phase 0 does from t = 0.5 s on. Measured after 10 pre-paced beats: 2.6e-4 mV and 8.6e-5 kPa; started
    # instead from the start-of-beat state (resting until its stimulus), 1.1 mV and 0.51 kPa (5 % of peak)
    def run(phase, duration):
        outputs = ["V_m", "T_active"]
        with FmuInstance(ep_import.fmus[2], "p", inputs=["lambda", "dlambda_dt"], outputs=outputs) as f:
            f.initialize(0.0, {"phase_offset": phase})
            n = round(duration / 1e-3)
            return np.array([f.exchange(k * 1e-3, 1e-3, np.array([1.0, 0.0])).copy() for k in range(n)])

    a, b = run(0.0, 2.0), run(1.0, 1.5)
    diff = np.abs(b - a[500:2000]).max(axis=0)
    assert diff[0] < 0.2 and diff[1] < 0.01 * a[:, 1].max(), diff


FREE_OSCILLATOR = """\
[[model]]
name: free_oscillator
desc: A FitzHugh-Nagumo oscillator with a Ca2+ readout: a spontaneously beating test cell.
membrane.v = -1.2
membrane.w = -0.6

[engine]
time = 0 [ms]
    in [ms]
    bind time

[membrane]
tau = 20 [ms]
    in [ms]
dot(v) = (v - v^3 / 3 - w + 0.5) / tau
    in [1]
dot(w) = 0.08 * (v + 0.7 - 0.8 * w) / tau
    in [1]
V = -40 [mV] + 20 [mV] * v
    in [mV]
    label membrane_potential
Ca = 0.1 [uM] + 0.225 [uM] * (v + 2)
    in [uM]
"""


@pytest.mark.slow  # long (a study, a cluster, a film or a process of its own): the slow tier, which CI runs
def test_a_spontaneously_beating_model_runs_free_with_its_phase_from_its_cycle(tmp_path):
    # no stimulus: the importer finds its own cycle (upstrokes of V_m) and stores it; a joint with
    # phase_offset = 0.2 s starts 0.2 s before its upstroke, i.e. runs as the joint of phase 0 does from
    # T - 0.2 s on (measured 6e-10; without the stored cycle both would start alike, 70 mV apart later)
    model = _write(tmp_path, "free.mmt", FREE_OSCILLATOR)
    res = importer.import_model(model, contraction="builtin:Land2017", prepace_beats=3, output_dir=tmp_path / "out")
    period = res.beat["cycle_s"]
    assert 0.7 < period < 0.9 and any("beats by itself" in n for n in res.notes)
    assert check_fmu(res.fmus[2], load_binary=True) == []

    def run(phase, duration):
        with FmuInstance(res.fmus[2], "f", inputs=["lambda", "dlambda_dt"], outputs=["V_m", "T_active"]) as f:
            f.initialize(0.0, {"phase_offset": phase})
            n = round(duration / 1e-3)
            return np.array([f.exchange(k * 1e-3, 1e-3, np.array([1.0, 0.0])).copy() for k in range(n)])

    a, b = run(0.0, 2.0), run(0.2, 1.0)
    shift = round((period - 0.2) / 1e-3)
    diff = np.abs(b - a[shift : shift + 1000]).max(axis=0)
    assert diff[0] < 1e-3 and diff[1] < 1e-4 * a[:, 1].max()
    assert b[0, 0] < a[0, 0] - 10  # and it is not where the phase-0 joint is (just after its upstroke)
    # the metrics' and films' beat is the model's own cycle, not the paper's 1.5 s (strides, beat phase)
    from biobot_cosim.cosim import scenario as scenario_files
    from biobot_cosim.cosim.orchestrator import CoSimulation
    from biobot_cosim.paths import PAPER_SCENARIOS

    sc = scenario_files.load(PAPER_SCENARIOS["VS"], ["simulation.duration_s=0.01", f'cell.fmu="{res.fmus[2]}"'])
    with pytest.warns(UserWarning), CoSimulation(sc) as cs:  # the preset's keys it lacks: one note
        assert cs.metrics_context().period_s == pytest.approx(period, rel=1e-9)


def test_the_ep_fmu_drives_the_robot_as_the_ventricular_scenario(ep_import, tmp_path):
    fmu = ep_import.fmus[2]
    sets = ["simulation.duration_s=1.2", f'cell.fmu="{fmu}"']
    sc = scenario.load(PAPER_SCENARIOS["VS"], sets)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert check_cell_models(sc) == []
    notes = [str(w.message) for w in caught if "cell.preset" in str(w.message)]
    # the ventricular preset's keys of the prescribed transient: one note, not fatal, T_ref applied
    assert len(notes) == 1 and "tau_ttp, tau_decay" in notes[0] and "T_ref" not in notes[0]
    out = tmp_path / "runs"
    cmd = [sys.executable, "-m", "biobot_cosim", "run", str(PAPER_SCENARIOS["VS"]), "-o", str(out)]
    for s in sets:
        cmd += ["--set", s]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.count("tau_ttp, tau_decay") == 1
    metrics = json.loads((out / "VS" / "metrics.json").read_text())
    # one beat at t = 0..0.3 s: the joints push (a 60 s run goes 36 um/s, docs/cell-import.md)
    assert metrics["distance_mm"] > 0.005
    assert 0 < metrics["power_uW"] < 10


@pytest.mark.slow  # long (a process, a cluster or a build of its own): the slow tier, which CI runs too
def test_a_myokit_model_with_a_protocol_is_paced_by_it(tmp_path):
    # myokit's example.mmt (Luo-Rudy 1991) is paced by its [[protocol]]: 0.5 ms every 1000 ms, in ms
    import myokit

    model = Path(myokit.__file__).parent / "_bin" / "example.mmt"
    res = importer.import_model(model, contraction="builtin:Land2017", output_dir=tmp_path)
    var = {v.name: v for v in load_model_description(res.fmus[3]).modelVariables}
    assert float(var["T_period"].start) == pytest.approx(1.0)
    assert float(var["stim_duration"].start) == pytest.approx(5e-4)
    assert res.roles["calcium"] == "ica.Ca_i" and check_fmu(res.fmus[3], load_binary=True) == []
    # its first beat: Ca from 0.2 uM (the file's 0.0002 mM) to a few uM, and Land contracts
    assert res.beat["Ca_min_uM"] == pytest.approx(0.2, rel=0.1) and res.beat["Ca_max_uM"] > 2.0
    assert res.beat["peak_T_active_kPa"] > 1.0


def test_the_default_solver_step_is_within_the_error_budget(ep_import):
    # the budget of benchmarks/bench_cell_import.py, shortened: Rush-Larsen at the default 20 us against
    # RK4 at 2 us (itself within 0.002 % of a 1 us reference), peak Ca and peak T_active within 1 %
    def peaks(solver, step):
        with FmuInstance(ep_import.fmus[2], "s", inputs=["lambda", "dlambda_dt"], outputs=["Ca", "T_active"]) as f:
            f.initialize(0.0, {"solver": importer.SOLVERS[solver], "dt_internal_max": step})
            rows = np.array([f.exchange(k * 5e-4, 5e-4, np.array([1.0, 0.0])).copy() for k in range(800)])
        return rows.max(axis=0)

    ref = peaks("rk4", 2e-6)
    got = peaks("rush-larsen", importer.DEFAULT_STEP_S["rush-larsen"])
    assert np.all(np.abs(got - ref) <= 0.01 * ref)


# -- 5. bad input -------------------------------------------------------------------------------------


def _nothing_left(folder, name):
    leftovers = [p.name for p in folder.iterdir() if p.name == name or p.name.startswith(f".{name}.")]
    fmus = [p for v in (2, 3) for p in [fmu_build.fmu_path(name, v, folder)] if p.exists()]
    return not leftovers and not fmus


def _write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


VOLT = """\
[[model]]
name: volt
membrane.V = -80

[engine]
time = 0 [ms]
    in [ms]
    bind time

[membrane]
dot(V) = (-80 [mV] - V) / 10 [ms]
    in [mV]
lambda = 1
    in [1]
dlambda_dt = 0 [1/ms]
    in [1/ms]
"""


BAD_UNITS = """\
<?xml version="1.0" encoding="UTF-8"?>
<model xmlns="http://www.cellml.org/cellml/2.0#" name="badunits">
  <component name="c">
    <variable name="t" units="second"/>
    <variable name="x" units="metre_per_bogus" initial_value="1"/>
    <math xmlns="http://www.w3.org/1998/Math/MathML">
      <apply><eq/><apply><diff/><bvar><ci>t</ci></bvar><ci>x</ci></apply><apply><minus/><ci>x</ci></apply></apply>
    </math>
  </component>
</model>
"""


def test_an_unknown_variable_in_a_map_is_named(tmp_path):
    with pytest.raises(importer.ImportFailure) as info:
        importer.import_model(LAND_CELLML, mapping={"tension": "land.Tension"}, output_dir=tmp_path)
    assert str(info.value) == f"{LAND_CELLML}: --map tension=land.Tension: the model has no variable 'land.Tension'"
    assert _nothing_left(tmp_path, "Land2017")


def test_a_unit_that_cannot_convert_is_named(tmp_path):
    model = _write(tmp_path, "volt.mmt", VOLT)
    with pytest.raises(importer.ImportFailure) as info:
        importer.import_model(model, mapping={"tension": "membrane.V"}, output_dir=tmp_path / "out")
    assert str(info.value) == f"{model}: tension (membrane.V): its unit [mV] cannot be converted to [kPa]"


def test_a_model_without_time_is_named(tmp_path):
    model = _write(tmp_path, "notime.mmt", VOLT.replace("    bind time\n", ""))
    with pytest.raises(importer.ImportFailure, match=r"notime\.mmt: the model has no time variable"):
        importer.import_model(model, output_dir=tmp_path / "out")


def test_a_cellml_file_that_fails_validation_is_named(tmp_path):
    model = _write(
        tmp_path,
        "invalid.cellml",
        '<?xml version="1.0"?>\n<model name="invalid name" xmlns="http://www.cellml.org/cellml/2.0#"/>\n',
    )
    with pytest.raises(importer.ImportFailure) as info:
        importer.import_model(model, output_dir=tmp_path / "out")
    text = str(info.value)
    assert text.startswith(f"{model}: fails validation") and "\n" not in text and "identifier" in text
    # a units reference to nothing: libCellML's validator names the variable and its component
    bad = _write(tmp_path, "units.cellml", BAD_UNITS)
    with pytest.raises(importer.ImportFailure) as info:
        importer.import_model(bad, output_dir=tmp_path / "out")
    text = str(info.value)
    assert text.startswith(f"{bad}: fails validation") and "Variable 'x' in component 'c'" in text
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_a_failed_reimport_leaves_the_earlier_import_as_it_was(ep_import):
    import hashlib

    def digests():
        return [hashlib.sha256(p.read_bytes()).hexdigest() for p in ep_import.fmus.values()]

    before = digests()
    with pytest.raises(importer.ImportFailure, match="became"):
        importer.import_model(
            EP_MODEL,
            contraction="builtin:Land2017",
            solver="rk4",
            step_s=5e-5,
            name=ep_import.name,
            output_dir=ep_import.folder.parent,
        )
    assert digests() == before and (ep_import.folder / "model.c").exists()
    assert not [p for p in ep_import.folder.parent.rglob("*.previous")]


def test_a_state_that_turns_non_finite_at_the_step_leaves_nothing(tmp_path):
    # RK4 at 50 us is beyond Beeler-Reuter's stability (the sodium upstroke; bench_cell_import.py)
    with pytest.raises(importer.ImportFailure) as info:
        importer.import_model(
            EP_MODEL, contraction="builtin:Land2017", solver="rk4", step_s=5e-5, output_dir=tmp_path, name="Unstable"
        )
    text = str(info.value)
    assert text.startswith(f"{EP_MODEL}: state membrane.V became") and "--step" in text and "\n" not in text
    assert _nothing_left(tmp_path, "Unstable")


def test_the_cli_prints_one_error_line_and_exits_2(tmp_path):
    mapping = _write(tmp_path, "map.toml", '[roles]\ntension = "land.nothere"\n')
    proc = subprocess.run(
        [sys.executable, "-m", "biobot_cosim", "fmu", "import", str(LAND_CELLML), "--mapping", str(mapping)]
        + ["-o", str(tmp_path / "out")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"error: {LAND_CELLML}: --map tension=land.nothere: the model has no variable 'land.nothere'"
    ]


def test_a_mapping_file_with_an_unknown_key_is_named(tmp_path):
    mapping = _write(tmp_path, "map.toml", 'rolez = {tension = "land.T_active"}\n')
    with pytest.raises(importer.ImportFailure, match=r"map\.toml: rolez: unknown key \(known: roles\)"):
        importer.read_mapping_file(mapping)


def test_an_imported_paced_model_follows_the_masters_stimuli(ep_import):
    # an imported model paced by its own stimulus gains the stimulus inputs; under controller.pacing at its
    # own period it runs as on its own clock (rounding of the beat time aside), so the master's pacing
    # reaches published cell models as it does the built-in ones
    from biobot_cosim.cells.interface import bind

    binding = bind(ep_import.fmus[2])[0]
    assert all(binding.name(r) for r in ("pace_source", "t_stim", "t_stim_prev"))
    sets = {"simulation.duration_s": 1.7, "cell.fmu": str(ep_import.fmus[2])}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the preset's transient keys the model lacks: noted elsewhere
        import biobot_cosim as bc

        own = bc.run(PAPER_SCENARIOS["VS"], set=sets)
        paced = bc.run(PAPER_SCENARIOS["VS"], set={**sets, "controller.pacing": True})
    tau = [c for c in own.timeseries.columns if c.endswith("_tau_Nm")]
    a, b = own.timeseries[tau].to_numpy(), paced.timeseries[tau].to_numpy()
    assert paced.metadata["controller"]["pacing"]["stimuli"] == 2  # each arm's beat at 1.5 s
    assert np.abs(a - b).max() <= 1e-7 * np.abs(a).max()
