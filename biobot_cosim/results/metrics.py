"""Metrics of a run (paper Section 2.6), computed from the signals at every communication point.

Owns ``MetricsStream``, which the orchestrator feeds at every communication point (whatever
``output.interval_s``, so no peak or integral depends on how often rows are written) and which
keeps bounded state (sums, extremes, the positions once per beat), so a run of an hour needs no
more memory than one of a minute; ``compute_metrics``, the same on a recorded time series; and
each metric's definition as a small function of arrays (``mean_speed``, ``strides``,
``phase_lags``, ...), which the tests hold the stream to. Units are in the keys.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

JOINTS = tuple(f"{s}_{j}" for s in ("L", "R") for j in ("J1", "J2", "J3", "J4"))


@dataclass(frozen=True)
class MetricsContext:
    """What the metrics need besides the signals: the steady-state window, the beat period, the
    film geometry (stress = torque / (A d)), the robot's weight (cost of transport) and the
    navigation target, if any."""

    t_start_s: float
    period_s: float
    A_film_m2: float
    moment_arm_m: float
    weight_N: float
    target_m: tuple[float, float] | None = None  # the navigation target, world x, y
    target_radius_m: float = 5e-4

    def as_dict(self) -> dict:
        return asdict(self)


def steady(t: np.ndarray, t_start_s: float) -> np.ndarray:
    return t >= t_start_s - 1e-12


def mean_speed(t, x, y, t_start_s) -> float:
    """Mean speed [m/s] over t >= t_start: straight-line displacement / time."""
    m = steady(t, t_start_s)
    if m.sum() < 2:
        return float("nan")
    i0, i1 = np.flatnonzero(m)[[0, -1]]
    return float(np.hypot(x[i1] - x[i0], y[i1] - y[i0]) / (t[i1] - t[i0]))


def strides(t, x, y, period_s, t_start_s) -> np.ndarray:
    """Displacement [m] per actuation cycle, from the position sampled once per period."""
    marks = np.arange(t_start_s, t[-1] + 1e-9, period_s)
    px, py = np.interp(marks, t, x), np.interp(marks, t, y)
    return np.hypot(np.diff(px), np.diff(py))


def within_target(distance_m, radius_m):
    """Arrived: the rod midpoint within the target's radius (the one test of the navigation metrics and of
    ``simulation.stop_at_target``)."""
    return distance_m <= radius_m


def turning_radius_mm(speed_m_s: float, rate_deg_s: float) -> float:
    """The radius [mm] of a steady turn at ``speed_m_s`` and ``rate_deg_s`` (NaN without a turn)."""
    rate = abs(math.radians(rate_deg_s))
    return float(speed_m_s / rate * 1e3) if rate > 1e-12 and math.isfinite(speed_m_s) else float("nan")


def cov_percent(v) -> float:
    v = np.asarray(v)
    return float(100 * np.std(v) / np.mean(v)) if len(v) > 1 and np.mean(v) != 0 else float("nan")


def phase_lags(t, signals: list[np.ndarray], period_s: float, t_start_s: float) -> list[float]:
    """Mean delay [s] between adjacent signals reaching their peak in each cycle."""
    m = steady(t, t_start_s)
    tt = t[m]
    lags = []
    for a, b in zip(signals[:-1], signals[1:], strict=True):
        d = []
        for c0 in np.arange(tt[0], tt[-1] - period_s, period_s):
            w = (tt >= c0) & (tt < c0 + period_s)
            ta = tt[w][np.argmax(a[m][w])]
            tb = tt[w][np.argmax(b[m][w])]
            d.append((tb - ta) % period_s)
        lags.append(float(np.median(d)) if d else float("nan"))
    return lags


def heading_rate(t, heading, t_start_s) -> float:
    """Least-squares slope [rad/s] of the heading over t >= t_start."""
    m = steady(t, t_start_s)
    if m.sum() < 2:
        return float("nan")
    return float(np.polyfit(t[m], heading[m], 1)[0])


def mean_power(t, work, t_start_s) -> float:
    """Mean power [W] over t >= t_start, from a work signal [J] integrated inside the steps."""
    m = steady(t, t_start_s)
    if m.sum() < 2:
        return float("nan")
    return float((work[m][-1] - work[m][0]) / (t[m][-1] - t[m][0]))


METRIC_SIGNALS = (
    "t_s",
    "heading_rad",
    "rod_x_m",
    "rod_y_m",
    "work_J",
    "positive_work_J",
    "absolute_work_J",
    # then the corner legs' "<leg>_Fn_N"
    *(f"{j}_{s}" for s in ("tau_Nm", "lambda", "alpha") for j in JOINTS),
)


def metric_columns(columns: list[str]) -> list[str]:
    """The columns of a run's time series that the metrics read, in the order of the orchestrator's
    compact row: t, heading, rod x y, the three works, the corner legs' normal forces (in the order of
    ``columns``), then tau, lambda and alpha of the eight joints."""
    corner = [c for c in columns if c.endswith("_Fn_N") and "_corner_" in c]
    return [*METRIC_SIGNALS[:7], *corner, *METRIC_SIGNALS[7:]]


def window_note(planned_end_s: float, context: MetricsContext) -> str:
    """Why the steady-state window cannot be used for a run planned to end at ``planned_end_s`` ("": it can)."""
    need = context.t_start_s + context.period_s
    if planned_end_s + 1e-9 >= need:
        return ""
    return (
        f"the run ({planned_end_s:g} s) is shorter than output.metrics_t_start_s + one beat ({need:g} s): the "
        "steady-state metrics are over the whole run, the settling transient included"
        + (
            f", and the speed is over less than one beat ({context.period_s:g} s)"
            if planned_end_s < context.period_s
            else ""
        )
    )


class MetricsStream:
    """The metrics of a run from every communication point, fed as it runs, in bounded memory.

    Rows (the ``metric_columns`` of the time series, in that order) are buffered ``chunk_rows`` at a
    time and folded into running values: first and last samples, sums and extremes over the
    steady-state window, the positions once per beat (strides, path), the per-beat peaks of each
    joint's activation (phase lags). What it keeps grows only with the number of beats. The result
    does not depend on how often rows are written to the file: every communication point is seen.

    ``planned_end_s``: where the run is meant to end; a run shorter than the steady-state window plus
    one beat uses the whole run instead, and says so (``window_note``). A run cut short keeps the
    window it was planned with.
    """

    def __init__(
        self, columns: list[str], context: MetricsContext, planned_end_s: float | None = None, chunk_rows: int = 2048
    ):
        self.columns = list(columns)
        self.context = context
        index = {c: i for i, c in enumerate(self.columns)}
        missing = [c for c in METRIC_SIGNALS if c not in index]
        if missing:
            raise KeyError(f"the metrics need the signals {', '.join(missing)}")
        self._i = index
        self.corner = [c for c in self.columns if "_corner_" in c and c.endswith("_Fn_N")]
        self._corner_ix = [index[c] for c in self.corner]
        self._tau_ix = [index[f"{j}_tau_Nm"] for j in JOINTS]
        self._lam_ix = [index[f"{j}_lambda"] for j in JOINTS]
        self._alpha_ix = [index[f"{j}_alpha"] for j in JOINTS]
        self.note = window_note(planned_end_s, context) if planned_end_s is not None else ""
        self.t0 = 0.0 if self.note else context.t_start_s
        self.period = context.period_s
        self._buf = np.empty((chunk_rows, len(self.columns)))
        self._n_buf = 0
        self.n = 0
        self.first = self.last = None  # rows
        self.first_steady = None
        self.n_steady = 0
        self._fn_sum = np.zeros(len(self.corner))
        self._peak_tau = np.full(len(JOINTS), -np.inf)
        self._peak_strain = np.full(len(JOINTS), -np.inf)
        self._fit = np.zeros(5)  # n, sum dt, sum h, sum dt^2, sum dt h (dt = t - t0)
        self._alpha_finite = np.ones(len(JOINTS), dtype=bool)
        self._stride_marks: list[tuple[float, float]] = []  # positions at t0 + k period
        self._cycles: dict[int, np.ndarray] = {}  # beat index -> (2, 8, 2): alpha / |tau|, joint, (peak, time)
        self._tt0 = None  # the first steady sample's time: the beats start there
        target = context.target_m
        self._nav = None
        if target is not None:
            self._nav = {
                "arrival": math.nan,
                "closest": math.inf,
                "closest_t": math.nan,
                "marks": [],
                "err_sum": 0.0,
                "err_n": 0,
                "last_err": math.nan,
            }

    # -- feeding -----------------------------------------------------------------------------------
    def slot(self) -> np.ndarray:
        """The buffer row the next ``commit`` takes (to fill in place instead of ``push``)."""
        return self._buf[self._n_buf]

    def commit(self) -> None:
        self._n_buf += 1
        if self._n_buf == len(self._buf):
            self._fold(self._buf)
            self._n_buf = 0

    def at_target(self, row: np.ndarray) -> bool:
        """Is the rod midpoint of the metric row ``row`` within the target's radius (a context without a
        target: never)?"""
        if self.context.target_m is None:
            return False
        tx, ty = self.context.target_m
        d = np.hypot(row[self._i["rod_x_m"]] - tx, row[self._i["rod_y_m"]] - ty)
        return bool(within_target(d, self.context.target_radius_m))

    def push(self, row: np.ndarray) -> None:
        """One communication point (the metric columns' values)."""
        self.slot()[:] = row
        self.commit()

    def push_block(self, data: np.ndarray) -> MetricsStream:
        """Many rows at once (e.g. a whole recorded time series, every column of ``columns``)."""
        self.flush()
        if len(data):
            self._fold(np.asarray(data, dtype=float))
        return self

    def flush(self) -> None:
        if self._n_buf:
            self._fold(self._buf[: self._n_buf])
            self._n_buf = 0

    def _fold(self, d: np.ndarray) -> None:
        ix = self._i
        t, x, y = d[:, ix["t_s"]], d[:, ix["rod_x_m"]], d[:, ix["rod_y_m"]]
        prev = self.last
        if self.first is None:
            self.first = d[0].copy()
        self.n += len(d)
        self._alpha_finite &= np.isfinite(d[:, self._alpha_ix]).all(axis=0)
        # the rod's track through this chunk, from the last sample before it
        track = (
            (t, x, y)
            if prev is None
            else tuple(np.concatenate([[prev[ix[c]]], v]) for c, v in (("t_s", t), ("rod_x_m", x), ("rod_y_m", y)))
        )
        self._sample_marks(self._stride_marks, self.t0, track, float(t[-1]))  # strides: once per beat from t0
        m = t >= self.t0 - 1e-12
        if m.any():
            s = d[m]
            ts = t[m]
            if self.first_steady is None:
                self.first_steady = s[0].copy()
                self._tt0 = float(ts[0])
            self.n_steady += len(s)
            self._fn_sum += s[:, self._corner_ix].sum(axis=0)
            tau = np.abs(s[:, self._tau_ix])
            self._peak_tau = np.maximum(self._peak_tau, tau.max(axis=0))
            self._peak_strain = np.maximum(self._peak_strain, np.abs(s[:, self._lam_ix] - 1).max(axis=0))
            h = s[:, ix["heading_rad"]]
            dt = ts - self.t0
            self._fit += (len(s), dt.sum(), h.sum(), (dt * dt).sum(), (dt * h).sum())
            self._fold_cycles(ts, s[:, self._alpha_ix], tau)
        if self._nav is not None:
            self._fold_navigation(d, track)
        self.last = d[-1].copy()

    def _sample_marks(self, marks: list, start: float, track, end: float, before_end: bool = False) -> None:
        """Append to ``marks`` the rod's position at start + k period (k from len(marks): as numpy's
        arange) up to ``end`` (or strictly before it), interpolated along ``track`` (t, x, y)."""
        pt, px, py = track
        k = len(marks)
        while True:
            mark = start + k * self.period
            if mark > end or (before_end and mark >= end):
                return
            marks.append((float(np.interp(mark, pt, px)), float(np.interp(mark, pt, py))))
            k += 1

    def _fold_cycles(self, ts: np.ndarray, alpha: np.ndarray, tau: np.ndarray) -> None:
        """Each beat's peak (value and time) of each joint's activation and torque magnitude."""
        tt0, period = self._tt0, self.period
        beat = np.floor((ts - tt0) / period).astype(int)
        start = tt0 + beat * period
        beat -= ts < start  # the window of beat i is [tt0 + i period, its start + period)
        beat += ts >= tt0 + beat * period + period
        for b in sorted(set(beat.tolist())):  # not np.unique: it imports numpy.ma (7 ms of every run's start)
            w = beat == b
            tw = ts[w]
            cur = self._cycles.get(int(b))
            if cur is None:
                cur = np.full((2, len(JOINTS), 2), -np.inf)
                self._cycles[int(b)] = cur
            for kind, sig in enumerate((alpha[w], tau[w])):
                with np.errstate(invalid="ignore"):
                    arg = np.argmax(np.where(np.isnan(sig), -np.inf, sig), axis=0)
                peak = sig[arg, np.arange(sig.shape[1])]
                better = peak > cur[kind, :, 0]  # strictly: the first sample of a tied peak
                cur[kind, better, 0] = peak[better]
                cur[kind, better, 1] = tw[arg[better]]

    def _fold_navigation(self, d: np.ndarray, track) -> None:
        nav, ix = self._nav, self._i
        tx, ty = self.context.target_m
        t, x, y, h = d[:, ix["t_s"]], d[:, ix["rod_x_m"]], d[:, ix["rod_y_m"]], d[:, ix["heading_rad"]]
        dist = np.hypot(x - tx, y - ty)
        if self.n == len(d):
            nav["start"] = float(dist[0])
            nav["t_first"] = float(t[0])
        arrived_before = math.isfinite(nav["arrival"])
        inside = np.flatnonzero(within_target(dist, self.context.target_radius_m))
        i = int(np.argmin(dist))
        if dist[i] < nav["closest"]:
            nav["closest"], nav["closest_t"] = float(dist[i]), float(t[i])
        error = heading_error(tx - x, ty - y, h)
        nav["last_err"] = float(error[-1])
        if arrived_before:
            return
        if len(inside):
            nav["arrival"] = float(t[inside[0]])
            upto = inside[0] + 1
        else:
            upto = len(d)
        nav["err_sum"] += float(np.nansum(np.abs(error[:upto])))
        nav["err_n"] += int(np.count_nonzero(np.isfinite(error[:upto])))
        # the path once per beat from the start until arrival (else the end)
        end = nav["arrival"] if len(inside) else float(t[-1])
        self._sample_marks(nav["marks"], nav["t_first"], track, end, before_end=bool(len(inside)))
        if len(inside):
            nav["marks"].append((float(x[inside[0]]), float(y[inside[0]])))

    # -- the result ----------------------------------------------------------------------------
    def result(self) -> dict:
        """Every metric of the paper's Section 2.6 (``compute_metrics``) from what was fed."""
        self.flush()
        if self.n == 0:
            raise ValueError("no samples")
        ix, ctx = self._i, self.context
        first, last = self.first, self.last
        t_first, t_last = first[ix["t_s"]], last[ix["t_s"]]
        x0, y0, x1, y1 = first[ix["rod_x_m"]], first[ix["rod_y_m"]], last[ix["rod_x_m"]], last[ix["rod_y_m"]]
        t0, period = self.t0, self.period
        duration = float(t_last - t_first)
        distance = float(np.hypot(x1 - x0, y1 - y0))
        speed = distance / duration if duration > 0 else float("nan")
        marks = np.array(self._stride_marks).reshape(-1, 2)
        if t0 + len(marks) * period < t_last + 1e-9:  # a mark within 1e-9 s past the end: the end position
            marks = np.vstack([marks, [[x1, y1]]])
        st = np.hypot(np.diff(marks[:, 0]), np.diff(marks[:, 1])) if len(marks) > 1 else np.zeros(0)
        steady_n = self.n_steady
        fs = self.first_steady

        def window(name):  # (value at the window's first sample, at the last)
            return (fs[ix[name]], last[ix[name]]) if steady_n >= 2 else (math.nan, math.nan)

        t_w = window("t_s")

        def power_of(name):
            w0, w1 = window(name)
            return float((w1 - w0) / (t_w[1] - t_w[0])) if steady_n >= 2 else float("nan")

        xw, yw = window("rod_x_m"), window("rod_y_m")
        windowed = float(np.hypot(xw[1] - xw[0], yw[1] - yw[0]) / (t_w[1] - t_w[0])) if steady_n >= 2 else math.nan
        power = power_of("absolute_work_J")
        h0 = float(first[ix["heading_rad"]])
        final_heading = float(np.degrees(-(last[ix["heading_rad"]] - h0)))
        dx, dy = float(x1 - x0), float(y1 - y0)
        n, sx, sh, sxx, sxh = self._fit
        fitted = (n * sxh - sx * sh) / (n * sxx - sx * sx) if n >= 2 and n * sxx - sx * sx > 0 else math.nan
        fn = self._fn_sum / steady_n if steady_n else np.full(len(self.corner), math.nan)
        out = {
            "t_end_s": float(t_last),
            "metrics_t_start_s": t0,
            "speed_um_s": speed * 1e6,
            "windowed_speed_um_s": windowed * 1e6,
            "distance_mm": distance * 1e3,
            "forward_distance_mm": (dx * np.cos(h0) + dy * np.sin(h0)) * 1e3,
            "stride_um": float(np.mean(st) * 1e6) if len(st) else float("nan"),
            "stride_cov_percent": cov_percent(st),
            "mean_corner_Fn_uN": float(fn.mean() * 1e6) if len(fn) else float("nan"),
            "corner_Fn_uN": {c.removesuffix("_Fn_N"): float(f * 1e6) for c, f in zip(self.corner, fn, strict=True)},
            "power_uW": power * 1e6,
            "positive_power_uW": power_of("positive_work_J") * 1e6,
            "net_power_uW": power_of("work_J") * 1e6,
            "cost_of_transport": float(power / (ctx.weight_N * speed)) if speed > 0 else float("nan"),
            "final_heading_deg": final_heading,
            "heading_rate_deg_s": final_heading / duration if duration > 0 else float("nan"),
            "fitted_heading_rate_deg_s": float(np.degrees(-fitted)),
            "turning_radius_mm": turning_radius_mm(windowed, float(np.degrees(-fitted))),
            "lateral_displacement_mm": float(np.sin(np.radians(final_heading)) * distance * 1e3),
            "lateral_deviation_mm": (dx * np.sin(h0) - dy * np.cos(h0)) * 1e3,
            "mean_dt_s": duration / (self.n - 1) if self.n > 1 else float("nan"),
        }
        lags = self._lags(t_last)
        for side_i, side in enumerate(("L", "R")):
            out[f"phase_lags_{side}_s"] = lags[side_i]
            for jj in range(4):
                j = JOINTS[4 * side_i + jj]
                peak = self._peak_tau[4 * side_i + jj] if steady_n else math.nan
                strain = self._peak_strain[4 * side_i + jj] if steady_n else math.nan
                out[j] = {
                    "peak_torque_uNm": float(peak * 1e6),
                    "peak_stress_kPa": float(peak / (ctx.A_film_m2 * ctx.moment_arm_m) / 1e3),
                    "peak_strain_percent": float(strain * 100),
                }
        # the paper's per-joint tables: the anterior joints (J3, J4) carry 1.55x (VS) the posterior ones' torque
        peak = {j: out[j]["peak_torque_uNm"] for j in JOINTS}
        posterior = np.mean([peak["L_J1"], peak["L_J2"]])
        out["anterior_posterior_torque_ratio"] = (
            float(np.mean([peak["L_J3"], peak["L_J4"]]) / posterior) if posterior > 0 else float("nan")
        )
        if self._nav is not None:
            out.update(self._navigation_result(x1, y1))
        before = steady_n < 2  # the run ended before its steady-state window held two samples
        out["null_because"] = _reasons(out, len(st), float(t_last) if before else None, t0)
        if self.note:
            out["window_note"] = self.note
        elif before:
            out["window_note"] = (
                f"the run ended at t = {float(t_last):g} s, before the steady-state window from "
                f"output.metrics_t_start_s = {t0:g} s: the windowed metrics are null"
            )
        return out

    def _lags(self, t_last: float) -> list[list[float]]:
        """Per side, the median delay between adjacent joints' peaks over the whole beats (the beats
        that start before t_last - period, as ``phase_lags``)."""
        out = []
        if self._tt0 is None:
            return [[math.nan] * 3, [math.nan] * 3]
        beats = [b for b in sorted(self._cycles) if self._tt0 + b * self.period < t_last - self.period]
        # per joint: the activation where the cell model reports it throughout, else the torque magnitude
        kind = np.where(self._alpha_finite, 0, 1)
        times = np.array([[self._cycles[b][kind[j], j, 1] for j in range(len(JOINTS))] for b in beats]).reshape(
            -1, len(JOINTS)
        )
        for side_i in range(2):
            lags = []
            for a in range(3):
                ja, jb = 4 * side_i + a, 4 * side_i + a + 1
                d = (times[:, jb] - times[:, ja]) % self.period
                lags.append(float(np.median(d)) if len(d) else float("nan"))
            out.append(lags)
        return out

    def _navigation_result(self, x1: float, y1: float) -> dict:
        nav = self._nav
        marks = np.array(nav["marks"]).reshape(-1, 2)
        if not math.isfinite(nav["arrival"]):
            marks = np.vstack([marks, [[x1, y1]]])  # the path ends at the end of the run
        path = float(np.sum(np.hypot(np.diff(marks[:, 0]), np.diff(marks[:, 1])))) if len(marks) > 1 else 0.0
        chord = float(np.hypot(marks[-1, 0] - marks[0, 0], marks[-1, 1] - marks[0, 1])) if len(marks) else 0.0
        tx, ty = self.context.target_m
        d_end = float(np.hypot(marks[-1, 0] - tx, marks[-1, 1] - ty)) if len(marks) else nav["start"]
        t_end = nav["arrival"] if math.isfinite(nav["arrival"]) else float(self.last[self._i["t_s"]])
        return {
            "time_to_target_s": nav["arrival"],
            "start_distance_mm": nav["start"] * 1e3,
            "closest_approach_mm": nav["closest"] * 1e3,
            "closest_approach_t_s": nav["closest_t"],
            "path_ratio": path / chord if chord > 0 else float("nan"),
            "mean_abs_heading_error_deg": float(np.degrees(nav["err_sum"] / nav["err_n"]))
            if nav["err_n"]
            else float("nan"),
            "final_heading_error_deg": float(np.degrees(nav["last_err"])),
            **_progress_metrics(
                path, nav["start"], d_end, nav["arrival"], t_end - nav["t_first"], self.context.target_radius_m
            ),
        }


def flatten(metrics: dict, prefix: str = "") -> dict[str, float]:
    """Nested metrics as scalar columns: ``L_J1.peak_torque_uNm``, ``phase_lags_L_s.0`` (texts left out)."""
    out = {}
    for k, v in metrics.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, name + "."))
        elif isinstance(v, list | tuple):
            out.update({f"{name}.{i}": float(x) for i, x in enumerate(v)})
        elif isinstance(v, int | float | np.floating) and not isinstance(v, bool):
            out[name] = float(v)
    return out


