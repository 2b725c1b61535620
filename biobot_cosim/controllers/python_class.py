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
import contextvars
import functools
import importlib
import importlib.util
import itertools
import os
import signal
import sys
import threading
import warnings
from pathlib import Path

from ..errors import ScenarioError

_LOCK = threading.RLock()  # re-entrant: a controller module may load another while it is imported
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


def _imported_names(file: Path) -> list[tuple[Path, str]]:
    """What ``file`` imports, as (folder the name is found from, dotted name): ``import x``, ``from x import
    y`` (x and x.y: a module of a package), relative imports from the file's own folder, and
    ``importlib.import_module("x")`` or ``__import__("x")`` with the name written out."""
    try:
        tree = ast.parse(file.read_bytes(), str(file))
    except (OSError, SyntaxError, ValueError):
        return []
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(None, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = file.parents[node.level - 1] if node.level else None  # from . import x: the file's folder
            if node.module:
                out.append((base, node.module))
            out += [(base, f"{node.module}.{a.name}" if node.module else a.name) for a in node.names]
        elif (
            isinstance(node, ast.Call)
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
            and (
                (isinstance(node.func, ast.Attribute) and node.func.attr == "import_module")
                or (isinstance(node.func, ast.Name) and node.func.id in ("__import__", "import_module"))
            )
        ):
            out.append((None, node.args[0].value))
    return out


def helper_files(path: str | Path) -> list[str]:
    """The Python files beside the controller file ``path`` that its code imports, and that theirs import
    in turn (``import helper``, ``from helper import x``, ``from pkg.sub import y`` for a package beside
    it, a relative import inside such a package, ``importlib.import_module("helper")``): the scenario
    hashes them with the file, and each run imports them afresh. Found from the files' text (their top
    level and functions alike); a name that is no file beside it (numpy, biobot_cosim) is left out, and so
    is a module whose name the code computes (the run warns of one it loads)."""
    path = Path(path).resolve()
    found: dict[str, None] = {}
    todo = [path]
    while todo:
        file = todo.pop()
        for base, name in _imported_names(file):
            parts = name.split(".")
            for k in range(1, len(parts) + 1):
                where = (base or path.parent).joinpath(*parts[:k])
                for candidate in (where.with_suffix(".py"), where / "__init__.py"):
                    resolved = candidate.resolve() if candidate.is_file() else None
                    if resolved is not None and resolved != path and str(resolved) not in found:
                        found[str(resolved)] = None
                        todo.append(resolved)
    return sorted(found)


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


# the helper modules the controllers' executions added to sys.modules (loaded from beside a controller file):
# dropped before the next execution, so that each imports its own afresh; a module the process had before
# (the host's own, biobot_cosim's) is never touched
_HELPERS: set[str] = set()
_LAST: dict[str, str] = {}  # spec -> the sys.modules name of its last execution (dropped at the next)

# whether a KeyboardInterrupt that a class's code raises is the class's own error: while the run's (or the
# check's) handler takes SIGINT and SIGTERM, a real Ctrl-C never raises one inside the class
CLASS_INTERRUPTS = contextvars.ContextVar("biobot_class_interrupts", default=False)


@contextlib.contextmanager
def signals_held():
    """Ctrl-C (SIGINT, SIGTERM) held while a class is loaded, made and reset outside a run (``check``): a
    KeyboardInterrupt raised inside is the class's own, named as its error; a real signal stops the command
    once the class is done (KeyboardInterrupt at the end). Where signals cannot be set (not the main
    thread), nothing is held."""
    got: list[int] = []

    def hold(signum, frame):
        got.append(signum)

    try:
        old = {s: signal.signal(s, hold) for s in (signal.SIGINT, signal.SIGTERM)}
    except ValueError:  # not in the main thread
        yield
        return
    token = CLASS_INTERRUPTS.set(True)
    try:
        yield
    finally:
        CLASS_INTERRUPTS.reset(token)
        for s, handler in old.items():
            signal.signal(s, handler)
    if got:
        raise KeyboardInterrupt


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
                folder = str(path.resolve().parent)
                for stale in _HELPERS & set(sys.modules):  # any controller's helpers: imported afresh below
                    del sys.modules[stale]
                _HELPERS.clear()
                loader_spec = importlib.util.spec_from_file_location(_fresh_name(path.stem), path)
                before = set(sys.modules)
                sys.path.insert(0, folder)  # `import helper` finds the file beside this controller, first
                try:
                    module = _execute(loader_spec, spec)
                finally:
                    with contextlib.suppress(ValueError):
                        sys.path.remove(folder)
                hashed = set(helper_files_cached(str(path)))
                for added in set(sys.modules) - before:
                    file = getattr(sys.modules[added], "__file__", None)
                    file = Path(file).resolve() if isinstance(file, str) else None
                    if file is not None and file != path.resolve() and _beside(file, Path(folder)):
                        _HELPERS.add(added)  # imported afresh by the next execution
                        if str(file) not in hashed:
                            warnings.warn(
                                f"controller.python: {spec}: its code imported {file}, which the run's hash does not "
                                "cover (its name is computed, not written in an import): an edit to it is not a "
                                "new scenario, so a study resumed after one would mix both versions",
                                stacklevel=2,
                            )
            else:
                found = importlib.util.find_spec(where)
                if found is None or found.origin in (None, "built-in", "frozen") or found.loader is None:
                    module = importlib.import_module(where)  # nothing to execute afresh (a built-in, ...)
                else:
                    # its relative imports resolve where its own would: in itself for a package's __init__. The
                    # fresh module is named inside that package, so that its spec's parent is its __package__
                    # (no ImportWarning, which an interpreter run with -W error turns into a failed import)
                    package = where if found.submodule_search_locations is not None else where.rpartition(".")[0]
                    leaf = _fresh_name(where.rpartition(".")[2])
                    fresh = importlib.util.spec_from_file_location(
                        f"{package}.{leaf}" if package else leaf, found.origin
                    )
                    module = _execute(fresh, spec)
        except ScenarioError:
            raise
        except (Exception, SystemExit, KeyboardInterrupt) as exc:  # the module failed to import: one line
            raise ScenarioError(
                f"controller.python: {spec}: the module does not import: {_own_error(exc, 'module')}"
            ) from None
        cls = getattr(module, name, None)
        if not isinstance(cls, type):
            raise ScenarioError(f"controller.python: {spec}: {where} has no class {name}")
        if not callable(getattr(cls, "step", None)):
            raise ScenarioError(f"controller.python: {spec}: {name} has no step(obs) method")
        for optional in ("reset", "close"):  # optional, but not an attribute of another kind under that name
            if hasattr(cls, optional) and not callable(getattr(cls, optional)):
                raise ScenarioError(
                    f"controller.python: {spec}: {name}.{optional} is {getattr(cls, optional)!r}, not a method "
                    f"({optional}() is optional: leave it out, or define it)"
                )
        return cls


def _beside(file: Path, folder: Path) -> bool:
    """Whether the module file lies in the controller's folder or below it, and not in an installed
    package there (a virtual environment beside the controller: numpy is never imported afresh)."""
    return file.is_relative_to(folder) and not {"site-packages", "dist-packages"} & set(file.parts)


def _fresh_name(stem: str) -> str:
    return f"_biobot_controller_{next(_LOADS)}_{stem.replace('.', '_')}"


def _execute(loader_spec, spec: str):
    """The module of ``loader_spec``, executed (registered in ``sys.modules``, as a dataclass or a pickle
    needs; the previous execution of the same ``spec`` is dropped from there: the class of a controller
    still running keeps its own module alive)."""
    module = importlib.util.module_from_spec(loader_spec)
    sys.modules[loader_spec.name] = module
    try:
        loader_spec.loader.exec_module(module)
    except BaseException:
        sys.modules.pop(loader_spec.name, None)
        raise
    old = _LAST.get(spec)
    if old is not None and old != loader_spec.name:
        sys.modules.pop(old, None)
    _LAST[spec] = loader_spec.name
    return module


def instantiate(spec: str, parameters: dict):
    """An instance of the class ``spec`` names, made with ``parameters`` as keyword arguments."""
    cls = load_class(spec)
    try:
        return cls(**parameters)
    except (Exception, SystemExit, KeyboardInterrupt) as exc:  # a sys.exit in __init__ too: never the process's
        raise ScenarioError(
            f"controller.python: {spec}({', '.join(f'{k}={v!r}' for k, v in parameters.items())}) failed: "
            f"{_own_error(exc, 'class')}"
        ) from None


def _own_error(exc: BaseException, whose: str) -> str:
    """What the user's code raised, as one line; a KeyboardInterrupt is its own only while signals are held
    (``signals_held``: a real Ctrl-C raises none inside), else it is the real one and is raised again."""
    if isinstance(exc, KeyboardInterrupt):
        if not CLASS_INTERRUPTS.get():
            raise exc
        return f"KeyboardInterrupt (raised by the {whose} itself)"
    return error_line(exc)


def error_line(exc: BaseException) -> str:
    """What the user's code raised, in one line: its type and message (a message over several lines
    joined; one whose text itself raises said so)."""
    try:
        said = " ".join(str(exc).split())
    except Exception:  # noqa: BLE001 - an exception whose message itself raises
        said = "(its message cannot be shown)"
    return f"{type(exc).__name__}: {said}" if said else type(exc).__name__
