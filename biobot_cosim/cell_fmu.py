"""One running instance of a cell-model FMU (FMI 2.0 or 3.0, co-simulation or model exchange).

Owns loading (through fmpy), instantiation, parameter setting, initialisation and a fast
exchange path for the orchestrator: set inputs, doStep, get outputs in three direct C calls
with value-reference arrays prepared once. A model-exchange FMU is integrated here instead
(classical RK4 with the inputs held over the communication step, stopping at the FMU's time
events and at state events located by bisection on its event indicators). Every FMI call's
status is checked; a failure raises ``FmuError`` naming the FMU, instance, function, status
and the FMU's own log messages. It knows nothing of robots or scenarios.
"""

from __future__ import annotations

import ctypes
import functools
import itertools
import os
import shutil
import sys
import tempfile
import weakref
import zipfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Model, FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.fmi3 import FMU3Model, FMU3Slave

from .errors import FmuError

STATUS = ["OK", "Warning", "Discard", "Error", "Fatal", "Pending"]

# FMI 2.0 loggers are variadic, so fmpy formats the message in a native proxy; that proxy keeps one
# Python callback for the whole process. So every FMI 2.0 instance shares the one callback below,
# which routes each message by the (unique) FMI instance name to the instance that logged it.
_FMI2_INSTANCES: weakref.WeakValueDictionary = weakref.WeakValueDictionary()
_FMI2_CALLBACKS = None
_instance_counter = itertools.count()


def _route_fmi2(env, instance_name, status, category, message) -> None:
    target = _FMI2_INSTANCES.get(instance_name.decode(errors="replace") if instance_name else "")
    if target is not None:
        target.messages.append(f"[{STATUS[status] if status < 6 else status}] {message.decode(errors='replace')}")


def _fmi2_callbacks():
    global _FMI2_CALLBACKS
    if _FMI2_CALLBACKS is None:
        from fmpy.logging import addLoggerProxy

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(_route_fmi2)
        addLoggerProxy(ctypes.byref(callbacks))
        _FMI2_CALLBACKS = callbacks  # kept for the life of the process: the proxy points at it
    return _FMI2_CALLBACKS


# FMU binaries that must not be finalised at process exit. pythonfmu3's export library (0.3.x,
# PySlaveInstance.cpp) resets a static std::shared_ptr from an __attribute__((destructor)) function
# that runs after the C++ static destructors have destroyed it: a use-after-free that now and then
# corrupts the heap at exit ("corrupted double-linked list", exit status 134), after all the work is
# done. Processes that loaded one leave through exit_skipping_finalizers.
_UNSAFE_AT_EXIT: set[str] = set()


def exit_skipping_finalizers(code: int) -> int:
    """Return ``code``; but if an FMU whose binary crashes at exit was loaded, flush the standard
    streams and end the process now with ``code``, skipping the library finalisers."""
    if _UNSAFE_AT_EXIT:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


def _platform_dirs() -> list[str]:
    """Binary folders of this platform: FMI 2.0 names (linux64) and FMI 3.0 tuples (x86_64-linux)."""
    import fmpy

    return [f"binaries/{fmpy.platform}/", f"binaries/{fmpy.platform_tuple}/"]


def load_model_description(path: str | Path):
    """Read and sanity-check an FMU file; raise ``FmuError`` naming the file on any problem.

    A run reads each FMU's description many times (scenario check, interface binding, one per
    instance); the parse is done once per file version (path, size, modification time)."""
    path = Path(path)
    if not path.exists():
        raise FmuError(f"FMU not found: {path}")
    st = path.stat()
    return _checked_description(str(path), st.st_size, st.st_mtime_ns)


@functools.lru_cache(maxsize=64)
def _checked_description(path_str: str, size: int, mtime_ns: int):
    """The checks of load_model_description; keyed by the file's version. Errors are not cached."""
    path = Path(path_str)
    if not zipfile.is_zipfile(path):
        raise FmuError(f"{path} is not an FMU (not a zip archive)")
    try:
        md = read_model_description(str(path), validate=True)
    except Exception as exc:  # fmpy raises plain Exceptions with the parser's message
        raise FmuError(f"{path}: the model description cannot be read: {exc}") from exc
    if md.coSimulation is None and md.modelExchange is None:
        raise FmuError(f"{path}: the FMU has neither a co-simulation nor a model-exchange interface")
    with zipfile.ZipFile(path) as z:
        names = z.namelist()
    ident = (md.coSimulation or md.modelExchange).modelIdentifier
    if not any(n.startswith(d) and Path(n).stem == ident for d in _platform_dirs() for n in names):
        raise FmuError(f"{path}: no binary for this platform ({', '.join(_platform_dirs())}{ident}.*)")
    return md


