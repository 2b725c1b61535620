"""The robot in another FMI master: the exported SSP run by libcosim against the native orchestrator.

``compare_system`` exports the scenario (``ssp.export_ssp``), runs the package in libcosim
(libcosimpy ``CosimExecution.from_ssp_file``, in a child process: ``isolation``) and the native
orchestrator in the matching mode (Jacobi, torque held over the step, the physics step equal to the
communication step), and compares the rod trajectory and every joint's stretch and torque. The
native default (Gauss-Seidel) runs beside them, for scale. A table (CSV, Markdown) and a figure
go to the output folder.

libcosim's fixed-step algorithm is Jacobi: every component steps from t_k with the inputs it was
given at t_k, the outputs transferred after all have stepped. The mechanics FMU holds its torque
inputs over the step and gives the stretch and gains at t_k+1, exactly what the orchestrator's
Jacobi master does, so the two differ by rounding only. libcosim reports values after steps only:
the comparison starts at t = dt.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..cosim.checks import load_checked
from ..cosim.orchestrator import CoSimulation
from ..cosim.scenario import Scenario, load
from ..errors import FmuError, ScenarioError, SimulationError
from ..mechanics.robot import JOINT_IDS
from ..paths import make_output_dir, refuse_to_replace
from .isolation import in_child_process
from .ssp import MECHANICS, export_ssp
from .ssp_check import check_ssp, fmi_versions

# the agreement asked of libcosim against the native Jacobi run (issue 19): the rod position
# relative to the distance travelled, each joint's stretch and torque relative to its peak
LIMIT = 1e-6
MATCHING_MODE = ["simulation.master=jacobi", 'simulation.torque_hold="constant"']


@dataclass
class Trace:
    """One master's run: t (from dt), rod x y, heading, and per joint lambda and tau [N.m]."""

    t: np.ndarray
    rod: np.ndarray  # (n, 2)
    heading: np.ndarray
    stretch: np.ndarray  # (n, 8)
    tau: np.ndarray  # (n, 8)
    wall_s: float = 0.0  # the stepping alone
    startup_s: float = 0.0  # loading and initialisation


def matching_overrides(scenario: Scenario, duration_s: float | None) -> list[str]:
    """The --set lines that put a scenario in the mode an SSP master runs: Jacobi, the torque held,
    the physics step equal to the communication step (and the duration)."""
    sim = scenario.simulation
    out = list(MATCHING_MODE) + [f"simulation.dt_physics_s={sim.dt_comm_s!r}"]
    k = sim.kinematics_every
    if sim.n_sub > 1:  # the refreshes keep their period in time
        out += [
            f"simulation.kinematics_every={max(1, k // sim.n_sub)}",
            f"simulation.mass_matrix_every={max(1, sim.mass_matrix_every // sim.n_sub)}",
        ]
    if duration_s is not None:
        out.append(f"simulation.duration_s={duration_s!r}")
    return out


def run_native(scenario: Scenario, clock=None) -> Trace:
    """The orchestrator on ``scenario``, every communication point recorded; ``clock`` (k -> t_k, h_k):
    the time and step the cell FMUs are handed, another master's (``libcosim_clock``,
    ``running_sum_clock``), or None: k * dt and dt."""
    dt = scenario.simulation.dt_comm_s
    sc = load_checked(scenario.path, [*scenario.overrides, f"output.interval_s={dt!r}"])
    t0 = time.perf_counter()
    with CoSimulation(sc) as cs:
        cs.cell_clock = clock
        t1 = time.perf_counter()
        result = cs.run()
        if cs.stop_requested or result.message.startswith("stopped by signal"):  # Ctrl-C or SIGTERM: interrupted
            raise KeyboardInterrupt
    if not result.complete:
        raise SimulationError(f"the native run did not finish: {result.message}")
    col = {c: i for i, c in enumerate(result.columns)}
    d = result.data[1:]  # from t = dt, as libcosim reports
    return Trace(
        d[:, col["t_s"]],
        d[:, [col["rod_x_m"], col["rod_y_m"]]],
        d[:, col["heading_rad"]],
        d[:, [col[f"{j}_lambda"] for j in JOINT_IDS]],
        d[:, [col[f"{j}_tau_Nm"] for j in JOINT_IDS]],
        wall_s=result.timings_s["wall_s"],
        startup_s=t1 - t0,
    )


