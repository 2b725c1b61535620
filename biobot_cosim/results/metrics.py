"""Metrics of a run (paper Section 2.6), computed from the recorded signals only.

Owns each metric as a small function of arrays (so each can be tested on a synthetic signal)
and ``compute_metrics``, which applies them to a run's time series given the few facts of the
run they need (``MetricsContext``). Units are in the keys.
"""

from __future__ import annotations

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


def compute_metrics(columns: list[str], data: np.ndarray, context: MetricsContext) -> dict:
    """All metrics of the paper's Section 2.6 from a run's recorded time series, by the paper's own
    definitions where its numbers show them (docs/modelling-choices.md), with the other readings
    beside them under their own names.

    - speed_um_s: distance / time at the end (the paper: speed x 60 s = distance in all four
      conditions); windowed_speed_um_s: straight-line displacement / time over t >= t_start.
    - power_uW: mean over t >= t_start of the sum over joints of |tau omega| (the paper's "absolute
      output power"); positive_power_uW and net_power_uW: of the summed joint power, its positive
      part and itself. cost_of_transport = power / (weight x speed).
    - heading_rate_deg_s: final heading / time (the paper: 0.107 deg/s = 6.4 deg / 60 s);
      fitted_heading_rate_deg_s: the least-squares slope over t >= t_start.
    - lateral_displacement_mm: sin(final heading) x distance (the paper: 0.184 mm = sin 6.4 deg x
      1.653 mm); lateral_deviation_mm: the measured displacement to the right.
    """
    col = {c: data[:, i] for i, c in enumerate(columns)}
    t = col["t_s"]
    t0 = context.t_start_s
    period = context.period_s
    if t[-1] < t0 + period:  # a short run: use all of it rather than nothing
        t0 = 0.0
    x, y = col["rod_x_m"], col["rod_y_m"]
    duration = float(t[-1] - t[0])
    distance = float(np.hypot(x[-1] - x[0], y[-1] - y[0]))
    speed = distance / duration if duration > 0 else float("nan")
    st = strides(t, x, y, period, t0)
    m = steady(t, t0)
    corner = [c for c in columns if "_corner_" in c and c.endswith("_Fn_N")]
    fn_corner = np.array([col[c][m].mean() for c in corner])
    dt = np.diff(t)
    power = mean_power(t, col["absolute_work_J"], t0)
    heading = col["heading_rad"]
    h0 = float(heading[0])  # the start heading: forward, lateral and turn are relative to it
    final_heading = float(np.degrees(-(heading[-1] - h0)))  # positive: turned right (towards low O2)
    dx, dy = float(x[-1] - x[0]), float(y[-1] - y[0])
    out = {
        "t_end_s": float(t[-1]),
        "metrics_t_start_s": t0,
        "speed_um_s": speed * 1e6,
        "windowed_speed_um_s": mean_speed(t, x, y, t0) * 1e6,
        "distance_mm": distance * 1e3,
        "forward_distance_mm": (dx * np.cos(h0) + dy * np.sin(h0)) * 1e3,
        "stride_um": float(np.mean(st) * 1e6) if len(st) else float("nan"),
        "stride_cov_percent": cov_percent(st),
        "mean_corner_Fn_uN": float(fn_corner.mean() * 1e6),
        "corner_Fn_uN": {c.removesuffix("_Fn_N"): float(f * 1e6) for c, f in zip(corner, fn_corner, strict=True)},
        "power_uW": power * 1e6,
        "positive_power_uW": mean_power(t, col["positive_work_J"], t0) * 1e6,
        "net_power_uW": mean_power(t, col["work_J"], t0) * 1e6,
        "cost_of_transport": float(power / (context.weight_N * speed)) if speed > 0 else float("nan"),
        "final_heading_deg": final_heading,
        "heading_rate_deg_s": final_heading / duration if duration > 0 else float("nan"),
        "fitted_heading_rate_deg_s": float(np.degrees(-heading_rate(t, heading, t0))),
        "lateral_displacement_mm": float(np.sin(np.radians(final_heading)) * distance * 1e3),
        "lateral_deviation_mm": (dx * np.sin(h0) - dy * np.cos(h0)) * 1e3,
        "mean_dt_s": float(np.mean(dt)) if len(dt) else float("nan"),
    }
    for side in ("L", "R"):
        joints = [j for j in JOINTS if j.startswith(side)]
        # the activation where the cell model reports it, else the torque magnitude
        alphas = [
            col[f"{j}_alpha"] if np.all(np.isfinite(col[f"{j}_alpha"])) else np.abs(col[f"{j}_tau_Nm"]) for j in joints
        ]
        out[f"phase_lags_{side}_s"] = phase_lags(t, alphas, period, t0)
        for j in joints:
            tau = np.abs(col[f"{j}_tau_Nm"][m])
            lam = col[f"{j}_lambda"][m]
            out[j] = {
                "peak_torque_uNm": float(tau.max() * 1e6),
                "peak_stress_kPa": float(tau.max() / (context.A_film_m2 * context.moment_arm_m) / 1e3),
                "peak_strain_percent": float(np.max(np.abs(lam - 1)) * 100),
            }
    # the paper's per-joint tables: the anterior joints (J3, J4) carry 1.55x (VS) the posterior ones' torque
    peak = {j: out[j]["peak_torque_uNm"] for j in JOINTS}
    posterior = np.mean([peak["L_J1"], peak["L_J2"]])
    out["anterior_posterior_torque_ratio"] = (
        float(np.mean([peak["L_J3"], peak["L_J4"]]) / posterior) if posterior > 0 else float("nan")
    )
    if context.target_m is not None:
        out.update(navigation(t, x, y, heading, context.target_m, context.target_radius_m, period))
    out["null_because"] = _reasons(out, len(st))
    return out


