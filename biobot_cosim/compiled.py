"""The package's compiled functions (numba) and where their machine code is kept.

``njit`` is numba's, with caching on. The cache is not numba's default (a ``__pycache__`` folder
beside each source file, so every checkout compiles again, about 12 s on 2 cores): it is one
folder per user (``paths.COMPILED_CACHE_DIR``) holding a subfolder per source folder and per
content of that folder, so that every checkout and install of the same sources shares one
compilation, and a changed source gets its own. The locator plugs into numba's list of cache
locators; should a numba release change that interface, numba's own locators serve as before.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

import numba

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


LOCATOR_INSTALLED = _install_locator()


def njit(function=None, **options):
    """numba.njit with the cache on (usable as @njit and @njit(...))."""
    options.setdefault("cache", True)
    if function is None:
        return numba.njit(**options)
    return numba.njit(**options)(function)