def libcosim_missing() -> str | None:
    try:
        import libcosimpy  # noqa: F401
    except ImportError:
        return "libcosimpy is not installed (pip install libcosimpy, or the dev extras)"
    return None


def _libcosim_run(
    ssp: str, step_s: float, n_steps: int, torque_scale: list[float], observe: bool, torque_outputs: list[str]
) -> dict:
    """The package through libcosim (in the child process); plain arrays back."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    t0 = time.perf_counter()
    ex = CosimExecution.from_ssp_file(ssp, step_size=int(round(step_s * 1e9)))
    mech = ex.slave_index_from_instance_name(MECHANICS)
    ref = {v.name.decode(): v.reference for v in ex.slave_variables(mech)}
    mech_refs = [ref[n] for n in ("rod_x_m", "rod_y_m", "heading_rad")] + [ref[f"{j}_lambda"] for j in JOINT_IDS]
    cells = [ex.slave_index_from_instance_name(j) for j in JOINT_IDS]
    cell_ref = []
    for c, torque in zip(cells, torque_outputs, strict=True):  # the outputs the export connected
        names = {v.name.decode(): v.reference for v in ex.slave_variables(c)}
        cell_ref.append(names[torque])
    observer = CosimObserver.create_last_value()
    ex.add_observer(observer)
    if not ex.step():  # the first step initialises: counted as start-up
        raise RuntimeError("libcosim: the first step failed")
    t1 = time.perf_counter()
    out = np.zeros((n_steps, 3 + 16))
    scale = np.asarray(torque_scale)

    def read(k):
        out[k, :11] = observer.last_real_values(mech, mech_refs)
        out[k, 11:] = [observer.last_real_values(c, [r])[0] for c, r in zip(cells, cell_ref, strict=True)] * scale

    if observe:
        read(0)
    for k in range(1, n_steps):
        if not ex.step():
            raise RuntimeError(f"libcosim: step {k + 1} (t = {(k + 1) * step_s:.6g} s) failed")
        if observe:
            read(k)
    if not observe:
        read(n_steps - 1)
    wall = time.perf_counter() - t1
    return {"data": out, "wall_s": wall, "startup_s": t1 - t0}


def omsimulator_missing() -> str | None:
    """Why OMSimulator cannot run here (None: its Python package imports, with its library)."""
    try:
        from OMSimulator import Capi  # noqa: F401
    except Exception as exc:  # noqa: BLE001 - an import error, or the library failing to load
        return (
            f"OMSimulator's Python package is not importable ({type(exc).__name__}: {exc}); it builds from "
            "its public source (docs/interop.md, 'OMSimulator'): put its lib/<arch> folder on PYTHONPATH"
        )
    return None


def _omsimulator_run(ssp: str, n_steps: int, torque_scale: list[float], torque_outputs: list[str]) -> dict:
    """The package through OMSimulator (in the child process): its library's SSP import (the path its
    command-line tool takes, which reads the package's step from the system's oms annotation), one
    master step at a time, every value read after each; plain arrays back, with the master's clock."""
    import ctypes
    import tempfile

    from OMSimulator import Capi

    lib = Capi.obj
    lib.oms_importFile.argtypes = [ctypes.c_char_p, ctypes.POINTER(ctypes.c_char_p)]
    lib.oms_getReal.argtypes = [ctypes.c_char_p, ctypes.POINTER(ctypes.c_double)]
    lib.oms_getTime.argtypes = [ctypes.c_char_p, ctypes.POINTER(ctypes.c_double)]
    lib.oms_getFixedStepSize.argtypes = [ctypes.c_char_p, ctypes.POINTER(ctypes.c_double)]
    lib.oms_setLoggingLevel(0)
    with tempfile.TemporaryDirectory(prefix="biobot_oms_") as tmp:  # where OMSimulator unpacks the FMUs
        lib.oms_setTempDirectory(tmp.encode())
        return _omsimulator_steps(lib, ssp, n_steps, torque_scale, torque_outputs)


