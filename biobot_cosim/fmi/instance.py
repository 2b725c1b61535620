"""One running instance of an FMU (FMI 2.0 or 3.0, co-simulation or model exchange).

Owns loading (through fmpy), instantiation, the FMU's log, access to variables by name,
initialisation and the exchange of the orchestrator: inputs in, one communication step, outputs
out. The step is the FMU's own doStep (``co_simulation``) or, for model exchange, the importer's
integrator (``model_exchange``). Every FMI call's status is checked; a failure raises
``FmuError`` naming the FMU, instance, function, status and the FMU's own log messages.
It knows nothing of cells, robots or scenarios.
"""

from __future__ import annotations

import contextlib
import ctypes
import itertools
import os
import shutil
import tempfile
import threading
import weakref
import zipfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from fmpy.fmi2 import FMU2Model, FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.fmi3 import FMU3Model, FMU3Slave

from ..errors import FmuError
from .co_simulation import CoSimulationStep
from .description import instantiation_token, load_model_description
from .model_exchange import ModelExchangeIntegrator
from .runtime_exit import release_runtime_at_exit
from .value_access import RealExchange, status_name, typed_accessors

INTERFACES = ("auto", "co-simulation", "model-exchange")

# FMI 2.0 loggers are variadic, so fmpy formats the message in a native proxy; that proxy keeps one
# Python callback for the whole process. So every FMI 2.0 instance shares the one callback below,
# which routes each message by the (unique) FMI instance name to the instance that logged it.
_FMI2_INSTANCES: weakref.WeakValueDictionary = weakref.WeakValueDictionary()
_FMI2_CALLBACKS = None
_instance_counter = itertools.count()

# The instances of one FMU file share its extracted folder (the eight joints of a run: one unzip,
# one shared library loaded, as FMI allows unless canBeInstantiatedOnlyOncePerProcess); the folder
# is removed when the last of them closes, or, inside ``keep_extracted``, when that ends (a study's
# planning opens and closes one instance per point). Keyed by the file's identity and the process.
_EXTRACTED: dict[tuple, list] = {}  # key -> [folder, number of open instances]
_KEEP = [0]  # how many keep_extracted blocks are open
# Threads of one process (two runs in a notebook): the shared folders' counts, and fmpy's loading of a
# shared library, which changes the process's working folder around it (os.chdir to the binaries and
# back): two loads at once would restore each other's folder. Held for those moments only.
_LOCK = threading.RLock()


def _extract(path: Path, shared: bool = True) -> tuple[str, tuple | None]:
    """The extracted folder of the FMU at ``path`` (made, or, ``shared``, shared with the open instances
    of the same file), and the key to release it with (None: a folder of its own)."""
    with _LOCK:
        return _extract_locked(path, shared)


def _extract_locked(path: Path, shared: bool) -> tuple[str, tuple | None]:
    key = None
    if shared:
        st = path.stat()
        key = (str(path.resolve()), st.st_mtime_ns, st.st_size, os.getpid())
        entry = _EXTRACTED.get(key)
        if entry is not None and os.path.isdir(entry[0]):
            entry[1] += 1
            return entry[0], key
    _sweep_stale_once()
    folder = tempfile.mkdtemp(prefix=_own_prefix())
    try:
        with zipfile.ZipFile(path) as z:
            z.extractall(folder)
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise
    if key is not None:
        _EXTRACTED[key] = [folder, 1]
    return folder, key


# an extracted folder's name: the prefix, the process id, "@", the host and a random part: whose it is,
# for the sweep (a temporary folder shared by containers or cluster nodes holds other hosts' folders)
EXTRACT_PREFIX = "biobot-fmu-"
_SWEPT = [False]


def _host() -> str:
    import socket

    return "".join(c if c.isalnum() or c in ".-" else "_" for c in socket.gethostname())[:64] or "host"


def _own_prefix() -> str:
    return f"{EXTRACT_PREFIX}{os.getpid()}@{_host()}~"


