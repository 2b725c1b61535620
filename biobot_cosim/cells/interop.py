"""Cross-tool validation of a cell model: the same protocol through several tools.

Owns the stretch protocols (isometric, length ramp) and one runner per tool: fmpy (FMI 2.0
and 3.0 co-simulation and model exchange, through ``FmuInstance``), fmpy's own model-exchange
simulation with CVode, libcosimpy (FMI 2.0) and rumoca (the Modelica twin in ``modelica/``).
Each runner returns a DataFrame of t_s and T_active_kPa (plus tau_Nm where the tool gives it).
``report`` writes the table of maximum differences and overlaid traces; ``compare`` does it all,
its output folder and FMUs checked first.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import BiobotError, FmuError
from ..fmi.instance import FmuInstance
from ..paths import MODELICA_DIR, make_output_dir, refuse_to_replace


@dataclass(frozen=True)
class StretchProtocol:
    """lambda(t) = lambda0 + ramp_rate * (clip(t, t_start, t_end) - t_start)."""

    name: str
    duration_s: float = 3.0
    lambda0: float = 1.0
    ramp_rate_per_s: float = 0.0
    t_ramp_start_s: float = 0.0
    t_ramp_end_s: float = 0.0

    def at(self, t_s: float) -> tuple[float, float]:
        """(lambda, dlambda_dt [1/s]) at t_s."""
        tc = min(max(t_s, self.t_ramp_start_s), self.t_ramp_end_s)
        lam = self.lambda0 + self.ramp_rate_per_s * (tc - self.t_ramp_start_s)
        rate = self.ramp_rate_per_s if self.t_ramp_start_s <= t_s < self.t_ramp_end_s else 0.0
        return lam, rate


PROTOCOLS = {
    "isometric": StretchProtocol("isometric"),
    # a 2 % stretch during the rise of the second beat: exercises h(lambda), Ca50(lambda) and zeta
    "ramp": StretchProtocol("ramp", ramp_rate_per_s=0.1, t_ramp_start_s=1.55, t_ramp_end_s=1.75),
}


def _step_inputs(protocol: StretchProtocol, t_s: float, dt_s: float) -> tuple[float, float]:
    # midpoint of the communication step: the held input is then second-order accurate
    return protocol.at(t_s + 0.5 * dt_s)


def _on_grid(t, t_active, tau, duration_s: float, dt_out_s: float) -> pd.DataFrame:
    """A variable-step solver's trace on the fixed output grid. Event points repeat a time; the
    value after the event (the last one at that time) is kept."""
    t = np.asarray(t)
    grid = np.arange(int(round(duration_s / dt_out_s)) + 1) * dt_out_s
    keep = np.r_[np.diff(t) > 0, True]
    return pd.DataFrame(
        {
            "t_s": grid,
            "T_active_kPa": np.interp(grid, t[keep], np.asarray(t_active)[keep]),
            "tau_Nm": np.interp(grid, t[keep], np.asarray(tau)[keep]),
        }
    )


def check_model(fmu: Path, model: str, fmi_version: int) -> None:
    """``FmuError`` unless ``fmu`` is an FMI ``fmi_version`` FMU of ``model`` (the Modelica twin compared
    with it is ``model``'s: another FMU would make every tool 'disagree')."""
    from ..fmi.description import load_model_description

    md = load_model_description(fmu)
    if md.modelName != model:
        raise FmuError(
            f"{fmu}: wrong model: this FMU is {md.modelName!r}, the comparison is of {model!r} "
            f"(use --model {md.modelName} or another FMU)"
        )
    if not md.fmiVersion.startswith(str(fmi_version)):
        raise FmuError(f"{fmu}: wrong FMI version: {md.fmiVersion}, this slot is for FMI {fmi_version}.0")


def run_fmpy(
    fmu: Path,
    protocol: StretchProtocol,
    dt_comm_s: float = 1e-3,
    parameters: dict | None = None,
    interface: str = "co-simulation",
) -> pd.DataFrame:
    """The protocol through fmpy (FMI 2.0 or 3.0, whichever the FMU is); with
    ``interface="model-exchange"`` the states are integrated by ``FmuInstance`` (RK4, time events) in
    the steps the FMU's own co-simulation takes (its ``dt_internal_max``, at most the communication step)."""
    n = int(round(protocol.duration_s / dt_comm_s))
    out = np.zeros((n + 1, 2))
    internal = _internal_step_s(fmu, parameters)
    with FmuInstance(
        fmu,
        "interop",
        inputs=["lambda", "dlambda_dt"],
        outputs=["T_active", "tau"],
        interface=interface,
        me_max_step_s=min(internal, dt_comm_s) if internal else 1e-4,
    ) as cell:
        lam0, _ = protocol.at(0.0)
        cell.initialize(0.0, {"lambda": lam0, **(parameters or {})})
        out[0] = list(cell.get(["T_active", "tau"]).values())
        for k in range(n):
            t = k * dt_comm_s
            out[k + 1] = cell.exchange(t, dt_comm_s, _step_inputs(protocol, t, dt_comm_s))
    return pd.DataFrame({"t_s": np.arange(n + 1) * dt_comm_s, "T_active_kPa": out[:, 0], "tau_Nm": out[:, 1]})


def _internal_step_s(fmu: Path, parameters: dict | None) -> float | None:
    """The largest internal step of the FMU's co-simulation (its dt_internal_max), if it has one."""
    if parameters and "dt_internal_max" in parameters:
        return float(parameters["dt_internal_max"])
    from ..fmi.description import load_model_description

    var = next((v for v in load_model_description(fmu).modelVariables if v.name == "dt_internal_max"), None)
    return float(var.start) if var is not None and var.start is not None else None


def run_cvode(
    fmu: Path, protocol: StretchProtocol, dt_out_s: float = 1e-3, parameters: dict | None = None
) -> pd.DataFrame:
    """The protocol through fmpy's own model-exchange simulation (SUNDIALS CVode, rtol 1e-9) with
    the stretch as a continuous input signal: an importer and an integrator that are not ours."""
    from fmpy import read_model_description, simulate_fmu

    # lambda(t) is piecewise linear: the corners and the rate steps as repeated time points; the
    # FMU's other inputs keep their start values
    corners = sorted({0.0, protocol.t_ramp_start_s, protocol.t_ramp_end_s, protocol.duration_s})
    others = [
        (v.name, float(v.start))
        for v in read_model_description(str(fmu)).modelVariables
        if v.causality == "input" and v.name not in ("lambda", "dlambda_dt")
    ]
    rows = []
    for t in corners:
        before = protocol.at(t - 1e-12)[1] if t > 0 else protocol.at(t)[1]
        for rate in (before, protocol.at(t)[1]):
            rows.append((t, protocol.at(t)[0], rate, *[start for _, start in others]))
    signal = np.array(
        rows, dtype=[("time", float), ("lambda", float), ("dlambda_dt", float)] + [(name, float) for name, _ in others]
    )
    result = simulate_fmu(
        str(fmu),
        fmi_type="ModelExchange",
        solver="CVode",
        relative_tolerance=1e-9,
        stop_time=protocol.duration_s,
        output_interval=dt_out_s,
        input=signal,
        start_values={"lambda": protocol.lambda0, **(parameters or {})},
        output=["T_active", "tau"],
    )
    return _on_grid(result["time"], result["T_active"], result["tau"], protocol.duration_s, dt_out_s)


def run_libcosim(
    fmu: Path, protocol: StretchProtocol, dt_comm_s: float = 1e-3, parameters: dict | None = None
) -> pd.DataFrame:
    """The protocol through libcosimpy (FMI 2.0 only)."""
    from fmpy import read_model_description
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    md = read_model_description(str(fmu))
    if not md.fmiVersion.startswith("2"):
        raise FmuError(f"{fmu}: libcosim imports FMI 2.0 FMUs only (this is FMI {md.fmiVersion})")
    vr = {v.name: v.valueReference for v in md.modelVariables}
    log_output_level(CosimLogLevel.WARNING)  # libcosim's default debug chatter buries real messages
    step_ns = int(round(dt_comm_s * 1e9))
    execution = CosimExecution.from_step_size(step_size=step_ns)
    index = execution.add_local_slave(CosimLocalSlave(fmu_path=str(fmu.resolve()), instance_name="interop"))
    lam0, _ = protocol.at(0.0)
    for name, value in {"lambda": lam0, **(parameters or {})}.items():
        execution.real_initial_value(index, vr[name], float(value))
    manipulator = CosimManipulator.create_override()
    execution.add_manipulator(manipulator)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    n = int(round(protocol.duration_s / dt_comm_s))
    out = np.zeros((n + 1, 2))
    outs = [vr["T_active"], vr["tau"]]
    for k in range(n):
        t = k * dt_comm_s
        manipulator.slave_real_values(
            index, [vr["lambda"], vr["dlambda_dt"]], list(_step_inputs(protocol, t, dt_comm_s))
        )
        if not execution.step():
            raise BiobotError(f"libcosim: step {k} (t = {t:.6g} s) failed")
        out[k + 1] = observer.last_real_values(index, outs)
    out[0] = np.nan  # libcosim reports values after steps only
    return pd.DataFrame({"t_s": np.arange(n + 1) * dt_comm_s, "T_active_kPa": out[:, 0], "tau_Nm": out[:, 1]})


def run_rumoca(
    protocol: StretchProtocol,
    dt_out_s: float = 1e-3,
    parameters: dict | None = None,
    model: str = "BiobotCells.LandCardiomyocyte",
) -> pd.DataFrame:
    """The protocol through rumoca on the Modelica twin, resampled on the output grid."""
    import rumoca

    session = rumoca.Session(roots=[str(MODELICA_DIR)])
    m = session.load(str(MODELICA_DIR / "BiobotCells" / "package.mo"), model=model)
    params = {
        "lambda0": protocol.lambda0,
        "ramp_rate": protocol.ramp_rate_per_s,
        "t_ramp_start": protocol.t_ramp_start_s,
        "t_ramp_end": protocol.t_ramp_end_s,
        **(parameters or {}),
    }
    # recompile: rumoca 0.10 folds parameters that appear in if-conditions (the ramp times) at
    # compile time, so simulate(params=...) alone would leave the ramp switched off
    m = m.with_params(recompile=True, **params)
    r = m.simulate((0.0, protocol.duration_s), dt=dt_out_s, config=rumoca.SimConfig(rtol=1e-9, atol=1e-12))
    return _on_grid(r.time, r["T_active"], r["tau"], protocol.duration_s, dt_out_s)


def max_relative_difference(a: pd.DataFrame, b: pd.DataFrame, column: str = "T_active_kPa") -> float:
    """max |a - b| over the common samples, relative to the peak of |a|."""
    x, y = a[column].to_numpy(), b[column].to_numpy()
    ok = np.isfinite(x) & np.isfinite(y)
    return float(np.max(np.abs(x[ok] - y[ok])) / np.max(np.abs(x[ok])))


def run_all(
    fmu2: Path, fmu3: Path, dt_comm_s: float = 1e-3, modelica_model: str = "BiobotCells.LandCardiomyocyte"
) -> dict[str, dict[str, pd.DataFrame]]:
    """Every protocol through every tool: {protocol: {tool: trace}}."""
    out = {}
    for name, protocol in PROTOCOLS.items():
        out[name] = {
            "fmpy FMI 2.0": run_fmpy(fmu2, protocol, dt_comm_s),
            "fmpy FMI 3.0": run_fmpy(fmu3, protocol, dt_comm_s),
            "fmpy FMI 2.0 model exchange": run_fmpy(fmu2, protocol, dt_comm_s, interface="model-exchange"),
            "fmpy FMI 3.0 model exchange": run_fmpy(fmu3, protocol, dt_comm_s, interface="model-exchange"),
            "fmpy CVode (model exchange)": run_cvode(fmu2, protocol, dt_comm_s),
            "libcosimpy FMI 2.0": run_libcosim(fmu2, protocol, dt_comm_s),
            "rumoca (Modelica)": run_rumoca(protocol, dt_comm_s, model=modelica_model),
        }
    return out


# the agreement limits (docs/numerical-checks.md), relative to the peak of T_active over two beats
LIMITS = {
    "fmpy FMI 3.0": 0.0,
    "libcosimpy FMI 2.0": 1e-6,
    "rumoca (Modelica)": 5e-3,
    # the same RK4 steps, here integrated by the importer: rounding only
    "fmpy FMI 2.0 model exchange": 1e-9,
    "fmpy FMI 3.0 model exchange": 1e-9,
    # variable-step CVode sees the stretch as it is; the co-simulation reference holds it at
    # each 1 ms step's midpoint, 5e-5 behind the ramp at the output time, and h(lambda) turns
    # that into 3e-4 of peak T_active (the isometric protocol agrees to 2e-8)
    "fmpy CVode (model exchange)": 1e-3,
}
REFERENCE = "fmpy FMI 2.0"


def compare(
    model: str, out_dir: Path, fmu2: Path | None = None, fmu3: Path | None = None, overwrite: bool = False
) -> tuple[pd.DataFrame, list[Path]]:
    """The whole comparison of ``model`` (its built FMUs unless ``fmu2`` / ``fmu3`` are given): the
    output folder and the FMUs checked first, then every tool run, then ``report`` to ``out_dir`` (new
    or empty, or with ``overwrite`` over an earlier comparison's files).

    Raises:
        OutputError: ``out_dir`` cannot be written, or holds files and not ``overwrite``; FmuError: an
        FMU of another model or FMI version.
    """
    from ..fmi import build

    refuse_to_replace(out_dir, "interop folder", overwrite)
    out_dir = make_output_dir(out_dir, "interop folder")
    fmu2 = Path(fmu2) if fmu2 else build.fmu_path(model, 2)
    fmu3 = Path(fmu3) if fmu3 else build.fmu_path(model, 3)
    check_model(fmu2, model, 2)
    check_model(fmu3, model, 3)
    traces = run_all(fmu2, fmu3, modelica_model=f"BiobotCells.{model}")
    return report(traces, out_dir)


def report(traces: dict[str, dict[str, pd.DataFrame]], out_dir: Path) -> tuple[pd.DataFrame, list[Path]]:
    """Table of maximum differences to fmpy FMI 2.0 (Markdown, CSV) and overlaid traces (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = make_output_dir(out_dir, "interop folder")
    rows = []
    for protocol, by_tool in traces.items():
        ref = by_tool[REFERENCE]
        for tool, tr in by_tool.items():
            if tool == REFERENCE:
                continue
            diff = max_relative_difference(ref, tr)
            rows.append(
                {
                    "protocol": protocol,
                    "tool": tool,
                    "max_rel_difference": diff,
                    "limit": LIMITS[tool],
                    "within_limit": diff <= LIMITS[tool],
                }
            )
    table = pd.DataFrame(rows)
    written = [out_dir / "interop.csv", out_dir / "interop.md"]
    table.to_csv(written[0], index=False)
    lines = [
        f"| protocol | tool | max difference to {REFERENCE} (of peak T_active) | limit | ok |",
        "|---|---|---|---|---|",
    ]
    for r in table.itertuples():
        ok = "yes" if r.within_limit else "NO"
        lines.append(f"| {r.protocol} | {r.tool} | {r.max_rel_difference:.3g} | {r.limit:g} | {ok} |")
    written[1].write_text("\n".join(lines) + "\n")
    for protocol, by_tool in traces.items():
        fig, ax = plt.subplots(figsize=(7, 4))
        for (tool, tr), style in zip(by_tool.items(), ["-", "--", ":", "-."] * 2, strict=False):
            ax.plot(tr.t_s, tr.T_active_kPa, style, label=tool)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("T_active [kPa]")
        ax.set_title(f"{protocol} protocol")
        ax.legend()
        fig.tight_layout()
        path = out_dir / f"interop_{protocol}.png"
        fig.savefig(path, dpi=120)
        plt.close(fig)
        written.append(path)
    return table, written
