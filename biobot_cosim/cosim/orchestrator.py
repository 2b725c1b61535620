"""The co-simulation master: eight cell-FMU instances and the mechanics, stepped together.

Owns the loop: at each communication point t_k = k * dt_comm_s it applies the due events, hands
every FMU its joint's film stretch and its arm's steering gain, steps the FMUs, and advances the
mechanics in whole physics substeps with the torques the master algorithm picks (``master``).
Recording (``recorder``), the result folder (``results.store``) and failure handling live here
too. It does not import pybullet or ctypes.
"""

from __future__ import annotations

import math
import os
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..controllers.python_class import source_file as controller_source_file
from ..errors import BiobotError, OutputError, ScenarioError, SimulationError
from ..results import store
from ..results.metrics import MetricsContext, MetricsStream, metric_columns
from ..words import Words
from .checks import check_cell_models
from .coupling import CellBank, gather_metric_row, master_paces
from .master import MASTERS
from .pacing import Pacer
from .recorder import Recorder
from .robot_parts import Sensing, anterior_legs, film_stretch, gains_at, make_mechanics, steering_and_events
from .scenario import Scenario
from .variability import beat_jitter


@dataclass
class RunResult:
    out_dir: Path | None
    columns: list[str]
    data: np.ndarray
    complete: bool
    message: str
    timings_s: dict = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)  # results.metrics.MetricsStream's, or {"error": why not}


class Stop(Exception):
    """Raised at a communication point after a stop request (a signal)."""