def _omsimulator_steps(lib, ssp: str, n_steps: int, torque_scale: list[float], torque_outputs: list[str]) -> dict:
    """``_omsimulator_run`` inside its temporary folder: import, step, read, free."""
    import ctypes

    t0 = time.perf_counter()
    name = ctypes.c_char_p()
    if lib.oms_importFile(ssp.encode(), ctypes.byref(name)) != 0:
        raise RuntimeError("OMSimulator: the package did not import")
    model = name.value
    system = model + b"." + model  # the package's system has the scenario's name, as the model
    step = ctypes.c_double()
    lib.oms_getFixedStepSize(system, ctypes.byref(step))
    lib.oms_setResultFile(model, b"", 0)
    if lib.oms_instantiate(model) != 0 or lib.oms_initialize(model) != 0:
        raise RuntimeError("OMSimulator: instantiation or initialisation failed")
    mech = [b"rod_x_m", b"rod_y_m", b"heading_rad"] + [f"{j}_lambda".encode() for j in JOINT_IDS]
    crefs = [system + b"." + MECHANICS.encode() + b"." + v for v in mech]
    crefs += [system + f".{j}.{torque}".encode() for j, torque in zip(JOINT_IDS, torque_outputs, strict=True)]
    value, now = ctypes.c_double(), ctypes.c_double()
    out, clock = np.zeros((n_steps, len(crefs))), np.zeros(n_steps)
    t1 = time.perf_counter()
    for k in range(n_steps):
        if lib.oms_doStep(model) != 0:
            raise RuntimeError(f"OMSimulator: step {k + 1} failed")
        lib.oms_getTime(model, ctypes.byref(now))
        clock[k] = now.value
        for i, c in enumerate(crefs):
            lib.oms_getReal(c, ctypes.byref(value))
            out[k, i] = value.value
    wall = time.perf_counter() - t1
    lib.oms_terminate(model)
    lib.oms_delete(model)
    out[:, 11:] *= np.asarray(torque_scale)
    return {"data": out, "clock": clock, "step_s": step.value, "wall_s": wall, "startup_s": t1 - t0}


def run_omsimulator(ssp: Path, step_s: float, n_steps: int, export) -> Trace:
    """The SSP package through OMSimulator, in a child process; refused where its step is not the
    package's, or where it stopped before the end (it would say only 'info' and report success)."""
    missing = omsimulator_missing()
    if missing:
        raise FmuError(f"OMSimulator: {missing}")
    try:
        got = in_child_process(
            _omsimulator_run, str(ssp), n_steps, list(export.torque_scale), list(export.torque_outputs)
        )
    except RuntimeError as exc:
        raise SimulationError(f"{exc}") from None
    if abs(got["step_s"] - step_s) > 1e-12 * step_s:
        raise SimulationError(f"OMSimulator: it steps {got['step_s']!r} s, not the package's {step_s!r} s")
    reached = got["clock"][-1]
    if abs(reached - n_steps * step_s) > 1e-9 * step_s * n_steps:
        raise SimulationError(f"OMSimulator: it stopped at t = {reached:.6g} s, not {n_steps * step_s:.6g} s")
    d = got["data"]
    return Trace(got["clock"], d[:, :2], d[:, 2], d[:, 3:11], d[:, 11:], got["wall_s"], got["startup_s"])


def libcosim_clock(step_s: float):
    """libcosim's clock for the cells (k -> t_k, h_k): integer nanoseconds, handed over as doubles."""
    ns = int(round(step_s * 1e9))
    return lambda k: (k * ns / 1e9, (k + 1) * ns / 1e9 - k * ns / 1e9)


def running_sum_clock(step_s: float, n_steps: int):
    """OMSimulator's clock for the cells (k -> t_k, h_k): t_k+1 = t_k + h summed in doubles and cut at
    the stop time n * h (its fixed-step master's doStep), each FMU stepped from its own t_k by
    t_k+1 - t_k."""
    stop, t = n_steps * step_s, [0.0]
    for _ in range(n_steps):
        t.append(min(t[-1] + step_s, stop))
    return lambda k: (t[k], t[k + 1] - t[k])


