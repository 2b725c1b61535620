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
them, with everything they call, into one extension module with numba's AOT compiler. Each function
is exported under its name and the digest of the files its machine code comes from (its module's
and those of the compiled functions it calls), so a process uses the module's version only where it
was built from the sources it runs (whatever build or process wrote the file), and never imports
numba. Where it is missing or stale for a function (one of those files changed since), that
function is numba's as before; and once any function needs numba (one without an AOT version, or a
dispatcher's attribute asked for), every function is numba's dispatcher, so that compiled code only
ever sees numba's dispatchers. ``BIOBOT_COSIM_AOT=0`` turns the module off (tests compare the two).
"""

from __future__ import annotations

import functools
import hashlib
import os
import sys
from pathlib import Path
from typing import NamedTuple

from .paths import COMPILED_CACHE_DIR, PACKAGE_DIR


@functools.lru_cache(maxsize=64)
def _file_digest(path: Path) -> bytes:
    return hashlib.sha256(path.read_bytes()).digest()


def _files_digest(paths) -> str:
    """16 hex digits of SHA-256 over the names and contents of ``paths``, in sorted order."""
    h = hashlib.sha256()
    for path in sorted(paths):
        h.update(path.name.encode())
        h.update(_file_digest(path))
    return h.hexdigest()[:16]


@functools.lru_cache(maxsize=32)
def _folder_digest(folder: Path) -> str:
    """The digest of the Python sources of a folder: numba's compiled code may call any function of its folder."""
    return _files_digest(folder.glob("*.py"))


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
    """numba, imported (and this package's cache locator installed) on first use. Only through
    ``_materialise``: numba imported while AOT versions are in place would let numba's functions
    defined later call them (a typing error)."""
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
    if name == "LOCATOR_INSTALLED":  # whether compiled code goes to the per-user cache (numba's, from now on)
        _materialise()
        return _state["locator"]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# -- ahead of time ---------------------------------------------------------------------------------
use_numba = _materialise  # from now on every compiled function is numba's (to fill numba's cache)


def _export_name(module: str, name: str, digest: str) -> str:
    """The name in the AOT module: the function's, and the digest of the sources it was built from (a
    module built from other sources has no such name, whatever folder or process it came from)."""
    return f"{module.removeprefix(__package__ + '.').replace('.', '__')}__{name}__{digest}"


def _source_digest(py_func) -> str:
    """The digest of the files that make the function's machine code: its own module's and those of
    every compiled function it can call (found through the module globals, whatever stands there: the
    stand-in, numba's dispatcher or an AOT version), so that editing any other file leaves the AOT
    module in use."""
    aot_sources = {id(e.aot): e.py_func for e in _ahead if e.aot is not None}
    files, todo = set(), [py_func]
    while todo:
        f = todo.pop()
        path = Path(f.__code__.co_filename).resolve()
        if path in files:
            continue
        files.add(path)
        for v in list(f.__globals__.values()):
            inner = aot_sources.get(id(v))
            if inner is None and (isinstance(v, _Deferred) or type(v).__name__ == "CPUDispatcher"):
                inner = v.py_func
            if inner is not None:
                todo.append(inner)
    return _files_digest(files)


def aot_dir() -> Path:
    """Where the AOT module of this Python and NumPy is kept (one per user, beside numba's cache; a
    build from other sources replaces it)."""
    import sysconfig

    import numpy

    tag = sysconfig.get_config_var("EXT_SUFFIX").split(".")[1]
    return COMPILED_CACHE_DIR / f"aot-{tag}-numpy{numpy.__version__}"


