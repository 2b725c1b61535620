"""The implicit scheme against the fine-step explicit-friction reference, and its step convergence,
under the prescribed travelling-wave torques of benchmarks/bench_mechanics.py."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
import mechanics_convergence as mc  # noqa: E402

from biobot_cosim.scenario import SCHEMA  # noqa: E402

DEFAULT_DT_S = SCHEMA["simulation"]["dt_physics_s"][2]  # the scenarios' default physics step


@pytest.fixture
def short_window(monkeypatch):
    monkeypatch.setattr(mc, "SETTLE_S", 0.05)
    monkeypatch.setattr(mc, "ACTUATE_S", 0.3)


def test_default_step_matches_the_explicit_reference_over_one_stroke(short_window):
    # 0.3 s covers the first two joints' strokes; the default step (0.2 ms) is within 2 % of friction
    # as an explicit force at 1e-5 s (measured: -0.54 %; 0.1 ms: -0.22 %); 1 ms is not (-2.7 %)
    ref, _ = mc.distance_after(1e-5, "explicit")
    fine, _ = mc.distance_after(DEFAULT_DT_S)
    coarse, _ = mc.distance_after(1e-3)
    assert fine == pytest.approx(ref, rel=0.02)
    assert abs(coarse - ref) / ref > 0.02


@pytest.mark.slow
def test_six_seconds_against_the_explicit_reference_and_halving():
    # issue 3: distance after 6 s within 2 % of the explicit reference; halving the step changes it < 1 %
    ref, _ = mc.distance_after(1e-5, "explicit")
    d, _ = mc.distance_after(DEFAULT_DT_S)
    d_half, _ = mc.distance_after(DEFAULT_DT_S / 2)
    assert d == pytest.approx(ref, rel=0.02)
    assert d_half == pytest.approx(d, rel=0.01)
