"""Films from recorded runs: the file has the frames and size asked for, and a frame's pixels show
the robot where the recorded signals put it."""

import json

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from biobot_cosim.cli import main
from biobot_cosim.paths import PAPER_SCENARIOS
from biobot_cosim.results import film


@pytest.fixture(scope="module")
def short_run(land_fmus, tmp_path_factory):
    out = tmp_path_factory.mktemp("film")
    code = main(
        [
            "run",
            str(PAPER_SCENARIOS["VG"]),
            "-o",
            str(out),
            "--set",
            "simulation.duration_s=1.5",
            "--set",
            "output.interval_s=0.05",
        ]
    )
    assert code == 0
    return out / "VG"


@pytest.mark.slow  # long (a process, a cluster or a build of its own): the slow tier, which CI runs too
def test_a_gif_and_an_mp4_have_the_frames_and_size_asked_for(short_run, tmp_path, capsys):
    # 1.5 s at speed 1 and 10 frames per second: a frame every 0.1 s, t = 0 .. 1.5: 16 frames
    assert main(["animate", str(short_run), "-o", str(tmp_path / "f.gif"), "--speed", "1", "--fps", "10", "-q"]) == 0
    assert "16 frames, 960 x 544 px" in capsys.readouterr().out
    # a leftover of issue 36: at fps 2.5 and speed 2.5 a 1.5 s beat spans 1.5 frames, said "2 frames per beat"
    assert main(["animate", str(short_run), "-o", str(tmp_path / "g.gif"), "--speed", "2.5", "--fps", "2.5", "-q"]) == 0
    assert "1.5 frames per beat" in capsys.readouterr().out
    with Image.open(tmp_path / "f.gif") as gif:
        assert gif.n_frames == 16 and gif.size == (960, 544)
    made = film.render(short_run, tmp_path / "f.mp4", speed=0.5, fps=4)  # a frame every 0.125 s: 13
    import imageio.v2 as imageio

    with imageio.get_reader(made.path) as reader:
        assert reader.count_frames() == 13 == made.n_frames
        assert reader.get_data(0).shape == (544, 960, 3)
    assert made.frame_times_s == pytest.approx(np.arange(13) * 0.125, abs=0.026)  # the nearest 0.05 s sample


def _moved_copy(run, tmp_path, speed_m_s):
    """The run's recording with everything carried along x at ``speed_m_s`` (a motion a pixel test can see)."""
    df = pd.read_csv(run / "timeseries.csv")
    for c in df.columns:
        if c.endswith("_x_m"):
            df[c] = df[c] + speed_m_s * df["t_s"]
    folder = tmp_path / "moved"
    folder.mkdir()
    df.to_csv(folder / "timeseries.csv", index=False)
    (folder / "metadata.json").write_text((run / "metadata.json").read_text())
    return folder


def _rod_pixel(frame):
    r, g, b = (frame[..., k].astype(int) for k in range(3))
    rows, cols = np.nonzero((r == 255) & (g == 0) & (b == 255))  # the rod marker's own colour
    assert len(rows) > 4
    return np.array([cols.mean(), rows.mean()])


def test_the_rod_midpoint_pixel_moves_as_the_recorded_position_does(short_run, tmp_path):
    data = film.load(_moved_copy(short_run, tmp_path, 2e-3))  # 2 mm/s: 3 mm over the run
    drawer = film.FrameDrawer(data)
    i, j = 0, len(data.t_s) - 1
    p_i, p_j = _rod_pixel(drawer.draw(i)), _rod_pixel(drawer.draw(j))
    want_i, want_j = drawer.to_pixel(data.rod_xy_m[[i, j]] * 1e3)
    assert p_i == pytest.approx(want_i, abs=1.5) and p_j == pytest.approx(want_j, abs=1.5)
    # the displacement in pixels is the recorded one (3 mm and a little) times the axes' scale
    scale = (want_j - want_i)[0] / ((data.rod_xy_m[j, 0] - data.rod_xy_m[i, 0]) * 1e3)
    assert (p_j - p_i)[0] == pytest.approx(scale * (data.rod_xy_m[j, 0] - data.rod_xy_m[i, 0]) * 1e3, abs=2.0)
    assert (p_j - p_i)[0] > 50  # it did move across the picture


def test_a_recording_without_the_film_columns_is_refused_naming_them(land_fmus, tmp_path, capsys):
    out = tmp_path / "o"
    sets = ["simulation.duration_s=0.2", "output.signals=['rod_*', 'heading_rad']"]
    assert main(["run", str(PAPER_SCENARIOS["VS"]), "-o", str(out), *sum((["--set", s] for s in sets), [])]) == 0
    capsys.readouterr()
    assert main(["animate", str(out / "VS"), "-o", str(tmp_path / "x.gif"), "-q"]) == 2
    err = capsys.readouterr().err
    assert str(out / "VS" / "timeseries.csv") in err and "L_rear_tip_x_m" in err
    assert not (tmp_path / "x.gif").exists()
    assert main(["animate", str(out / "VS"), "-o", str(tmp_path / "x.avi")]) == 2
    assert "a film is .mp4 or .gif" in capsys.readouterr().err


