"""The package's compiled functions (numba) and where their machine code is kept.

``njit`` is numba's, with caching on. The cache is not numba's default (a ``__pycache__`` folder
beside each source file, so every checkout compiles again, about 12 s on 2 cores): it is one
folder per user (``paths.COMPILED_CACHE_DIR``) holding a subfolder per source folder and per
content of that folder, so that every checkout and install of the same sources shares one
compilation, and a changed source gets its own. The locator plugs into numba's list of cache
locators; should a numba release change that interface, numba's own locators serve as before.

numba itself is imported only when compiled code is first called (about 0.2 s of every start-up
otherwise: ``check``, ``--help`` and the tools that never step the mechanics need none of it).
Until then ``njit`` hands back a stand-in (``_Deferred``); the first call of any of them compiles
(or loads from the cache) nothing yet, but puts numba's dispatchers in place of every stand-in in
this package's modules, so that compiled code that calls another compiled function sees numba's
dispatcher when it is typed.

Ahead of time. Even from its cache, numba costs about 0.7 s of every process that steps the
mechanics (its import, its CPU target, the loading of the cached code): more than a short run
itself (benchmarks/bench_startup.py). So the functions Python calls on every step carry their
signature (``@njit(aot="...")``) and ``biobot-cosim compile`` (``build_ahead_of_time``) compiles
them, with everything they call, into one extension module with numba's AOT compiler. A process
that finds that module, built from the same sources, uses its functions and never imports numba.
Where it is missing or stale for a function's source folder (the sources changed since), that
function is numba's as before; and once any function needs numba (one without an AOT version, or a
dispatcher's attribute asked for), every function is numba's dispatcher, so that compiled code only
ever sees numba's dispatchers. ``BIOBOT_COSIM_AOT=0`` turns the module off (tests compare the two).
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import sys
from pathlib import Path
from typing import NamedTuple

from .paths import COMPILED_CACHE_DIR, PACKAGE_DIR


@functools.lru_cache(maxsize=32)
def _folder_digest(folder: Path) -> str:
    """SHA-256 over the Python sources of a folder: compiled code may call any function of its folder."""
    h = hashlib.sha256()
    for f in sorted(folder.glob("*.py")):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _install_locator() -> bool:
    import numba

    try:
        from numba.core import caching

        base, impl = caching._CacheLocator, caching.CacheImpl
    except (ImportError, AttributeError):
        return False

    class PackageCacheLocator(base):
        """This package's functions: cached by the content of their source folder, in one place per user."""

        def __init__(self, py_func, py_file: str, relative: Path):
            self._lineno = py_func.__code__.co_firstlineno
            self._stamp = _folder_digest(Path(py_file).resolve().parent)
            folder = "-".join(relative.parent.parts or ("top",))
            self._cache_path = str(COMPILED_CACHE_DIR / f"numba-{numba.__version__}" / f"{folder}-{self._stamp}")

        def get_cache_path(self) -> str:
            return self._cache_path

        def get_source_stamp(self):
            return self._stamp

        def get_disambiguator(self) -> str:
            return str(self._lineno)

        @classmethod
        def from_function(cls, py_func, py_file):
            try:
                relative = Path(py_file).resolve().relative_to(PACKAGE_DIR)
            except (ValueError, OSError):
                return None  # not this package's: numba's own locators decide
            locator = cls(py_func, py_file, relative)
            try:
                locator.ensure_cache_path()
            except OSError:
                return None  # the user cache cannot be written: numba's default place instead
            return locator

    if not any(c.__name__ == "PackageCacheLocator" for c in impl._locator_classes):
        impl._locator_classes.insert(0, PackageCacheLocator)
    return True


_state = {"numba": None, "locator": False, "materialised": False}
_deferred: list[_Deferred] = []
AOT_MODULE = "_biobot_cosim_kernels"


class _Ahead(NamedTuple):
    """A function with a signature for the AOT module."""

    module: str
    name: str
    py_func: object
    signature: str
    aot: object  # its AOT version in use, or None
    deferred: object  # its stand-in (None: numba was imported when it was defined)


_ahead: list[_Ahead] = []


def _numba():
    """numba, imported (and this package's cache locator installed) on first use."""
    if _state["numba"] is None:
        import numba

        _state["locator"] = _install_locator()
        _state["numba"] = numba
    return _state["numba"]


class _Deferred:
    """A function to be compiled by numba: it becomes numba's dispatcher when any such function is
    first called (or one of its dispatcher's attributes is asked for)."""

    def __init__(self, function, options: dict):
        self.py_func = function
        self.options = options
        self.dispatcher = None
        functools.update_wrapper(self, function)

    def __call__(self, *args, **kwargs):
        if self.dispatcher is None:
            _materialise()
        return self.dispatcher(*args, **kwargs)

    def __getattr__(self, name):
        if name in ("dispatcher", "py_func", "options") or name.startswith("__"):
            raise AttributeError(name)
        if self.dispatcher is None:
            _materialise()
        return getattr(self.dispatcher, name)


