"""The LandCardiomyocyte FMU through the project's wrapper: accuracy, step independence,
FMI 2.0 = FMI 3.0, state save/restore, and refusal of bad parameters."""

import numpy as np
import pytest

from biobot_cosim.cells.demo import simulate_joint
from biobot_cosim.cells.interop import PROTOCOLS, run_fmpy
from biobot_cosim.cells.land2017 import LandParameters, active_tension, isometric_twitches, steady_state
from biobot_cosim.errors import FmuError
from biobot_cosim.fmi.instance import FmuInstance

EXTERNAL_CA = {"ca_source": 1, "T_ref": 120.0}


@pytest.mark.parametrize("version", [2, 3])
def test_initial_state_is_the_closed_form_steady_state(land_fmus, version):
    # docs/land2017.md: T_active = 112.80 kPa at Ca = 1 uM, lambda = 1 (T_ref = 120 kPa)
    with FmuInstance(land_fmus[version], "ss") as cell:
        cell.initialize(0.0, {**EXTERNAL_CA, "Ca_in": 1.0})
        v = cell.get(["T_active", "CaTRPN", "B", "W", "S"])
    assert v["T_active"] == pytest.approx(112.80, abs=0.01)
    assert [v["CaTRPN"], v["B"], v["S"], v["W"]] == pytest.approx([0.6068, 0.0600, 0.2350, 0.3525], abs=1e-4)


def test_odes_converge_to_the_steady_state_from_elsewhere(land_fmus):
    # start from the Ca = 0.5 state, hold Ca = 1.0: after 2 s (slowest rate ~1/s... k_su ~ 18/s) the
    # integrated ODEs must reach the closed form, which checks the RHS and the integrator together
    p = LandParameters()
    x0 = steady_state(0.5, 1.0, p)
    with FmuInstance(land_fmus[2], "conv", inputs=["Ca_in"], outputs=["T_active"]) as cell:
        cell.set(dict(zip(["CaTRPN", "B", "W", "S", "zeta_w", "zeta_s"], x0, strict=True)))
        cell.initialize(0.0, {**EXTERNAL_CA, "Ca_in": 1.0})
        for k in range(2000):
            t = cell.exchange(k * 1e-3, 1e-3, [1.0])[0]
    assert t == pytest.approx(active_tension(steady_state(1.0, 1.0, p), 1.0, p), rel=1e-6)


def test_rhs_check_value_through_the_fmu(land_fmus):
    # one short step from the docs/land2017.md RHS state: (x(h) - x0)/h approximates dx/dt to O(h)
    x0 = [0.2609, 0.89, 0.0444, 0.0052, 0.0, 0.0]
    h = 1e-7
    with FmuInstance(land_fmus[3], "rhs", inputs=["Ca_in", "dlambda_dt"], outputs=["CaTRPN", "B", "W", "S"]) as cell:
        cell.set(dict(zip(["CaTRPN", "B", "W", "S", "zeta_w", "zeta_s"], x0, strict=True)))
        cell.initialize(0.0, {**EXTERNAL_CA, "Ca_in": 0.504})
        x1 = cell.exchange(0.0, h, [0.504, 100.0]).copy()
    per_ms = (x1 - np.array(x0[:4])) / h / 1000.0
    assert per_ms == pytest.approx([0.00288, -0.00661, 0.00291, 0.00044], rel=5e-3, abs=5e-6)


def test_communication_step_independence(land_fmus):
    # 0.1, 1 and 5 ms agree within 0.5 % of peak T_active over two beats (docs/numerical-checks.md)
    traces = {dt: simulate_joint(land_fmus[2], 3.0, dt) for dt in (1e-4, 1e-3, 5e-3)}
    ref = traces[1e-4].set_index(np.round(traces[1e-4].t_s, 6))
    peak = ref.T_active_kPa.max()
    for dt in (1e-3, 5e-3):
        tr = traces[dt]
        diff = np.abs(tr.T_active_kPa.to_numpy() - ref.loc[np.round(tr.t_s, 6), "T_active_kPa"].to_numpy())
        assert diff.max() / peak < 5e-3, dt


def test_fmi2_and_fmi3_give_identical_traces(land_fmus):
    for protocol in PROTOCOLS.values():
        a = run_fmpy(land_fmus[2], protocol)
        b = run_fmpy(land_fmus[3], protocol)
        assert np.array_equal(a.T_active_kPa.to_numpy(), b.T_active_kPa.to_numpy())


@pytest.fixture(scope="module")
def ventricular_reference():
    """The ventricular twitches at lambda = 1 from the NumPy equations, integrated by SciPy (Radau,
    rtol 1e-10): no code shared with the C FMU."""
    return isometric_twitches(3.0, LandParameters(T_ref=9.2), tau_ttp_s=0.080, tau_decay_s=0.200)


