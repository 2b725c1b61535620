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
import warnings
from collections.abc import Mapping

import gymnasium as gym
import numpy as np

from ..controllers.interface import real_number
from ..cosim.orchestrator import CoSimulation
from ..cosim.overrides import overlaps
from ..cosim.scenario import Scenario
from ..errors import ScenarioError
from .runs import load_scenario

DEFAULT_SCENARIO = "packaged:navigate/V_0.toml"
EXTERNAL = "biobot_cosim.controllers.external:External"
RESET_OPTIONS = ("start_heading_deg",)  # what reset(options=...) takes
# the keys the environment sets itself: its agent is the controller
ENV_OWNED = (
    "controller.law",
    "controller.gain_source",  # the old name of controller.law
    "controller.python",
    "controller.fmu",
    "controller.parameters",  # the agent's own: the environment's class takes none
    "controller.enabled",
    "controller.t_enable_s",
    "controller.rate",
)
O2_BOUND = 10.0  # the observation space: normalised O2 within +-10 (a value outside is clipped, with a warning)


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

    With ``[variability]`` on in the scenario (``variability.seed`` set), every ``reset`` draws a new robot
    from the environment's random generator (domain randomisation; ``reset(seed=...)`` repeats it) and
    ``info["robot_seed"]`` says which: the robot of ``variability.seed = robot_seed``.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        scenario=DEFAULT_SCENARIO,
        set: dict | None = None,
        step_s: float | None = None,
        duration_s: float | None = None,
        pacing: bool = False,
        render_mode: str | None = None,
    ):
        if render_mode is not None:
            raise ValueError(
                f"Navigate-v0: render_mode = {render_mode!r}: this environment renders nothing (render_modes = []); "
                "run the scenario with bc.run(..., output=...) and film it with biobot-cosim animate"
            )
        self.render_mode = None
        if not isinstance(pacing, bool | np.bool_):
            raise ValueError(f"Navigate-v0: pacing = {pacing!r}: True or False")
        for name, value in (("step_s", step_s), ("duration_s", duration_s)):
            x = None if value is None else real_number(value)
            if value is not None and (x is None or not math.isfinite(x) or x <= 0):
                raise ValueError(f"Navigate-v0: {name} = {value!r}: a number of seconds above 0 (or None: the default)")
        if set is not None and not isinstance(set, Mapping):
            raise ValueError(
                f"Navigate-v0: set = {set!r}: a dict of key paths to values, e.g. {{'controller.k_p': 2.0}}"
            )
        changes = dict(set or {})

        def keys(prefix, value):  # the key paths a set gives, its tables' too ({"controller": {"enabled": ...}})
            if isinstance(value, Mapping):
                return [p for k, v in value.items() for p in keys(f"{prefix}.{k}" if prefix else str(k), v)]
            return [prefix]

        given = keys("", changes)
        owned = sorted(k for k in given if any(overlaps(k, o) for o in ENV_OWNED))
        if owned:  # the agent is the controller: a key that would take it from the agent is refused
            raise ValueError(
                f"Navigate-v0: set[{owned[0]!r}]: the environment sets it (the agent's actions are the commands: "
                "controller.law, python, fmu, parameters, enabled, t_enable_s and rate are the environment's; "
                "step_s sets the rate)"
            )
        if "controller.pacing" in given:
            raise ValueError(
                "Navigate-v0: set['controller.pacing']: the environment's pacing argument sets it (pacing=True: the "
                "actions then hold each arm's period too)"
            )
        if "simulation.start_heading_deg" in given:  # each reset sets it: drawn, or its option
            raise ValueError(
                "Navigate-v0: set['simulation.start_heading_deg']: each reset() sets the start heading (drawn from "
                "the seed, or reset(options={'start_heading_deg': ...}))"
            )
        if duration_s is not None and "simulation.duration_s" in given:
            raise ValueError(
                f"Navigate-v0: duration_s = {duration_s!r} and set['simulation.duration_s'] both give the episode's "
                "length: give it once"
            )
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
        # a problem of a key the environment set is named by what the user gave: its argument, or the
        # environment itself (the keys it owns), not a set[...] the user never typed
        given_as = {
            "simulation.duration_s": f"duration_s = {duration_s!r}",
            "controller.pacing": f"pacing = {pacing!r}",
        }
        given_as.update({k: f"Navigate-v0's own {k} = {changes[k]!r}" for k in ENV_OWNED if k in changes})
        try:
            if isinstance(scenario, Scenario):  # a loaded scenario, as bc.run takes one
                self.base = scenario.with_(changes)
            else:
                self.base = load_scenario(scenario, changes)
        except ScenarioError as exc:
            renamed = []
            for problem in exc.problems:
                for key, what in given_as.items():
                    if key not in given:
                        problem = problem.replace(f"set[{key!r}]", what)
                renamed.append(problem)
            raise ScenarioError(renamed) from None
        for k, ev in enumerate(self.base.settings.events):  # an event would rebuild the agent's controller
            if ev.set.startswith("controller."):
                raise ValueError(
                    f"{scenario}: events[{k}]: {ev.set} at t = {ev.t_s:g} s: in Navigate-v0 the agent is the "
                    "controller, and an event on a controller key would take it from the agent (drop the event)"
                )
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
        # the O2 as the controller sees it (normalised: 1 is environment.O2_ref); a value outside is clipped,
        # with a warning
        self.observation_space = gym.spaces.Box(-O2_BOUND, O2_BOUND, shape=(n_sensors,), dtype=np.float32)
        dt = self.base.simulation.dt_comm_s
        period = float(self.base.cell_parameters("L").get("T_period", 1.5))
        steps = (float(step_s) if step_s is not None else period) / dt
        if step_s is not None and (steps < 1 - 1e-6 or abs(steps - round(steps)) > 1e-6 * max(1.0, steps)):
            raise ValueError(
                f"Navigate-v0: step_s = {step_s!r}: a whole number of communication steps (simulation.dt_comm_s = "
                f"{dt:g} s), e.g. {dt:g} or {max(1, round(steps)) * dt:g}"
            )
        self.steps_per_action = max(1, int(round(steps)))
        self._ended: str | None = "call reset() before the first step()"  # why step() cannot go on
        self.n_comm = self.base.simulation.n_comm
        self.target_m = np.array([env.target_x_m, env.target_y_m])
        self.target_radius_m = env.target_radius_m
        self._cs = None
        self._scenarios: dict[float, object] = {}
        self._warned_clip = False

    def _scenario_at(self, heading_deg: float):
        key = round(heading_deg % 360.0, 9)
        if key not in self._scenarios:
            self._scenarios[key] = self.base.with_({"simulation.start_heading_deg": key})
        return self._scenarios[key]

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if options is not None and not isinstance(options, Mapping):
            raise ValueError(f"Navigate-v0: reset options = {options!r}: a dict, e.g. {{'start_heading_deg': 90.0}}")
        unknown = sorted(str(k) for k in (options or {}) if k not in RESET_OPTIONS)
        if unknown:
            raise ValueError(f"Navigate-v0: reset option {unknown[0]!r} is not one of {', '.join(RESET_OPTIONS)}")
        heading = (options or {}).get("start_heading_deg")
        if heading is not None:
            x = real_number(heading)
            if x is None or not math.isfinite(x):
                raise ValueError(
                    f"Navigate-v0: reset option start_heading_deg = {heading!r}: a finite number of degrees"
                )
            heading = x
        super().reset(seed=seed)
        if heading is None:
            heading = float(self.np_random.uniform(0.0, 360.0))
        self.close()
        h = float(heading) % 360.0
        self._start_heading_deg = 0.0 if h >= 360.0 else h  # -1e-20 % 360 rounds to 360.0: that is 0
        scenario = self._scenario_at(self._start_heading_deg)
        self._robot_seed = None
        if self.base.settings.variability.active:  # domain randomisation: a new robot at every reset
            self._robot_seed = int(self.np_random.integers(0, 2**31 - 1))
            scenario = scenario.with_({"variability.seed": self._robot_seed})
        self._cs = CoSimulation(scenario)
        self._law = self._cs.steering.law
        self._k = 0
        self._cs.sample(0)
        self._distance_m = self._distance()
        self._ended = None
        return self._observation(), self._info()

    def step(self, action):
        if self._ended is not None or self._cs is None:
            raise RuntimeError(f"Navigate-v0: {self._ended or 'the environment is closed'}; call reset()")
        a = self._checked_action(action)
        space = self.action_space
        if not self._warned_clip and (np.any(a < space.low) or np.any(a > space.high)):
            self._warned_clip = True  # once an environment: an agent exploring past the bounds would flood
            warnings.warn(
                f"Navigate-v0: action {a.tolist()} at t = {self._cs.t_s:.6g} s is outside the action space "
                f"[{', '.join(f'{x:.6g}' for x in space.low)}] to [{', '.join(f'{x:.6g}' for x in space.high)}]: "
                "clipped to it (said once)",
                stacklevel=2,
            )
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
        try:
            while self._k < end:
                cs.step()
                self._k += 1
                cs.sample(self._k)
        except BaseException:  # Ctrl-C or a failure inside a step: the run's state is no step's end
            self._ended = f"the last step was stopped at t = {cs.t_s:.6g} s, inside a communication step"
            raise
        before, self._distance_m = self._distance_m, self._distance()
        terminated = bool(self._distance_m <= self.target_radius_m)
        truncated = bool(self._k >= self.n_comm and not terminated)
        if terminated or truncated:
            self._ended = f"the episode ended ({'terminated' if terminated else 'truncated'} at t = {cs.t_s:.6g} s)"
        return self._observation(), float((before - self._distance_m) * 1e3), terminated, truncated, self._info()

    def _checked_action(self, action) -> np.ndarray:
        """The action as an array of the action space's shape, or a ValueError: real numbers only (no
        bool, string, complex number or mapping), as many as the space holds, finite."""
        shape = self.action_space.shape
        names = "(gain_L, gain_R, period_L_s, period_R_s)" if self.pacing else "(gain_L, gain_R)"
        a = None if isinstance(action, Mapping | str | bytes) else np.asarray(action)
        if a is None or a.dtype.kind not in "iuf":
            raise ValueError(f"Navigate-v0: action {action!r}: {shape[0]} real numbers {names}")
        if a.size != shape[0] or a.ndim > 1 and a.shape != shape:
            raise ValueError(f"Navigate-v0: action of shape {a.shape}: {shape[0]} real numbers {names}")
        a = a.astype(float).reshape(shape)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"Navigate-v0: action {a.tolist()} is not finite")
        return a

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
        if steering.sensor is not None and steering._o2 is not None:  # [variability.sensors]: the reading
            o2 = steering.sensor.read(self._cs.t_s, steering._o2)
        seen = np.array(o2, dtype=np.float32)  # a copy: nothing done to it reaches the run
        if np.any(np.abs(seen) > O2_BOUND):
            warnings.warn(
                f"Navigate-v0: the O2 at the sensors is {seen.tolist()} at t = {self._cs.t_s:.6g} s, outside the "
                f"observation space [-{O2_BOUND:g}, {O2_BOUND:g}] (1 is environment.O2_ref): clipped",
                stacklevel=3,
            )
        return np.clip(seen, -O2_BOUND, O2_BOUND)

    def render(self):
        """Nothing: this environment renders nothing (``render_mode`` None, Gymnasium's convention)."""
        return None

    def _info(self) -> dict:
        rod = self._cs.mech.rod_position_m
        return {
            "t_s": self._cs.t_s,
            "distance_mm": self._distance_m * 1e3,
            "rod_m": (float(rod[0]), float(rod[1])),
            "heading_rad": float(self._cs.mech.heading),
            "start_heading_deg": self._start_heading_deg,
            **({"robot_seed": self._robot_seed} if self._robot_seed is not None else {}),
        }

    def __reduce__(self):
        raise TypeError(
            "Navigate-v0 cannot be pickled (it holds FMU instances and a PyBullet world); make a new one in each "
            "process with gym.make(...) and the same arguments"
        )

    def close(self):
        if self._cs is not None:
            self._cs.close()
            self._cs = None
        self._ended = "the environment is closed"
