"""Films of a run, rendered from its recorded signals (no rerun).

A frame shows a top view (the arms' outlines through their joints, the rod, the ten legs coloured
by normal force or by stick/slip, the trail of the rod midpoint, the O2 field behind and the
target if any) and a side view of the left arm with its bending exaggerated (every segment's
angle to the ground times ``BEND_EXAGGERATION``, written on the frame: the films bend 3-4 degrees),
with the time, the beat's phase and the speed over the last beat. ``render`` writes MP4
(imageio-ffmpeg) or GIF (Pillow). At the defaults (``SPEED``, ``FPS``) a 1.5 s beat spans 12
frames and a 60 s run makes a 24 s film. Only the moving artists are drawn per frame (the axes,
the O2 field and the labels once, as a background).

The recorder keeps what a frame needs at the output decimation: ``<arm>_<point>_<axis>_m`` for
the arms, ``<leg>_<axis>_m``, ``<leg>_Fn_N`` and ``<leg>_v_fwd_m_s`` for the legs.
"""

from __future__ import annotations

import contextlib
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..environment.oxygen import field_image
from ..errors import OutputError
from ..paths import ensure_writable_file
from ..words import CLI_WORDS, Words
from .store import folder_state, read_json_object, read_timeseries

ARM_POINTS = ("rear_tip", "J1", "J2", "J3", "J4", "front_tip")
SIDES = ("L", "R")
ROD_COLOUR = (1.0, 0.0, 1.0)  # magenta, drawn without antialiasing: the rod midpoint's pixels
SIZE_PX = (960, 544)  # divisible by 16, as H.264 wants
FORMATS = (".mp4", ".gif")
MAX_FRAMES = 20000  # about 17 minutes of film at 20 frames per second
SPEED = 2.5  # simulated seconds per second of film: a 1.5 s beat on 12 frames at FPS
FPS = 20.0
BEND_EXAGGERATION = 10.0  # the side view's segment angles: 3-4 degrees of bending become 30-40


def slip_band_m_s(friction: dict) -> float:
    """The slip speed below which a leg is drawn as sticking: the friction law's own band (the paper's
    law: v_reg_m_s; the coulomb law: eps_m_s)."""
    from ..mechanics.force_laws import FrictionParameters

    f = FrictionParameters.model_validate(friction)
    return f.eps_m_s if f.law == "coulomb" else f.v_reg_m_s


@dataclass(frozen=True)
class Film:
    """A rendered film: where, how many frames, their size and the simulated time of each."""

    path: Path
    n_frames: int
    size_px: tuple[int, int]  # width, height
    frame_times_s: np.ndarray
    frames_per_beat: float = 0.0  # the beat's period over the frames' spacing (0: the period is not known)


@dataclass
class FilmData:
    """The recorded series a film draws, one row per sample."""

    t_s: np.ndarray
    rod_xy_m: np.ndarray  # (n, 2)
    heading_rad: np.ndarray
    arms_m: np.ndarray  # (n, 2, 6, 3)
    legs_m: np.ndarray  # (n, n_leg, 3)
    leg_fn_N: np.ndarray  # (n, n_leg)
    leg_v_m_s: np.ndarray  # (n, n_leg)
    leg_names: list[str]
    settings: dict  # the scenario as it ran (metadata.json), may be empty
    name: str
    period_s: float = 0.0  # the beat's period (metadata.json's metrics context; 0: not known)