def test_the_film_draws_the_target_of_a_navigation_run(short_run, tmp_path):
    folder = _moved_copy(short_run, tmp_path, 0.0)
    meta = json.loads((folder / "metadata.json").read_text())
    meta["settings"]["environment"].update(kind="radial", O2_min=0.5, target_x_m=4e-3, target_y_m=0.0)
    (folder / "metadata.json").write_text(json.dumps(meta))
    drawer = film.FrameDrawer(film.load(folder))
    assert drawer.top.get_xlim()[1] >= 5.0  # the view reaches past the target (4 mm, +1 mm margin)
    frame = drawer.draw(0)
    col, row = drawer.to_pixel([[4.0, 0.0]])[0].round().astype(int)
    # the target's cross is drawn in black on the field
    patch = frame[row - 3 : row + 4, col - 3 : col + 4].astype(int)
    assert patch.sum(axis=2).min() < 100


def test_frame_counts_out_of_reason_are_refused_before_rendering(short_run, tmp_path, capsys):
    # 1.5 s at speed 0.001 and 10 000 fps would be 15 million frames; at speed 1000 a single one
    assert main(["animate", str(short_run), "-o", str(tmp_path / "a.mp4"), "--speed", "0.001", "--fps", "10000"]) == 2
    assert "ask for 15000001 frames" in capsys.readouterr().err
    assert main(["animate", str(short_run), "-o", str(tmp_path / "b.gif"), "--speed", "1000"]) == 2
    assert "give one frame" in capsys.readouterr().err
    # a GIF's delays are in hundredths of a second: 100 fps would be shown at 10 fps by most viewers
    assert main(["animate", str(short_run), "-o", str(tmp_path / "c.gif"), "--fps", "100"]) == 2
    assert "at most 50 frames per second" in capsys.readouterr().err
    assert not list(tmp_path.glob("*.gif")) and not list(tmp_path.glob("*.mp4"))


def test_a_cut_off_recording_still_makes_a_film_and_says_what_it_left_out(short_run, tmp_path):
    folder = tmp_path / "cut"
    folder.mkdir()
    text = (short_run / "timeseries.csv").read_text()
    (folder / "timeseries.csv").write_text(text[: len(text) - 200])  # a killed run's last line, half written
    (folder / "metadata.json").write_text((short_run / "metadata.json").read_text())
    with pytest.warns(UserWarning, match="1 damaged row"):
        made = film.render(folder, tmp_path / "cut.gif", speed=1, fps=4)
    assert made.n_frames == 6  # t = 0 .. 1.25 s: the last sample (1.5 s) was the one cut off


def test_at_the_default_speed_a_beat_spans_ten_frames_and_a_paper_run_films_in_under_40_s(short_run, tmp_path):
    # the gait is what a viewer wants to see: a 1.5 s beat on at least 10 frames (issue 22), while a
    # 60 s paper run still gives a film of under 40 s
    made = film.render(short_run, tmp_path / "d.gif")
    spacing_s = float(np.median(np.diff(made.frame_times_s)))
    assert 1.5 / spacing_s >= 10
    assert made.frames_per_beat == pytest.approx(1.5 / spacing_s, rel=0.05)  # 0.05 s samples round the times
    assert film.frame_count(np.array([0.0, 60.0]), film.SPEED, film.FPS) / film.FPS < 40


def test_the_side_view_multiplies_every_segment_angle_and_keeps_its_length(short_run):
    # the bending drawn is the recorded one times BEND_EXAGGERATION: each segment's angle to the
    # ground, with its length kept (so 3-4 degrees show as 30-40), the rod's point left in place
    data = film.load(short_run)
    drawer = film.FrameDrawer(data)
    k = film.BEND_EXAGGERATION
    i = int(np.argmax(np.ptp(data.arms_m[:, 0, :, 2], axis=1)))  # the most bent sample of the left arm
    h = data.heading_rad[i]
    along = np.array([np.cos(h), np.sin(h)])
    a = (data.arms_m[i, 0, :, :2] - data.rod_xy_m[i]) @ along * 1e3
    z = data.arms_m[i, 0, :, 2] * 1e3
    a2, z2, _, _ = drawer.side_view_mm(i)
    angle, angle2 = np.arctan2(np.diff(z), np.diff(a)), np.arctan2(np.diff(z2), np.diff(a2))
    assert np.degrees(np.abs(angle)).max() > 1.0  # a beat bends the arm by degrees: the test sees it
    np.testing.assert_allclose(angle2, k * angle, atol=1e-9)
    np.testing.assert_allclose(np.hypot(np.diff(a2), np.diff(z2)), np.hypot(np.diff(a), np.diff(z)), rtol=1e-9)
    np.testing.assert_allclose(0.5 * (z2[2] + z2[3]), 0.5 * (z[2] + z[3]), atol=1e-12)


@pytest.mark.slow  # long (a process, a cluster or a build of its own): the slow tier, which CI runs too
def test_the_report_films_every_run_on_parallel_processes(short_run, tmp_path):
    # `report --films` (make paper) renders one film per run, one process per core: each file whole
    import shutil

    other = tmp_path / "other" / "VG"
    shutil.copytree(short_run, other)
    out = tmp_path / "report"
    assert main(["report", str(short_run), str(other), "-o", str(out), "--films"]) == 0
    films = sorted((out / "films").glob("*.mp4"))
    assert len(films) == 2 and not list((out / "films").glob("*.partial*"))
    import imageio.v3 as iio

    for f in films:  # 1.5 s at 2.5 simulated s per film s and 20 fps: 13 frames
        assert len(list(iio.imiter(f))) == film.frame_count(np.array([0.0, 1.5]), film.SPEED, film.FPS)
