"""The build: the model folder through ``fmi/build.py`` (CMake, the machine's compiler) into
``DIR/fmi{2,3}/<NAME>.fmu``, and the output folder it happens in.

Takes the output folder, the name and the model folder's files; gives the FMUs. Before any work it checks
that the output folder can take them (``check_output_folder``: nothing the import would destroy, no
folder the build would damage); while it works it holds the folder (``Staging``: one import at a time,
``.import.lock``; a killed import's leftovers undone; the model folder generated in a temporary folder
and renamed only once built and checked, ``check_interface``); a failure leaves the earlier import's
folder and FMUs as they were.
"""

from __future__ import annotations

import os
import re
import secrets
import shutil
from pathlib import Path

from ...errors import OutputError
from ...fmi import build as fmu_build
from ...paths import BUILD_DIR, FMU_SOURCES, HolderLock, LockHeld
from ..interface import check_fmu
from .common import ImportFailure
from .model_folder import GENERATED_MARK, MODEL_FILES

DEFAULT_OUTPUT_DIR = BUILD_DIR / "imported"
# folders the output folder holds beside the model folders (fmi/build.py: the FMUs, CMake's build, the
# generated headers; `fmu build`'s native helper): a model folder of that name would replace one
OUTPUT_FOLDERS = ("fmi2", "fmi3", "cmake", "generated", "native")
# the project's own FMUs, built into the same fmi2/ and fmi3/ folders (system/build.py: the mechanics)
PROJECT_FMUS = (*fmu_build.PROJECT_MODELS, "BiobotMechanics")
LOCK_FILE = ".import.lock"


def output_folder_problem(out_dir: Path) -> str | None:
    """Why FMUs may not be built into ``out_dir`` (``fmu import -o``, ``fmu build --build-dir``), without
    creating anything, or None: it cannot be written, it lies in the project's FMU sources, a folder the
    build writes is a file there, or its ``cmake/`` folder holds another CMake project's build (which
    fmi/build.py would discard as a moved cache)."""
    from ...paths import writable_dir_problem

    why = writable_dir_problem(out_dir)
    if why:
        return f"cannot be written: {why}"
    try:
        resolved, sources = out_dir.resolve(), FMU_SOURCES.resolve()
    except OSError as exc:
        return f"cannot be resolved: {exc.strerror or exc}"
    if resolved == sources or sources in resolved.parents:
        return f"lies in the project's FMU sources ({FMU_SOURCES}): choose a folder outside them"
    for sub in ("fmi2", "fmi3", "cmake", "generated"):
        p = out_dir / sub
        if (p.exists() or p.is_symlink()) and not p.is_dir():
            return f"{p} is a file, not a folder (the build writes its {sub}/ folder there)"
    cache = out_dir / "cmake" / "CMakeCache.txt"
    if cache.is_file():
        text = cache.read_text(errors="replace")
        if "CMAKE_PROJECT_NAME:STATIC=" in text and "CMAKE_PROJECT_NAME:STATIC=biobot_cell_fmus" not in text:
            return f"{cache.parent} holds another CMake project's build, which the FMU build would discard"
    return None


def earlier_import_problem(folder: Path) -> str | None:
    """Why ``folder`` (``DIR/<NAME>``) may not be replaced by the import, or None: absent, empty, or an
    earlier import's model folder (only the files an import writes, its variables.toml an import's)."""
    if folder.is_symlink():
        return f"{folder} is a link, not an imported model's folder"
    if not folder.exists():
        return None
    if not folder.is_dir():
        return f"{folder} is a file, not an imported model's folder"
    names = sorted(p.name for p in folder.iterdir())
    if not names:
        return None
    others = [n for n in names if n not in MODEL_FILES]
    if others:
        listed = ", ".join(others[:3]) + (f" and {len(others) - 3} more" if len(others) > 3 else "")
        return f"{folder} holds files that no import wrote ({listed}), which the import would delete"
    try:
        first = (folder / "variables.toml").read_text(errors="replace").partition("\n")[0]
    except OSError:
        first = ""
    if GENERATED_MARK not in first:
        return f"{folder} holds a model folder that no import wrote (its variables.toml is not generated)"
    return None


def check_output_folder(path: Path, out_dir: Path, name: str) -> None:
    """The output folder can take the import of ``name``, checked before any work (OutputError)."""
    why = output_folder_problem(out_dir)
    if why:
        raise OutputError(f"{path}: -o {out_dir}: {why}")
    why = earlier_import_problem(out_dir / name)
    if why:
        raise OutputError(f"{path}: --name {name}: {why}: choose another --name or -o")
    for version in fmu_build.FMI_VERSIONS:
        target = fmu_build.fmu_path(name, version, out_dir)
        if target.is_dir() or (target.is_symlink() and not target.exists()):
            raise OutputError(f"{path}: --name {name}: {target} is not an FMU file: choose another --name or -o")


class ImportLock:
    """An exclusive lock on the output folder (``.import.lock``, flock) for one import: two imports into
    one folder share its cmake/ and generated/ folders and its build.log."""

    def __init__(self, out_dir: Path, path: Path):
        try:
            self._lock = HolderLock(out_dir / LOCK_FILE, f"pid {os.getpid()}: fmu import {path}")
        except OSError as exc:
            raise ImportFailure(f"{path}: -o {out_dir}: {LOCK_FILE} cannot be opened: {exc.strerror or exc}") from None
        except LockHeld as held:
            raise ImportFailure(
                f"{path}: -o {out_dir}: another import is building in this folder ({held.who}); wait for it or "
                "choose another -o"
            ) from None

    def close(self) -> None:
        self._lock.close()