@functools.lru_cache(maxsize=1)
def _aot_module():
    """The AOT module, or None where there is none (or ``BIOBOT_COSIM_AOT=0``)."""
    if os.environ.get("BIOBOT_COSIM_AOT", "1") == "0":
        return None
    import importlib.machinery
    import importlib.util

    path = aot_dir() / f"{AOT_MODULE}{importlib.machinery.EXTENSION_SUFFIXES[0]}"
    try:
        spec = importlib.util.spec_from_file_location(AOT_MODULE, path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    except (OSError, ImportError, AttributeError):
        return None  # none built, or a broken one: numba's
    return module


def _ahead_of_time(f, signature: str):
    """The AOT version of ``f`` if the module has one built from the files its machine code comes
    from as they are now (``_source_digest``); argument-checked with ``BIOBOT_COSIM_AOT_CHECK=1``."""
    if _state["numba"] is not None:
        return None
    module = _aot_module()
    fast = getattr(module, _export_name(f.__module__, f.__name__, _source_digest(f)), None)
    if fast is not None and os.environ.get("BIOBOT_COSIM_AOT_CHECK") == "1":
        fast = _checked(fast, signature, f"{f.__module__}.{f.__name__}")
    return fast


def _argument_checks(signature: str) -> list:
    """(text, check) per argument of a signature such as ``i8(f8, b1, f8[::1], f8[:, ::1])``: for
    arrays the dtype, the dimensions and (``::1``) C order; for scalars a number of that kind. Only
    the notation ``aot=`` uses here."""
    import numbers

    import numpy as np

    depth = 0
    for start in range(len(signature) - 1, -1, -1):  # the argument list: the last top-level parenthesis
        depth += {")": 1, "(": -1}.get(signature[start], 0)
        if depth == 0:
            break
    args, part, depth = [], "", 0
    for ch in signature[start + 1 : -1] + ",":
        depth += {"[": 1, "]": -1}.get(ch, 0)
        if ch == "," and depth == 0:
            args.append(part.strip())
            part = ""
        else:
            part += ch
    scalars = {"f8": numbers.Real, "i8": numbers.Integral, "b1": (bool, np.bool_)}
    dtypes = {"f8": np.float64, "i8": np.int64, "b1": np.bool_}
    checks = []
    for a in args:
        kind = a.split("[")[0]
        if "[" not in a:
            checks.append((a, lambda v, t=scalars[kind]: isinstance(v, t)))
        else:
            ndim, c_order = a.count(":") - a.count("::1"), a.endswith("::1]")
            checks.append(
                (
                    a,
                    lambda v, d=dtypes[kind], n=ndim, c=c_order: (
                        isinstance(v, np.ndarray) and v.dtype == d and v.ndim == n and (v.flags.c_contiguous or not c)
                    ),
                )
            )
    return checks


def _checked(fast, signature: str, name: str, calls: int = 200):
    """``fast`` with its arguments checked against its signature for its first ``calls`` calls (each
    call site passes the same types every time; checking every call would cost the tests about 15 s of
    CPU): an AOT function does no checks of its own, and a wrong dtype or layout is read as if it were
    right (or crashes)."""
    checks = _argument_checks(signature)
    left = [calls]

    def call(*args):
        if left[0] <= 0:
            return fast(*args)
        left[0] -= 1
        if len(args) != len(checks):
            raise TypeError(f"{name}: {len(args)} arguments, its AOT signature has {len(checks)}")
        for i, (v, (want, ok)) in enumerate(zip(args, checks, strict=True)):
            if not ok(v):
                got = (
                    f"{v.dtype}, {v.ndim} dimensions, C order {v.flags.c_contiguous}"
                    if hasattr(v, "flags")
                    else type(v).__name__
                )
                raise TypeError(f"{name}: argument {i} is {got}; its AOT signature says {want}")
        return fast(*args)

    return call


def aot_functions() -> dict[str, bool]:
    """Every function with an AOT signature imported so far: whether its AOT version is in use."""
    return {f"{e.module}.{e.name}": e.aot is not None and not _state["materialised"] for e in _ahead}


def _built_from_these_sources() -> bool:
    """Whether the AOT module holds every function with an AOT signature imported so far, each built
    from the sources it has now."""
    module = _aot_module()
    return module is not None and all(
        hasattr(module, _export_name(e.module, e.name, _source_digest(e.py_func))) for e in _ahead
    )


def build_ahead_of_time(force: bool = False) -> Path | None:
    """Compile every function with an AOT signature among the imported modules (the caller imports
    them) into the AOT module, with all they call; returns its folder (about 20 s), or None where it
    was built from these sources already (and ``force`` is not given).

    Raises:
        ImportError: this numba has no AOT compiler (numba.pycc).
        Exception: what the compiler raises (no C compiler: RuntimeError).
    """
    import shutil
    import tempfile
    import warnings

    if not force and _built_from_these_sources():
        return None
    _materialise()  # what they call are numba's dispatchers while they are compiled
    from numba.core.errors import NumbaPendingDeprecationWarning, NumbaPerformanceWarning

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NumbaPendingDeprecationWarning)
        from numba.pycc import CC

    folder = aot_dir()
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=folder.parent, prefix=".aot-"))
    try:
        cc = CC(AOT_MODULE)
        cc.output_dir = str(tmp)
        cc.verbose = False
        for e in _ahead:
            cc.export(_export_name(e.module, e.name, _source_digest(e.py_func)), e.signature)(e.py_func)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NumbaPerformanceWarning)
            cc.compile()
        shutil.rmtree(folder, ignore_errors=True)  # a process that loaded the old module keeps it
        try:
            tmp.rename(folder)
        except OSError:  # another build put its folder there meanwhile: the names tell which sources each holds
            pass
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    _aot_module.cache_clear()
    return folder


def njit(function=None, *, aot: str | None = None, **options):
    """numba.njit with the cache on (usable as @njit and @njit(...)); compiled when first called.

    ``aot``: the function's signature (numba's notation) for the AOT module. The caller must pass
    exactly these types: an AOT function neither dispatches on them nor checks them (a wrong dtype or
    a non-contiguous array where ``::1`` is given is read wrongly or crashes the process). The tests
    run with ``BIOBOT_COSIM_AOT_CHECK=1``, which checks the first calls of each against the signature."""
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
        fast = _ahead_of_time(f, aot)
        _ahead.append(_Ahead(f.__module__, f.__name__, f, aot, fast, d))
        return d if fast is None else fast

    return wrap if function is None else wrap(function)