class CoSimulation:
    """One run of a scenario.

    Args:
        scenario: a validated scenario.
        out_dir: where results go (None: keep in memory only).
        progress: a callable(k, n) for progress reporting, or None.

    Raises:
        ScenarioError: the scenario's cell models do not fit their FMUs (every problem listed).
        FmuError: an FMU fails to instantiate or initialise.
    """

    def __init__(self, scenario: Scenario, out_dir: Path | None = None, progress=None, gui: bool = False):
        problems = check_cell_models(scenario)
        if problems:
            raise ScenarioError(problems)
        self.scenario = scenario
        self.out_dir = out_dir
        self.progress = progress
        sim = scenario.simulation
        self.dt_comm = sim.dt_comm_s
        self.n_comm = sim.n_comm
        self.n_sub = sim.n_sub
        self.master = MASTERS[sim.master]
        self.linear_torque = sim.torque_hold == "linear"
        self.decimation = max(1, int(round(scenario.output.interval_s / self.dt_comm)))
        self._progress_every = max(1, int(round(0.1 / self.dt_comm)))  # progress: every 0.1 s of simulated time
        self.steering = self.events = None  # made once the cells are: their clocks are the controller's beats
        self.stop_requested = False
        # the time and step the cell FMUs are handed at communication point k: k * dt_comm_s and dt_comm_s,
        # or another master's clock (system.interop: libcosim's nanoseconds, OMSimulator's running sum),
        # to show that a difference between two masters is that clock and nothing else
        self.cell_clock = None  # None, or a callable k -> (t_k [s], h_k [s])
        self._k = 0
        self.gui = gui  # show each recorded state in PyBullet's window, in real time
        self.mech = None
        self.cells = None
        try:  # whatever fails from here closes what was opened (the FMU instances, PyBullet)
            self.mech = make_mechanics(scenario, gui)
            self.cells = CellBank(scenario)
            # each arm's beat as its J1's cells keep it (their T_period and phase_offset, the FMU's own where
            # the scenario sets none): what a controller called once a beat counts
            j1 = self.cells.clocks_s[[0, len(self.cells.clocks_s) // 2]]
            self.steering, self.events = steering_and_events(scenario, tuple(map(tuple, j1)))
            self.pacer = None
            if master_paces(scenario):  # the master stimulates the cells (check_cell_models saw the inputs)
                if not self.cells.paced:
                    key = "controller.pacing" if scenario.controller.pacing else "variability.beats (the jitter)"
                    raise ScenarioError([f"{scenario.path}: {key}: a cell FMU has no stimulus inputs"])
                self.pacer = Pacer(self.cells.clocks_s, scenario.controller.period_min_s, beat_jitter(scenario))
                self.steering.attach_pacer(self.pacer)
                self.cells.set_stimuli(self.pacer.t_stim_s, self.pacer.t_stim_prev_s)
            self.stretch_of = film_stretch(scenario, self.cells.moment_arm_m)
            self.anterior_legs = anterior_legs(self.mech)
            self.sensing = Sensing(self.mech, self.anterior_legs)
            legs = self.mech.layout.legs
            self.recorder = Recorder(self.mech.layout)
            # the metrics see every communication point (not only the written rows): a compact row of
            # the signals they read, built by _metric_row in the order of metric_columns
            self.metric_columns = metric_columns(self.recorder.columns)
            corner = [k for k, leg in enumerate(legs) if leg.corner]
            self._packed = self.mech.packed_outputs(corner)  # rod x y, works, corner F_n: one np.take
            self._metric_row_buf = np.empty(len(self.metric_columns))
            # the values at the current communication point (what the recorder reads)
            self.t_s = 0.0
            self.arm_gains = np.ones(2)
            self._tau_prev = np.zeros(8)  # the torques at the previous communication point (Jacobi, linear)
            self._timings = {"fmu_s": 0.0, "mechanics_s": 0.0}
            self.recorder.prepare(self)  # each row in one compiled call from the arrays above
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        if getattr(self, "steering", None) is not None:
            self.steering.close()
        if self.cells is not None:
            self.cells.close()
            self.cells = None
        if self.mech is not None:
            self.mech.close()
            self.mech = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    @property
    def instances(self):
        """The FMU instances (for their GUIDs and logs)."""
        return self.cells.instances if self.cells is not None else []

    def metrics_context(self) -> MetricsContext:
        sc = self.scenario
        params, cell = sc.cell_parameters("L"), sc.cell
        return MetricsContext(
            t_start_s=sc.output.metrics_t_start_s,
            # the beat: a drawn robot's (its mean period multiplier; the jitter spreads its beats around it)
            period_s=self._beat_period_s(params) * sc.variability_draw.period_of("L"),
            A_film_m2=float(params.get("A_film", cell.A_film_m2)),
            moment_arm_m=float(params.get("moment_arm", cell.moment_arm_m)),
            weight_N=sc.robot.weight_N,
            target_m=sc.environment.target_m,
            target_radius_m=sc.environment.target_radius_m,
        )

    def _beat_period_s(self, params: dict) -> float:
        """The beat's period: the scenario's T_period, else the FMU's own (an imported model paced at its
        own rate: T_period; a free-running one: its cycle T_cycle, measured at import), else 1.5 s."""
        if "T_period" in params:
            return float(params["T_period"])
        for name in ("T_period", "T_cycle"):
            own = self.cells.start_value(name) if self.cells is not None else None
            if own is not None and math.isfinite(own) and own > 0:
                return float(own)
        return 1.5

    def _metric_row(self, r: np.ndarray | None = None) -> np.ndarray:
        """The values of ``metric_columns`` now, into ``r`` (t, heading, rod x y, the three works, the
        corner legs' normal forces, then tau, lambda and alpha of the eight joints); tests check it
        against the recorder's row. A few microseconds: it runs at every communication point."""
        r = self._metric_row_buf if r is None else r
        cells = self.cells
        state, index, scale = self._packed
        gather_metric_row(
            r, self.t_s, self.mech.heading, state, index, scale, cells.tau_Nm, cells.stretch, cells.extras
        )
        return r

    # -- one communication step -------------------------------------------------------------
    def sample(self, k: int) -> None:
        """The state at t_k: events due, the arm gains, the film stretch (and the cells' next inputs)."""
        self.t_s = k * self.dt_comm
        self._k = k
        mech = self.mech
        self.arm_gains[:] = gains_at(self.t_s, self.steering, self.events, self.sensing)
        pacer = self.pacer
        if pacer is not None and pacer.advance(self.t_s, self.dt_comm):  # the stimuli due in this step
            self.cells.set_stimuli(pacer.t_stim_s, pacer.t_stim_prev_s)
        self.cells.prepare(self.stretch_of, mech.joint_angles_rad, mech.joint_rates_rad_s, self.arm_gains)

    @property
    def stretch(self) -> np.ndarray:
        return self.cells.stretch

    @property
    def tau_Nm(self) -> np.ndarray:
        return self.cells.tau_Nm

    @property
    def alpha(self) -> np.ndarray:
        return self.cells.extras[:, 0]

    @property
    def calcium_uM(self) -> np.ndarray:
        return self.cells.extras[:, 1]

    @property
    def active_tension_kPa(self) -> np.ndarray:
        return self.cells.extras[:, 2]

    @property
    def extras(self) -> np.ndarray:
        return self.cells.extras

    def step(self) -> None:
        """From t_k (after ``sample``) to t_k+1: the cells, then the mechanics."""
        t, h = (self.t_s, self.dt_comm) if self.cell_clock is None else self.cell_clock(self._k)
        tau_k = self.cells.tau_Nm.copy()
        c0 = time.perf_counter()
        bad = self.cells.exchange(t, h)
        c1 = time.perf_counter()
        if bad >= 0:
            raise SimulationError(
                "non-finite torque from the cell model",
                t_s=t + self.dt_comm,
                participant=self.cells.joints[bad].name,
                last_values={"tau_Nm": self.cells.tau_Nm[bad], "lambda": self.cells.stretch[bad]},
            )
        start, end = self.master.mechanics_torques(tau_k, self.cells.tau_Nm, self._tau_prev, self.linear_torque)
        self.mech.set_joint_torques(start)
        self.mech.advance(self.n_sub, end if self.linear_torque else None)
        self._tau_prev = tau_k
        self._timings["fmu_s"] += c1 - c0
        self._timings["mechanics_s"] += time.perf_counter() - c1

    # -- the run ----------------------------------------------------------------------------------
    def run(
        self, overwrite: bool = False, holder: str = "", keep_rows: bool = True, words: Words | None = None
    ) -> RunResult:
        """Run to the end (or to a failure or a stop request) and write the results.

        With an output folder, the folder is locked for the run (``holder`` names the run to a second
        writer), and ``metadata.json`` says "running" from the start: a folder whose run was killed
        says so. A failure to write (a full disk) ends the run like any failure: with its message.

        The metrics see every communication point, whatever ``output.interval_s``; memory stays
        bounded however long the run unless ``keep_rows``: keep the written rows in memory, as
        ``RunResult.data`` (False: ``data`` is empty; with an output folder the rows are in
        timeseries.csv; the command line and studies keep none they do not need).

        Raises:
            OutputError: the folder holds results and not ``overwrite``, or another run holds it.
        """
        cols = self.recorder.columns
        writer = folder = None
        if self.out_dir is not None:
            folder = store.RunFolder(self.out_dir, overwrite, holder, words)  # words: the caller's (API, CLI)
            try:
                self._write_metadata(None)
                keep = store.select_signals(cols, self.scenario.output.signals)
                writer = store.TimeSeriesWriter(self.out_dir / "timeseries.csv", cols, keep=keep)
            except OSError as exc:
                folder.close()
                raise OutputError(f"{self.out_dir}: cannot write the results: {exc.strerror or exc}") from exc
        rows = store.RowBlocks(len(cols))
        if writer and keep_rows:

            def record(row):
                writer.append(row)
                rows.append(row)

        else:
            record = writer.append if writer else rows.append if keep_rows else None  # None: no row is built
        metrics = MetricsStream(self.metric_columns, self.metrics_context(), planned_end_s=self.n_comm * self.dt_comm)
        self._metrics = metrics
        wall0 = time.perf_counter()
        complete, message = False, ""
        old_handlers = self._install_signal_handlers()
        self.steering.signals_caught = bool(old_handlers)
        k = 0
        raised = None
        try:
            # simulation.stop_at_target: the metrics' own arrival test of each communication point's row
            arrive = metrics.at_target if self.scenario.simulation.stop_at_target else None
            for k in range(self.n_comm + 1):
                self.sample(k)
                slot = metrics.slot()
                self._metric_row(slot)
                metrics.commit()
                stopping = self.stop_requested  # read once: a stopped run's last state is recorded too
                arrived = arrive is not None and arrive(slot)
                if k % self.decimation == 0 or k == self.n_comm or stopping or arrived:  # the end state always
                    if record is not None:  # a study's point keeps no rows: about 10 % of its run
                        record(self.recorder.row(self))
                    if self.gui:
                        self.mech.show()
                        time.sleep(max(0.0, self.t_s - (time.perf_counter() - wall0)))
                if k == self.n_comm:
                    break
                if arrived:  # simulation.stop_at_target: the run ends here, complete
                    message = f"complete: the target reached at t = {self.t_s:.6g} s (simulation.stop_at_target)"
                    break
                if stopping:
                    raise Stop()
                self.step()
                if self.progress and k % self._progress_every == 0:
                    self.progress(k, self.n_comm)
            complete, message = True, message or "complete"
        except (Stop, KeyboardInterrupt):  # a KeyboardInterrupt the handler did not catch (a progress callback's)
            message = f"stopped by signal at t = {k * self.dt_comm:.6g} s"
        except BiobotError as exc:
            message = f"failed: {exc}"
            if not isinstance(exc, SimulationError):
                message = f"failed at t = {k * self.dt_comm:.6g} s: {exc}"
        except OSError as exc:  # the time series could not be written: a full disk, a vanished folder
            message = f"failed at t = {k * self.dt_comm:.6g} s: cannot write {self.out_dir}: {exc.strerror or exc}"
        except BaseException as exc:  # anything else (a progress callback's error, a bug): the folder is
            # finished as a failed run (its metadata says so, its lock is released), then it propagates
            raised = exc
            message = f"failed at t = {k * self.dt_comm:.6g} s: {type(exc).__name__}: {exc}"
        finally:
            self._restore_signal_handlers(old_handlers)
            self.steering.signals_caught = False
            if writer:
                try:
                    writer.close()
                except OSError as exc:
                    if complete:
                        complete, message = False, f"failed at the end: cannot write {self.out_dir}: {exc.strerror}"
        try:
            result = self.finish(rows.array(), complete, message, time.perf_counter() - wall0, metrics)
        finally:
            if folder is not None:
                folder.close()
        if raised is not None:
            raise raised
        return result

    def finish(
        self, data: np.ndarray, complete: bool, message: str, wall_s: float, metrics_stream: MetricsStream
    ) -> RunResult:
        """The run's result; its metrics and metadata written where there is an output folder (a failure
        to write them is added to the message: what was computed is still returned)."""
        t = self._timings
        timings = {
            "wall_s": wall_s,
            **t,
            "orchestration_s": wall_s - t["fmu_s"] - t["mechanics_s"],
            **self.steering.timings,  # the controller's calls: their number and their time
            **({f"mechanics_{k}": v for k, v in self.mech.timings_s.items()} if self.mech else {}),
        }
        try:
            with np.errstate(invalid="ignore", divide="ignore"):  # a short run: NaN, its reason noted
                metrics = metrics_stream.result()
        except (ValueError, IndexError, KeyError, np.linalg.LinAlgError) as exc:  # too little data for some metric
            metrics = {"error": f"metrics not computed: {exc}"}
        reasons = metrics.get("null_because")
        if not complete and isinstance(reasons, dict):  # a target missed because the run stopped, not the robot
            for key in ("time_to_target_s", "time_ratio"):
                if reasons.get(key) == "the target was not reached":
                    reasons[key] = f"the target was not reached before the run ended ({message})"
        result = RunResult(self.out_dir, self.recorder.columns, data, complete, message, timings, metrics)
        if self.out_dir is not None:
            try:
                store.write_json_atomic(self.out_dir / "metrics.json", result.metrics)
                self._write_metadata(result)
            except OSError as exc:
                result.complete = False
                result.message += f"; metrics and metadata not written: {exc.strerror or exc}"
        return result

    def _write_metadata(self, result: RunResult | None) -> None:
        """metadata.json of a finished run, or (result None) of one that starts: status "running"."""
        store.write_json_atomic(self.out_dir / "metadata.json", self.metadata(result))

    def metadata(self, result: RunResult | None) -> dict:
        """What metadata.json holds: of a finished run, or (result None) of one that starts ("running")."""
        sc = self.scenario
        meta = {
            "scenario": sc.name,
            "scenario_file": str(sc.path),
            "scenario_hash": sc.hash,
            "overrides": list(sc.overrides),  # the --set lines, in order (also at the end of scenario_text)
            "scenario_text": sc.text,
            "input_files": dict(sc.inputs),  # each file the settings name, with its SHA-256 (in the hash)
            "fmu": {j.name: str(j.fmu.path) for j in self.cells.joints} if self.cells else {},
            "fmu_guids": sorted({i.guid for i in self.instances}),
            "packages": store.package_versions(),
            "metrics_context": self.metrics_context().as_dict(),
            "settings": sc.settings.model_dump(mode="json"),  # the scenario as it ran (films read it)
            "duration_s": self.scenario.simulation.duration_s,
            "controller": self.controller_record(),
        }
        if sc.settings.variability.active:  # the drawn robot, and the --set lines that repeat it without the seed
            drawn = sc.variability_draw
            meta["variability"] = {**drawn.model_dump(mode="json"), "replay": drawn.as_replay()}
        if result is None:
            meta.update(
                status="running",
                complete=False,
                pid=os.getpid(),
                message="started; a run that ends leaves its own message here (none: it was killed)",
                started=time.strftime("%Y-%m-%dT%H:%M:%S"),
            )
        else:
            meta.update(
                status="complete" if result.complete else "incomplete",
                complete=result.complete,
                message=result.message,
                timings_s=result.timings_s,
                # implicit steps that had to be split in halves (docs/mechanics.md): a law or eps that needs many
                # is near the limit of the step it is solved on
                step_halvings=self.mech.halvings if self.mech else None,
                t_end_s=float(result.metrics.get("t_end_s", 0.0)),
                events_applied=self.events.applied,
            )
        return meta

    def controller_record(self) -> dict:
        """The controller as metadata.json records it: its law or class, its rate, and for a user's class
        the source file and its SHA-256 (also in input_files and the scenario hash)."""
        c = self.steering.controller  # as the run ended (an event may have changed it)
        out = {"law": c.law, "name": self.steering.name, "rate": self.steering.rate}
        if self.pacer is not None:  # the master's pacing: the stimuli fired and each arm's period at the end
            out["pacing"] = {"stimuli": self.pacer.stimuli, "period_s": list(self.pacer.period_s)}
        if c.law == "python":
            inputs = dict(self.scenario.inputs)
            source = controller_source_file(c.python)
            out.update(source_file=source, source_sha256=inputs.get(str(source)) if source else None)
        return out

    def _install_signal_handlers(self):
        def handler(signum, frame):
            self.stop_requested = True

        try:
            return {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
        except ValueError:  # not in the main thread
            return {}

    @staticmethod
    def _restore_signal_handlers(old) -> None:
        for s, h in old.items():
            signal.signal(s, h)
