"""Pre-pacing: the import's own runs of the first-built FMU at rest (lambda = 1), to a steady state.

Takes the prepared model, the FMI 2.0 FMU of the first build and the beat; runs one beat, or
``--prepace-beats`` beats, or a free (spontaneously beating) model through its upstrokes; gives a
``Beats``: the figures of the last beat (peak T_active and its time, the Ca2+ range), the start values
the second build takes (the states at the end, the Ca2+ range of alpha) and the states stored over the
last beat (a joint starts at its phase of them). A state that turns non-finite at the chosen step is an
``ImportFailure`` that names it. ``check_runs`` bounds the work of these runs before anything is built.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from ...errors import FmuError
from .common import ImportFailure, Prepared

# states stored over the last pre-paced beat: a joint starts at its phase of the limit cycle
LIMIT_CYCLE_SAMPLES = 100
# the import's own runs (a beat or the pre-pacing, and a free model's search for its cycle), in internal
# steps of the solver: at about 1 us each (Beeler-Reuter 1977 + Land 2017 measured 0.7-0.9 us; more for a
# larger model) a warning beyond 1e7 (10 s), refused beyond 3e7 (30 s); the benchmark's reference, RK4
# at the budget's 1 us over 10 beats of 1.5 s, is 1.5e7
WARN_IMPORT_STEPS = 1e7
MAX_IMPORT_STEPS = 3e7
# a free model's search for its cycle stops after this much simulated time (run_free)
FREE_LIMIT_S = 120.0


@dataclass
class Beats:
    beat: dict  # figures of the last beat (or cycle)
    overrides: dict = field(default_factory=dict)  # start values of the second build: states, Ca range
    cycle: list | None = None  # the states at LIMIT_CYCLE_SAMPLES points of the last beat, for model.c
    cycle_period: float | None = None  # its length [s]
    free_cycle_s: float | None = None  # a free model's own cycle [s] (the table's T_cycle)


def runs_free(prep: Prepared, prepace_beats: int) -> bool:
    """Whether the import runs the model free in search of its own cycle (run_free)."""
    own_phase = any(e.name == "phase_offset" for e in prep.parameters)  # a model with its own phase
    return prepace_beats > 0 and prep.pacing is None and prep.membrane_potential is not None and not own_phase


def check_runs(prep: Prepared, path: Path, prepace_beats: int, period: float, step_s: float, given: list) -> None:
    """The work of the import's runs, before any: at most MAX_IMPORT_STEPS internal steps (a warning from
    WARN_IMPORT_STEPS). ``--prepace-beats`` on a model without states is said in a note."""
    beats = max(prepace_beats, 1)
    sim = beats * period
    runs = f"{beats} beat(s) of {period:g} s"
    if runs_free(prep, prepace_beats):
        sim += FREE_LIMIT_S
        runs += f" and up to {FREE_LIMIT_S:g} s of the free model's search for its cycle"
    steps = sim / min(step_s, 1e-3)  # the runs sample every 1 ms at most: one internal step at least each
    options = " ".join(given) or f"--step {step_s:g} (the default)"
    text = f"the import's runs ({runs}) take {'up to ' if 'up to' in runs else ''}{steps:.3g} internal steps"
    if steps > MAX_IMPORT_STEPS:
        raise ImportFailure(
            f"{path}: {options}: {text}, more than {MAX_IMPORT_STEPS:.0e} (about {MAX_IMPORT_STEPS * 1e-6:.0f} s "
            "at 1 us a step): choose a larger --step or fewer --prepace-beats"
        )
    if steps > WARN_IMPORT_STEPS:
        warnings.warn(
            f"{path}: {options}: {text}: about {steps * 1e-6:.0f} s at 1 us a step", UserWarning, stacklevel=3
        )
    if prepace_beats > 0 and not prep.states:
        prep.notes.append(f"--prepace-beats {prepace_beats}: the model has no states: there is nothing to pre-pace")


def run(prep: Prepared, fmu: Path, path: Path, prepace_beats: int, period: float, solver: str, step_s: float) -> Beats:
    """The runs of the first-built FMU and what the second build takes from them; their notes go to
    ``prep.notes``."""
    state_names = [e.name for e in prep.states]
    try:
        last = run_beats(fmu, max(prepace_beats, 1), period, min(1e-3, period / 100), state_names)
    except FmuError as exc:
        m = re.search(r"state (\w+) became (\S+) in the step from t = (\S+) s", str(exc))
        if m:
            state = {e.name: e.var.qname() for e in prep.states}.get(m.group(1), m.group(1))
            other = "rk4" if solver == "rush-larsen" else "rush-larsen"
            raise ImportFailure(
                f"{path}: state {state} became {m.group(2)} at t = {m.group(3)} s with the {solver} solver "
                f"at an internal step of {step_s:g} s: choose a smaller --step (or --solver {other})"
            ) from None
        raise
    notes = prep.notes
    beats = Beats(last["beat"])
    free = None
    if runs_free(prep, prepace_beats):
        free = run_free(fmu, prepace_beats, state_names)
        if free is None:
            notes.append("the model is not paced and does not beat by itself: it starts at its start values")
        else:
            last = free
            beats = Beats(free["beat"], free_cycle_s=free["period"])
            beats.overrides.update(free["states"])
            notes.append(
                f"the model beats by itself every {free['period']:.4g} s ({1 / free['period']:.3g} Hz): "
                f"run through {max(prepace_beats, 2)} upstrokes, it starts at the last one; phase_offset moves "
                f"each joint along this stored cycle ({LIMIT_CYCLE_SAMPLES} states)"
            )
    elif prepace_beats > 0 and prep.states:
        beats.overrides.update(last["states"])
        notes.append(f"pre-paced for {prepace_beats} beat(s) of {period:g} s: the states start at the end of the last")
    if "Ca_min_uM" in beats.beat and not any(e.name == "Ca_diastolic" for e in prep.parameters):
        beats.overrides["Ca_diastolic"] = beats.beat["Ca_min_uM"]
        beats.overrides["Ca_systolic"] = beats.beat["Ca_max_uM"]
        notes.append(
            f"Ca_diastolic, Ca_systolic of alpha: {beats.beat['Ca_min_uM']:.4g}, {beats.beat['Ca_max_uM']:.4g} uM "
            "(the range of the "
            + ("last cycle)" if free else "last pre-paced beat)" if prepace_beats else "first beat)")
        )
    if free is not None and prep.states:
        beats.cycle, beats.cycle_period = free["cycle"], free["period"]
    if prepace_beats > 0 and prep.pacing is not None and prep.states:
        beats.cycle, beats.cycle_period = last["cycle"], period
        notes.append(
            f"each joint starts at its phase of the last pre-paced beat ({LIMIT_CYCLE_SAMPLES} stored states), "
            f"while T_period = {period:g} s"
        )
    return beats


def run_beats(fmu: Path, beats: int, period: float, sample_dt: float, states: list[str]) -> dict:
    """Run the FMU for ``beats`` beats at rest (lambda = 1); the states at the end and the figures of
    the last beat (Ca range, peak T_active and its time)."""
    import numpy as np

    from ...fmi.instance import FmuInstance

    outputs = ["T_active"] + (["Ca"] if "Ca" in _names(fmu) else [])
    with FmuInstance(fmu, "prepace", inputs=["lambda", "dlambda_dt"], outputs=outputs) as inst:
        inst.initialize(0.0)
        t = 0.0
        for _ in range(max(beats - 1, 0)):
            inst.exchange(t, period, np.array([1.0, 0.0]))
            t += period
        per = max(1, round(period / sample_dt / LIMIT_CYCLE_SAMPLES))
        n = per * LIMIT_CYCLE_SAMPLES
        rows, cycle = [], []
        for k in range(n):
            if k % per == 0:  # the state at the start of each of the cycle's equal parts
                cycle.append([inst.get([s])[s] for s in states])
            out = inst.exchange(t, period / n, np.array([1.0, 0.0]))
            t += period / n
            rows.append((t, *out))
        final = inst.get(states)
    arr = np.array(rows)
    k = int(np.argmax(arr[:, 1]))
    beat = {
        "peak_T_active_kPa": float(arr[k, 1]),
        "time_to_peak_s": float(arr[k, 0] - (t - period)),
    }
    if "Ca" in outputs:
        beat["Ca_min_uM"] = float(arr[:, 2].min())
        beat["Ca_max_uM"] = float(arr[:, 2].max())
    return {"states": final, "beat": beat, "cycle": cycle}


def run_free(fmu: Path, cycles: int, states: list[str], dt: float = 1e-3, limit_s: float = FREE_LIMIT_S) -> dict | None:
    """Run a free (spontaneously beating) model at rest through ``cycles`` upstrokes of its V_m after a
    10 s probe; the state at the last upstroke (phase 0), the cycle length, the states over one cycle
    from there and that cycle's figures. None if it does not beat by itself within ``limit_s``."""
    import numpy as np

    from ...fmi.instance import FmuInstance

    outputs = ["V_m", "T_active"] + (["Ca"] if "Ca" in _names(fmu) else [])
    with FmuInstance(fmu, "free", inputs=["lambda", "dlambda_dt"], outputs=outputs) as inst:
        inst.initialize(0.0)
        probe = round(10.0 / dt)
        v = np.array([inst.exchange(k * dt, dt, np.array([1.0, 0.0]))[0] for k in range(probe)])
        late = v[probe // 2 :]
        if late.max() - late.min() < 1.0:  # mV: no action potentials
            return None
        threshold = 0.5 * (late.max() + late.min())
        t, last, ups = probe * dt, v[-1], []
        while len(ups) < max(cycles, 2):
            if t > limit_s:
                return None
            now = inst.exchange(t, dt, np.array([1.0, 0.0]))[0]
            t += dt
            if last < threshold <= now:
                ups.append(t)
            last = now
        period = ups[-1] - ups[-2]
        start = inst.get(states)
        per = max(1, round(period / dt / LIMIT_CYCLE_SAMPLES))
        n, rows, cycle = per * LIMIT_CYCLE_SAMPLES, [], []
        for k in range(n):
            if k % per == 0:
                cycle.append([inst.get([s])[s] for s in states])
            rows.append((t + period / n, *inst.exchange(t, period / n, np.array([1.0, 0.0]))))
            t += period / n
    arr = np.array(rows)
    k = int(np.argmax(arr[:, 2]))
    beat = {"peak_T_active_kPa": float(arr[k, 2]), "time_to_peak_s": float(arr[k, 0] - (t - period)), "cycle_s": period}
    if "Ca" in outputs:
        beat["Ca_min_uM"], beat["Ca_max_uM"] = float(arr[:, 3].min()), float(arr[:, 3].max())
    return {"states": start, "beat": beat, "cycle": cycle, "period": period}


def _names(fmu: Path) -> set:
    from ...fmi.description import load_model_description

    return {v.name for v in load_model_description(fmu).modelVariables}