def run_libcosim(ssp: Path, step_s: float, n_steps: int, export, observe: bool = True) -> Trace:
    """The SSP package through libcosim, in a child process (a pythonfmu binary may abort a process as
    it unloads). ``export``: what ``export_ssp`` returned (each joint's connected torque output and
    its scale to N.m). The caller refuses FMI 3.0 components first (``refuse_fmi3``): libcosimpy
    crashes on them."""
    missing = libcosim_missing()
    if missing:
        raise FmuError(f"libcosim: {missing}")
    try:
        got = in_child_process(
            _libcosim_run, str(ssp), step_s, n_steps, list(export.torque_scale), observe, list(export.torque_outputs)
        )
    except RuntimeError as exc:
        raise SimulationError(f"libcosim: {exc}") from None
    d = got["data"]
    t = np.arange(1, n_steps + 1) * step_s
    return Trace(t, d[:, :2], d[:, 2], d[:, 3:11], d[:, 11:], got["wall_s"], got["startup_s"])


def refuse_fmi3(package) -> None:
    bad = {n: v for n, v in fmi_versions(package).items() if not v.startswith("2")}
    if bad:
        names = ", ".join(f"{n} (FMI {v})" for n, v in bad.items())
        raise FmuError(f"libcosim imports FMI 2.0 FMUs only; the package has {names} (use builtin:<Model>)")


def differences(ref: Trace, other: Trace) -> dict[str, float]:
    """The measures of agreement: rod position (the end and the worst point, relative to the distance
    travelled), heading [rad], stretch (worst joint, relative to its largest strain |lambda - 1|: lambda
    itself is about 1, its excursion about 1e-3) and torque (worst joint, relative to its peak)."""
    travelled = np.linalg.norm(ref.rod[-1] - ref.rod[0]) or 1.0
    rod_err = np.linalg.norm(other.rod - ref.rod, axis=1)
    strain_peak = np.abs(ref.stretch - 1.0).max(axis=0)
    lam = np.abs(other.stretch - ref.stretch).max(axis=0) / np.where(strain_peak > 0, strain_peak, 1.0)
    tau_peak = np.abs(ref.tau).max(axis=0)
    tau = np.abs(other.tau - ref.tau).max(axis=0) / np.where(tau_peak > 0, tau_peak, 1.0)
    return {
        "rod_end": float(rod_err[-1] / travelled),
        "rod_max": float(rod_err.max() / travelled),
        "heading_rad": float(np.abs(other.heading - ref.heading).max()),
        "lambda": float(lam.max()),
        "tau": float(tau.max()),
    }


@dataclass
class SystemComparison:
    table: list[dict]
    written: list[Path]
    ok: bool
    traces: dict[str, Trace]
    notes: list[str] = field(default_factory=list)  # why a difference is expected, where one is


CONTROLLER_LAG_NOTE = (
    "the controller FMU is a component of its own in the package: a fixed-step master hands it the O2 and "
    "takes its gains one communication step later than the native run, which calls it within the step; the "
    "difference is that lag (docs/interop.md: with a controller FMU of its own)"
)


MASTER_CHOICES = ("libcosim", "omsimulator", "all")


def fmi3_twin(scenario: Scenario) -> Scenario | None:
    """The scenario with the FMI 3.0 builds of its cell FMUs (``builtin:fmi3/<Model>``), for a package all
    FMI 3.0; None where a cell FMU has none (a file of the user's, an arm or joint of its own)."""
    cell = scenario.cell
    own = [j for j in type(cell.joints).model_fields if getattr(getattr(cell.joints, j), "fmu", None)]
    if cell.left_fmu or cell.right_fmu or own or not cell.fmu.startswith("builtin:") or "fmi3/" in cell.fmu:
        return None
    return scenario.reread([f'cell.fmu="builtin:fmi3/{cell.fmu.removeprefix("builtin:")}"'])