def sweep_stale_folders(root: str | None = None) -> list[str]:
    """Remove the extracted FMU folders under ``root`` (default the temporary folder) of this host's
    processes of this user that no longer run (killed by SIGTERM or SIGKILL, which leave no time to clean
    up); the folders removed. Another host's or user's, a running process's, and a name without a
    process id are left alone."""
    root = root or tempfile.gettempdir()
    removed, host = [], _host()
    try:
        entries = list(os.scandir(root))
    except OSError:
        return removed
    for entry in entries:
        rest = entry.name.removeprefix(EXTRACT_PREFIX)
        pid_text, at, tail = rest.partition("@")
        if rest == entry.name or not at or not pid_text.isdigit() or tail.rpartition("~")[0] != host:
            continue
        try:
            if not entry.is_dir(follow_symlinks=False) or entry.stat().st_uid != os.getuid():
                continue
            os.kill(int(pid_text), 0)
            continue  # it runs (or another user's process has that id)
        except ProcessLookupError:
            shutil.rmtree(entry.path, ignore_errors=True)
            removed.append(entry.path)
        except (OSError, OverflowError):
            continue
    return removed


def _sweep_stale_once() -> None:
    if not _SWEPT[0]:
        _SWEPT[0] = True
        sweep_stale_folders()


def _release(key: tuple | None, folder: str | None) -> None:
    with _LOCK:
        entry = _EXTRACTED.get(key) if key is not None else None
        if entry is not None and entry[0] == folder:
            entry[1] -= 1
            if entry[1] > 0 or _KEEP[0]:
                return
            del _EXTRACTED[key]
    if folder:
        shutil.rmtree(folder, ignore_errors=True)


@contextlib.contextmanager
def keep_extracted():
    """Within the block, an FMU's extracted folder outlives its last instance, for the next one (each
    point of a study's plan instantiates its FMU once); at its end those no instance uses go."""
    with _LOCK:
        _KEEP[0] += 1
    try:
        yield
    finally:
        with _LOCK:
            _KEEP[0] -= 1
            unused = []
            if not _KEEP[0]:
                for key, (folder, users) in list(_EXTRACTED.items()):
                    if users <= 0:
                        del _EXTRACTED[key]
                        unused.append(folder)
        for folder in unused:
            shutil.rmtree(folder, ignore_errors=True)


def _route_fmi2(env, instance_name, status, category, message) -> None:
    target = _FMI2_INSTANCES.get(instance_name.decode(errors="replace") if instance_name else "")
    if target is not None:
        target.messages.append(f"[{status_name(status)}] {message.decode(errors='replace')}")


def _fmi2_callbacks():
    global _FMI2_CALLBACKS
    if _FMI2_CALLBACKS is None:
        from fmpy.logging import addLoggerProxy

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(_route_fmi2)
        addLoggerProxy(ctypes.byref(callbacks))
        _FMI2_CALLBACKS = callbacks  # kept for the life of the process: the proxy points at it
    return _FMI2_CALLBACKS


