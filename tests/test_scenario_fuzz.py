"""Property-based checks of the scenario contract: every generated scenario either fails ``check``
with problems that each name the file and a key, or runs a short simulation to completion with
finite results. (Accepting input that then crashes or returns nonsense is what these look for.)"""

import math
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from biobot_cosim.cosim import scenario
from biobot_cosim.cosim.checks import load_checked
from biobot_cosim.cosim.orchestrator import CoSimulation
from biobot_cosim.cosim.schema import SECTIONS, ScenarioSettings
from biobot_cosim.errors import ScenarioError
from biobot_cosim.paths import PAPER_SCENARIOS

# keys and values: inside the ranges, at their edges, beyond them, of the wrong type
NUMBERS = st.one_of(
    st.floats(-1e3, 1e3), st.sampled_from([0.0, -1.0, 1e-9, 1e9, math.nan, math.inf]), st.integers(-5, 5)
)
WRONG = st.one_of(st.text(max_size=4), st.booleans(), st.lists(st.floats(0, 1), max_size=3))
RANGES = {  # key -> the range of its meaningful values (the paper's robot within a factor of a few)
    "robot.leg_radius_m": (1e-6, 1e-3),
    "robot.support_clearance_m": (0.0, 3e-5),
    "robot.contact_stiffness_N_m": (0.5, 20.0),
    "robot.contact_damping_N_s_m": (0.0, 2.0),
    "robot.joint_damping_N_m_s_rad": (0.0, 1e-6),
    "robot.stop_angle_rad": (0.01, 1.5),
    "robot.arm_spacing_m": (1e-3, 6e-3),
    "friction.mu_k_bwd": (0.0, 2.0),
    "friction.mu_s_fwd": (0.0, 2.0),
    "friction.v_reg_m_s": (1e-6, 1e-3),
    "friction.v_reg_lat_m_s": (1e-6, 1e-3),
    "friction.sigma_visc_N_s_m": (0.0, 0.1),
    "cell.wave_speed_m_s": (1e-3, 1e-1),
    "cell.parameters.T_ref": (0.0, 20.0),
    "cell.parameters.gamma_exp": (0.0, 3.0),
    "environment.dO2_dx_per_m": (-200.0, 200.0),
    "controller.k_p": (0.0, 20.0),
    "controller.gain_min": (0.0, 1.5),
    "controller.t_enable_s": (0.0, 0.05),
}
SCALED = {key: st.floats(*r) for key, r in RANGES.items()}  # values around each key's meaningful range
CHOICES = {
    "simulation.master": st.sampled_from(["jacobi", "gauss-seidel", "newton"]),
    "cell.stretch_sign": st.sampled_from(["per-joint", "common", "other"]),
    "robot.corner_leg_attachment": st.sampled_from(["inner", "outer", "middle"]),
}
KEYS = sorted(SCALED) + sorted(CHOICES)
# the envelope in which a run must complete: the paper's robot within a factor of a few
MEANINGFUL = {  # RANGES, narrower where the model has known limits
    **RANGES,
    "robot.leg_radius_m": (5e-5, 4e-4),
    "robot.contact_stiffness_N_m": (0.5, 20.0),
    "cell.parameters.T_ref": (0.0, 20.0),
    "robot.stop_angle_rad": (0.01, 1.5),
    # below about 1.75e-4 m/s the anisotropic forward law has a falling branch steep enough
    # to stall the implicit step (docs/mechanics.md, "Friction regularisation limit")
    "friction.v_reg_m_s": (1.75e-4, 1e-3),
}


def _meaningful(key, value) -> bool:
    if key in CHOICES:
        return True
    low, high = MEANINGFUL[key]
    return isinstance(value, int | float) and not isinstance(value, bool) and low <= value <= high