def compare_system(
    scenario_path: Path,
    out_dir: Path,
    duration_s: float | None = None,
    overwrite: bool = False,
    master: str = "libcosim",
) -> SystemComparison:
    """Export, run in ``master`` (libcosim, omsimulator or all) and natively, compare, write the table and
    figure (into a new or empty ``out_dir``, or with ``overwrite`` over an earlier comparison's files).

    Each master's run is compared with the native Jacobi run on its own clock (k * dt, the limit 1e-6)
    and on that master's clock (libcosim's nanoseconds, OMSimulator's running sum: the difference that
    remains is the clock's, to the bit). OMSimulator runs the FMI 2.0 package and, where the cells have
    FMI 3.0 builds, the package with every FMU FMI 3.0.

    Raises:
        ScenarioError: the scenario does not load or does not export; FmuError: a missing build or
        master, a broken package; OutputError: ``out_dir`` cannot be written, or holds files and not
        ``overwrite``; SimulationError: the native or a master's run failed.
    """
    if master not in MASTER_CHOICES:
        raise FmuError(f"--master {master!r}: not one of {', '.join(MASTER_CHOICES)}")
    masters = ["libcosim", "omsimulator"] if master == "all" else [master]
    for m in masters:  # before anything is written or run: a master that is not here is said at once
        missing = libcosim_missing() if m == "libcosim" else omsimulator_missing()
        if missing:
            raise FmuError(f"{m}: {missing}")
    if duration_s is not None and not (
        isinstance(duration_s, int | float) and math.isfinite(duration_s) and duration_s > 0
    ):
        raise ScenarioError(f"--duration {duration_s!r}: a number of seconds above 0 (or none: the scenario's)")
    refuse_to_replace(out_dir, "interop folder", overwrite)
    # the scenario loaded and checked before the folder is made: bad input leaves nothing behind
    base = load(scenario_path, [f"simulation.duration_s={duration_s!r}"] if duration_s else None)  # its steps
    matching = matching_overrides(base, duration_s)
    jacobi = load_checked(scenario_path, matching)
    out_dir = make_output_dir(out_dir, "interop folder")
    sim = jacobi.simulation
    packages = [("FMI 2.0", jacobi, 2)]
    if "omsimulator" in masters:
        twin = fmi3_twin(jacobi)
        if twin is not None:
            packages.append(("FMI 3.0", twin, 3))
    exported = {}
    import tempfile

    for label, sc, version in packages:
        ssp = out_dir / f"{jacobi.name}{'' if version == 2 else '_fmi3'}.ssp"
        export = export_ssp(sc, ssp, overwrite=True, fmi_version=version)  # the folder was checked above
        with tempfile.TemporaryDirectory(prefix="biobot_ssp_check_") as tmp:
            check_ssp(ssp, Path(tmp))
        exported[label] = (ssp, export)
    native = run_native(jacobi)
    traces = {"native Jacobi": native}
    runs = []  # (name, trace, the native run on that master's clock)
    if "libcosim" in masters:
        ssp, export = exported["FMI 2.0"]
        with tempfile.TemporaryDirectory(prefix="biobot_ssp_check_") as tmp:
            refuse_fmi3(check_ssp(ssp, Path(tmp)))
        lib = run_libcosim(ssp, sim.dt_comm_s, sim.n_comm, export)
        runs.append(("libcosim (SSP)", lib, run_native(jacobi, libcosim_clock(sim.dt_comm_s))))
    if "omsimulator" in masters:
        on_its_clock = run_native(jacobi, running_sum_clock(sim.dt_comm_s, sim.n_comm))
        for label, (ssp, export) in exported.items():
            oms = run_omsimulator(ssp, sim.dt_comm_s, sim.n_comm, export)
            runs.append((f"OMSimulator (SSP, {label})", oms, on_its_clock))
    rows = []
    for name, other, same_clock in runs:
        traces[name] = other
        # the limit: against the native run on the master's own clock (the whole difference that can be
        # the package's); libcosim keeps today's limit on the plain clock too (its nanoseconds are that close)
        plain_limit = LIMIT if name.startswith("libcosim") else None
        for reference, limit in ((native, plain_limit), (same_clock, LIMIT)):
            for q, value in differences(reference, other).items():
                rows.append(
                    {
                        "master": name if reference is native else f"{name} vs native on its clock",
                        "quantity": q,
                        "difference": value,
                        "limit": limit,
                        "within": None if limit is None else bool(value <= limit),
                    }
                )
    gauss = run_native(jacobi.reread(["simulation.master=gauss-seidel"]))  # the native default beside them
    traces["native Gauss-Seidel"] = gauss
    rows += [
        {"master": "native Gauss-Seidel", "quantity": q, "difference": v, "limit": None, "within": None}
        for q, v in differences(native, gauss).items()
    ]
    ok = all(r["within"] for r in rows if r["within"] is not None)
    written = _write(rows, traces, out_dir, jacobi)
    notes = [CONTROLLER_LAG_NOTE] if jacobi.settings.controller.law == "fmu" else []
    return SystemComparison(rows, written + [p for p, _ in exported.values()], ok, traces, notes)


