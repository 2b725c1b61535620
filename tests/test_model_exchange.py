"""Model exchange: the project's C FMUs export it (FMI 2.0 and 3.0) and FmuInstance integrates any
model-exchange FMU, stopping at its time events and at state events located on its indicators."""

import numpy as np
import pytest
from fmpy import read_model_description
from helpers import in_child_process

from biobot_cosim.cosim import scenario
from biobot_cosim.cosim.orchestrator import CoSimulation
from biobot_cosim.fmi import build as fmu_build
from biobot_cosim.fmi.instance import FmuInstance
from biobot_cosim.paths import SCENARIOS_DIR

SCALE_NM = 8e3 * 1e-7 * 5e-4  # PyLatchME: tau = T_max [Pa] * A_film * moment arm * a


def _trace(fmu, interface, n=3000, dt=1e-3, parameters=None, outputs=("T_active",)):
    """A stretch-and-release protocol; returns the outputs and the instance's event counts."""
    with FmuInstance(fmu, "me", inputs=["lambda", "dlambda_dt"], outputs=list(outputs), interface=interface) as cell:
        cell.initialize(0.0, parameters or {})
        y = np.array(
            [cell.exchange(k * dt, dt, [1.0 + 0.02 * np.sin(5 * k * dt), 0.1 * np.cos(5 * k * dt)]) for k in range(n)]
        )
        return y, getattr(cell, "me_events", None)


@pytest.mark.parametrize("model", fmu_build.MODELS)
@pytest.mark.parametrize("version", [2, 3])
def test_the_c_fmus_offer_model_exchange_with_their_states(land_fmus, model, version):
    md = read_model_description(str(fmu_build.fmu_path(model, version)), validate=True)
    assert md.modelExchange is not None and md.coSimulation is not None
    states = [u.variable.derivative.name for u in md.derivatives]
    expected = {"LandCardiomyocyte": ["CaTRPN", "B", "W", "S", "zeta_w", "zeta_s"], "HillTwitch": ["a", "v_f"]}
    assert states == expected[model]


@pytest.mark.parametrize("model", fmu_build.MODELS)
@pytest.mark.parametrize("version", [2, 3])
def test_model_exchange_reproduces_co_simulation(land_fmus, model, version):
    # the importer's RK4 takes the same 0.1 ms steps as the FMU's own, with the same held inputs;
    # the time events (beat starts, Ca2+ peaks) fall on the 1 ms grid here, so only rounding differs
    fmu = fmu_build.fmu_path(model, version)
    same_steps = {"dt_internal_max": 1e-4}  # the importer's default me_max_step_s
    cs, _ = _trace(fmu, "co-simulation", parameters=same_steps)
    me, events = _trace(fmu, "model-exchange", parameters=same_steps)
    assert np.max(np.abs(me - cs)) / np.max(np.abs(cs)) < 1e-9
    # 3 s, beats at 0 and 1.5 s: Land has events at each beat start and Ca2+ peak (0.08, 1.5, 1.58 s),
    # HillTwitch at each beat start (1.5 s), plus the one at t = 3 s that ends the last step
    assert events["time"] == {"LandCardiomyocyte": 4, "HillTwitch": 2}[model]
    assert events["state"] == 0


def test_time_events_off_the_communication_grid_split_the_step(land_fmus):
    # a 0.37 ms phase offset puts every event inside a 1 ms step: the importer stops there
    _, events = _trace(
        fmu_build.fmu_path("LandCardiomyocyte", 2), "model-exchange", parameters={"phase_offset": 0.00037}
    )
    assert events["time"] == 4  # 0.37 ms (the beat start), 80.37 ms, 1500.37 ms, 1580.37 ms


@pytest.fixture(scope="module")
def latch_fmu(python_fmu_builder):
    return python_fmu_builder("PyLatchME")


def _latch_exact(t, tau=0.02, a_release=0.8, period=0.15):
    """PyLatchME's activation in closed form: contract to a_release, relax until the next beat."""
    a, t0, contracting = 0.0, 0.0, True
    while True:
        beat_end = (np.floor(t0 / period + 1e-9) + 1) * period
        if contracting:
            t_release = t0 + tau * np.log((1 - a) / (1 - a_release))
            if t <= min(t_release, beat_end):
                return 1 - (1 - a) * np.exp(-(t - t0) / tau)
            if t_release < beat_end:
                a, t0, contracting = a_release, t_release, False
            else:
                a, t0 = 1 - (1 - a) * np.exp(-(beat_end - t0) / tau), beat_end
        else:
            if t <= beat_end:
                return a * np.exp(-(t - t0) / tau)
            a, t0, contracting = a * np.exp(-(beat_end - t0) / tau), beat_end, True