def _literal(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\\\", "\\\\\\\\").replace('"', '\\\\"') + '"'
    return "[" + ", ".join(_literal(x) for x in v) + "]"


def _value(key):
    good = SCALED[key] if key in SCALED else CHOICES[key]
    return st.one_of(good, good, NUMBERS, WRONG)  # mostly meaningful values, some junk


KNOWN = {f"{s}.{k}" for s, m in SECTIONS.items() for k in m.model_fields} | set(ScenarioSettings.model_fields)


@settings(derandomize=True, max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_a_scenario_is_refused_with_its_keys_named_or_runs_to_a_finite_end(land_fmus, tmp_path, data):
    keys = data.draw(st.lists(st.sampled_from(KEYS), min_size=1, max_size=4, unique=True))
    values = [data.draw(_value(k)) for k in keys]
    overrides = [f"{k}={_literal(v)}" for k, v in zip(keys, values, strict=True)]
    try:
        sc = load_checked(PAPER_SCENARIOS["VS"], ["simulation.duration_s=0.06", *overrides])
    except ScenarioError as exc:
        for p in exc.problems:
            assert p.startswith(str(PAPER_SCENARIOS["VS"])), p
            for o in overrides:  # a problem of an override's key names the override first
                p = p.replace(f"--set {o!r}: ", "", 1)
            named = re.match(r"^\S+: ([A-Za-z_][\w\[\]]*(?:\.[\w\[\]]+)*)", p)
            assert named, p
            top = named.group(1).split("[")[0]
            assert any(top == k or top.startswith(k + ".") or k.startswith(top) for k in KNOWN), p
        return
    with CoSimulation(sc) as cs:
        result = cs.run()
    inside = all(_meaningful(k, v) for k, v in zip(keys, values, strict=True))
    # inside the meaningful ranges a run completes; an accepted but extreme value (a tension fifty
    # times the paper's) may end the run, and then with a SimulationError naming the time and the part
    assert result.complete or (
        not inside and re.search(r"\(t = [\d.e+-]+ s, (mechanics|[LR]_J\d)\)", result.message)
    ), (overrides, result.message)
    assert np.all(np.isfinite(result.data)[:, ~np.isnan(result.data).all(axis=0)]), overrides
    assert "error" not in result.metrics, result.metrics  # a run cut short still gets its metrics
    if result.complete:
        assert all(math.isfinite(v) for v in (result.metrics["distance_mm"], result.metrics["power_uW"]))


@settings(derandomize=True, max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(text=st.text(max_size=60))
def test_arbitrary_text_is_caught(tmp_path, text):
    f = tmp_path / "junk.toml"
    f.write_text(text)
    try:
        scenario.load(f)
    except ScenarioError as exc:
        assert str(f) in str(exc)


@settings(derandomize=True, max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(dt_comm=st.floats(-1.0, 1.0), dt_phys=st.floats(-1.0, 1.0), duration=st.floats(-10.0, 1e9))
def test_step_combinations(tmp_path, dt_comm, dt_phys, duration):
    f = tmp_path / "steps.toml"
    f.write_text(
        f"[simulation]\ndt_comm_s = {dt_comm!r}\ndt_physics_s = {dt_phys!r}\nduration_s = {duration!r}\n"
        "[output]\ninterval_s = 1.0\n"
    )
    try:
        sc = scenario.load(f)
    except ScenarioError:
        return
    sim = sc.simulation
    # whatever is accepted divides evenly and is positive
    assert sim.dt_comm_s >= sim.dt_physics_s > 0 and sim.duration_s > 0
    n = sim.dt_comm_s / sim.dt_physics_s
    assert abs(n - round(n)) <= 1e-9 * n
    assert sim.n_comm >= 1  # and a run takes at least one step


@pytest.mark.parametrize("duration", [1e-300, 1e-4, 0.0019])
def test_a_run_shorter_than_one_communication_step_is_refused(tmp_path, duration):
    # issue 36: 1e-300 s ran "complete" with 0 steps (1e-4 was refused, as not a whole number of steps)
    f = tmp_path / "short.toml"
    f.write_text(f"[simulation]\nduration_s = {duration!r}\n")
    with pytest.raises(
        ScenarioError, match=rf"duration_s: {duration!r} s is shorter than one communication step of 0.002 s"
    ):
        scenario.load(f)


def test_a_name_with_a_trailing_newline_is_refused(tmp_path):
    # the class of the bare-key defect (a regex's `$` matches before a trailing newline): "VS\n" was a valid
    # scenario name, and a run's folder would have been named with a newline
    from biobot_cosim.cosim.schema import check_name

    assert check_name("VS") is None and check_name("VS\n") is not None
    f = tmp_path / "nl.toml"
    f.write_text('name = "VS\\n"\n')
    with pytest.raises(ScenarioError, match="name"):
        scenario.load(f)


def test_an_imported_models_name_with_a_trailing_newline_is_refused():
    from biobot_cosim.cells.importer.options import name_problem

    assert name_problem("beeler") is None and "C identifier" in name_problem("beeler\n")