class CellFmu:
    """An FMU instance with name-based access and a fast exchange path.

    Args:
        path: the .fmu file.
        instance_name: unique name of this instance (appears in every error).
        inputs: names of the variables set at each exchange, in order.
        outputs: names of the variables read after each step, in order.
        logging_on: pass the FMU's debug logging through.
        interface: "co-simulation", "model-exchange", or "auto" (co-simulation where the FMU has it).
        me_max_step_s: model exchange: the longest RK4 step taken here.

    Use as a context manager, or call ``close()``.
    """

    def __init__(self, path: str | Path, instance_name: str, inputs: Sequence[str] = (),
                 outputs: Sequence[str] = (), logging_on: bool = False, interface: str = "auto",
                 me_max_step_s: float = 1e-4):
        self.path = Path(path)
        self.instance_name = instance_name
        self.md = load_model_description(self.path)
        self.fmi_version = self.md.fmiVersion
        self.guid = self.md.guid if self.fmi_version.startswith("2") else self.md.instantiationToken
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.messages: list[str] = []
        if (self.md.generationTool or "").lower().startswith("pythonfmu"):
            _UNSAFE_AT_EXIT.add(str(self.path))
        if interface not in ("auto", "co-simulation", "model-exchange"):
            raise FmuError(f"interface must be auto, co-simulation or model-exchange, not {interface!r}")
        use_cs = self.md.coSimulation is not None and interface != "model-exchange"
        if not use_cs and (self.md.modelExchange is None or interface == "co-simulation"):
            raise FmuError(f"{self.path}: the FMU has no {interface} interface")
        self.interface = "co-simulation" if use_cs else "model-exchange"
        self.me_max_step_s = float(me_max_step_s)
        self._unzip_dir = tempfile.mkdtemp(prefix="biobot-fmu-")
        self._fmu = None
        self._state = "closed"
        try:
            with zipfile.ZipFile(self.path) as z:
                z.extractall(self._unzip_dir)
            kwargs = dict(guid=self.guid, unzipDirectory=self._unzip_dir,
                          modelIdentifier=(self.md.coSimulation if use_cs else self.md.modelExchange).modelIdentifier,
                          instanceName=f"{instance_name}#{next(_instance_counter)}")
            if self.fmi_version.startswith("2"):
                self._fmu = (FMU2Slave if use_cs else FMU2Model)(**kwargs)
                _FMI2_INSTANCES[kwargs["instanceName"]] = self
                self._fmu.instantiate(callbacks=_fmi2_callbacks(), loggingOn=logging_on)
            else:
                self._fmu = (FMU3Slave if use_cs else FMU3Model)(**kwargs)
                self._fmu.instantiate(loggingOn=logging_on, logMessage=self._log3)
        except FmuError:
            self._cleanup()
            raise
        except Exception as exc:
            self._cleanup()
            raise FmuError(f"{self.path}: instance {instance_name!r} could not be instantiated: {exc}"
                           + self._message_tail()) from exc
        self._state = "instantiated"
        self._prefix = "fmi2" if self.fmi_version.startswith("2") else "fmi3"
        self._real_type = "Real" if self._prefix == "fmi2" else "Float64"
        f = self._fmu._functions
        self._c_set = f[f"{self._prefix}Set{self._real_type}"]
        self._c_get = f[f"{self._prefix}Get{self._real_type}"]
        self._c_step = f[f"{self._prefix}DoStep"] if use_cs else None
        self._component = self._fmu.component
        self.configure_exchange(inputs, outputs)

    # -- logging ------------------------------------------------------------------------
    def _log3(self, env, status, category, message):
        self.messages.append(f"[{STATUS[status] if status < 6 else status}] {message.decode(errors='replace')}")

    def _message_tail(self, n: int = 8) -> str:
        return ("\n  FMU log: " + "\n  FMU log: ".join(self.messages[-n:])) if self.messages else ""

    def _fail(self, function: str, status: int) -> FmuError:
        return FmuError(f"{self.path.name} instance {self.instance_name!r}: {function} returned "
                        f"{STATUS[status] if 0 <= status < 6 else status}" + self._message_tail())

    # -- name lookup ----------------------------------------------------------------------
    def vr(self, name: str) -> int:
        """Value reference of variable ``name``; ``FmuError`` if the FMU has none."""
        try:
            return self.variables[name].valueReference
        except KeyError:
            raise FmuError(f"{self.path.name}: no variable named {name!r}") from None

    def configure_exchange(self, inputs: Sequence[str], outputs: Sequence[str]) -> None:
        """Prepare the value-reference arrays of the fast path."""
        self.input_names = tuple(inputs)
        self.output_names = tuple(outputs)
        n_in, n_out = len(self.input_names), len(self.output_names)
        self._vr_in = (ctypes.c_uint32 * n_in)(*[self.vr(n) for n in self.input_names])
        self._vr_out = (ctypes.c_uint32 * n_out)(*[self.vr(n) for n in self.output_names])
        self._buf_in = np.zeros(n_in)
        self._buf_out = np.zeros(n_out)
        self._p_in = self._buf_in.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self._p_out = self._buf_out.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        # fmi3DoStep's four output arguments, allocated once (the flags are not used: no event mode)
        self._flag, self._last_time = ctypes.c_bool(), ctypes.c_double()
        self._step3_out = (ctypes.byref(self._flag), ctypes.byref(self._flag), ctypes.byref(self._flag),
                           ctypes.byref(self._last_time))

    # -- generic access ---------------------------------------------------------------
    def _accessors(self, var):
        """(getter, setter, cast) of fmpy's Python layer for this variable's type."""
        v2 = self._prefix == "fmi2"
        if var.type in ("Real", "Float64"):
            return (self._fmu.getReal, self._fmu.setReal, float) if v2 else \
                (self._fmu.getFloat64, self._fmu.setFloat64, float)
        if var.type in ("Integer", "Int32"):
            return (self._fmu.getInteger, self._fmu.setInteger, int) if v2 else \
                (self._fmu.getInt32, self._fmu.setInt32, int)
        if var.type == "Boolean":
            return self._fmu.getBoolean, self._fmu.setBoolean, bool
        raise FmuError(f"{self.path.name}: variable {var.name!r} has type {var.type}, which is not supported")

    def _variable(self, name: str):
        var = self.variables.get(name)
        if var is None:
            raise FmuError(f"{self.path.name}: no variable named {name!r}")
        return var

    def set(self, values: dict[str, float]) -> None:
        """Set variables by name (parameters before ``initialize``, inputs any time)."""
        for name, value in values.items():
            var = self._variable(name)
            _, setter, cast = self._accessors(var)
            try:
                setter([var.valueReference], [cast(value)])
            except Exception as exc:  # fmpy raises FMICallException; the FMU's log says why
                raise FmuError(f"{self.path.name} instance {self.instance_name!r}: setting {name} = {value!r} "
                               f"failed: {exc}" + self._message_tail()) from exc

    def get(self, names: Sequence[str]) -> dict[str, float]:
        """Read variables by name."""
        out = {}
        for name in names:
            var = self._variable(name)
            getter, _, _ = self._accessors(var)
            try:
                out[name] = getter([var.valueReference])[0]
            except Exception as exc:  # as in set()
                raise FmuError(f"{self.path.name} instance {self.instance_name!r}: reading {name} failed: {exc}"
                               + self._message_tail()) from exc
        return out

    # -- life cycle -------------------------------------------------------------------
    def initialize(self, start_time_s: float = 0.0, parameters: dict[str, float] | None = None) -> None:
        """Set parameters, then run the initialisation mode at ``start_time_s``."""
        if parameters:
            self.set(parameters)
        try:
            if self._prefix == "fmi2":
                self._fmu.setupExperiment(startTime=start_time_s)
                self._fmu.enterInitializationMode()
                self._fmu.exitInitializationMode()
            else:
                self._fmu.enterInitializationMode(startTime=start_time_s)
                self._fmu.exitInitializationMode()
            if self.interface == "model-exchange":
                self._start_continuous_time(start_time_s)
        except Exception as exc:
            raise FmuError(f"{self.path.name} instance {self.instance_name!r}: initialisation failed: {exc}"
                           + self._message_tail()) from exc
        self._state = "step"
        self.time_s = start_time_s

    # -- model exchange -----------------------------------------------------------------
    def _start_continuous_time(self, t_s: float) -> None:
        """After initialisation (event mode): settle the discrete states, enter continuous time."""
        fmu, v2 = self._fmu, self._prefix == "fmi2"
        self._nx = self.md.numberOfContinuousStates
        self._nz = self.md.numberOfEventIndicators or 0
        self._x = (ctypes.c_double * max(self._nx, 1))()
        self._dx = (ctypes.c_double * max(self._nx, 1))()
        self._z = (ctypes.c_double * max(self._nz, 1))()
        self._c_derivatives = fmu.getDerivatives if v2 else fmu.getContinuousStateDerivatives
        self._update_discrete = fmu.newDiscreteStates if v2 else fmu.updateDiscreteStates
        self.me_events = {"time": 0, "state": 0, "step": 0}
        self._handle_event(t_s)
        fmu.enterContinuousTimeMode()
        fmu.getContinuousStates(self._x, self._nx)
        self._z_before = self._indicators()

    def _handle_event(self, t_s: float) -> None:
        """Event mode: iterate the discrete states to a fixed point and note the next time event."""
        for _ in range(100):
            need, terminate, _, _, defined, next_time = self._update_discrete()
            if terminate:
                raise FmuError(f"{self.path.name} instance {self.instance_name!r}: the FMU asked to terminate the "
                               f"simulation at t = {t_s:.9g} s" + self._message_tail())
            if not need:
                break
        else:
            raise FmuError(f"{self.path.name} instance {self.instance_name!r}: the event iteration at t = "
                           f"{t_s:.9g} s did not settle in 100 rounds" + self._message_tail())
        self._next_event_s = next_time if defined else np.inf

    def _indicators(self) -> np.ndarray:
        if self._nz == 0:
            return np.zeros(0)
        self._fmu.getEventIndicators(self._z, self._nz)
        return np.array(self._z[:self._nz])

    def _derivatives(self, t_s: float, x: np.ndarray) -> np.ndarray:
        self._set_point(t_s, x)
        self._c_derivatives(self._dx, self._nx)
        return np.array(self._dx[:self._nx])

    def _set_point(self, t_s: float, x: np.ndarray) -> None:
        self._x[:self._nx] = x
        self._fmu.setTime(t_s)
        self._fmu.setContinuousStates(self._x, self._nx)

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
            x_mid = self._rk4(t, x, mid)
            self._set_point(t + mid, x_mid)
            if self._crossed(self._indicators()):
                hi = mid
            else:
                lo = mid
        return hi, self._rk4(t, x, hi)

    def _exchange_me(self, t_s: float, dt_s: float) -> np.ndarray:
        """Model exchange: the inputs are held; the states are integrated here (classical RK4 in
        steps of at most me_max_step_s, cut at time events and at located state events)."""
        t_end = t_s + dt_s
        tol = 1e-12 * max(1.0, abs(t_end))
        h_nom = dt_s / max(1, int(np.ceil(dt_s / self.me_max_step_s - 1e-9)))
        t, x = t_s, np.array(self._x[:self._nx])
        fmu = self._fmu
        try:
            self._check(0, self._set_inputs(), t_s, dt_s)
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
                    raise FmuError(f"{self.path.name} instance {self.instance_name!r}: the FMU asked to terminate "
                                   f"the simulation at t = {t + h:.9g} s" + self._message_tail())
                t, x = (t_end if abs(t + h - t_end) <= tol else t + h), x_new
                if time_event or state_event or step_event:
                    self.me_events["time" if time_event else "state" if state_event else "step"] += 1
                    fmu.enterEventMode()
                    self._handle_event(t)
                    fmu.enterContinuousTimeMode()
                    fmu.getContinuousStates(self._x, self._nx)  # an event may reinitialise states
                    x = np.array(self._x[:self._nx])
                self._z_before = self._indicators()
            self._set_point(t_end, x)  # the FMU sits at the communication point
            self._check(2, self._get_outputs(), t_s, dt_s)
        except FmuError:
            raise
        except Exception as exc:  # fmpy raises FMICallException; the FMU's log says why
            raise FmuError(f"{self.path.name} instance {self.instance_name!r}: model-exchange step at t = "
                           f"{t:.9g} s failed: {exc}" + self._message_tail()) from exc
        if not np.all(np.isfinite(x)):
            raise FmuError(f"{self.path.name} instance {self.instance_name!r}: states became {x} in the step "
                           f"from t = {t_s:.9g} s")
        return self._buf_out

    def exchange(self, t_s: float, dt_s: float, inputs) -> np.ndarray:
        """Set the inputs, advance from ``t_s`` by ``dt_s`` and return the outputs (a reused array)."""
        self._buf_in[:] = inputs
        if self._c_step is None:
            return self._exchange_me(t_s, dt_s)
        self._check(0, self._set_inputs(), t_s, dt_s)
        self._check(1, self._do_step(t_s, dt_s), t_s, dt_s)
        self._check(2, self._get_outputs(), t_s, dt_s)
        return self._buf_out

    # the three raw calls of an exchange; each returns the FMI status
    def _set_inputs(self) -> int:
        n = len(self._buf_in)
        if self._prefix == "fmi2":
            return self._c_set(self._component, self._vr_in, n, self._p_in)
        return self._c_set(self._component, self._vr_in, n, self._p_in, n)

    def _do_step(self, t_s: float, dt_s: float) -> int:
        if self._prefix == "fmi2":
            return self._c_step(self._component, t_s, dt_s, 1)
        return self._c_step(self._component, t_s, dt_s, True, *self._step3_out)

    def _get_outputs(self) -> int:
        n = len(self._buf_out)
        if self._prefix == "fmi2":
            return self._c_get(self._component, self._vr_out, n, self._p_out)
        return self._c_get(self._component, self._vr_out, n, self._p_out, n)

    def _check(self, phase: int, status: int, t_s: float, dt_s: float) -> None:
        """Raise for an error status; a warning (1) goes on, its message kept in self.messages."""
        if status > 1:
            raise self.exchange_failure(phase, status, t_s, dt_s)

    def fast_path(self) -> dict:
        """What a native caller needs to exchange with this co-simulation instance (batch_exchange)."""
        if self._c_step is None:
            raise FmuError(f"{self.path.name} instance {self.instance_name!r}: a model-exchange instance has no "
                           "fast path")
        addr = lambda fn: ctypes.cast(fn, ctypes.c_void_p).value  # noqa: E731
        return {"fmi_version": 2 if self._prefix == "fmi2" else 3, "component": self._component,
                "set_real": addr(self._c_set), "do_step": addr(self._c_step), "get_real": addr(self._c_get),
                "vr_in": self._vr_in, "vr_out": self._vr_out}

    def exchange_failure(self, phase: int, status: int, t_s: float, dt_s: float) -> FmuError:
        """The error ``exchange`` raises when its set (phase 0), step (1) or get (2) call fails."""
        function = [f"{self._prefix}Set{self._real_type}({', '.join(self.input_names)})",
                    f"{self._prefix}DoStep(t = {t_s:.9g} s, h = {dt_s:.9g} s)",
                    f"{self._prefix}Get{self._real_type}"][phase]
        return self._fail(function, status)

    def get_state(self):
        """Snapshot of the FMU state (for rollback); free with ``free_state``."""
        return self._fmu.getFMUState()

    def set_state(self, state) -> None:
        self._fmu.setFMUState(state)

    def free_state(self, state) -> None:
        self._fmu.freeFMUState(state)

    def close(self) -> None:
        """Terminate and free the instance; safe to call twice."""
        if self._fmu is not None and self._state != "closed":
            try:
                if self._state == "step":
                    self._fmu.terminate()
            except Exception:  # terminating a failed instance may itself fail; freeing must go on
                pass
            finally:
                self._fmu.freeInstance()
                self._state = "closed"
        self._cleanup()

    def _cleanup(self) -> None:
        shutil.rmtree(self._unzip_dir, ignore_errors=True)

    def __enter__(self) -> CellFmu:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
