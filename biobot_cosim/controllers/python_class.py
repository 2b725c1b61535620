"""A user's controller class named in a scenario: ``controller.python = "file.py:Class"`` (a file,
relative to the scenario's folder) or ``"package.module:Class"`` (an importable module).

Naming Python code in a scenario runs that code in the simulation (as an FMU's native code runs):
docs/controller-interface.md says so where users read about it. The code's SHA-256, and those of the
helper modules beside a controller file that it imports, are part of the run's hash and its metadata
(``source_file``), so that an edit to the class or a helper is a new scenario. Every run executes the
module (and those helpers) afresh: a module's state never carries from one run to the next.
"""

from __future__ import annotations

import ast
import contextlib
import functools
import importlib
import importlib.util
import itertools
import os
import sys
import threading
from pathlib import Path

from ..errors import ScenarioError

_LOCK = threading.Lock()
_LOADS = itertools.count()  # each execution of a controller's module gets a name of its own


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


def helper_files(path: str | Path) -> list[str]:
    """The Python files beside the controller file ``path`` that its code imports (``import helper``,
    ``from helper import x``, ``from pkg.sub import y`` for a package beside it): the scenario hashes
    them with the file, and each run imports them afresh. Found from the file's text (its own top level
    and functions alike); a name that is no file beside it (numpy, biobot_cosim) is left out."""
    path = Path(path)
    try:
        tree = ast.parse(path.read_bytes(), str(path))
    except (OSError, SyntaxError, ValueError):
        return []
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names.add(node.module)
    found = []
    for name in sorted(names):
        parts = name.split(".")
        for k in range(1, len(parts) + 1):
            base = path.parent.joinpath(*parts[:k])
            for candidate in (base.with_suffix(".py"), base / "__init__.py"):
                if candidate.is_file() and candidate.resolve() != path.resolve():
                    found.append(str(candidate.resolve()))
    return sorted(dict.fromkeys(found))


def helper_files_cached(path: str) -> list[str]:
    """``helper_files(path)``, parsed once per version of the file (a study loads thousands of scenarios)."""
    try:
        st = os.stat(path)
    except OSError:
        return []
    return list(_helper_files_of(path, st.st_mtime_ns, st.st_size))


@functools.lru_cache(maxsize=64)
def _helper_files_of(path: str, mtime_ns: int, size: int) -> tuple[str, ...]:
    return tuple(helper_files(path))


def _loaded_from(files: list[str]) -> list[str]:
    """The names in ``sys.modules`` of modules loaded from ``files`` (a controller's helpers; never
    ``__main__``)."""
    wanted, out = set(files), []
    for name, module in list(sys.modules.items()):
        file = getattr(module, "__file__", None)
        if name != "__main__" and isinstance(file, str):
            with contextlib.suppress(OSError, ValueError):
                if str(Path(file).resolve()) in wanted:
                    out.append(name)
    return out


def load_class(spec: str) -> type:
    """The class ``spec`` names, from its code as it is now: the module is executed afresh at every call
    (under a name of its own), and so are the helper modules beside a controller file, so that no run
    sees what an earlier one left in a module's state. ScenarioError with the key and the reason if the
    class cannot be had."""
    where, name = split_spec(spec)
    with _LOCK:
        try:
            if is_file_spec(where):
                path = Path(where)
                if not path.is_file():
                    raise ScenarioError(f"controller.python: {where}: no such file")
                folder = path.resolve().parent
                for stale in _loaded_from(helper_files(path)):  # its helpers, imported afresh by this execution
                    del sys.modules[stale]
                loader_spec = importlib.util.spec_from_file_location(_fresh_name(path.stem), path)
                sys.path.insert(0, str(folder))  # `import helper` finds the file beside it
                try:
                    module = _execute(loader_spec)
                finally:
                    with contextlib.suppress(ValueError):
                        sys.path.remove(str(folder))
            else:
                found = importlib.util.find_spec(where)
                if found is None or found.origin in (None, "built-in", "frozen") or found.loader is None:
                    module = importlib.import_module(where)  # nothing to execute afresh (a built-in, ...)
                else:
                    fresh = importlib.util.spec_from_file_location(_fresh_name(where), found.origin)
                    # its relative imports resolve where its own would: in itself for a package's __init__
                    package = where if found.submodule_search_locations is not None else where.rpartition(".")[0]
                    module = _execute(fresh, package=package)
        except ScenarioError:
            raise
        except (Exception, SystemExit) as exc:  # the user's module failed to import (or called sys.exit): one line
            raise ScenarioError(
                f"controller.python: {spec}: the module does not import: {type(exc).__name__}: {exc}"
            ) from None
        cls = getattr(module, name, None)
        if not isinstance(cls, type):
            raise ScenarioError(f"controller.python: {spec}: {where} has no class {name}")
        if not callable(getattr(cls, "step", None)):
            raise ScenarioError(f"controller.python: {spec}: {name} has no step(obs) method")
        return cls


def _fresh_name(stem: str) -> str:
    return f"_biobot_controller_{next(_LOADS)}_{stem.replace('.', '_')}"


def _execute(loader_spec, package: str | None = None):
    """The module of ``loader_spec``, executed (registered in ``sys.modules`` while it runs, as a
    dataclass or a pickle needs; the previous execution of the same code is dropped from there)."""
    module = importlib.util.module_from_spec(loader_spec)
    if package is not None:
        module.__package__ = package  # its relative imports resolve in its own package
    sys.modules[loader_spec.name] = module
    try:
        loader_spec.loader.exec_module(module)
    except BaseException:
        sys.modules.pop(loader_spec.name, None)
        raise
    stem = loader_spec.name.split("_", 4)[-1]
    for old in [n for n in sys.modules if n.startswith("_biobot_controller_") and n.endswith("_" + stem)]:
        if old != loader_spec.name:
            del sys.modules[old]  # the class of a running controller keeps its own module alive
    return module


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