def recover_killed_import(out_dir: Path, name: str) -> list[str]:
    """What an import of ``name`` killed outright (SIGKILL) left behind, undone under the lock: its
    temporary model folder removed, the FMUs of the last complete import put back."""
    notes = []
    for p in out_dir.glob(f".{name}.*"):
        if p.is_dir() and not p.is_symlink() and re.fullmatch(rf"\.{name}\.[A-Za-z0-9_]{{8}}", p.name):
            shutil.rmtree(p, ignore_errors=True)
    for version in fmu_build.FMI_VERSIONS:
        target = fmu_build.fmu_path(name, version, out_dir)
        kept = target.with_suffix(".fmu.previous")
        if kept.is_file():
            kept.replace(target)
            notes.append(f"{target.name} (FMI {version}.0) of the last complete import put back (an import was killed)")
    return notes


def make_temporary_folder(out_dir: Path, name: str) -> Path:
    """``out_dir/.<name>.<8 hex>``, made as any folder (its mode follows the umask: it becomes the model
    folder; tempfile.mkdtemp makes 0700)."""
    while True:
        tmp = out_dir / f".{name}.{secrets.token_hex(4)}"
        try:
            tmp.mkdir()
        except FileExistsError:
            continue
        return tmp


class Staging:
    """An import's hold on its output folder, from the lock to the rename (a context manager).

    Entering makes the output folder, takes the lock, undoes a killed import's leftovers (``recovered``:
    their notes), makes the temporary model folder (``folder``) and moves the FMUs of an earlier import
    of the name aside. ``write`` and ``build`` fill and build the folder, ``commit`` renames it to
    ``DIR/<NAME>``. Leaving by an exception (Ctrl-C and SIGTERM included) removes the temporary folder and
    this import's FMUs and puts the earlier import's back; the lock is released either way."""

    def __init__(self, out_dir: Path, name: str, path: Path):
        self.out_dir, self.name, self.path = out_dir, name, path
        self.recovered: list[str] = []
        self._previous: dict[int, Path] = {}

    def __enter__(self) -> Staging:
        from ...paths import make_output_dir

        self.out_dir = make_output_dir(self.out_dir, "import folder")
        self._lock = ImportLock(self.out_dir, self.path)
        try:
            self.recovered = recover_killed_import(self.out_dir, self.name)
            self.folder = make_temporary_folder(self.out_dir, self.name)
        except BaseException:
            self._lock.close()
            raise
        # the FMUs of an earlier import of this name: put back should this one fail
        previous = {v: fmu_build.fmu_path(self.name, v, self.out_dir) for v in fmu_build.FMI_VERSIONS}
        self._previous = {v: p for v, p in previous.items() if p.exists()}
        try:
            for p in self._previous.values():
                p.replace(p.with_suffix(".fmu.previous"))
        except BaseException:
            self._undo()
            self._lock.close()
            raise
        return self

    def write(self, files: dict[str, str]) -> None:
        for file_name, text in files.items():
            (self.folder / file_name).write_text(text)

    def build(self) -> dict[int, Path]:
        """FMI version -> the FMU built from the folder as it is."""
        built = fmu_build.build((self.name,), self.out_dir, fmu_build.FMU_SOURCES, {self.name: self.folder})
        return {v: built[(self.name, v)] for v in fmu_build.FMI_VERSIONS}

    def commit(self, fmus: dict[int, Path]) -> Path:
        """Rename the folder to ``DIR/<NAME>`` (replacing an earlier import's, which check_output_folder
        allowed); the model folder."""
        missing = [str(p) for p in fmus.values() if not p.is_file()]
        if missing:  # nothing but this import writes them while it holds the lock
            raise ImportFailure(f"{self.path}: the build did not leave {', '.join(missing)}")
        final = self.out_dir / self.name
        if final.exists():
            shutil.rmtree(final)
        self.folder.rename(final)
        return final

    def _undo(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)
        for version in fmu_build.FMI_VERSIONS:  # no FMU of a failed import (an earlier one's was moved aside)
            target = fmu_build.fmu_path(self.name, version, self.out_dir)
            target.unlink(missing_ok=True)
            target.with_suffix(".fmu.tmp").unlink(missing_ok=True)
        for p in self._previous.values():  # the earlier import's FMUs, with its folder, stay as they were
            if p.with_suffix(".fmu.previous").exists():
                p.with_suffix(".fmu.previous").replace(p)

    def __exit__(self, exc_type, exc, tb) -> bool:
        try:
            if exc_type is None:
                for p in self._previous.values():
                    p.with_suffix(".fmu.previous").unlink(missing_ok=True)
            else:
                self._undo()
        finally:
            self._lock.close()
        return False


def check_interface(fmus: dict[int, Path]) -> None:
    """Both FMUs conform to the cell-model interface, their binaries loaded (``fmu check``)."""
    for fmu in fmus.values():
        problems = check_fmu(fmu, load_binary=True)
        if problems:
            raise ImportFailure(f"{fmu}: the generated FMU misses the interface", problems)