def navigation(t, x, y, heading, target_m, radius_m, period_s) -> dict:
    """The navigation metrics of a run towards ``target_m`` (world x, y):

    - time_to_target_s: when the rod midpoint first comes within ``radius_m`` of the target;
    - closest_approach_mm and its time; start_distance_mm: the distance at t = 0;
    - path_ratio: path length over the straight line between the path's ends, the path ending at
      arrival (else at the end of the run), from the position once per beat (the stepping within a
      beat, a few um back and forth, is not progress);
    - heading errors: the angle from the body's heading to the target's direction (positive: the
      target to the left), its mean magnitude until arrival (else over the whole run) and its value
      at the end (behind the robot, +-180, once it has passed the target).
    """
    d = np.hypot(x - target_m[0], y - target_m[1])
    inside = np.flatnonzero(d <= radius_m)
    arrival = float(t[inside[0]]) if len(inside) else float("nan")
    i_close = int(np.argmin(d))
    t_end = arrival if len(inside) else float(t[-1])
    marks = np.append(np.arange(t[0], t_end, period_s), t_end)
    px, py = np.interp(marks, t, x), np.interp(marks, t, y)
    path = float(np.sum(np.hypot(np.diff(px), np.diff(py))))
    chord = float(np.hypot(px[-1] - px[0], py[-1] - py[0]))
    bearing = np.arctan2(target_m[1] - y, target_m[0] - x)
    error = (bearing - heading + np.pi) % (2 * np.pi) - np.pi
    m = t <= t_end + 1e-12
    return {
        "time_to_target_s": arrival,
        "start_distance_mm": float(d[0] * 1e3),
        "closest_approach_mm": float(d[i_close] * 1e3),
        "closest_approach_t_s": float(t[i_close]),
        "path_ratio": path / chord if chord > 0 else float("nan"),
        "mean_abs_heading_error_deg": float(np.degrees(np.mean(np.abs(error[m])))) if m.any() else float("nan"),
        "final_heading_error_deg": float(np.degrees(error[-1])),
    }


def _reasons(metrics: dict, n_strides: int) -> dict[str, str]:
    """Why each metric that is not a number is not (metrics.json then holds null for it)."""
    known = {
        "stride_um": "no whole actuation cycle after metrics_t_start_s",
        "stride_cov_percent": "fewer than two strides after metrics_t_start_s",
        "cost_of_transport": "the robot did not move",
        "anterior_posterior_torque_ratio": "no torque at the posterior joints",
        "time_to_target_s": "the target was not reached",
        "path_ratio": "the robot did not move",
    }
    out = {}
    for key, value in metrics.items():
        values = value if isinstance(value, list) else [value]
        if any(isinstance(v, float) and not np.isfinite(v) for v in values):
            out[key] = known.get(
                key, "less than one whole actuation cycle" if key.startswith("phase_lags") else "not a finite number"
            )
    return out