class FmuInstance:
    """An FMU instance with name-based access and a fast exchange path.

    Args:
        path: the .fmu file.
        instance_name: unique name of this instance (appears in every error).
        inputs: names of the variables set at each exchange, in order.
        outputs: names of the variables read after each step, in order.
        logging_on: pass the FMU's debug logging through.
        interface: "co-simulation", "model-exchange", or "auto" (co-simulation where the FMU has it).
        me_max_step_s: model exchange: the longest RK4 step of the importer's integrator [s].

    Use as a context manager, or call ``close()``.
    """

    def __init__(
        self,
        path: str | Path,
        instance_name: str,
        inputs: Sequence[str] = (),
        outputs: Sequence[str] = (),
        logging_on: bool = False,
        interface: str = "auto",
        me_max_step_s: float = 1e-4,
    ):
        self.path = Path(path)
        self.instance_name = instance_name
        self.md = load_model_description(self.path)
        self.fmi_version = self.md.fmiVersion
        self.fmi2 = self.fmi_version.startswith("2")
        self.guid = instantiation_token(self.md)
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.messages: list[str] = []
        if interface not in INTERFACES:
            raise FmuError(f"interface must be one of {', '.join(INTERFACES)}, not {interface!r}")
        use_cs = self.md.coSimulation is not None and interface != "model-exchange"
        if not use_cs and (self.md.modelExchange is None or interface == "co-simulation"):
            raise FmuError(f"{self.path}: the FMU has no {interface} interface")
        self.interface = "co-simulation" if use_cs else "model-exchange"
        self._unzip_dir, self._unzip_key, self._released = None, None, False
        self.fmpy_instance = None
        self._state = "closed"
        try:
            once = getattr(
                self.md.coSimulation if use_cs else self.md.modelExchange, "canBeInstantiatedOnlyOncePerProcess", False
            )
            # alone in the process anyway (canBeInstantiatedOnlyOncePerProcess): a folder of its own
            self._unzip_dir, self._unzip_key = _extract(self.path, shared=not once)
            kwargs = dict(
                guid=self.guid,
                unzipDirectory=self._unzip_dir,
                modelIdentifier=(self.md.coSimulation if use_cs else self.md.modelExchange).modelIdentifier,
                instanceName=f"{instance_name}#{next(_instance_counter)}",
            )
            with _LOCK:  # fmpy loads the library with the working folder changed around it
                if self.fmi2:
                    self.fmpy_instance = (FMU2Slave if use_cs else FMU2Model)(**kwargs)
                    _FMI2_INSTANCES[kwargs["instanceName"]] = self
                    self.fmpy_instance.instantiate(callbacks=_fmi2_callbacks(), loggingOn=logging_on)
                else:
                    self.fmpy_instance = (FMU3Slave if use_cs else FMU3Model)(**kwargs)
                    self.fmpy_instance.instantiate(loggingOn=logging_on, logMessage=self._log3)
                release_runtime_at_exit(self._unzip_dir)  # a pythonfmu binary's reset at exit (runtime_exit)
        except FmuError:
            self._cleanup()
            raise
        except Exception as exc:
            self._cleanup()
            raise FmuError(
                f"{self.path}: instance {instance_name!r} could not be instantiated: {exc}" + self._message_tail()
            ) from exc
        self._state = "instantiated"
        functions, component = self.fmpy_instance._functions, self.fmpy_instance.component
        self.component = component
        self.do_step = CoSimulationStep(functions, self.fmi2, component) if use_cs else None
        self.integrator = ModelExchangeIntegrator(self, me_max_step_s) if not use_cs else None
        self.configure_exchange(inputs, outputs)

    # -- logging and errors -----------------------------------------------------------------
    def _log3(self, env, status, category, message):
        self.messages.append(f"[{status_name(status)}] {message.decode(errors='replace')}")

    def _message_tail(self, n: int = 8) -> str:
        return ("\n  FMU log: " + "\n  FMU log: ".join(self.messages[-n:])) if self.messages else ""

    def error(self, message: str, with_log: bool = True) -> FmuError:
        """An FmuError naming this FMU and instance, with the FMU's last log messages."""
        return FmuError(
            f"{self.path.name} instance {self.instance_name!r}: {message}" + (self._message_tail() if with_log else "")
        )

    def check(self, phase: int, status: int, t_s: float, dt_s: float) -> None:
        """Raise for an error status of an exchange's set (phase 0), step (1) or get (2) call; a
        warning (1) goes on, its message kept in ``messages``."""
        if status > 1:
            raise self.exchange_failure(phase, status, t_s, dt_s)

    def exchange_failure(self, phase: int, status: int, t_s: float, dt_s: float) -> FmuError:
        """The error ``exchange`` raises when its set (phase 0), step (1) or get (2) call fails."""
        prefix, real = ("fmi2", "Real") if self.fmi2 else ("fmi3", "Float64")
        function = [
            f"{prefix}Set{real}({', '.join(self.input_names)})",
            f"{prefix}DoStep(t = {t_s:.9g} s, h = {dt_s:.9g} s)",
            f"{prefix}Get{real}",
        ][phase]
        return self.error(f"{function} returned {status_name(status)}")

    # -- variables by name --------------------------------------------------------------------
    def vr(self, name: str) -> int:
        """Value reference of variable ``name``; ``FmuError`` if the FMU has none."""
        return self._variable(name).valueReference

    def _variable(self, name: str):
        var = self.variables.get(name)
        if var is None:
            raise FmuError(f"{self.path.name}: no variable named {name!r}")
        return var

    def set(self, values: dict[str, float]) -> None:
        """Set variables by name (parameters before ``initialize``, inputs any time)."""
        for name, value in values.items():
            var = self._variable(name)
            _, setter, cast = typed_accessors(self.fmpy_instance, self.fmi2, var, self.path.name)
            try:
                setter([var.valueReference], [cast(value)])
            except Exception as exc:  # fmpy raises FMICallException; the FMU's log says why
                raise self.error(f"setting {name} = {value!r} failed: {exc}") from exc

    def get(self, names: Sequence[str]) -> dict[str, float]:
        """Read variables by name."""
        out = {}
        for name in names:
            var = self._variable(name)
            getter, _, _ = typed_accessors(self.fmpy_instance, self.fmi2, var, self.path.name)
            try:
                out[name] = getter([var.valueReference])[0]
            except Exception as exc:  # as in set()
                raise self.error(f"reading {name} failed: {exc}") from exc
        return out

    def configure_exchange(self, inputs: Sequence[str], outputs: Sequence[str]) -> None:
        """Prepare the value-reference arrays and buffers of ``exchange``."""
        self.input_names = tuple(inputs)
        self.output_names = tuple(outputs)
        self.reals = RealExchange(
            self.fmpy_instance._functions,
            self.fmi2,
            self.component,
            [self.vr(n) for n in self.input_names],
            [self.vr(n) for n in self.output_names],
        )

    # -- life cycle -----------------------------------------------------------------------------
    def initialize(self, start_time_s: float = 0.0, parameters: dict[str, float] | None = None) -> None:
        """Set parameters, then run the initialisation mode at ``start_time_s``."""
        if parameters:
            self.set(parameters)
        fmu = self.fmpy_instance
        try:
            if self.fmi2:
                fmu.setupExperiment(startTime=start_time_s)
                fmu.enterInitializationMode()
            else:
                fmu.enterInitializationMode(startTime=start_time_s)
            fmu.exitInitializationMode()
            if self.integrator is not None:
                self.integrator.start(start_time_s)
        except FmuError:
            raise
        except Exception as exc:
            raise self.error(f"initialisation failed: {exc}") from exc
        self._state = "step"
        self.time_s = start_time_s

    def exchange(self, t_s: float, dt_s: float, inputs) -> np.ndarray:
        """Set the inputs, advance from ``t_s`` by ``dt_s`` and return the outputs (a reused array)."""
        self.reals.inputs[:] = inputs
        if self.integrator is not None:
            return self.integrator.exchange(t_s, dt_s)
        self.check(0, self.reals.set_inputs(), t_s, dt_s)
        self.check(1, self.do_step(t_s, dt_s), t_s, dt_s)
        self.check(2, self.reals.get_outputs(), t_s, dt_s)
        return self.reals.outputs

    @property
    def me_events(self) -> dict | None:
        """Model exchange: how many time, state and step events the integrator met."""
        return self.integrator.events if self.integrator is not None else None

    def get_state(self):
        """Snapshot of the FMU state (for rollback); free with ``free_state``."""
        return self.fmpy_instance.getFMUState()

    def set_state(self, state) -> None:
        self.fmpy_instance.setFMUState(state)

    def free_state(self, state) -> None:
        self.fmpy_instance.freeFMUState(state)

    def close(self) -> None:
        """Terminate and free the instance; safe to call twice."""
        if self.fmpy_instance is not None and self._state != "closed":
            try:
                if self._state == "step":
                    self.fmpy_instance.terminate()
            except Exception:  # terminating a failed instance may itself fail; freeing must go on
                pass
            finally:
                self.fmpy_instance.freeInstance()
                self._state = "closed"
        self._cleanup()

    def _cleanup(self) -> None:
        if self._released:  # released once: a second close leaves a shared folder alone
            return
        self._released = True
        _release(self._unzip_key, self._unzip_dir)

    def __enter__(self) -> FmuInstance:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def binary_problem(path: str | Path) -> str | None:
    """Why the FMU's binary cannot be loaded and instantiated (None: it can); the check ``fmu check`` adds
    to the description's, for cell and controller FMUs alike."""
    try:
        FmuInstance(path, "check").close()
    except FmuError as exc:
        return f"the binary cannot be loaded and instantiated: {exc}"
    return None
