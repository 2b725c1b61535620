"""Property-based checks of scenario validation: malformed input always ends in a ScenarioError
that names the file (never a traceback from deep inside)."""

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from biobot_cosim.cosim import scenario
from biobot_cosim.cosim.schema import SECTIONS
from biobot_cosim.errors import ScenarioError

KEYS = [(sec, key) for sec, model in SECTIONS.items() for key in model.model_fields]
VALUES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**12), 10**12),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
    st.lists(st.floats(allow_nan=False), max_size=5),
)


def _toml_value(v):
    if v is None:
        return None
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    return "[" + ", ".join(repr(float(x)) for x in v) + "]"


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(entries=st.lists(st.tuples(st.sampled_from(KEYS), VALUES), min_size=1, max_size=4))
def test_wrong_types_and_values_end_in_a_scenario_error(tmp_path, entries):
    lines = {}
    for (sec, key), value in entries:
        text = _toml_value(value)
        if text is not None:
            lines.setdefault(sec, {})[key] = text
    body = "\n".join(f"[{sec}]\n" + "\n".join(f"{k} = {v}" for k, v in kv.items()) for sec, kv in lines.items())
    f = tmp_path / "fuzz.toml"
    f.write_text(body + '\n[cell]\nfmu = "no/such.fmu"\n' if "cell" not in lines else body)
    try:
        scenario.load(f)
    except ScenarioError as exc:
        assert all(str(f) in p for p in exc.problems), exc.problems


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(text=st.text(max_size=60))
def test_arbitrary_text_is_caught(tmp_path, text):
    f = tmp_path / "junk.toml"
    f.write_text(text)
    try:
        scenario.load(f)
    except ScenarioError as exc:
        assert str(f) in str(exc)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(dt_comm=st.floats(-1.0, 1.0), dt_phys=st.floats(-1.0, 1.0), duration=st.floats(-10.0, 1e9))
def test_step_combinations(tmp_path, dt_comm, dt_phys, duration):
    f = tmp_path / "steps.toml"
    f.write_text(f"[simulation]\ndt_comm_s = {dt_comm!r}\ndt_physics_s = {dt_phys!r}\nduration_s = {duration!r}\n")
    try:
        sc = scenario.load(f)
    except ScenarioError:
        return
    sim = sc.simulation
    # whatever is accepted divides evenly and is positive
    assert sim.dt_comm_s >= sim.dt_physics_s > 0 and sim.duration_s > 0
    n = sim.dt_comm_s / sim.dt_physics_s
    assert abs(n - round(n)) <= 1e-9 * n