_MEANING = {
    "rod_end": "rod position at the end, abs(difference) / distance travelled",
    "rod_max": "rod position, worst time, abs(difference) / distance travelled",
    "heading_rad": "heading, worst time [rad]",
    "lambda": "film stretch, worst joint and time, / its largest strain abs(lambda - 1)",
    "tau": "joint torque, worst joint and time, / its peak",
}


def _write(rows, traces, out_dir: Path, scenario: Scenario) -> list[Path]:
    import csv

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    csv_path, md_path, png = (out_dir / f"system_{scenario.name}.{ext}" for ext in ("csv", "md", "png"))
    with csv_path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    lines = [
        f"Against the native orchestrator in Jacobi mode ({scenario.name}, {scenario.simulation.duration_s:g} s, "
        f"dt = {scenario.simulation.dt_comm_s:g} s)",
        "",
        "| master | quantity | difference | limit | ok |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        ok = "" if r["within"] is None else ("yes" if r["within"] else "NO")
        limit = "" if r["limit"] is None else f"{r['limit']:g}"
        lines.append(f"| {r['master']} | {_MEANING[r['quantity']]} | {r['difference']:.3g} | {limit} | {ok} |")
    n = len(traces["native Jacobi"].t)
    lines += ["", "| run | wall per step [us] | start-up [s] |", "|---|---|---|"]
    lines += [f"| {name} | {tr.wall_s / max(n, 1) * 1e6:.0f} | {tr.startup_s:.2f} |" for name, tr in traces.items()]
    md_path.write_text("\n".join(lines) + "\n")
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    native = traces["native Jacobi"]
    travelled = np.linalg.norm(native.rod[-1] - native.rod[0]) or 1.0
    planar = np.abs(native.rod[:, 1] - native.rod[0, 1]).max() > 0.01 * travelled  # a turning run: its path
    styles = ["-", "--", ":", "-.", (0, (1, 3))]
    for k, (name, tr) in enumerate(traces.items()):
        style, colour = styles[k % len(styles)], f"C{k}"
        if planar:
            a.plot(tr.rod[:, 0] * 1e3, tr.rod[:, 1] * 1e3, linestyle=style, color=colour, label=name)
        else:
            a.plot(tr.t, tr.rod[:, 0] * 1e3, linestyle=style, color=colour, label=name)
        if tr is not native:
            err = np.linalg.norm(tr.rod - native.rod, axis=1)
            b.semilogy(tr.t, np.maximum(err, 1e-18), linestyle=style, color=colour, label=f"{name} - native Jacobi")
    a.set_xlabel("rod x [mm]" if planar else "t [s]")
    a.set_ylabel("rod y [mm]" if planar else "rod x [mm]")
    a.set_title("rod path" if planar else "rod position along the heading")
    a.legend()
    b.set_xlabel("t [s]")
    b.set_ylabel("|rod position difference| [m] (1e-18: none)")
    b.set_title("difference to the native Jacobi run")
    b.legend()
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return [csv_path, md_path, png]
