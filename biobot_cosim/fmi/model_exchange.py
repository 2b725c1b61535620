"""The model-exchange integrator: the importer advances an FMU's continuous states itself.

Classical RK4 in steps of at most ``max_step_s`` with the inputs held over the communication
step, stopping at the FMU's time events, at state events (located by bisection on its event
indicators to 1e-12 s) and at step events, each followed by the event iteration. Used by
``FmuInstance`` for FMUs run through their model-exchange interface; FMI 2.0 and 3.0.
"""

from __future__ import annotations

import ctypes

import numpy as np

from ..errors import FmuError


class ModelExchangeIntegrator:
    """Integrates the states of ``owner`` (an FmuInstance in model-exchange mode).

    Args:
        owner: the instance; its ``reals`` are the inputs and outputs, its ``error`` and ``check``
            turn problems into FmuErrors naming the instance.
        max_step_s: the longest RK4 step.
    """

    def _hint(self) -> str:
        return (
            f" (the orchestrator's RK4 steps at most {self.max_step_s:g} s: a stiff model, an ionic one, needs "
            "a shorter step, cell.me_max_step_s, or its co-simulation interface)"
        )

    def __init__(self, owner, max_step_s: float):
        self.owner = owner
        self.max_step_s = float(max_step_s)
        fmu, md = owner.fmpy_instance, owner.md
        fmi2 = md.fmiVersion.startswith("2")
        self.fmu = fmu
        self._nx = md.numberOfContinuousStates
        self._nz = md.numberOfEventIndicators or 0
        self._x = (ctypes.c_double * max(self._nx, 1))()
        self._dx = (ctypes.c_double * max(self._nx, 1))()
        self._z = (ctypes.c_double * max(self._nz, 1))()
        self._c_derivatives = fmu.getDerivatives if fmi2 else fmu.getContinuousStateDerivatives
        self._update_discrete = fmu.newDiscreteStates if fmi2 else fmu.updateDiscreteStates
        self.events = {"time": 0, "state": 0, "step": 0}
        self._next_event_s = np.inf
        self._z_before = np.zeros(0)
        # inputs whose change is an event (the master's stimulus times: a new one moves the next time event)
        self.event_inputs: tuple[str, ...] = ()
        self._event_input_values = None

    def start(self, t_s: float) -> None:
        """After initialisation (event mode): settle the discrete states, enter continuous time."""
        self._handle_event(t_s)
        self.fmu.enterContinuousTimeMode()
        self.fmu.getContinuousStates(self._x, self._nx)
        self._z_before = self._indicators()

    def _handle_event(self, t_s: float) -> None:
        """Event mode: iterate the discrete states to a fixed point and note the next time event."""
        for _ in range(100):
            need, terminate, _, _, defined, next_time = self._update_discrete()
            if terminate:
                raise self.owner.error(f"the FMU asked to terminate the simulation at t = {t_s:.9g} s")
            if not need:
                break
        else:
            raise self.owner.error(f"the event iteration at t = {t_s:.9g} s did not settle in 100 rounds")
        self._next_event_s = next_time if defined else np.inf

    def _indicators(self) -> np.ndarray:
        if self._nz == 0:
            return np.zeros(0)
        self.fmu.getEventIndicators(self._z, self._nz)
        return np.array(self._z[: self._nz])

    def _set_point(self, t_s: float, x: np.ndarray) -> None:
        self._x[: self._nx] = x
        self.fmu.setTime(t_s)
        self.fmu.setContinuousStates(self._x, self._nx)

    def _derivatives(self, t_s: float, x: np.ndarray) -> np.ndarray:
        self._set_point(t_s, x)
        self._c_derivatives(self._dx, self._nx)
        return np.array(self._dx[: self._nx])

    def _rk4(self, t: float, x: np.ndarray, h: float) -> np.ndarray:
        k1 = self._derivatives(t, x)
        k2 = self._derivatives(t + 0.5 * h, x + 0.5 * h * k1)
        k3 = self._derivatives(t + 0.5 * h, x + 0.5 * h * k2)
        k4 = self._derivatives(t + h, x + h * k3)
        return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    def _crossed(self, z: np.ndarray) -> bool:
        return bool(np.any((self._z_before > 0) != (z > 0)))

    def _locate_state_event(self, t: float, x: np.ndarray, h: float) -> tuple[float, np.ndarray]:
        """Bisect [t, t + h] for the first sign change of an indicator; return the step just past it."""
        lo, hi = 0.0, h
        tol = 1e-12 * max(1.0, abs(t))
        while hi - lo > tol:
            mid = 0.5 * (lo + hi)
            self._set_point(t + mid, self._rk4(t, x, mid))
            if self._crossed(self._indicators()):
                hi = mid
            else:
                lo = mid
        return hi, self._rk4(t, x, hi)

    def _inputs_event(self, t_s: float, x: np.ndarray) -> np.ndarray:
        """An event at t_s where an event input changed (its new value may bring a time event forward)."""
        names = list(self.owner.input_names)
        now = np.array([self.owner.reals.inputs[names.index(n)] for n in self.event_inputs])
        if self._event_input_values is not None and np.array_equal(now, self._event_input_values):
            return x
        self._event_input_values = now
        self.fmu.enterEventMode()
        self._handle_event(t_s)
        self.fmu.enterContinuousTimeMode()
        self.fmu.getContinuousStates(self._x, self._nx)
        return np.array(self._x[: self._nx])

    def exchange(self, t_s: float, dt_s: float) -> np.ndarray:
        """With the owner's inputs held, integrate from t_s to t_s + dt_s; the outputs there."""
        owner, fmu = self.owner, self.fmu
        t_end = t_s + dt_s
        tol = 1e-12 * max(1.0, abs(t_end))
        h_nom = dt_s / max(1, int(np.ceil(dt_s / self.max_step_s - 1e-9)))
        t, x = t_s, np.array(self._x[: self._nx])
        try:
            owner.check(0, owner.reals.set_inputs(), t_s, dt_s)
            if self.event_inputs:
                x = self._inputs_event(t_s, x)
            while t < t_end - tol:
                h = min(h_nom, t_end - t)
                time_event = self._next_event_s <= t + h + tol
                if time_event:
                    h = max(self._next_event_s - t, 0.0)
                x_new = self._rk4(t, x, h) if h > 0 else x
                self._set_point(t + h, x_new)
                state_event = bool(self._nz) and self._crossed(self._indicators())
                if state_event:
                    h, x_new = self._locate_state_event(t, x, h)
                    time_event = False
                    self._set_point(t + h, x_new)
                step_event, terminate = fmu.completedIntegratorStep()
                if terminate:
                    raise owner.error(f"the FMU asked to terminate the simulation at t = {t + h:.9g} s")
                t, x = (t_end if abs(t + h - t_end) <= tol else t + h), x_new
                if time_event or state_event or step_event:
                    self.events["time" if time_event else "state" if state_event else "step"] += 1
                    fmu.enterEventMode()
                    self._handle_event(t)
                    fmu.enterContinuousTimeMode()
                    fmu.getContinuousStates(self._x, self._nx)  # an event may reinitialise states
                    x = np.array(self._x[: self._nx])
                self._z_before = self._indicators()
            self._set_point(t_end, x)  # the FMU sits at the communication point
            owner.check(2, owner.reals.get_outputs(), t_s, dt_s)
        except FmuError:
            raise
        except Exception as exc:  # fmpy raises FMICallException; the FMU's log says why
            said = " ".join([str(exc), *owner.messages[-4:]]).lower()  # the exception and the FMU's last words
            hint = self._hint() if "finite" in said or "nan" in said else ""
            raise owner.error(f"model-exchange step at t = {t:.9g} s failed: {exc}{hint}") from exc
        if not np.all(np.isfinite(x)):
            raise owner.error(f"states became {x} in the step from t = {t_s:.9g} s{self._hint()}", with_log=False)
        return owner.reals.outputs