def _latch_trace(fmu, dt, n):
    with FmuInstance(
        fmu, "latch", inputs=["lambda", "dlambda_dt", "gain"], outputs=["tau"], interface="model-exchange"
    ) as cell:
        cell.initialize(0.0)
        a = np.array([cell.exchange(k * dt, dt, [1.0, 0.0, 1.0])[0] for k in range(n)]) / SCALE_NM
        return a, dict(cell.me_events)


def test_state_and_time_events_of_a_python_fmu_are_located(latch_fmu):
    # PyLatchME switches from contraction to relaxation when a reaches 0.8 (a state event, 32.2 ms
    # into each beat) and back at each beat start (a time event every 150 ms). Stepping over the
    # switch would cost an error of order (step / tau) = 5e-3; located, RK4 leaves 1e-10.
    dt = 1e-3
    a, events = in_child_process(_latch_trace, latch_fmu, dt, 450)  # pythonfmu3: see helpers.py
    exact = np.array([_latch_exact((k + 1) * dt) for k in range(450)])
    assert np.max(np.abs(a - exact)) < 1e-8
    assert events["state"] == 3  # one release per beat: 32.2, 182.1, 332.1 ms
    assert events["time"] == 3  # beat starts at 150, 300 and 450 ms


def test_the_robot_runs_on_the_fmi2_model_exchange_interface(land_fmus):
    # the paper's cell model through FMI 2.0 model exchange: the same crawl as co-simulation
    # both integrate with RK4 in 0.1 ms steps: the FMU inside its doStep, the importer between them
    overrides = [
        "simulation.duration_s=0.3",
        "controller.enabled=false",
        "cell.parameters.dt_internal_max=1e-4",
        "cell.me_max_step_s=1e-4",
    ]
    runs = {}
    for interface in ("co-simulation", "model-exchange"):
        sc = scenario.load(SCENARIOS_DIR / "paper" / "VS.toml", overrides + [f'cell.fmi_interface="{interface}"'])
        with CoSimulation(sc) as cs:
            result = cs.run()
        col = {c: result.data[:, i] for i, c in enumerate(result.columns)}
        runs[interface] = col
        assert result.complete
    x_cs, x_me = runs["co-simulation"]["rod_x_m"], runs["model-exchange"]["rod_x_m"]
    assert np.max(np.abs(runs["co-simulation"]["L_J1_tau_Nm"])) > 1e-8  # the cells do pull
    assert np.max(np.abs(x_me - x_cs)) <= 1e-9 * max(np.max(np.abs(x_cs)), 1e-6)


def test_a_stimulus_the_master_fires_is_a_time_event_under_model_exchange(land_fmus):
    # controller.pacing under model exchange: a new t_stim set at a communication point (here inside the
    # first 1 ms step, at 0.37 ms) is an event at that point, which brings the stimulus' time event (and
    # the peak's, 80 ms later) forward: the same trace as the joint's own clock at that phase, the same events
    path = fmu_build.fmu_path("LandCardiomyocyte", 2)
    s, prev = 0.00037, 0.00037 - 1.5

    def trace(params, stim):
        with FmuInstance(
            path,
            "m",
            inputs=["lambda", "dlambda_dt", "t_stim", "t_stim_prev"],
            outputs=["T_active"],
            interface="model-exchange",
        ) as f:
            f.integrator.event_inputs = ("t_stim", "t_stim_prev")
            f.initialize(0.0, params)
            out = np.array([f.exchange(k * 1e-3, 1e-3, [1.0, 0.0, *stim])[0] for k in range(200)])
            return out, dict(f.me_events)

    own, own_events = trace({"phase_offset": s}, (-1e9, -1e9))
    paced, paced_events = trace({"pace_source": 1, "t_stim_prev": prev}, (s, prev))
    # without the event at the input's change the stimulus was missed (0 time events, measured)
    assert own_events["time"] == 2 and paced_events["time"] == 2  # 0.37 ms and 80.37 ms
    # measured 4.4e-9 of the peak apart, against 1.3e-6 between this model-exchange trace and co-simulation
    assert np.max(np.abs(paced - own)) <= 1e-7 * np.max(np.abs(own))