def load(folder: str | Path) -> FilmData:
    """The series of the run in ``folder`` that a film needs.

    Raises:
        OutputError: no time series, or it lacks the film's columns (named, with the pattern to
            record them).
    """
    folder = Path(folder)
    csv = folder / "timeseries.csv"
    if not csv.is_file():
        raise OutputError(f"{folder}: no timeseries.csv (not a run's result folder?)")
    try:
        df, dropped = read_timeseries(csv)
    except (OSError, ValueError) as exc:
        raise OutputError(f"{csv}: cannot read the time series: {exc}") from None
    if dropped:
        warnings.warn(f"{csv}: {dropped} damaged row(s) left out of the film", stacklevel=2)
    meta = read_json_object(folder / "metadata.json")[0] or {}
    legs = [c.removesuffix("_Fn_N") for c in df.columns if c.endswith("_Fn_N")]
    arm_cols = [f"{s}_{p}_{ax}_m" for s in SIDES for p in ARM_POINTS for ax in "xyz"]
    leg_cols = [f"{leg}_{ax}_m" for leg in legs for ax in "xyz"]
    need = ["t_s", "rod_x_m", "rod_y_m", "heading_rad", *arm_cols, *leg_cols, *(f"{leg}_v_fwd_m_s" for leg in legs)]
    missing = [c for c in need if c not in df.columns]
    if missing or not legs:
        shown = ", ".join(missing[:4]) + (f" and {len(missing) - 4} more" if len(missing) > 4 else "")
        raise OutputError(
            f"{csv}: lacks the columns a film needs ({shown or 'the legs'}); record them "
            "(output.signals unset, or with 'rod_*', 'heading_rad', 'L_*_m', 'R_*_m', '*_Fn_N', '*_v_fwd_m_s')"
        )
    if len(df) < 2:
        raise OutputError(f"{csv}: fewer than two samples, nothing to animate")
    n = len(df)
    return FilmData(
        t_s=df["t_s"].to_numpy(),
        rod_xy_m=df[["rod_x_m", "rod_y_m"]].to_numpy(),
        heading_rad=df["heading_rad"].to_numpy(),
        arms_m=df[arm_cols].to_numpy().reshape(n, 2, len(ARM_POINTS), 3),
        legs_m=df[leg_cols].to_numpy().reshape(n, len(legs), 3),
        leg_fn_N=df[[f"{leg}_Fn_N" for leg in legs]].to_numpy(),
        leg_v_m_s=df[[f"{leg}_v_fwd_m_s" for leg in legs]].to_numpy(),
        leg_names=legs,
        settings=meta.get("settings") or {},
        name=meta.get("scenario") or folder.name,
        period_s=_period_s(meta),
    )


def _period_s(meta: dict) -> float:
    period = (meta.get("metrics_context") or {}).get("period_s")
    return float(period) if isinstance(period, int | float) and math.isfinite(period) and period > 0 else 0.0


def frame_count(t_s: np.ndarray, speed: float, fps: float) -> int:
    """How many frames a film of samples ``t_s`` has at ``speed`` and ``fps`` (counted, not made)."""
    return int(math.floor((t_s[-1] - t_s[0]) / (speed / fps) + 1e-9)) + 1


def frame_times(t_s: np.ndarray, speed: float, fps: float) -> np.ndarray:
    """The simulated time of each frame: every speed / fps seconds from the first sample, to the last."""
    return t_s[0] + speed / fps * np.arange(frame_count(t_s, speed, fps))


