"""Where things are: the package's data (scenarios, FMU and Modelica sources), the folder the
FMUs are built into, and the cache of compiled code; and whether a folder or file the user names
for output can be written (``writable_dir_problem``, ``ensure_writable_dir``, ``make_output_dir``
and their file variants: every command asks them before its work starts).

The one module that knows the two layouts: an installed wheel carries ``scenarios/``, ``fmus/``
and ``modelica/`` inside the package; a checkout (an editable install) has them beside it.
Everything else asks here. It imports nothing of the package but ``errors``.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from .errors import OutputError

PACKAGE_DIR = Path(__file__).resolve().parent
CHECKOUT_DIR = PACKAGE_DIR.parent


def _data(name: str) -> Path:
    installed = PACKAGE_DIR / name  # the wheel's copy (pyproject.toml maps the folder into the package)
    return installed if installed.is_dir() else CHECKOUT_DIR / name


SCENARIOS_DIR = _data("scenarios")
FMU_SOURCES = _data("fmus")
MODELICA_DIR = _data("modelica")
PAPER_CONDITIONS = ("AS", "VS", "AG", "VG")
PAPER_SCENARIOS = {name: SCENARIOS_DIR / "paper" / f"{name}.toml" for name in PAPER_CONDITIONS}


def _user_cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "biobot-cosim"


def running_from_checkout() -> bool:
    """True when the package runs from a source checkout (its fmus/ folder beside the package)."""
    return (CHECKOUT_DIR / "pyproject.toml").is_file() and (CHECKOUT_DIR / "fmus").is_dir()


# Built FMUs and the importer's native helper: the checkout's build/ folder, or (installed) the user's
# cache; BIOBOT_COSIM_BUILD_DIR overrides both.
BUILD_DIR = Path(
    os.environ.get("BIOBOT_COSIM_BUILD_DIR")
    or (CHECKOUT_DIR / "build" if running_from_checkout() else _user_cache_dir() / "build")
)
FMU_BUILD_DIR = BUILD_DIR / "fmus"

# Machine code of the compiled (numba) functions: one folder per user, shared by every checkout and
# install of the same sources (biobot_cosim/compiled.py); BIOBOT_COSIM_CACHE_DIR overrides.
CACHE_DIR = Path(os.environ.get("BIOBOT_COSIM_CACHE_DIR") or _user_cache_dir())
COMPILED_CACHE_DIR = CACHE_DIR / "compiled"


def native_library(name: str, build_dir: Path | None = None) -> Path:
    """Where the FMU build puts the importer's native helper ``name`` (a shared library)."""
    import sys

    suffix = ".dylib" if sys.platform == "darwin" else ".so"
    return (build_dir or FMU_BUILD_DIR) / "native" / f"{name}{suffix}"


# -- can the user's output go there? -------------------------------------------------------------
NAME_MAX_BYTES = 255  # a name's longest on the file systems this runs on (ext4, xfs, tmpfs, overlay)
PATH_MAX_BYTES = 4095


def path_name_problem(path: str | Path) -> str | None:
    """Why ``path`` can name no file at all (None: it can): empty, a NUL byte, a name longer than the
    file system takes (the system calls would raise ENAMETOOLONG or ValueError deep inside a command)."""
    text = str(path)
    if not text:
        return "an empty path names no file or folder"
    if "\0" in text:
        return "the path holds a NUL byte"
    for part in Path(text).parts:
        size = len(os.fsencode(part))
        if size > NAME_MAX_BYTES:
            return f"the name {part[:24]}... is {size} bytes long: file systems take at most {NAME_MAX_BYTES}"
    if len(os.fsencode(text)) > PATH_MAX_BYTES:
        return f"the path is {len(os.fsencode(text))} bytes long: at most {PATH_MAX_BYTES}"
    return None


def writable_dir_problem(path: str | Path) -> str | None:
    """Why a folder at ``path`` could not be created (with its parents) and written, without creating
    anything, or None: a name no file system takes, a file of that name or above it, no permission, a
    read-only file system."""
    why = path_name_problem(path)
    if why:
        return why
    path = Path(path)
    if path.exists() and not path.is_dir():
        return "a file of that name exists"
    existing = next((p for p in [path, *path.parents] if p.exists() or p.is_symlink()), Path("."))
    if not existing.is_dir():
        return f"{existing} is a file, not a folder" if existing.exists() else f"{existing} is a broken link"
    try:
        if os.statvfs(existing).f_flag & os.ST_RDONLY:
            return f"{existing} is on a read-only file system"
    except OSError:
        pass
    if not os.access(existing, os.W_OK | os.X_OK):
        return f"no permission to write in {existing}"
    # root passes every access check, and /proc or /sys answer like folders: try a file there
    try:
        fd, probe = tempfile.mkstemp(prefix=".biobot-write-probe-", dir=existing)
    except OSError as exc:
        return f"{existing} does not take new files ({exc.strerror or exc})"
    os.close(fd)
    os.unlink(probe)
    return None


