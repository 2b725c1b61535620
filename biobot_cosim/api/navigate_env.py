"""``Navigate-v0``: a Gymnasium environment for designing a steering controller from Python, on the
orchestrator itself (``cosim.orchestrator.CoSimulation``: no second simulator).

``reset(seed)`` places the robot at a start heading (drawn evenly over 360 deg, or ``options``'
``start_heading_deg``) in the scenario's field; ``step(action)`` holds the action as the two arms'
gains (with ``pacing``: the gains and the arms' beat periods [s]) for one beat (or ``step_s``) and
advances the run; the observation is what a controller sees
(the O2 at its sensors); the reward is the progress towards the target over the step [mm]. An episode
ends (``terminated``) when the rod midpoint is within the target's radius, and is truncated at the
scenario's duration. Registered as ``biobot_cosim/Navigate-v0`` by ``import biobot_cosim.gym``.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from ..cosim.orchestrator import CoSimulation
from .runs import load_scenario

DEFAULT_SCENARIO = "packaged:navigate/V_0.toml"
EXTERNAL = "biobot_cosim.controllers.external:External"


class NavigateEnv(gym.Env):
    """The robot in an O2 field, steered by the agent's per-arm gains.

    Args:
        scenario: a scenario with a target (``environment.target_x_m``, ``target_y_m``); default the
            ventricular robot with the core 5 mm ahead (``scenarios/navigate/V_0.toml``).
        set: overrides, as ``bc.run``'s ``set``.
        step_s: the time one step advances [s]; default one beat (``T_period``, 1.5 s).
        duration_s: the episode's length [s] (default the scenario's).
        pacing: the master paces the cells (``controller.pacing``) and the action is (gain_L, gain_R,
            period_L_s, period_R_s), the periods within ``controller.period_min_s`` .. ``period_max_s``
            (a step still lasts ``step_s`` or the cells' own period: an arm paced faster beats more
            than once a step).
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        scenario: str = DEFAULT_SCENARIO,
        set: dict | None = None,
        step_s: float | None = None,
        duration_s: float | None = None,
        pacing: bool = False,
    ):
        changes = dict(set or {})
        self.pacing = bool(pacing)
        if self.pacing:
            changes["controller.pacing"] = True
        changes.update(
            {
                "controller.law": "python",
                "controller.python": EXTERNAL,
                "controller.t_enable_s": 0.0,
                "controller.rate": "beat" if step_s is None else "step",  # a beat a step: called once a beat
            }
        )
        if duration_s is not None:
            changes["simulation.duration_s"] = float(duration_s)
        self.base = load_scenario(scenario, changes)
        env = self.base.environment
        if env.target_x_m is None or env.target_y_m is None:
            raise ValueError(f"{scenario}: Navigate-v0 needs environment.target_x_m and target_y_m")
        c = self.base.settings.controller
        n_sensors = len(c.sensors_m) or 2
        self.gain_max = c.gain_max
        low, high = [0.0, 0.0], [c.gain_max, c.gain_max]
        if self.pacing:  # and each arm's beat period [s]
            low += [c.period_min_s] * 2
            high += [c.period_max_s] * 2
        self.period_range_s = (c.period_min_s, c.period_max_s)
        self.action_space = gym.spaces.Box(np.float32(low), np.float32(high), dtype=np.float32)
        self.observation_space = gym.spaces.Box(-10.0, 10.0, shape=(n_sensors,), dtype=np.float32)
        dt = self.base.simulation.dt_comm_s
        period = float(self.base.cell_parameters("L").get("T_period", 1.5))
        self.steps_per_action = max(1, int(round((step_s or period) / dt)))
        self.n_comm = self.base.simulation.n_comm
        self.target_m = np.array([env.target_x_m, env.target_y_m])
        self.target_radius_m = env.target_radius_m
        self._cs = None
        self._scenarios: dict[float, object] = {}

    def _scenario_at(self, heading_deg: float):
        key = round(heading_deg % 360.0, 9)
        if key not in self._scenarios:
            self._scenarios[key] = self.base.with_({"simulation.start_heading_deg": key})
        return self._scenarios[key]

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        heading = (options or {}).get("start_heading_deg")
        if heading is None:
            heading = float(self.np_random.uniform(0.0, 360.0))
        self.close()
        self._cs = CoSimulation(self._scenario_at(float(heading)))
        self._law = self._cs.steering.law
        self._k = 0
        self._cs.sample(0)
        self._distance_m = self._distance()
        return self._observation(), self._info()

    def step(self, action):
        a = np.asarray(action, dtype=float).reshape(self.action_space.shape)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"Navigate-v0: action {a.tolist()} is not finite")
        gains = tuple(float(g) for g in np.clip(a[:2], 0.0, self.gain_max))
        if self.pacing:
            lo, hi = self.period_range_s
            periods = [float(v) for v in np.clip(a[2:], lo, hi)]
            self._law.command = dict(
                zip(("gain_L", "gain_R", "period_L_s", "period_R_s"), gains + tuple(periods), strict=True)
            )
        else:
            self._law.command = gains
        cs = self._cs
        cs.steering.call_again()  # the new command from this communication point on, whatever the rate
        cs.sample(self._k)  # the gains at this communication point: the new command (events are applied once)
        end = min(self._k + self.steps_per_action, self.n_comm)
        while self._k < end:
            cs.step()
            self._k += 1
            cs.sample(self._k)
        before, self._distance_m = self._distance_m, self._distance()
        terminated = bool(self._distance_m <= self.target_radius_m)
        truncated = bool(self._k >= self.n_comm and not terminated)
        return self._observation(), float((before - self._distance_m) * 1e3), terminated, truncated, self._info()

    def _distance(self) -> float:
        rod = self._cs.mech.rod_position_m
        return float(math.hypot(rod[0] - self.target_m[0], rod[1] - self.target_m[1]))

    def _observation(self) -> np.ndarray:
        steering = self._cs.steering
        o2 = (
            steering._o2
            if steering._o2 is not None
            else [steering.environment.O2_ref] * self.observation_space.shape[0]
        )
        return np.clip(np.asarray(o2, dtype=np.float32), -10.0, 10.0)

    def _info(self) -> dict:
        rod = self._cs.mech.rod_position_m
        return {
            "t_s": self._cs.t_s,
            "distance_mm": self._distance_m * 1e3,
            "rod_m": (float(rod[0]), float(rod[1])),
            "heading_rad": float(self._cs.mech.heading),
        }

    def close(self):
        if self._cs is not None:
            self._cs.close()
            self._cs = None
