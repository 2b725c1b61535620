"""FMU files and their model descriptions: read once per file version and checked (a zip, a
description that parses, an interface, a binary for this platform); every problem an
``FmuError`` naming the file."""

from __future__ import annotations

import functools
import zipfile
from pathlib import Path

from fmpy import read_model_description

from ..errors import FmuError


def platform_dirs() -> list[str]:
    """Binary folders of this platform: FMI 2.0 names (linux64) and FMI 3.0 tuples (x86_64-linux)."""
    import fmpy

    return [f"binaries/{fmpy.platform}/", f"binaries/{fmpy.platform_tuple}/"]


def load_model_description(path: str | Path):
    """Read and sanity-check an FMU file; raise ``FmuError`` naming the file on any problem.

    A run reads each FMU's description many times (scenario check, interface binding, one per
    instance); the parse is done once per file version (path, size, modification time)."""
    path = Path(path)
    if not path.exists():
        raise FmuError(f"FMU not found: {path}")
    st = path.stat()
    return _checked_description(str(path), st.st_size, st.st_mtime_ns)


@functools.lru_cache(maxsize=64)
def _checked_description(path_str: str, size: int, mtime_ns: int):
    """The checks of load_model_description; keyed by the file's version. Errors are not cached."""
    path = Path(path_str)
    if not zipfile.is_zipfile(path):
        raise FmuError(f"{path} is not an FMU (not a zip archive)")
    try:
        md = read_model_description(str(path), validate=True)
    except Exception as exc:  # fmpy raises plain Exceptions with the parser's message
        raise FmuError(f"{path}: the model description cannot be read: {exc}") from exc
    if md.coSimulation is None and md.modelExchange is None:
        raise FmuError(f"{path}: the FMU has neither a co-simulation nor a model-exchange interface")
    with zipfile.ZipFile(path) as z:
        names = z.namelist()
    ident = (md.coSimulation or md.modelExchange).modelIdentifier
    if not any(n.startswith(d) and Path(n).stem == ident for d in platform_dirs() for n in names):
        raise FmuError(f"{path}: no binary for this platform ({', '.join(platform_dirs())}{ident}.*)")
    return md


def instantiation_token(md) -> str:
    """The GUID (FMI 2.0) or instantiation token (FMI 3.0) of a model description."""
    return md.guid if md.fmiVersion.startswith("2") else md.instantiationToken


def declared_unit(var) -> str | None:
    """A variable's unit: its own, or its declared type's."""
    if var.declaredType is not None and getattr(var.declaredType, "unit", None):
        return var.declaredType.unit
    return var.unit
