"""The navigation benchmark's parts (docs/navigation.md): the tissue-like O2 field, the run that ends at
the target, and the progress metrics (chemotactic index, time ratio)."""

import math

import numpy as np
import pytest

import biobot_cosim as bc
from biobot_cosim.environment.oxygen import OxygenSettings, field_from
from biobot_cosim.results.metrics import navigation


def tissue(**keys):
    return field_from(OxygenSettings(kind="tissue", centre_x_m=5e-3, radius_m=8e-3, **keys))


def test_the_tissue_field_runs_from_the_tumour_median_to_normal_tissue_in_mmhg():
    f = tissue()
    o2 = f.value(np.array([[5e-3, 0.0], [5e-3 + 4e-3, 0.0], [5e-3 + 9e-3, 0.0]]))
    # 10 mmHg at the core, 28 mmHg half way, 46 mmHg (O2 = 1) at and beyond 8 mm: normalised by 46 mmHg
    assert o2 * 46.0 == pytest.approx([10.0, 28.0, 46.0])


def test_the_tissue_noise_has_its_amplitude_correlation_and_seed():
    pts = np.random.default_rng(0).uniform(-8e-3, 8e-3, (20000, 2))
    a, b = tissue(noise_mmHg=4.0, noise_seed=3), tissue(noise_mmHg=4.0, noise_seed=3)
    noise = (a.value(pts) - tissue().value(pts)) * 46.0
    assert noise.std() == pytest.approx(4.0, rel=0.05)  # the tile is normalised; a sample of it within 5 %
    assert np.array_equal(a.value(pts), b.value(pts))  # a seed is a field
    assert not np.array_equal(a.value(pts), tissue(noise_mmHg=4.0, noise_seed=4).value(pts))
    # a Gaussian kernel of sigma l gives the correlation exp(-d^2 / 4 l^2): 0.78 at l, 0.37 at 2 l
    l_m = 140e-6
    for d, expect in ((l_m, math.exp(-0.25)), (2 * l_m, math.exp(-1.0))):
        r = np.corrcoef(a._noise_at(pts), a._noise_at(pts + [d, 0.0]))[0, 1]
        assert r == pytest.approx(expect, abs=0.03)


def test_a_tissue_field_must_be_hypoxic_at_its_core():
    with pytest.raises(ValueError, match="pO2_core_mmHg: 50.0 is above pO2_normal_mmHg"):
        OxygenSettings(kind="tissue", pO2_core_mmHg=50.0)
    with pytest.raises(ValueError, match="O2_ref must be 1"):
        OxygenSettings(kind="tissue", O2_ref=0.8)


def test_a_run_that_stops_at_the_target_ends_there_complete(land_fmus):
    # the core 5 mm ahead with a target radius of 4.9 mm: reached after 100 um, at 43 um/s about 2.4 s
    r = bc.run(
        "scenarios/navigate/V_0.toml",
        set={"simulation.stop_at_target": True, "environment.target_radius_m": 4.9e-3},
    )
    m = r.metrics
    assert r.complete and "the target reached at t = " in r.message
    assert m["t_end_s"] == pytest.approx(m["time_to_target_s"]) and 1.5 < m["t_end_s"] < 4.0
    assert r.timeseries.index[-1] == pytest.approx(m["t_end_s"])  # the end state is the last row
    assert m["chemotactic_index"] == pytest.approx(1.0, abs=0.02)  # straight at the core
    assert m["final_distance_mm"] == pytest.approx(4.9, abs=0.01)


def test_the_progress_metrics_of_a_known_path():
    # along x at 1 mm/s to a target 5 mm ahead (radius 0.5 mm): there at 4.5 s; straight: index 1, ratio 1
    t = np.linspace(0.0, 10.0, 1001)
    x, y = 1e-3 * t, np.zeros_like(t)
    m = navigation(t, x, y, np.zeros_like(t), (5e-3, 0.0), 5e-4, 1.5)
    assert m["time_to_target_s"] == pytest.approx(4.5) and m["time_ratio"] == pytest.approx(1.0, abs=1e-6)
    assert m["chemotactic_index"] == pytest.approx(1.0)
    # a path across the target's line at 3 mm to the side: no arrival; the index is the net approach per path
    m = navigation(t, x, np.full_like(t, 3e-3), np.zeros_like(t), (5e-3, 0.0), 5e-4, 1.5)
    d0, d1 = math.hypot(5.0, 3.0), math.hypot(5.0, 3.0)  # from (0, 3) to (10, 3): as far as it started
    assert math.isnan(m["time_ratio"]) and m["chemotactic_index"] == pytest.approx((d0 - d1) / 10.0, abs=1e-9)
    assert m["final_distance_mm"] == pytest.approx(d1)


def test_an_unfinished_benchmark_says_its_table_is_partial(tmp_path):
    # issue 36: an interrupted benchmark's navigation.csv had no partial flag, gave arrival rate 1.0 from 2 runs
    # and left out a base scenario that had no rows yet
    import pandas as pd

    from biobot_cosim.studies.navigation import summary_rows
    from biobot_cosim.studies.study_file import load_study

    f = tmp_path / "nav.toml"
    f.write_text(
        'name = "nav"\nscenarios = ["paper:VS", "paper:AS"]\nduration_s = 1.0\n'
        "set = ['environment.target_x_m=0.005', 'environment.target_y_m=0.0']\n"
        '[design]\nkind = "grid"\n[[design.variables]]\nname = "heading"\nkey = "simulation.start_heading_deg"\n'
        "values = [0.0, 90.0, 180.0, 270.0]\n"
    )
    study = load_study(f)
    done = pd.DataFrame(
        {
            "point": [0, 1],
            "scenario": ["VS", "VS"],
            "var.heading": [0.0, 90.0],
            "status": ["complete", "complete"],
            "metric.time_to_target_s": [100.0, 120.0],
            "metric.chemotactic_index": [0.9, 0.8],
        }
    )
    rows = summary_rows(done, study).set_index("scenario")
    assert rows.loc["VS", "arrival_rate"] == 1.0 and rows.loc["VS", "runs"] == 2  # of what finished ...
    assert rows.loc["VS", "planned"] == 4 and rows.loc["VS", "partial"]  # ... and said to be partial
    assert rows.loc["AS", "runs"] == 0 and rows.loc["AS", "planned"] == 4 and rows.loc["AS", "partial"]
    assert math.isnan(rows.loc["AS", "arrival_rate"])