def metric_names(columns: list[str], navigation: bool) -> list[str]:
    """The flattened names of every metric a run with these time-series columns reports (with the
    navigation metrics where it has a target), from the metrics of a synthetic two-sample series."""
    cols = metric_columns(columns)
    context = MetricsContext(5.0, 1.5, 1.0, 1.0, 1.0, (1.0, 0.0) if navigation else None)
    data = np.zeros((2, len(cols)))
    data[:, cols.index("t_s")] = (0.0, 10.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return list(flatten(compute_metrics(cols, data, context)))


def compute_metrics(columns: list[str], data: np.ndarray, context: MetricsContext, planned_end_s=None) -> dict:
    """All metrics of the paper's Section 2.6 from a run's time series (every row is a sample), by the
    paper's own definitions where its numbers show them (docs/modelling-choices.md), with the other
    readings beside them under their own names. ``planned_end_s`` (default: the last row's time)
    decides whether the steady-state window fits (``window_note``).

    - speed_um_s: distance / time at the end (the paper: speed x 60 s = distance in all four
      conditions); windowed_speed_um_s: straight-line displacement / time over t >= t_start.
    - power_uW: mean over t >= t_start of the sum over joints of |tau omega| (the paper's "absolute
      output power"); positive_power_uW and net_power_uW: of the summed joint power, its positive
      part and itself. cost_of_transport = power / (weight x speed).
    - final_heading_deg: the turn from the start heading at the run's end, positive clockwise seen from
      above (to the robot's right: the world heading ``heading_rad`` fell; the paper's sign, its VG robot
      turning away from the weakened arm); heading_rate_deg_s: final heading / time (the paper: 0.107
      deg/s = 6.4 deg / 60 s);
      fitted_heading_rate_deg_s: the least-squares slope over t >= t_start.
    - turning_radius_mm: windowed speed / |fitted heading rate| (the steady turn's radius; NaN where it
      does not turn; the chord for the arc: within 1 % for a turn of up to 28 deg in the window);
    - lateral_displacement_mm: sin(final heading) x distance (the paper: 0.184 mm = sin 6.4 deg x
      1.653 mm); lateral_deviation_mm: the measured displacement to the right.
    - peaks (torque, stress, strain) over t >= t_start; phase lags: the median delay between adjacent
      joints' per-beat activation peaks; corner loads: the mean over t >= t_start.
    """
    data = np.asarray(data, dtype=float)
    end = float(data[-1, columns.index("t_s")]) if planned_end_s is None and len(data) else planned_end_s
    stream = MetricsStream(columns, context, planned_end_s=end)
    return stream.push_block(data).result()


def navigation(t, x, y, heading, target_m, radius_m, period_s) -> dict:
    """The navigation metrics of a run towards ``target_m`` (world x, y):

    - time_to_target_s: when the rod midpoint first comes within ``radius_m`` of the target;
    - closest_approach_mm and its time; start_distance_mm: the distance at t = 0;
    - path_ratio: path length over the straight line between the path's ends, the path ending at
      arrival (else at the end of the run), from the position once per beat (the stepping within a
      beat, a few um back and forth, is not progress);
    - heading errors: the angle from the body's heading to the target's direction (positive: the
      target to the left), its mean magnitude until arrival (else over the whole run) and, as
      final_heading_error_deg, its value at the run's last sample (behind the robot, +-180, once it has
      passed the target; a run that stops at the target ends at its arrival);
    - chemotactic_index, final_distance_mm (at the path's end: at arrival, else at the run's end; a run
      that goes on past the target may end elsewhere), time_ratio: ``_progress_metrics``.
    """
    d = np.hypot(x - target_m[0], y - target_m[1])
    inside = np.flatnonzero(within_target(d, radius_m))
    arrival = float(t[inside[0]]) if len(inside) else float("nan")
    i_close = int(np.argmin(d))
    t_end = arrival if len(inside) else float(t[-1])
    marks = np.append(np.arange(t[0], t_end, period_s), t_end)
    px, py = np.interp(marks, t, x), np.interp(marks, t, y)
    path = float(np.sum(np.hypot(np.diff(px), np.diff(py))))
    chord = float(np.hypot(px[-1] - px[0], py[-1] - py[0]))
    error = heading_error(target_m[0] - x, target_m[1] - y, heading)
    m = (t <= t_end + 1e-12) & np.isfinite(error)
    d_end = float(np.hypot(px[-1] - target_m[0], py[-1] - target_m[1]))
    return {
        "time_to_target_s": arrival,
        "start_distance_mm": float(d[0] * 1e3),
        "closest_approach_mm": float(d[i_close] * 1e3),
        "closest_approach_t_s": float(t[i_close]),
        "path_ratio": path / chord if chord > 0 else float("nan"),
        "mean_abs_heading_error_deg": float(np.degrees(np.mean(np.abs(error[m])))) if m.any() else float("nan"),
        "final_heading_error_deg": float(np.degrees(error[-1])),
        **_progress_metrics(path, float(d[0]), d_end, arrival, t_end - float(t[0]), radius_m),
    }


def _progress_metrics(
    path_m: float, d_start_m: float, d_end_m: float, arrival_s: float, span_s: float, radius_m: float
):
    """The benchmark's progress metrics (docs/navigation.md), from the path once per beat up to arrival (else the
    end): chemotactic_index = (start distance - end distance) / path length (1: straight at the target, 0:
    no net progress, < 0: away; for a core the gradient points at it); final_distance_mm at the path's end;
    time_ratio = time to target / the straight-line time to the target's edge at the run's own mean speed
    (path / time): the same as the path over the straight distance to the edge."""
    speed = path_m / span_s if span_s > 0 else float("nan")
    straight_s = (d_start_m - radius_m) / speed if speed > 0 else float("nan")
    return {
        "chemotactic_index": (d_start_m - d_end_m) / path_m if path_m > 0 else float("nan"),
        "final_distance_mm": d_end_m * 1e3,
        "time_ratio": arrival_s / straight_s if math.isfinite(arrival_s) and straight_s > 0 else float("nan"),
    }


def heading_error(dx, dy, heading):
    """The heading's angle from the bearing to the target (+-pi) at each sample; NaN where the robot is on
    the target's centre (within 1 nm), where no bearing is defined."""
    dx, dy = np.asarray(dx, dtype=float), np.asarray(dy, dtype=float)
    error = (np.arctan2(dy, dx) - heading + np.pi) % (2 * np.pi) - np.pi
    return np.where(np.hypot(dx, dy) > 1e-9, error, np.nan)


def _reasons(metrics: dict, n_strides: int, ended_s: float | None = None, window_s: float = 0.0) -> dict[str, str]:
    """Why each metric that is not a number is not (metrics.json then holds null for it); ``ended_s``: the
    run ended there, before the steady-state window from ``window_s`` (its windowed metrics have no data)."""
    known = {
        "stride_um": "no whole actuation cycle after metrics_t_start_s",
        "stride_cov_percent": "fewer than two strides after metrics_t_start_s",
        "cost_of_transport": "the robot did not move",
        "anterior_posterior_torque_ratio": "no torque at the posterior joints",
        "time_to_target_s": "the target was not reached",
        "time_ratio": "the target was not reached",
        "path_ratio": "the robot did not move",
        "chemotactic_index": "the robot did not move",
        "final_heading_error_deg": "the robot is on the target's centre: no bearing to it",
        "mean_abs_heading_error_deg": "no bearing to the target up to the arrival: the robot was on its centre",
    }
    arrival = metrics.get("time_to_target_s")
    if isinstance(arrival, float) and math.isfinite(arrival) and arrival <= 1e-9:  # runs start at t = 0
        # it started inside the target: reached at once, no path and no straight-line time to compare
        known.update(
            time_ratio="the run started inside the target",
            path_ratio="the run started inside the target (no path)",
            chemotactic_index="the run started inside the target (no path)",
        )
    if ended_s is not None:  # every metric of the window: not the robot's doing, the run's end
        early = f"the run ended at t = {ended_s:g} s, before the steady-state window (from {window_s:g} s)"
        known.update(
            {
                k: early
                for k in ("stride_um", "stride_cov_percent", "cost_of_transport", "anterior_posterior_torque_ratio")
            }
        )
        default = early
    else:
        default = "not a finite number"
    out = {}
    for key, value in metrics.items():
        values = value if isinstance(value, list) else [value]
        if any(isinstance(v, float) and not np.isfinite(v) for v in values):
            out[key] = known.get(
                key,
                "less than one whole actuation cycle" if key.startswith("phase_lags") and ended_s is None else default,
            )
    return out
