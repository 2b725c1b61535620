"""The co-simulation master: eight cell-FMU instances and the mechanics, stepped together.

Owns the loop: at each communication point t_k = k * dt_comm_s it hands each FMU its joint's
stretch lambda and dlambda/dt (from the mechanics) and its arm's gain (from the O2
controller), and each joint its FMU's torque; the mechanics advances in whole physics
substeps. Jacobi (both sides use values at t_k) or Gauss-Seidel (FMUs first, the mechanics
then uses their torques at t_k+1) ordering. Time-triggered events, recording and failure
handling live here too. It does not import pybullet or ctypes.
"""

from __future__ import annotations

import signal
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import results
from .batch_exchange import BatchExchange
from .cell_fmu import CellFmu
from .cell_interface import CellBinding, bind
from .controller import arm_gains, o2_at
from .errors import BiobotError, FmuError, SimulationError
from .friction import FrictionParameters
from .mechanics import Mechanics
from .robot_model import JOINT_NAMES, SIDES, RobotParameters
from .scenario import Scenario


@dataclass
class RunResult:
    out_dir: Path | None
    columns: list[str]
    data: np.ndarray
    complete: bool
    message: str
    timings_s: dict = field(default_factory=dict)


@dataclass
class _Joint:
    """One joint's cell-model instance and how its values convert to the interface's."""

    cell: CellFmu
    in_factors: np.ndarray  # lambda, dlambda_dt[, gain]: interface -> FMU units
    gain_in_fmu: bool  # else the orchestrator applies the gain to the torque
    torque_scale: float  # FMU torque (or tension) output -> joint torque [N.m]
    alpha_scale: float
    moment_arm_m: float


class Stop(Exception):
    """Raised from the signal handler: stop at the next communication point."""


