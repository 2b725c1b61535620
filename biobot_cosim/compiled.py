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
"""

from __future__ import annotations

import functools
import hashlib
import sys
from pathlib import Path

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


_state = {"numba": None, "locator": False}
_deferred: list[_Deferred] = []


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
    """numba's dispatcher for every deferred function, put in their place in this package's modules."""
    numba = _numba()
    for d in _deferred:
        if d.dispatcher is None:
            d.dispatcher = numba.njit(**d.options)(d.py_func)
    _deferred.clear()
    for name, module in list(sys.modules.items()):
        if module is None or not (name == __package__ or name.startswith(f"{__package__}.")):
            continue
        for attr, value in list(vars(module).items()):
            if isinstance(value, _Deferred) and value.dispatcher is not None:
                setattr(module, attr, value.dispatcher)


def __getattr__(name: str):
    if name == "LOCATOR_INSTALLED":  # whether compiled code goes to the per-user cache (numba imported to tell)
        _numba()
        return _state["locator"]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def njit(function=None, **options):
    """numba.njit with the cache on (usable as @njit and @njit(...)); compiled when first called."""
    options.setdefault("cache", True)

    def wrap(f):
        if _state["numba"] is not None:  # numba is in already: straight to its dispatcher
            return _state["numba"].njit(**options)(f)
        d = _Deferred(f, options)
        _deferred.append(d)
        return d

    return wrap if function is None else wrap(function)
