"""A user's controller class named in a scenario: ``controller.python = "file.py:Class"`` (a file,
relative to the scenario's folder) or ``"package.module:Class"`` (an importable module).

Naming Python code in a scenario runs that code in the simulation (as an FMU's native code runs):
docs/controller-interface.md says so where users read about it. The code's SHA-256 is part of the
run's hash and its metadata (``source_file``), so that an edit to the class is a new scenario.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import sys
import threading
from pathlib import Path

from ..errors import ScenarioError

_LOCK = threading.Lock()
_CACHE: dict[tuple, type] = {}


def split_spec(spec: str) -> tuple[str, str]:
    """(module or file, class name) of ``spec``; ScenarioError for one without ``:Class``."""
    where, sep, name = spec.rpartition(":")
    if not sep or not where or not name.isidentifier():
        raise ScenarioError(f"controller.python: {spec!r} is not 'file.py:Class' or 'module.path:Class'")
    return where, name


def is_file_spec(where: str) -> bool:
    return where.endswith(".py") or "/" in where or "\\" in where


def source_file(spec: str) -> str | None:
    """The file that holds the class of ``spec`` (a file spec: the file; a module: its source file as
    ``importlib.util.find_spec`` finds it: the module itself is not run, its parent packages are imported),
    or None."""
    where, _ = split_spec(spec)
    if is_file_spec(where):
        return where
    try:
        found = importlib.util.find_spec(where)
    except (ImportError, ValueError):
        return None
    return found.origin if found is not None and found.origin not in (None, "built-in", "frozen") else None


def load_class(spec: str) -> type:
    """The class ``spec`` names (a file is imported under a name of its own, keyed by its digest, so
    two versions of one file never mix); ScenarioError with the key and the reason if it cannot be."""
    where, name = split_spec(spec)
    digest = ""
    if is_file_spec(where) and Path(where).is_file():
        digest = hashlib.sha256(Path(where).read_bytes()).hexdigest()
    key = (spec, digest)
    with _LOCK:
        if key in _CACHE:
            return _CACHE[key]
        try:
            if is_file_spec(where):
                path = Path(where)
                if not path.is_file():
                    raise ScenarioError(f"controller.python: {where}: no such file")
                mod_name = f"_biobot_controller_{digest[:16]}_{path.stem}"
                loader_spec = importlib.util.spec_from_file_location(mod_name, path)
                module = importlib.util.module_from_spec(loader_spec)
                sys.modules[mod_name] = module
                try:
                    loader_spec.loader.exec_module(module)
                except BaseException:
                    sys.modules.pop(mod_name, None)
                    raise
            else:
                module = importlib.import_module(where)
        except ScenarioError:
            raise
        except Exception as exc:  # the user's module failed to import: its own error, in one line
            raise ScenarioError(
                f"controller.python: {spec}: the module does not import: {type(exc).__name__}: {exc}"
            ) from None
        cls = getattr(module, name, None)
        if not isinstance(cls, type):
            raise ScenarioError(f"controller.python: {spec}: {where} has no class {name}")
        if not callable(getattr(cls, "step", None)):
            raise ScenarioError(f"controller.python: {spec}: {name} has no step(obs) method")
        _CACHE[key] = cls
        return cls


def instantiate(spec: str, parameters: dict):
    """An instance of the class ``spec`` names, made with ``parameters`` as keyword arguments."""
    cls = load_class(spec)
    try:
        return cls(**parameters)
    except Exception as exc:
        raise ScenarioError(
            f"controller.python: {spec}({', '.join(f'{k}={v!r}' for k, v in parameters.items())}) failed: "
            f"{type(exc).__name__}: {exc}"
        ) from None