def test_ventricular_peak_tension(land_fmus, ventricular_reference):
    # the prescribed ventricular transient at lambda = 1 peaks 82 ms after the Ca2+ peak (the lag of
    # troponin binding, k_TRPN = 100/s, and crossbridge cycling); the FMU's peak and its time must be
    # the independent reference's (7.287 kPa at 162 ms into the beat)
    t_ref, T_ref = ventricular_reference
    in_beat = t_ref >= 1.5
    i_ref = np.argmax(np.where(in_beat, T_ref, -np.inf))
    df = simulate_joint(land_fmus[2], 3.0)
    second_beat = df[df.t_s >= 1.5]
    i = second_beat.T_active_kPa.idxmax()
    assert second_beat.T_active_kPa[i] == pytest.approx(T_ref[i_ref], abs=0.005)
    assert second_beat.t_s[i] == pytest.approx(t_ref[i_ref], abs=0.002)


def test_torque_law(land_fmus):
    # tau = tau_sign * T_active[Pa] * A_film * moment_arm * alpha^gamma_exp * gain, checked on outputs
    with FmuInstance(
        land_fmus[2], "tau", inputs=["lambda", "dlambda_dt", "gain"], outputs=["tau", "T_active", "alpha"]
    ) as cell:
        cell.initialize(0.0, {"tau_sign": -1.0, "gamma_exp": 2.0})
        for k in range(150):
            tau, t_active, alpha = cell.exchange(k * 1e-3, 1e-3, [1.0, 0.0, 0.5])
    assert tau == pytest.approx(-1.0 * t_active * 1e3 * 1e-7 * 5e-4 * alpha**2 * 0.5, rel=1e-12)
    assert tau < 0


def test_get_and_set_fmu_state_rolls_back(land_fmus):
    with FmuInstance(land_fmus[3], "roll", inputs=["lambda", "dlambda_dt", "gain"], outputs=["T_active"]) as cell:
        cell.initialize(0.0)
        for k in range(100):
            cell.exchange(k * 1e-3, 1e-3, [1, 0, 1])
        state = cell.get_state()
        first = [cell.exchange((100 + k) * 1e-3, 1e-3, [1, 0, 1])[0] for k in range(50)]
        cell.set_state(state)
        again = [cell.exchange((100 + k) * 1e-3, 1e-3, [1, 0, 1])[0] for k in range(50)]
        cell.free_state(state)
    assert first == again
    assert first[-1] != first[0]  # the trace moved, so the comparison means something


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name, value", [("T_ref", -1.0), ("tau_ttp", 0.0), ("T_period", 0.05), ("r_s", 1.5)])
def test_bad_parameters_are_refused_with_a_message(land_fmus, version, name, value):
    with FmuInstance(land_fmus[version], "bad") as cell:
        with pytest.raises(FmuError) as info:
            cell.initialize(0.0, {name: value})
    assert f"invalid parameter {name} = {value:g}" in str(info.value)


def test_wrong_communication_point_is_refused(land_fmus):
    with FmuInstance(land_fmus[2], "t", inputs=["gain"], outputs=["tau"]) as cell:
        cell.initialize(0.0)
        cell.exchange(0.0, 1e-3, [1.0])
        with pytest.raises(FmuError, match="does not match the FMU time"):
            cell.exchange(0.5, 1e-3, [1.0])


def test_setting_an_output_is_refused(land_fmus):
    with FmuInstance(land_fmus[2], "o") as cell:
        cell.initialize(0.0)
        with pytest.raises(FmuError, match="tau"):
            cell.set({"tau": 1.0})


def test_reference_result_is_reproduced(land_fmus, ventricular_reference):
    # fmus/LandCardiomyocyte/LandCardiomyocyte_ref.csv is a regression value: the FMU's own output when
    # it was written, so any change of the model shows up here (to 1e-8 of peak). That it was right
    # is checked against the independent NumPy/SciPy reference (measured: 1.2e-8 of peak).
    import pandas as pd

    from biobot_cosim.paths import FMU_SOURCES

    ref = pd.read_csv(FMU_SOURCES / "LandCardiomyocyte" / "LandCardiomyocyte_ref.csv")
    df = simulate_joint(land_fmus[3], 3.0, 1e-3).iloc[::10].reset_index(drop=True)
    assert np.max(np.abs(df.T_active_kPa - ref.T_active_kPa)) < 1e-8 * ref.T_active_kPa.max()
    t_ref, T_ref = ventricular_reference
    independent = np.interp(ref.t_s, t_ref, T_ref)
    assert np.max(np.abs(independent - ref.T_active_kPa)) < 1e-6 * ref.T_active_kPa.max()


def test_a_build_folder_that_moved_forgets_cmakes_cache(tmp_path):
    # CMake refuses a cache written for another folder (a checkout or an import folder copied or
    # moved): the build drops such a cache and configures again; its own cache it keeps
    from biobot_cosim.fmi import build as fmu_build

    cmake_dir = tmp_path / "cmake"
    (cmake_dir / "CMakeFiles").mkdir(parents=True)
    cache = cmake_dir / "CMakeCache.txt"
    sources = fmu_build.FMU_SOURCES
    for where, kept in ((cmake_dir, True), (tmp_path / "elsewhere" / "cmake", False)):
        cache.write_text(f"CMAKE_CACHEFILE_DIR:INTERNAL={where}\nCMAKE_HOME_DIRECTORY:INTERNAL={sources}\n")
        fmu_build._forget_moved_cache(cmake_dir, sources)
        assert cache.exists() is kept and (cmake_dir / "CMakeFiles").exists() is kept