class CoSimulation:
    """One run of a scenario.

    Args:
        scenario: a validated scenario.
        out_dir: where results go (None: keep in memory only).
        progress: a callable(k, n) for progress reporting, or None.
    """

    def __init__(self, scenario: Scenario, out_dir: Path | None = None, progress=None):
        self.scenario = scenario
        self.out_dir = out_dir
        self.progress = progress
        sim = scenario.section("simulation")
        self.dt_comm = sim["dt_comm_s"]
        self.n_comm = int(round(sim["duration_s"] / self.dt_comm))
        self.n_sub = int(round(self.dt_comm / sim["dt_physics_s"]))
        self.master = sim["master"]
        self.linear_torque = sim["torque_hold"] == "linear"
        self.env = dict(scenario.section("environment"))
        self.ctrl = dict(scenario.section("controller"))
        self.events = list(scenario.data["events"])
        self._events_applied = 0
        self._gains_key = None
        self._gains_value = (1.0, 1.0)
        self.decimation = scenario.section("output")["decimation"]
        robot = RobotParameters(**scenario.section("robot"))
        self.robot = robot
        self._stop_requested = False
        self.mech = Mechanics(robot, FrictionParameters(**scenario.section("friction")),
                              dt_s=sim["dt_physics_s"], kinematics_every=sim["kinematics_every"])
        self.cells: list[CellFmu] = []
        cell = scenario.section("cell")
        stretch_per_rad = []  # d / L_seg per joint: the film's strain per radian of joint angle
        self.joints: list[_Joint] = []
        try:
            bindings: dict[Path, CellBinding] = {}
            for side in SIDES:
                for i, jname in enumerate(JOINT_NAMES):
                    fmu = scenario.fmu_path_for(side, jname)
                    if fmu not in bindings:
                        binding, problems = bind(fmu, cell["mapping"], cell["torque_from_tension"])
                        if problems:
                            raise FmuError(f"{fmu} does not meet the interface", problems)
                        bindings[fmu] = binding
                    joint = self._instantiate(scenario, side, i, jname, bindings[fmu],
                                              scenario.cell_parameters(side, jname))
                    self.joints.append(joint)
                    stretch_per_rad.append(joint.moment_arm_m / robot.segment_length_m)
        except BaseException:
            self.close()
            raise
        self.tau_sign = np.array([float(cell["tau_sign"][i]) for _ in SIDES for i in range(4)])
        self.stretch_per_rad = np.array(stretch_per_rad)
        self._prepare_batch()
        self.anterior_legs = [next(k for k, leg in enumerate(self.mech.layout.legs)
                                   if leg.side == s and leg.corner and leg.anterior) for s in SIDES]

    def _instantiate(self, scenario: Scenario, side: str, i: int, jname: str, binding: CellBinding,
                     params: dict) -> _Joint:
        """One joint's FMU instance with its parameters, and the conversions of its binding."""
        cell = scenario.section("cell")
        names = ["lambda", "dlambda_dt"] + (["gain"] if binding.name("gain") else [])
        inst = CellFmu(scenario.fmu_path_for(side, jname), f"{side}_{jname}", inputs=[binding.name(r) for r in names],
                       interface=cell["fmi_interface"], me_max_step_s=cell["me_max_step_s"])
        self.cells.append(inst)  # from here on closed with the others, also if what follows fails
        torque_role = "T_active" if binding.torque_from_tension else "tau"
        outputs = [binding.name(torque_role)] + ([binding.name("alpha")] if binding.name("alpha") else [])
        inst.configure_exchange(inst.input_names, outputs)
        values = dict(params)
        values[binding.name("phase_offset")] = (cell["joint_x_m"][i] / cell["wave_speed_m_s"]
                                                * binding.factor("phase_offset"))
        sign = float(cell["tau_sign"][i])
        if binding.name("tau_sign"):
            values[binding.name("tau_sign")] = sign * binding.factor("tau_sign")
        inst.initialize(0.0, values)
        # the film's moment arm: the FMU's own, else the scenario's (the paper's d = half the thickness)
        arm = (inst.get(["moment_arm"])["moment_arm"] if "moment_arm" in inst.variables
               else cell["moment_arm_m"])
        if binding.torque_from_tension:  # tau = tau_sign * T_active [kPa -> Pa] * A_film * d * gain
            scale = sign * 1e3 * cell["A_film_m2"] * arm / binding.factor("T_active")
        else:
            scale = 1.0 / binding.factor("tau")
        return _Joint(inst, np.array([binding.factor(r) for r in names]), bool(binding.name("gain")), scale,
                      1.0 / binding.factor("alpha") if binding.name("alpha") else 1.0, arm)

    def _prepare_batch(self) -> None:
        """The native batch exchange (all co-simulation instances) and its per-joint constants."""
        self.batch = BatchExchange.for_cells([j.cell for j in self.joints])
        if self.batch is None:
            return
        n = len(self.joints)
        self._in_factors = np.zeros((n, 3))
        for i, j in enumerate(self.joints):
            self._in_factors[i, :len(j.in_factors)] = j.in_factors
        self._gain_in_fmu = np.array([j.gain_in_fmu for j in self.joints])
        self._torque_scale = np.array([j.torque_scale for j in self.joints])
        self._alpha_scale = np.array([j.alpha_scale if len(j.cell.output_names) > 1 else np.nan
                                      for j in self.joints])

    def _exchange_cells(self, t: float, lam: np.ndarray, dlam: np.ndarray, gains: np.ndarray,
                        tau: np.ndarray, alpha: np.ndarray) -> None:
        """Hand lambda, dlambda/dt (and gain) to every FMU, step them, read torque and alpha."""
        if self.batch is not None:
            ins = self.batch.inputs
            ins[:, 0] = lam * self._in_factors[:, 0]
            ins[:, 1] = dlam * self._in_factors[:, 1]
            if ins.shape[1] > 2:
                ins[:, 2] = gains * self._in_factors[:, 2]
            out = self.batch.exchange(t, self.dt_comm)
            tau[:] = out[:, 0] * self._torque_scale * np.where(self._gain_in_fmu, 1.0, gains)
            alpha[:] = (out[:, 1] if out.shape[1] > 1 else np.nan) * self._alpha_scale
            return
        for i, j in enumerate(self.joints):
            f = j.in_factors
            inputs = (lam[i] * f[0], dlam[i] * f[1], gains[i] * f[2]) if j.gain_in_fmu else \
                (lam[i] * f[0], dlam[i] * f[1])
            out = j.cell.exchange(t, self.dt_comm, inputs)
            tau[i] = out[0] * j.torque_scale * (1.0 if j.gain_in_fmu else gains[i])
            alpha[i] = out[1] * j.alpha_scale if len(out) > 1 else np.nan

    def close(self) -> None:
        for c in self.cells:
            c.close()
        self.cells = []
        if self.mech is not None:
            self.mech.close()
            self.mech = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _stretch(self) -> tuple[np.ndarray, np.ndarray]:
        """Film stretch and rate per joint: lambda = 1 - tau_sign * theta * d / L_seg."""
        f = self.stretch_per_rad
        return 1 - self.tau_sign * self.mech.joint_angles_rad * f, -self.tau_sign * self.mech.joint_rates_rad_s * f

    def _gains(self, t: float) -> tuple[float, float]:
        c = self.ctrl
        if not c["enabled"] or t < c["t_enable_s"]:
            return 1.0, 1.0
        # the legs' positions change only at a kinematics refresh, the parameters only at an event
        key = (self.mech.kinematics_version, self._events_applied)
        if key != self._gains_key:
            legs = self.mech.leg_pos[self.anterior_legs] * 1e-3
            o2 = o2_at(legs, self.env["O2_ref"], self.env["dO2_dx_per_m"], self.env["dO2_dy_per_m"])
            self._gains_key = key
            self._gains_value = arm_gains(o2[0], o2[1], c["k_p"], c["deadband"], c["gain_min"], c["gain_max"])
        return self._gains_value

    def _apply_events(self, t: float) -> None:
        while self.events and self.events[0]["t_s"] <= t + 1e-12:
            ev = self.events.pop(0)
            section, key = ev["set"].split(".")
            (self.env if section == "environment" else self.ctrl)[key] = ev["value"]
            self._events_applied += 1

    def run(self, overwrite: bool = False) -> RunResult:
        """Run to the end (or to a failure or a stop request) and write the results."""
        cols = results.timeseries_columns()
        writer = None
        if self.out_dir is not None:
            results.prepare_output_dir(self.out_dir, overwrite)
            keep = results.select_signals(cols, self.scenario.section("output")["signals"])
            writer = results.TimeSeriesWriter(self.out_dir / "timeseries.csv", cols, keep=keep)
        rows: list[np.ndarray] = []
        record = writer.append if writer else rows.append
        t_fmu = t_mech = 0.0
        wall0 = time.perf_counter()
        complete, message = False, ""
        tau = np.zeros(8)
        tau_prev = np.zeros(8)  # the torques at the previous communication point
        alpha = np.zeros(8)
        gains = np.zeros(8)
        old_handlers = self._install_signal_handlers()
        k = 0
        try:
            for k in range(self.n_comm + 1):
                t = k * self.dt_comm
                self._apply_events(t)
                lam, dlam = self._stretch()
                g_l, g_r = self._gains(t)
                if k % self.decimation == 0 or k == self.n_comm:  # the end state always
                    s = self.mech
                    record(np.concatenate([[t], s.rod_position_m, [s.heading, g_l, g_r, s.work, s.positive_work],
                                           s.joint_angles_rad, tau, lam, alpha, s.leg_fn * 1e-9]))
                if k == self.n_comm:
                    break
                if self._stop_requested:
                    raise Stop()
                gains[:4], gains[4:] = g_l, g_r
                # what the mechanics sees over [t_k, t_k+1]: Jacobi knows tau(t_k) (and tau(t_k-1) to
                # extrapolate), Gauss-Seidel also tau(t_k+1) (to interpolate)
                tau_start = tau.copy()
                if self.master == "jacobi":
                    tau_end = 2 * tau - tau_prev if self.linear_torque else tau.copy()
                c0 = time.perf_counter()
                self._exchange_cells(t, lam, dlam, gains, tau, alpha)
                c1 = time.perf_counter()
                if not np.all(np.isfinite(tau)):
                    bad = int(np.flatnonzero(~np.isfinite(tau))[0])
                    raise SimulationError("non-finite torque from the cell model", t_s=t + self.dt_comm,
                                          participant=self.cells[bad].instance_name,
                                          last_values={"tau_Nm": tau[bad], "lambda": lam[bad]})
                if self.master == "gauss-seidel":
                    tau_end = tau
                if self.linear_torque:
                    self.mech.set_joint_torques(tau_start)
                    self.mech.advance(self.n_sub, tau_end)
                else:
                    self.mech.set_joint_torques(tau_end)
                    self.mech.advance(self.n_sub)
                tau_prev = tau_start
                t_fmu += c1 - c0
                t_mech += time.perf_counter() - c1
                if self.progress and k % 500 == 0:
                    self.progress(k, self.n_comm)
            complete, message = True, "complete"
        except Stop:
            message = f"stopped by signal at t = {k * self.dt_comm:.6g} s"
        except BiobotError as exc:
            message = f"failed: {exc}"
            if not isinstance(exc, SimulationError):
                message = f"failed at t = {k * self.dt_comm:.6g} s: {exc}"
        finally:
            self._restore_signal_handlers(old_handlers)
            if writer:
                writer.close()
        data = writer.array() if writer else np.array(rows)
        wall = time.perf_counter() - wall0
        timings = {"wall_s": wall, "fmu_s": t_fmu, "mechanics_s": t_mech, "orchestration_s": wall - t_fmu - t_mech}
        result = RunResult(self.out_dir, cols, data, complete, message, timings)
        if self.out_dir is not None:
            self._write_metadata(result)
        return result

    def _write_metadata(self, result: RunResult) -> None:
        from .metrics import compute_metrics

        sc = self.scenario
        try:
            metrics = compute_metrics(result.columns, result.data, sc, self.robot)
        except (ValueError, IndexError) as exc:  # too little data for some metric
            metrics = {"error": f"metrics not computed: {exc}"}
        results.write_json_atomic(self.out_dir / "metrics.json", metrics)
        results.write_json_atomic(self.out_dir / "metadata.json", {
            "scenario": sc.name, "scenario_file": str(sc.path), "scenario_hash": sc.hash, "scenario_text": sc.text,
            "fmu": {f"{side}_{j}": str(sc.fmu_path_for(side, j)) for side in SIDES for j in JOINT_NAMES},
            "fmu_guids": sorted({c.guid for c in self.cells}) if self.cells else [],
            "packages": results.package_versions(), "timings_s": result.timings_s,
            "complete": result.complete, "message": result.message,
            "t_end_s": float(result.data[-1, 0]) if len(result.data) else 0.0})

    def _install_signal_handlers(self):
        def handler(signum, frame):
            self._stop_requested = True

        try:
            return {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
        except ValueError:  # not in the main thread
            return {}

    @staticmethod
    def _restore_signal_handlers(old) -> None:
        for s, h in old.items():
            signal.signal(s, h)