class FrameDrawer:
    """The figure of a film, its artists updated frame by frame (matplotlib, Agg)."""

    def __init__(self, data: FilmData, colour_by: str = "force", size_px=SIZE_PX):
        import matplotlib

        matplotlib.use("Agg", force=False)
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.data = data
        self.colour_by = colour_by
        dpi = 100
        self.fig = Figure(figsize=(size_px[0] / dpi, size_px[1] / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        self.top = self.fig.add_axes([0.06, 0.09, 0.50, 0.84])
        self.colour_bar_axes = self.fig.add_axes([0.575, 0.09, 0.012, 0.84])
        self.colour_bar_axes.set_visible(False)  # until there is a field to show
        self.side = self.fig.add_axes([0.71, 0.52, 0.27, 0.36])
        self.text = self.fig.add_axes([0.68, 0.06, 0.30, 0.36])
        self.text.axis("off")
        self._setup_top()
        self._setup_side()
        self._left_legs = [k for k, n in enumerate(data.leg_names) if n.startswith("L_")]
        self.label = self.text.text(0.0, 0.9, "", va="top", family="monospace", fontsize=10)
        self._period_s = data.period_s
        self._moving = [
            self.trail,
            *self.arms,
            self.rod,
            self.legs,
            self.rod_marker,
            self.side_arm,
            self.side_legs,
            self.label,
        ]
        for artist in self._moving:  # drawn frame by frame over the background, not with it
            artist.set_animated(True)
        self._background = None

    # -- layout ----------------------------------------------------------------------------
    def _extent_mm(self):
        d = self.data
        pts = np.concatenate([d.arms_m[..., :2].reshape(-1, 2), d.legs_m[..., :2].reshape(-1, 2)]) * 1e3
        target = self._target_mm()
        if target is not None:
            pts = np.vstack([pts, target])
        lo, hi = pts.min(axis=0) - 1.0, pts.max(axis=0) + 1.0
        return lo, hi

    def _target_mm(self):
        env = self.data.settings.get("environment") or {}
        if env.get("target_x_m") is None or env.get("target_y_m") is None:
            return None
        return np.array([env["target_x_m"], env["target_y_m"]]) * 1e3

    def _setup_top(self):
        ax, d = self.top, self.data
        lo, hi = self._extent_mm()
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax.set_title(f"{d.name}: top view", fontsize=10)
        self._draw_field(lo, hi)
        target = self._target_mm()
        if target is not None:
            env = d.settings["environment"]
            r = env.get("target_radius_m", 5e-4) * 1e3
            from matplotlib.patches import Circle

            ax.add_patch(Circle(target, r, fill=False, color="k", lw=1.2, ls="--"))
            ax.plot(*target, "k+", ms=10)
        (self.trail,) = ax.plot([], [], color="0.2", lw=1.0)
        self.arms = [ax.plot([], [], "-o", color="0.35", lw=3, ms=3)[0] for _ in SIDES]
        (self.rod,) = ax.plot([], [], color="goldenrod", lw=2.5)
        self.legs = ax.scatter(np.zeros(len(d.leg_names)), np.zeros(len(d.leg_names)), s=28, zorder=4)
        fn_max = float(np.nanpercentile(d.leg_fn_N, 99))  # the colour scale's top (a brief spike saturates)
        fn_max = fn_max if np.isfinite(fn_max) else 1.0
        self.fn_max = fn_max if fn_max > 0 else 1.0
        (self.rod_marker,) = ax.plot([], [], "s", ms=5, color=ROD_COLOUR, mec=ROD_COLOUR, antialiased=False, zorder=6)

    def _draw_field(self, lo, hi):
        env = self.data.settings.get("environment")
        h0 = math.radians((self.data.settings.get("simulation") or {}).get("start_heading_deg", 0.0))
        values = field_image(env, (lo[0], hi[0]), (lo[1], hi[1]), start_heading_rad=h0) if env else None
        if values is None:
            return  # no field, a uniform one, or a grid file that moved: the film goes without
        im = self.top.imshow(
            values, origin="lower", extent=(lo[0], hi[0], lo[1], hi[1]), cmap="RdYlBu", alpha=0.55, aspect="auto"
        )
        self.colour_bar_axes.set_visible(True)
        self.fig.colorbar(im, cax=self.colour_bar_axes, label="O$_2$ (normalised)")

    def _setup_side(self):
        ax = self.side
        k = BEND_EXAGGERATION
        ax.set_title(f"left arm, side view: bending x{k:g}", fontsize=9)
        ax.set_xlabel("along the heading (mm)", fontsize=8)
        ax.set_ylabel("z (mm)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlim(-3.4, 3.4)
        ax.set_ylim(-1.6, 2.4)
        ax.axhline(0.0, color="0.5", lw=1)
        (self.side_arm,) = ax.plot([], [], "-o", color="0.35", lw=2, ms=3)
        (self.side_legs,) = ax.plot([], [], "o", color="tab:blue", ms=4)

    def side_view_mm(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The left arm and its legs in the side view at sample i [mm]: (arm along, arm z, legs along,
        legs z), every segment's angle to the ground times BEND_EXAGGERATION, its lengths kept, the
        point between J2 and J3 (the rod) where it is; a leg's height above the ground (its contact
        point's) exaggerated as much, at its place along the bent arm."""
        d = self.data
        h = d.heading_rad[i]
        along = np.array([math.cos(h), math.sin(h)])
        arm = d.arms_m[i, 0]
        a = (arm[:, :2] - d.rod_xy_m[i]) @ along * 1e3
        z = arm[:, 2] * 1e3
        da, dz = np.diff(a), np.diff(z)
        length, angle = np.hypot(da, dz), np.arctan2(dz, da)
        a_new = np.concatenate([[0.0], np.cumsum(length * np.cos(BEND_EXAGGERATION * angle))])
        z_new = np.concatenate([[0.0], np.cumsum(length * np.sin(BEND_EXAGGERATION * angle))])
        mid = len(a) // 2  # the rod sits between the middle joints (J2, J3)
        a_new += 0.5 * (a[mid - 1] + a[mid]) - 0.5 * (a_new[mid - 1] + a_new[mid])
        z_new += 0.5 * (z[mid - 1] + z[mid]) - 0.5 * (z_new[mid - 1] + z_new[mid])
        left = self._left_legs
        la = (d.legs_m[i, left, :2] - d.rod_xy_m[i]) @ along * 1e3
        # a leg where its place along the arm went; its height above the ground exaggerated as much
        s_cum = np.concatenate([[0.0], np.cumsum(length)])
        la_new = np.interp(np.interp(la, a, s_cum), s_cum, a_new)
        lz_new = BEND_EXAGGERATION * d.legs_m[i, left, 2] * 1e3
        return a_new, z_new, la_new, lz_new

    # -- a frame ---------------------------------------------------------------------------------
    def _leg_colours(self, i: int):
        import matplotlib

        d = self.data
        if self.colour_by == "slip":
            v_reg = slip_band_m_s(self.data.settings.get("friction") or {})
            v = d.leg_v_m_s[i]
            cols = np.where(v > v_reg, 0, np.where(v < -v_reg, 1, 2))
            palette = np.array([[0.1, 0.6, 0.1, 1.0], [0.85, 0.1, 0.1, 1.0], [0.3, 0.3, 0.3, 1.0]])
            return palette[cols]
        return matplotlib.colormaps["viridis"](np.clip(d.leg_fn_N[i] / self.fn_max, 0, 1))

    def draw(self, i: int) -> np.ndarray:
        """The RGB pixels (height, width, 3) of the frame at sample i."""
        d = self.data
        mm = 1e3
        self.trail.set_data(d.rod_xy_m[: i + 1, 0] * mm, d.rod_xy_m[: i + 1, 1] * mm)
        for line, arm in zip(self.arms, d.arms_m[i], strict=True):
            line.set_data(arm[:, 0] * mm, arm[:, 1] * mm)
        mids = 0.5 * (d.arms_m[i, :, 2, :2] + d.arms_m[i, :, 3, :2]) * mm
        self.rod.set_data(mids[:, 0], mids[:, 1])
        self.legs.set_offsets(d.legs_m[i, :, :2] * mm)
        self.legs.set_facecolors(self._leg_colours(i))
        self.rod_marker.set_data([d.rod_xy_m[i, 0] * mm], [d.rod_xy_m[i, 1] * mm])
        h = d.heading_rad[i]
        arm_a, arm_z, leg_a, leg_z = self.side_view_mm(i)
        self.side_arm.set_data(arm_a, arm_z)
        self.side_legs.set_data(leg_a, leg_z)
        self.label.set_text(
            f"t = {d.t_s[i]:6.2f} s   beat {self._beat_phase(i)}\n"
            f"speed {self._speed_um_s(i):6.1f} um/s (last beat)\n"
            f"heading {-math.degrees(h - d.heading_rad[0]):+6.2f} deg (+: right)\n"
            + (
                "legs: green slips forward,\n      red back, grey sticks"
                if self.colour_by == "slip"
                else f"legs: normal force,\n      purple 0 to yellow {self.fn_max * 1e6:.0f} uN"
            )
        )
        canvas = self.canvas
        if self._background is None:  # the first frame: all but the moving artists, kept as the background
            canvas.draw()
            self._background = canvas.copy_from_bbox(self.fig.bbox)
        else:
            canvas.restore_region(self._background)
        for artist in self._moving:
            artist.axes.draw_artist(artist)
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()

    def _beat_phase(self, i: int) -> str:
        """Which beat, and how far into it (the prescribed transient's period; '' if not known)."""
        period = self._period_s
        if not period:
            return ""
        n, frac = divmod(self.data.t_s[i] / period, 1.0)
        return f"{int(n) + 1} at {frac:4.0%}"

    def _speed_um_s(self, i: int) -> float:
        d = self.data
        period_s = self._period_s or 1.5
        j = int(np.searchsorted(d.t_s, d.t_s[i] - period_s))
        dt = d.t_s[i] - d.t_s[j]
        return float(np.hypot(*(d.rod_xy_m[i] - d.rod_xy_m[j])) / dt * 1e6) if dt > 0 else 0.0

    def to_pixel(self, xy_mm) -> np.ndarray:
        """Pixel (column, row from the top) of a top-view point [mm] in a drawn frame."""
        x, y = self.top.transData.transform(np.atleast_2d(xy_mm)).T
        height = self.canvas.get_width_height()[1]
        return np.column_stack([x, height - y])


def render(
    folder: str | Path,
    out_file: str | Path | None = None,
    *,
    speed: float | None = None,
    fps: float | None = None,
    colour_by: str = "force",
    progress: Callable[[int, int], None] | None = None,
    overwrite: bool = True,
    words: Words = CLI_WORDS,
) -> Film:
    """Render the run in ``folder`` to ``out_file`` (default: ``<folder>/film.mp4``); a file already at
    ``out_file`` only with ``overwrite`` (``words``: how the refusal names that option). The default
    file, the run's own film, is always replaced.

    ``speed``: simulated seconds per second of film (None: ``SPEED``); ``fps``: frames per second of
    film (None: ``FPS``). One frame
    shows the sample nearest its time. ``progress(done, total)`` is called after each frame. A run
    that is still running, was killed or stopped early is filmed as far as it was recorded, with a
    warning that says so. Interrupted (KeyboardInterrupt) or failed, it leaves no partial file.

    Raises:
        OutputError: the folder has no film data, a bad format or speed, or the file cannot be
            written (checked before any frame is drawn).
    """
    folder = Path(folder)
    if folder.is_file():
        raise OutputError(f"{folder}: is a file, not a run's result folder (give the folder that holds timeseries.csv)")
    speed = SPEED if speed is None else speed
    fps = FPS if fps is None else fps
    out = Path(out_file) if out_file is not None else folder / "film.mp4"
    if out.suffix.lower() not in FORMATS:
        raise OutputError(f"{out}: a film is .mp4 or .gif")
    if out_file is not None and not overwrite and out.exists():
        raise OutputError(
            f"{out}: a file of that name exists; {words.overwrite_option} to replace it, or give another name"
        )
    ensure_writable_file(out, "film")
    for name, value in (("speed", speed), ("fps", fps)):  # each named alone: fps 0 is not the speed's fault
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise OutputError(f"{name}: {value!r} is not a number")
        if not (value > 0 and math.isfinite(value)):
            raise OutputError(f"{name} {value:g}: must be a positive number")
    if out.suffix.lower() == ".gif" and fps > 50:
        raise OutputError(
            f"fps {fps:g}: a GIF's frame delays are in hundredths of a second and viewers slow delays under "
            "0.02 s down: at most 50 frames per second (or make an .mp4)"
        )
    if colour_by not in ("force", "slip"):
        raise OutputError(f"colour_by: {colour_by!r} is not 'force' or 'slip'")
    data = load(folder)
    unfinished = _unfinished(folder)
    if unfinished:
        warnings.warn(
            f"{folder}: the film is of an incomplete run ({unfinished}), up to t = {data.t_s[-1]:g} s", stacklevel=2
        )
    span = data.t_s[-1] - data.t_s[0]
    n_frames = frame_count(data.t_s, speed, fps)  # before the frames' times are made: 1e9 frames fit no memory
    if n_frames > MAX_FRAMES:
        raise OutputError(
            f"speed {speed:g} and fps {fps:g} ask for {n_frames} frames of this {span:g} s run; "
            f"at most {MAX_FRAMES}: raise the speed or lower the fps"
        )
    times = frame_times(data.t_s, speed, fps)
    if len(times) < 2:
        raise OutputError(f"speed {speed:g} and fps {fps:g} give one frame of this {span:g} s run: lower the speed")
    if len(times) > 2 * len(data.t_s):
        warnings.warn(
            f"{len(times)} frames from {len(data.t_s)} recorded samples: each sample shows in about "
            f"{len(times) / len(data.t_s):.0f} frames (record more often with output.interval_s, or raise --speed)",
            stacklevel=2,
        )
    rows = np.clip(np.searchsorted(data.t_s, times - 1e-9), 0, len(data.t_s) - 1)
    drawer = FrameDrawer(data, colour_by)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        if out.suffix.lower() == ".mp4":
            _write_mp4(out, drawer, rows, fps, progress)
        else:
            _write_gif(out, drawer, rows, fps, progress)
    except OSError as exc:
        raise OutputError(f"{out}: cannot write the film: {exc.strerror or exc}") from None
    w, h = drawer.canvas.get_width_height()
    return Film(out, len(rows), (w, h), data.t_s[rows], data.period_s * fps / speed)


def _unfinished(folder: Path) -> str:
    """Why the run in ``folder`` did not finish ("" if it did, or if nothing says)."""
    state = folder_state(folder)
    if state == "incomplete":
        message = (read_json_object(folder / "metadata.json")[0] or {}).get("message") or ""
        return message or "it stopped early"
    return {
        "running": "it is still running",
        "killed": "it was killed before it finished",
        "no metadata": "no metadata.json: it may have crashed",
        "unreadable metadata": f"its metadata.json {read_json_object(folder / 'metadata.json')[1]}",
    }.get(state, "")


def _write_mp4(out: Path, drawer: FrameDrawer, rows, fps, progress) -> None:
    import imageio.v2 as imageio

    tmp = out.with_name(out.name + ".partial.mp4")
    try:
        writer = imageio.get_writer(
            tmp, fps=fps, codec="libx264", quality=7, macro_block_size=16, ffmpeg_log_level="error"
        )
        try:
            with _interrupts_between_frames() as interrupted:
                for k, i in enumerate(rows):
                    try:
                        writer.append_data(drawer.draw(int(i)))
                    except Exception:  # ffmpeg got the Ctrl-C too and is gone: the interrupt, not its pipe
                        if interrupted():
                            raise KeyboardInterrupt from None
                        raise
                    if interrupted():  # Ctrl-C: taken between frames, never inside matplotlib's drawing
                        raise KeyboardInterrupt
                    if progress:
                        progress(k + 1, len(rows))
        except BaseException:
            _close_quietly(writer)
            raise
        writer.close()
        tmp.replace(out)
    except BaseException:  # interrupted (Ctrl-C) or failed: no partial file is left behind
        tmp.unlink(missing_ok=True)
        raise


@contextlib.contextmanager
def _interrupts_between_frames():
    """SIGINT (and SIGTERM) held while a frame is drawn: a KeyboardInterrupt raised inside matplotlib's
    renderer can surface as another error ("Invalid bounding box", exit 1); it is raised after the frame.
    Yields a callable: has a signal come? (Outside the main thread signals stay as they are.)"""
    import signal
    import threading

    came: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield lambda: False
        return
    old = {s: signal.signal(s, lambda signum, frame: came.append(signum)) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield lambda: bool(came)
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _close_quietly(writer) -> None:
    """Close an MP4 writer; after an interrupt its ffmpeg may be gone already (Ctrl-C reaches it too)."""
    try:
        writer.close()
    except (OSError, RuntimeError, ValueError):
        pass


def _write_gif(out: Path, drawer: FrameDrawer, rows, fps, progress) -> None:
    from PIL import Image

    frames = []
    for k, i in enumerate(rows):
        frames.append(Image.fromarray(drawer.draw(int(i))).quantize(colors=128, method=Image.Quantize.MEDIANCUT))
        if progress:
            progress(k + 1, len(rows))
    tmp = out.with_name(out.name + ".partial.gif")
    try:
        frames[0].save(tmp, save_all=True, append_images=frames[1:], duration=int(round(1000 / fps)), loop=0)
        tmp.replace(out)
    except BaseException:  # interrupted or failed: no partial file is left behind
        tmp.unlink(missing_ok=True)
        raise