def _materialise() -> None:
    """numba's dispatcher for every deferred function, put in their place in this package's modules
    (and in place of their AOT versions: from now on compiled code may be typed, and it calls dispatchers)."""
    numba = _numba()
    replace = {}
    for d in _deferred:
        if d.dispatcher is None:
            d.dispatcher = numba.njit(**d.options)(d.py_func)
        replace[id(d)] = d.dispatcher
    _deferred.clear()
    for entry in _ahead:
        if entry.aot is not None:
            replace[id(entry.aot)] = entry.deferred.dispatcher
    _state["materialised"] = True
    for name, module in list(sys.modules.items()):
        if module is None or not (name == __package__ or name.startswith(f"{__package__}.")):
            continue
        for attr, value in list(vars(module).items()):
            if id(value) in replace:
                setattr(module, attr, replace[id(value)])


def __getattr__(name: str):
    if name == "LOCATOR_INSTALLED":  # whether compiled code goes to the per-user cache (numba imported to tell)
        _numba()
        return _state["locator"]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# -- ahead of time ---------------------------------------------------------------------------------
def use_numba() -> None:
    """From now on every compiled function is numba's (its AOT version unused): to fill numba's cache."""
    _materialise()


def _export_name(module: str, name: str) -> str:
    return f"{module.removeprefix(__package__ + '.').replace('.', '__')}__{name}"


def _source_digest(py_func) -> str:
    return _folder_digest(Path(py_func.__code__.co_filename).resolve().parent)


def aot_dir() -> Path:
    """Where the AOT module of this Python and NumPy is kept (one per user, beside numba's cache)."""
    import sysconfig

    import numpy

    tag = sysconfig.get_config_var("EXT_SUFFIX").split(".")[1]
    return COMPILED_CACHE_DIR / f"aot-{tag}-numpy{numpy.__version__}"


@functools.lru_cache(maxsize=1)
def _aot_module():
    """(the AOT module, its manifest: export name -> source digest), or (None, {}) where there is none."""
    if os.environ.get("BIOBOT_COSIM_AOT", "1") == "0":
        return None, {}
    folder = aot_dir()
    try:
        manifest = json.loads((folder / "manifest.json").read_text())
        import importlib.machinery
        import importlib.util

        path = folder / f"{AOT_MODULE}{importlib.machinery.EXTENSION_SUFFIXES[0]}"
        spec = importlib.util.spec_from_file_location(AOT_MODULE, path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    except (OSError, ValueError, ImportError, AttributeError):
        return None, {}  # none built, or a broken one: numba's
    return module, manifest


def _ahead_of_time(f):
    """The AOT version of ``f`` if the module has one built from the sources of ``f``'s folder."""
    if _state["numba"] is not None:
        return None
    module, manifest = _aot_module()
    name = _export_name(f.__module__, f.__name__)
    if module is None or manifest.get(name) != _source_digest(f):
        return None
    return getattr(module, name, None)


def aot_functions() -> dict[str, bool]:
    """Every function with an AOT signature imported so far: whether its AOT version is in use."""
    return {f"{e.module}.{e.name}": e.aot is not None and not _state["materialised"] for e in _ahead}


def _built_from_these_sources() -> bool:
    """Whether the AOT module holds every function with an AOT signature imported so far, each built
    from the sources it has now."""
    module, manifest = _aot_module()
    return module is not None and all(
        manifest.get(_export_name(e.module, e.name)) == _source_digest(e.py_func) for e in _ahead
    )


def build_ahead_of_time(force: bool = False) -> Path | None:
    """Compile every function with an AOT signature among the imported modules (the caller imports
    them) into the AOT module, with all they call; returns its folder (about 20 s), or None where it
    was built from these sources already (and ``force`` is not given). ImportError: this numba has
    no AOT compiler (numba.pycc)."""
    import shutil
    import tempfile
    import warnings

    if not force and _built_from_these_sources():
        return None

    from numba.core.errors import NumbaPendingDeprecationWarning, NumbaPerformanceWarning

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NumbaPendingDeprecationWarning)
        from numba.pycc import CC

    _materialise()  # what they call are numba's dispatchers while they are compiled
    folder = aot_dir()
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=folder.parent, prefix=".aot-"))
    try:
        cc = CC(AOT_MODULE)
        cc.output_dir = str(tmp)
        cc.verbose = False
        for e in _ahead:
            cc.export(_export_name(e.module, e.name), e.signature)(e.py_func)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NumbaPerformanceWarning)
            cc.compile()
        manifest = {_export_name(e.module, e.name): _source_digest(e.py_func) for e in _ahead}
        (tmp / "manifest.json").write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
        shutil.rmtree(folder, ignore_errors=True)  # a process that loaded the old module keeps it
        tmp.rename(folder)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    _aot_module.cache_clear()
    return folder


def njit(function=None, *, aot: str | None = None, **options):
    """numba.njit with the cache on (usable as @njit and @njit(...)); compiled when first called.

    ``aot``: the function's signature (numba's notation) for the AOT module; the caller must pass
    exactly these types (an AOT function does not dispatch on them)."""
    options.setdefault("cache", True)

    def wrap(f):
        if _state["numba"] is not None:  # numba is in already: straight to its dispatcher
            d = _state["numba"].njit(**options)(f)
            if aot is not None:
                _ahead.append(_Ahead(f.__module__, f.__name__, f, aot, None, None))
            return d
        d = _Deferred(f, options)
        _deferred.append(d)
        if aot is None:
            return d
        fast = _ahead_of_time(f)
        _ahead.append(_Ahead(f.__module__, f.__name__, f, aot, fast, d))
        return d if fast is None else fast

    return wrap if function is None else wrap(function)