def writable_file_problem(path: str | Path) -> str | None:
    """Why file ``path`` could not be written (its missing folders created), without creating
    anything, or None."""
    why = path_name_problem(path)
    if why:
        return why
    path = Path(path)
    if path.is_dir():
        return "a folder of that name exists"
    if path.exists() and not os.access(path, os.W_OK):
        return "no permission to write it"
    if path.parent.exists() and not path.parent.is_dir():
        return f"{path.parent} is a file, not a folder"
    return writable_dir_problem(path.parent)


def _ensure(problem, path: str | Path, what: str) -> Path:
    why = problem(path)
    if why:
        raise OutputError(f"{path}: {what} cannot be written: {why}")
    return Path(path)


def ensure_writable_dir(path: str | Path, what: str = "output folder") -> Path:
    """``path`` as a Path if a folder can be created and written there (nothing is left behind).

    Raises:
        OutputError: ``<path>: <what> cannot be written: <why>``.
    """
    return _ensure(writable_dir_problem, path, what)


def ensure_writable_file(path: str | Path, what: str = "output file") -> Path:
    """``path`` as a Path if the file can be written there (nothing is left behind).

    Raises:
        OutputError: ``<path>: <what> cannot be written: <why>``.
    """
    return _ensure(writable_file_problem, path, what)


def refuse_to_replace(path: str | Path, what: str, overwrite: bool, hint: str = "use --overwrite to replace") -> None:
    """Unless ``overwrite``: refuse a file that exists at ``path``, or a folder there that holds anything
    (the outputs of an earlier command), as ``run`` and ``study`` refuse their folders.

    Raises:
        OutputError: ``<path>: <what> already exists (...); <hint> it``, naming a few of a folder's files.
    """
    path = Path(path)
    if overwrite or not path.exists():
        return
    if path.is_dir():
        held = sorted(p.name for p in path.iterdir())
        if not held:
            return
        shown = ", ".join(held[:3]) + (f" and {len(held) - 3} more" if len(held) > 3 else "")
        raise OutputError(f"{path}: {what} already holds files ({shown}); {hint} them, or give another folder")
    raise OutputError(f"{path}: {what} already exists; {hint} it")


def make_output_dir(path: str | Path, what: str = "output folder") -> Path:
    """Create folder ``path`` (and its parents) for a command's output, checked first
    (``ensure_writable_dir``); the folder, as a Path.

    Raises:
        OutputError: ``<path>: <what> cannot be written: <why>``.
    """
    path = ensure_writable_dir(path, what)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{path}: {what} cannot be written: {exc.strerror or exc}") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise OutputError(f"{path}: {what} cannot be written: no permission to write in it")
    return path


def write_text_file(path: str | Path, text: str, what: str = "output file") -> Path:
    """Write ``text`` to ``path``, creating its missing folders; checked first (``ensure_writable_file``).

    Raises:
        OutputError: the file cannot be written (named, with the reason).
    """
    path = ensure_writable_file(path, what)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    except OSError as exc:
        raise OutputError(f"{path}: {what} cannot be written: {exc.strerror or exc}") from None
    return path


class LockHeld(Exception):
    """``HolderLock``: another process holds the lock; ``who`` is what it wrote in the file."""

    def __init__(self, who: str):
        super().__init__(who)
        self.who = who


class HolderLock:
    """An exclusive, non-blocking lock (flock) on the file ``path`` that names its holder to a second
    taker: the one mechanism of the result folders' ``.lock`` (results.store.FolderLock) and the
    importer's ``.import.lock``. ``remove``: the file goes when the lock is released.

    Raises:
        OSError: the file cannot be opened.
        LockHeld: another process holds it (``who``: the holder it named).
    """

    def __init__(self, path: Path, holder: str, remove: bool = False):
        import fcntl

        self.path, self._remove = Path(path), remove
        self._fh = self.path.open("a+")
        try:
            fcntl.flock(self._fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._fh.seek(0)
            who = self._fh.read().strip() or "another process"
            self._fh.close()
            raise LockHeld(who) from None
        self._fh.seek(0)
        self._fh.truncate()
        self._fh.write(holder + "\n")
        self._fh.flush()

    def close(self) -> None:
        import fcntl

        if not self._fh.closed:
            fcntl.flock(self._fh, fcntl.LOCK_UN)
            self._fh.close()
            if self._remove:
                self.path.unlink(missing_ok=True)
