"""The robot's mechanics as a co-simulation participant of its own: what the mechanics FMU wraps.

The package's own parts, put together as the orchestrator puts them (``cosim.orchestrator``):
``mechanics.world.Mechanics`` integrates the torques it is given, ``cosim.coupling.FilmStretch``
turns the joint angles and rates into each film's stretch, and ``cosim.controller.Steering``
(with ``cosim.events.EventQueue``) gives the two arms' gains from the O2 at the anterior legs.
No second implementation: only the order of a step is written here.

Why the O2 controller lives here and not in an FMU of its own: its law is algebraic (the gains
follow from the O2 at t_k with no state), so as an FMU it would be a direct-feedthrough
component between the mechanics and the cells. A fixed-step master such as libcosim reads a
component's outputs right after its own step, before the new O2 reaches it, so the gains the
cells see would lag one communication step behind the orchestrator's (which samples the O2,
then steps the cells): the issue's agreement to 1e-6 could not hold. Inside the mechanics the
gains are outputs of the same step as the leg positions they come from, which is exactly what
the orchestrator's Jacobi master does. The O2 samples at the anterior legs are outputs too
(``O2_L``, ``O2_R``), for an outer model to watch.
"""

from __future__ import annotations

import json

import numpy as np

from biobot_cosim.cosim.master import MASTERS
from biobot_cosim.cosim.robot_parts import (
    Sensing,
    anterior_legs,
    film_stretch,
    gains_at,
    make_mechanics,
    steering_and_events,
)
from biobot_cosim.cosim.schema import ScenarioSettings
from biobot_cosim.mechanics.robot import JOINT_IDS

# the sections whose scalar keys are parameters of their own in the mechanics FMU
PARAMETER_SECTIONS = ("robot", "friction", "environment", "controller")


def scalar_keys() -> dict[str, type]:
    """``section.key`` -> Python type of every scalar key (float, int, bool, str) of the sections
    the mechanics FMU has as parameters of their own; the others (tuples, keys whose default is
    None) travel in ``scenario_json`` only."""
    defaults = ScenarioSettings()
    out = {}
    for section in PARAMETER_SECTIONS:
        for key, value in getattr(defaults, section).model_dump().items():
            if type(value) in (float, int, bool, str):
                out[f"{section}.{key}"] = type(value)
    return out


def settings_from(scenario_json: str, overrides: dict[str, object]) -> ScenarioSettings:
    """The settings of ``scenario_json`` (a ``ScenarioSettings`` as JSON; empty: the defaults)
    with ``section.key`` overrides; pydantic's ValidationError for a value the schema refuses."""
    data = json.loads(scenario_json) if scenario_json.strip() else {}
    for name, value in overrides.items():
        section, key = name.split(".", 1)
        data.setdefault(section, {})[key] = value
    return ScenarioSettings.model_validate(data)


class MechanicsModel:
    """The mechanics, film stretch and steering of one robot, stepped from outside.

    Args:
        settings: the scenario's settings (robot, friction, environment, controller, events and the
            simulation's physics step, refresh intervals, start heading and torque hold).
        moment_arm_m: per joint (L_J1..R_J4), the film's moment arm (the cell FMU's own, else the
            scenario's ``cell.moment_arm_m``).
        torque_scale: per joint, the factor from the torque input to N.m (1 for a cell FMU whose
            torque output is in N.m).
    """

    def __init__(self, settings: ScenarioSettings, moment_arm_m, torque_scale):
        sim = settings.simulation
        self.settings = settings
        self.dt_physics = sim.dt_physics_s
        self.linear = sim.torque_hold == "linear"
        self.master = MASTERS["jacobi"]  # a master outside sets the torques once per step: Jacobi
        self.mech = make_mechanics(settings)
        try:
            self.stretch_of = film_stretch(settings, moment_arm_m)
            self.torque_scale = np.asarray(torque_scale, dtype=float)
            self.steering, self.events = steering_and_events(settings)
            self.anterior_legs = anterior_legs(self.mech)
            self.sensing = Sensing(self.mech, self.anterior_legs)
            self.tau_prev = np.zeros(len(JOINT_IDS))
            self.sample(0.0)
        except BaseException:
            self.close()
            raise

    def _anterior_leg_positions_m(self) -> np.ndarray:
        return self.mech.leg_positions_m[self.anterior_legs]

    def sample(self, t_s: float) -> None:
        """The outputs at t_s: events due, the arm gains, the stretch and its rate (``CoSimulation.sample``)."""
        mech = self.mech
        self.t_s = t_s
        self.gains = gains_at(t_s, self.steering, self.events, self.sensing)
        self.angles = mech.joint_angles_rad
        self.stretch, self.rate = self.stretch_of(self.angles, mech.joint_rates_rad_s)

    def o2_at_anterior_legs(self) -> np.ndarray:
        """The O2 at the left and right anterior leg: the controller's inputs and the samples it took, or,
        where ``controller.sensors_m`` puts its sensors elsewhere, a sample of its own."""
        if self.steering.sensors_m is not None:
            return self.steering.o2_at(self._anterior_leg_positions_m()[:, :2], self.t_s)
        return self.steering.o2(self.t_s, self._anterior_leg_positions_m, self.mech.kinematics_version)

    def step(self, t_s: float, dt_s: float, tau_in) -> None:
        """From t_s to t_s + dt_s with the torque inputs held (or, with torque_hold = linear,
        extrapolated from the previous step's, as the Jacobi master does). A step within rounding of zero
        (a master's last step to its stop time on a clock that sums its steps) changes nothing; a master's
        time within rounding of the mechanics' counts as it (a running sum drifts by about 1e-13 s in 10 s)."""
        close = 1e-6 * self.dt_physics  # far below any step a master would repeat or skip, far above rounding
        if abs(dt_s) <= close:
            return
        if abs(t_s - self.t_s) > close:  # a master that repeats or skips a step
            raise ValueError(
                f"a step from t = {t_s!r} s, but the mechanics is at t = {self.t_s!r} s: it steps forward only, "
                "from where it is (no rollback)"
            )
        n_sub = int(round(dt_s / self.dt_physics))
        if n_sub < 1 or abs(n_sub * self.dt_physics - dt_s) > 1e-9 * dt_s:
            raise ValueError(
                f"the communication step {dt_s!r} s is not a whole multiple of the physics step {self.dt_physics!r} s"
            )
        tau_k = np.asarray(tau_in, dtype=float) * self.torque_scale
        start, end = self.master.mechanics_torques(tau_k, tau_k, self.tau_prev, self.linear)
        self.mech.set_joint_torques(start)
        self.mech.advance(n_sub, end if self.linear else None)
        self.tau_prev = tau_k
        t_next = t_s + dt_s
        k = round(t_next / dt_s)  # the orchestrator's time is k * dt: the same float
        self.sample(k * dt_s if abs(k * dt_s - t_next) < 1e-9 * dt_s else t_next)

    def close(self) -> None:
        if getattr(self, "steering", None) is not None:
            self.steering.close()
        if self.mech is not None:
            self.mech.close()
            self.mech = None
